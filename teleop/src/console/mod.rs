//! The operator console: what the paper's operator sees and does, in a browser. `teleop run`
//! and `teleop demo` serve it (default `127.0.0.1:7070`, `--console ADDR`, `--console off`):
//! the operator camera with the hands drawn, the robot's wrist and tripod cameras, the state
//! (alpha and its last minute, clutch, gripper, calibration and its quality, each stage's rate,
//! latency, health and restarts), buttons to swap the pose variant and restart a stage, and the
//! calibration wizard. Live over a WebSocket (JSON state, JPEG views); the same over a plain
//! HTTP API for scripts.
//!
//! The web server runs on a thread of its own; the supervisor hands it each state
//! ([`Console::update`]) and takes its commands ([`Console::commands`]); the views are drawn on a
//! third thread ([`views`]). Nothing here ever blocks the supervisor: every hand-over is "latest
//! wins".
//!
//! Only the operator gets in ([`access`]): a token per run in the URL printed at start (and by
//! `teleop console-url`), a look-only viewer token beside it, the console's own `Host` and
//! origin, and beyond loopback HTTPS ([`tls`]) unless `--console-insecure`.

pub mod access;
pub mod draw;
mod server;
pub mod state;
pub mod tls;
pub mod views;

use crate::config::ConsoleConfig;
use shared_types::calibration::WizardAction;
use shared_types::config::PoseVariant;
use shared_types::Stage;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use tokio::sync::watch;

/// What a console button asks the supervisor.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConsoleCommand {
    /// An episode button (start with a task text, stop, discard).
    Episode(crate::record::EpisodeCommand),
    /// Run this pose variant.
    Swap(PoseVariant),
    /// Restart this stage.
    Restart(Stage),
    /// A calibration wizard button.
    Wizard(WizardAction),
}

/// What the threads share.
pub struct Shared {
    /// The latest JPEG of each view ([`views::VIEWS`]).
    pub views: [watch::Sender<Option<Arc<Vec<u8>>>>; 3],
    /// The latest state, as JSON.
    pub state: watch::Sender<Arc<String>>,
    /// Open WebSockets.
    pub clients: AtomicUsize,
    /// When a view was last asked for over HTTP (CLOCK_MONOTONIC ns).
    pub last_view_request_ns: AtomicU64,
    /// Set to stop the threads.
    pub stop: AtomicBool,
    commands: std::sync::Mutex<std::sync::mpsc::Sender<ConsoleCommand>>,
}

impl Shared {
    /// Whether anybody looks at the views (an open page, or a view fetched in the last 5 s).
    pub fn watched(&self) -> bool {
        let recent = stage_runtime::time::monotonic_ns()
            .saturating_sub(self.last_view_request_ns.load(Ordering::Relaxed))
            < 5_000_000_000;
        self.clients.load(Ordering::Relaxed) > 0 || recent
    }

    fn command(&self, c: ConsoleCommand) {
        if let Ok(tx) = self.commands.lock() {
            let _ = tx.send(c);
        }
    }
}

/// A running console.
pub struct Console {
    shared: Arc<Shared>,
    commands: std::sync::mpsc::Receiver<ConsoleCommand>,
    threads: Vec<std::thread::JoinHandle<()>>,
    addr: SocketAddr,
    urls: ConsoleUrls,
    record: PathBuf,
}

/// Where a running console is, as `teleop console-url` reads it.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct ConsoleUrls {
    /// The operator's URL, with its token.
    pub url: String,
    /// The look-only URL, with the viewer's token.
    pub viewer_url: String,
    /// Over HTTPS: the certificate's SHA-256 fingerprint.
    pub fingerprint: Option<String>,
    /// The supervisor serving it.
    pub pid: u32,
}

/// The file where the console of `domain` keeps its URLs while it runs (owner-only).
pub fn urls_file(domain: &str) -> PathBuf {
    stage_runtime::paths::home()
        .join("consoles")
        .join(format!("{domain}.json"))
}

/// The URLs of the console running for `domain`.
pub fn running_urls(domain: &str) -> Result<ConsoleUrls, String> {
    let path = urls_file(domain);
    let text = std::fs::read_to_string(&path).map_err(|_| {
        format!("no console is running for domain `{domain}` (no {}): start `teleop run` or `teleop demo`, or pass --domain", path.display())
    })?;
    let urls: ConsoleUrls =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e} (delete it)", path.display()))?;
    let alive = rustix::process::Pid::from_raw(urls.pid as i32)
        .is_some_and(|p| rustix::process::test_kill_process(p).is_ok());
    if !alive {
        return Err(format!(
            "the console of domain `{domain}` (pid {}) is no longer running",
            urls.pid
        ));
    }
    Ok(urls)
}

/// The addresses of this machine's interfaces (for a console bound to 0.0.0.0 or ::).
fn interface_addresses() -> Vec<std::net::IpAddr> {
    let mut out = Vec::new();
    let mut list: *mut libc::ifaddrs = std::ptr::null_mut();
    // SAFETY: getifaddrs fills `list` with a linked list that we only read and then free once
    // with freeifaddrs; each `ifa_addr` is null or points to a sockaddr of its `sa_family`.
    unsafe {
        if libc::getifaddrs(&mut list) != 0 {
            return out;
        }
        let mut at = list;
        while let Some(ifa) = at.as_ref() {
            if let Some(sa) = ifa.ifa_addr.as_ref() {
                match i32::from(sa.sa_family) {
                    libc::AF_INET => {
                        let v4 = &*(ifa.ifa_addr as *const libc::sockaddr_in);
                        out.push(std::net::Ipv4Addr::from(u32::from_be(v4.sin_addr.s_addr)).into());
                    }
                    libc::AF_INET6 => {
                        let v6 = &*(ifa.ifa_addr as *const libc::sockaddr_in6);
                        out.push(std::net::Ipv6Addr::from(v6.sin6_addr.s6_addr).into());
                    }
                    _ => {}
                }
            }
            at = ifa.ifa_next;
        }
        libc::freeifaddrs(list);
    }
    out
}

