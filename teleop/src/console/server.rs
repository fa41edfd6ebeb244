//! The console's web server (axum on a single-threaded tokio runtime of its own): the page, the
//! HTTP API and the WebSocket.
//!
//! - `GET /` the page; `GET /api/state` the state (JSON); `GET /api/view/{operator,wrist,tripod}.jpg`
//!   the latest view;
//! - `POST /api/swap/{depth,mono}`, `POST /api/restart/{camera,pose,correspondence,arm}`,
//!   `POST /api/wizard/{start,accept,redo,cancel}`: the buttons;
//! - `GET /ws`: the state as text messages (5 per second) and each view as a binary message
//!   (one byte, its index in [`super::views::VIEWS`], then the JPEG) as it is drawn; a slow
//!   browser gets the newest only.
//!
//! Every request passes [`guard`] first ([`super::access`] decides): the token URL
//! (`/?token=...`) opens a session (an HttpOnly, SameSite=Strict cookie) and drops the token
//! from the address bar; anything else needs that cookie or `Authorization: Bearer`, the
//! console's own `Host` and origin, and for an action a JSON body.

use super::access::{Access, Request as Facts};
use super::tls::TlsListener;
use super::views::VIEWS;
use super::{ConsoleCommand, Shared};
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use shared_types::calibration::WizardAction;
use shared_types::config::PoseVariant;
use shared_types::Stage;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

const INDEX: &str = include_str!("index.html");

/// What a request without a session sees: how to get one.
const LOCKED: &str = "<!doctype html><meta charset=utf-8><title>rgbd-teleop console</title>\
<p>This console needs its token. Open the URL <code>teleop</code> printed when it started \
(<code>http://HOST:PORT/?token=...</code>), or print it again with <code>teleop console-url</code> \
(<code>--viewer</code> for the look-only one). Scripts send <code>Authorization: Bearer TOKEN</code>.";

fn value_of(h: &HeaderMap, name: header::HeaderName) -> Option<&str> {
    h.get(name).and_then(|v| v.to_str().ok())
}

fn refuse(status: u16, text: String, page: bool) -> Response {
    let status = StatusCode::from_u16(status).unwrap_or(StatusCode::FORBIDDEN);
    if page {
        (status, Html(LOCKED)).into_response()
    } else {
        (status, text).into_response()
    }
}

/// Lets a request through only as [`Access`] says, and opens a session for the token URL.
async fn guard(State(access): State<Arc<Access>>, req: axum::extract::Request, next: Next) -> Response {
    let h = req.headers();
    let facts = Facts {
        acts: req.method() != Method::GET && req.method() != Method::HEAD,
        host: value_of(h, header::HOST),
        origin: value_of(h, header::ORIGIN),
        fetch_site: h.get("sec-fetch-site").and_then(|v| v.to_str().ok()),
        authorization: value_of(h, header::AUTHORIZATION),
        cookie: value_of(h, header::COOKIE),
        content_type: value_of(h, header::CONTENT_TYPE),
    };
    let page = req.uri().path() == "/";
    let token = req
        .uri()
        .query()
        .and_then(|q| q.split('&').find_map(|kv| kv.strip_prefix("token=")));
    let mut response = match (page, token) {
        (true, Some(token)) => match (access.check_sender(&facts), access.role_of(token)) {
            (Err(refusal), _) => refuse(refusal.status(), refusal.to_string(), false),
            (Ok(()), None) => refuse(401, String::new(), true),
            (Ok(()), Some(role)) => {
                tracing::info!(?role, "console: a browser opened a session");
                let token = match role {
                    super::access::Role::Operator => access.operator_token(),
                    super::access::Role::Viewer => access.viewer_token(),
                };
                let mut r = (StatusCode::SEE_OTHER, [(header::LOCATION, "/")]).into_response();
                if let Ok(v) = HeaderValue::from_str(&access.set_cookie(token)) {
                    r.headers_mut().insert(header::SET_COOKIE, v);
                }
                r
            }
        },
        _ => match access.check(&facts) {
            Ok(_) => next.run(req).await,
            Err(refusal) => {
                tracing::debug!(path = %req.uri().path(), %refusal, "console: refused");
                refuse(
                    refusal.status(),
                    refusal.to_string(),
                    page && refusal.status() == 401,
                )
            }
        },
    };
    // never framed by another page, never cached, never a referrer with a token in it
    let h = response.headers_mut();
    h.insert(
        "content-security-policy",
        HeaderValue::from_static("frame-ancestors 'none'"),
    );
    h.insert("x-frame-options", HeaderValue::from_static("DENY"));
    h.insert("referrer-policy", HeaderValue::from_static("no-referrer"));
    h.entry(header::CACHE_CONTROL)
        .or_insert(HeaderValue::from_static("no-store"));
    response
}

/// How the console is served: plain HTTP (loopback, or `--console-insecure`) or HTTPS.
pub enum Transport {
    /// Plain HTTP.
    Plain,
    /// HTTPS with this certificate.
    Tls(tokio_rustls::TlsAcceptor),
}

/// Serves until `shared.stop`.
pub fn serve(
    listener: std::net::TcpListener,
    transport: Transport,
    access: Arc<Access>,
    shared: Arc<Shared>,
) {
    let rt = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            tracing::error!(error = %e, "console off: no async runtime");
            return;
        }
    };
    rt.block_on(async move {
        let listener = match tokio::net::TcpListener::from_std(listener) {
            Ok(l) => l,
            Err(e) => {
                tracing::error!(error = %e, "console off");
                return;
            }
        };
        let stop = shared.clone();
        let app = Router::new()
            .route("/", get(|| async { Html(INDEX) }))
            .route("/api/state", get(state))
            .route("/api/view/{name}", get(view))
            .route("/api/swap/{variant}", post(swap))
            .route("/api/restart/{stage}", post(restart))
            .route("/api/wizard/{action}", post(wizard))
            .route("/api/episode/{action}", post(episode))
            .route("/ws", get(ws))
            .with_state(shared)
            .layer(axum::middleware::from_fn_with_state(access, guard));
        let shutdown = async move {
            while !stop.stop.load(Ordering::Relaxed) {
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        };
        let served = match transport {
            Transport::Plain => axum::serve(listener, app).with_graceful_shutdown(shutdown).await,
            Transport::Tls(acceptor) => match TlsListener::new(listener, acceptor) {
                Ok(l) => axum::serve(l, app).with_graceful_shutdown(shutdown).await,
                Err(e) => Err(e),
            },
        };
        if let Err(e) = served {
            tracing::error!(error = %e, "console stopped");
        }
    });
}

async fn state(State(s): State<Arc<Shared>>) -> Response {
    let body = s.state.borrow().clone();
    ([(header::CONTENT_TYPE, "application/json")], body.to_string()).into_response()
}

async fn view(State(s): State<Arc<Shared>>, Path(name): Path<String>) -> Response {
    let Some(i) = VIEWS.iter().position(|v| name == format!("{v}.jpg")) else {
        return (
            StatusCode::NOT_FOUND,
            format!("no view {name}: operator.jpg, wrist.jpg or tripod.jpg"),
        )
            .into_response();
    };
    s.last_view_request_ns
        .store(stage_runtime::time::monotonic_ns(), Ordering::Relaxed);
    let mut rx = s.views[i].subscribe();
    // the views are drawn only while someone looks: wait a moment for the first one
    let now = rx.borrow().clone();
    let jpeg = match now {
        Some(j) => Some(j),
        None => tokio::time::timeout(Duration::from_secs(3), rx.wait_for(|v| v.is_some()))
            .await
            .ok()
            .and_then(|r| r.ok().and_then(|v| v.clone())),
    };
    match jpeg {
        Some(j) => (
            [
                (header::CONTENT_TYPE, "image/jpeg"),
                (header::CACHE_CONTROL, "no-store"),
            ],
            j.to_vec(),
        )
            .into_response(),
        None => (
            StatusCode::SERVICE_UNAVAILABLE,
            format!("no {name} frames yet (is that camera running?)"),
        )
            .into_response(),
    }
}

fn send(s: &Shared, c: ConsoleCommand) -> Response {
    let said = format!("{c:?}");
    s.command(c);
    (StatusCode::ACCEPTED, said).into_response()
}