/// Why the console could not start.
#[derive(Debug, thiserror::Error)]
pub enum ConsoleError {
    /// The address is taken or not ours.
    #[error("cannot serve the console on {addr}: {source} (another run holds the port? pass --console ADDR or --console off)")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// HTTPS could not be set up.
    #[error("cannot serve the console over HTTPS: {0} (or pass --console-insecure for plain HTTP, which exposes the token, the camera and the arm to the network)")]
    Tls(#[from] tls::TlsError),
    /// No random tokens, or no file for `teleop console-url`.
    #[error("cannot make the console's tokens or write {path}: {source}")]
    Session {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

impl Console {
    /// Serves the console on `addr` for the pipeline on `domain`, the views at `views_hz`; who
    /// may reach it as `config` says (HTTPS beyond loopback unless `config.insecure`).
    pub fn start(
        addr: SocketAddr,
        domain: &str,
        views_hz: f64,
        config: &ConsoleConfig,
    ) -> Result<Self, ConsoleError> {
        let listener =
            std::net::TcpListener::bind(addr).map_err(|source| ConsoleError::Bind { addr, source })?;
        let addr = listener.local_addr().unwrap_or(addr);
        listener
            .set_nonblocking(true)
            .map_err(|source| ConsoleError::Bind { addr, source })?;
        let record = urls_file(domain);
        let session = |source| ConsoleError::Session {
            path: record.clone(),
            source,
        };
        let interfaces = if addr.ip().is_unspecified() {
            interface_addresses()
        } else {
            Vec::new()
        };
        let names = access::host_names(addr, &config.hosts, &interfaces);
        let https = !addr.ip().is_loopback() && !config.insecure;
        let tls = if https {
            Some(tls::load(
                config,
                &stage_runtime::paths::home().join("console-tls"),
                &names,
            )?)
        } else {
            None
        };
        let access = access::Access::new(
            &names,
            addr.port(),
            https,
            access::Token::generate().map_err(session)?,
            access::Token::generate().map_err(session)?,
        );
        let shown = if addr.ip().is_unspecified() || addr.ip().is_loopback() {
            if addr.is_ipv6() && !addr.ip().is_loopback() {
                format!("[::1]:{}", addr.port())
            } else {
                format!("127.0.0.1:{}", addr.port())
            }
        } else {
            addr.to_string()
        };
        let scheme = if https { "https" } else { "http" };
        let urls = ConsoleUrls {
            url: format!("{scheme}://{shown}/?token={}", access.operator_token().as_str()),
            viewer_url: format!("{scheme}://{shown}/?token={}", access.viewer_token().as_str()),
            fingerprint: tls.as_ref().map(|t| t.fingerprint.clone()),
            pid: std::process::id(),
        };
        if let Some(dir) = record.parent() {
            use std::os::unix::fs::DirBuilderExt;
            std::fs::DirBuilder::new()
                .recursive(true)
                .mode(0o700)
                .create(dir)
                .map_err(session)?;
        }
        let json = serde_json::to_string_pretty(&urls).map_err(|e| session(std::io::Error::other(e)))?;
        crate::certs::write_private(&record, &json).map_err(session)?;
        if !addr.ip().is_loopback() && config.insecure {
            tracing::warn!(
                "console on {addr} over plain HTTP (--console-insecure): anyone on the network path can read the token, the operator camera and the state, and with the token drive the arm"
            );
        }
        let transport = match tls {
            Some(t) => server::Transport::Tls(t.acceptor),
            None => server::Transport::Plain,
        };
        let access = Arc::new(access);
        let (tx, rx) = std::sync::mpsc::channel();
        let shared = Arc::new(Shared {
            views: std::array::from_fn(|_| watch::channel(None).0),
            state: watch::channel(Arc::new("{}".to_owned())).0,
            clients: AtomicUsize::new(0),
            last_view_request_ns: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            commands: std::sync::Mutex::new(tx),
        });
        let mut threads = Vec::new();
        let s = shared.clone();
        threads.push(std::thread::spawn(move || {
            server::serve(listener, transport, access, s)
        }));
        let (s, d) = (shared.clone(), domain.to_owned());
        threads.push(std::thread::spawn(move || views::run(d, s, views_hz)));
        Ok(Self {
            shared,
            commands: rx,
            threads,
            addr,
            urls,
            record,
        })
    }

    /// Where it is served.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Its URLs (with their tokens) and certificate.
    pub fn urls(&self) -> &ConsoleUrls {
        &self.urls
    }

    /// Hands the console the latest state (JSON).
    pub fn update(&self, state: serde_json::Value) {
        self.shared.state.send_replace(Arc::new(state.to_string()));
    }

    /// Makes the views be drawn as if a browser were watching (benchmarks, tests).
    pub fn watch(&self) {
        self.shared
            .last_view_request_ns
            .store(stage_runtime::time::monotonic_ns(), Ordering::Relaxed);
    }

    /// The buttons pressed since the last call.
    pub fn commands(&self) -> Vec<ConsoleCommand> {
        self.commands.try_iter().collect()
    }
}

impl Drop for Console {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        let _ = std::fs::remove_file(&self.record);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