/// `POST /api/episode/start|stop|discard`, the start with `{"task": "..."}` (optional: the
/// last episode's task).
async fn episode(
    State(s): State<Arc<Shared>>,
    Path(action): Path<String>,
    Json(body): Json<serde_json::Value>,
) -> Response {
    use crate::record::EpisodeCommand;
    let command = match action.as_str() {
        "start" => {
            let task = match body.get("task") {
                None | Some(serde_json::Value::Null) => None,
                Some(serde_json::Value::String(t)) if t.len() <= shared_types::control::TASK_BYTES => {
                    Some(t.clone())
                }
                Some(serde_json::Value::String(_)) => {
                    return (
                        StatusCode::BAD_REQUEST,
                        format!(
                            "the task text is at most {} bytes",
                            shared_types::control::TASK_BYTES
                        ),
                    )
                        .into_response()
                }
                Some(_) => return (StatusCode::BAD_REQUEST, "task must be a string").into_response(),
            };
            EpisodeCommand::Start(task)
        }
        "stop" => EpisodeCommand::Stop,
        "discard" => EpisodeCommand::Discard,
        _ => {
            return (
                StatusCode::BAD_REQUEST,
                "the episode actions are start, stop, discard",
            )
                .into_response()
        }
    };
    send(&s, ConsoleCommand::Episode(command))
}

async fn swap(
    State(s): State<Arc<Shared>>,
    Path(variant): Path<String>,
    Json(_): Json<serde_json::Value>,
) -> Response {
    match variant.as_str() {
        "depth" => send(&s, ConsoleCommand::Swap(PoseVariant::Depth)),
        "mono" => send(&s, ConsoleCommand::Swap(PoseVariant::Mono)),
        _ => (StatusCode::BAD_REQUEST, "the pose variant is depth or mono").into_response(),
    }
}

async fn restart(
    State(s): State<Arc<Shared>>,
    Path(stage): Path<String>,
    Json(_): Json<serde_json::Value>,
) -> Response {
    match stage.parse::<Stage>() {
        Ok(stage) => send(&s, ConsoleCommand::Restart(stage)),
        Err(e) => (StatusCode::BAD_REQUEST, e).into_response(),
    }
}

async fn wizard(
    State(s): State<Arc<Shared>>,
    Path(action): Path<String>,
    Json(_): Json<serde_json::Value>,
) -> Response {
    let action = match action.as_str() {
        "start" => WizardAction::Start,
        "accept" => WizardAction::Accept,
        "redo" => WizardAction::Redo,
        "cancel" => WizardAction::Cancel,
        _ => {
            return (
                StatusCode::BAD_REQUEST,
                "the wizard's actions are start, accept, redo, cancel",
            )
                .into_response()
        }
    };
    send(&s, ConsoleCommand::Wizard(action))
}

async fn ws(State(s): State<Arc<Shared>>, upgrade: WebSocketUpgrade) -> Response {
    upgrade.on_upgrade(move |socket| client(socket, s))
}

async fn send_view(
    socket: &mut WebSocket,
    i: usize,
    rx: &mut tokio::sync::watch::Receiver<Option<Arc<Vec<u8>>>>,
) -> bool {
    let jpeg = rx.borrow_and_update().clone();
    let Some(j) = jpeg else { return true };
    let mut msg = Vec::with_capacity(j.len() + 1);
    msg.push(i as u8);
    msg.extend_from_slice(&j);
    socket.send(Message::Binary(msg.into())).await.is_ok()
}

async fn client(mut socket: WebSocket, s: Arc<Shared>) {
    s.clients.fetch_add(1, Ordering::Relaxed);
    let [mut v0, mut v1, mut v2] = [0, 1, 2].map(|i| s.views[i].subscribe());
    let mut tick = tokio::time::interval(Duration::from_millis(200));
    loop {
        let ok = tokio::select! {
            _ = tick.tick() => {
                let state = s.state.borrow().clone();
                socket.send(Message::Text(state.to_string().into())).await.is_ok()
            }
            r = v0.changed() => r.is_ok() && send_view(&mut socket, 0, &mut v0).await,
            r = v1.changed() => r.is_ok() && send_view(&mut socket, 1, &mut v1).await,
            r = v2.changed() => r.is_ok() && send_view(&mut socket, 2, &mut v2).await,
            incoming = socket.recv() => !matches!(incoming, Some(Ok(Message::Close(_))) | None | Some(Err(_))),
        };
        if !ok || s.stop.load(Ordering::Relaxed) {
            break;
        }
    }
    s.clients.fetch_sub(1, Ordering::Relaxed);
}
