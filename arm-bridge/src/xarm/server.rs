//! `arm-bridge serve-xarm`: the simulated arm behind the xArm controller's sockets (control on
//! 502, reports on 30001-30003, all shifted by `port_offset`), so that the vendor's SDK and the
//! bridge's own xArm driver can drive the simulation exactly as they would drive the robot.

use super::controller::SimController;
use super::protocol::{FrameBuffer, CONTROL_PORT, REPORT_NORMAL_PORT, REPORT_REAL_PORT, REPORT_RICH_PORT};
use crate::backend::ArmBackend;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Where and how fast the simulated controller serves.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// Address to bind (loopback by default).
    pub bind: String,
    /// Added to every vendor port (0: 502, 30001, 30002, 30003).
    pub port_offset: u16,
    /// Real-time report rate (port 30003), Hz.
    pub real_report_hz: f64,
    /// Normal and rich report rate (ports 30001, 30002), Hz.
    pub report_hz: f64,
}

impl Default for ServeConfig {
    fn default() -> Self {
        Self {
            bind: "127.0.0.1".into(),
            port_offset: 0,
            real_report_hz: 100.0,
            report_hz: 10.0,
        }
    }
}

/// Why serving failed.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// A port could not be bound.
    #[error("cannot listen on {addr}: {source} (is another controller or serve-xarm running? ports below 1024 need root: use --port-offset)")]
    Bind {
        /// The address.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// The simulation failed.
    #[error(transparent)]
    Backend(#[from] crate::backend::BackendError),
}

/// A port shifted by the offset.
pub fn port(base: u16, offset: u16) -> u16 {
    base.saturating_add(offset)
}

fn lock(c: &Mutex<SimController>) -> std::sync::MutexGuard<'_, SimController> {
    c.lock().unwrap_or_else(|p| p.into_inner())
}

fn serve_control(stream: TcpStream, controller: Arc<Mutex<SimController>>) {
    let peer = stream.peer_addr().map(|a| a.to_string()).unwrap_or_default();
    tracing::info!(%peer, "serve-xarm: control client connected");
    let _ = stream.set_nodelay(true);
    let mut reader = match stream.try_clone() {
        Ok(s) => s,
        Err(_) => return,
    };
    let mut writer = stream;
    let mut frames = FrameBuffer::default();
    let mut buf = [0u8; 2048];
    loop {
        let n = match reader.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        frames.push(&buf[..n]);
        loop {
            match frames.next_frame() {
                Ok(Some(f)) => {
                    let reply = lock(&controller).handle(&f);
                    if let Some(r) = reply {
                        if writer.write_all(&r.encode()).is_err() {
                            return;
                        }
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(%peer, error = %e, "serve-xarm: closing the connection");
                    return;
                }
            }
        }
    }
    tracing::info!(%peer, "serve-xarm: control client left");
}

fn serve_reports(mut stream: TcpStream, port: u16, hz: f64, controller: Arc<Mutex<SimController>>) {
    let _ = stream.set_nodelay(true);
    let period = Duration::from_secs_f64(1.0 / hz);
    let mut next = Instant::now();
    loop {
        let frame = lock(&controller).report().encode(port);
        if stream.write_all(&frame).is_err() {
            return;
        }
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
}

fn listen(addr: &str) -> Result<TcpListener, ServeError> {
    TcpListener::bind(addr).map_err(|source| ServeError::Bind {
        addr: addr.to_owned(),
        source,
    })
}

/// Serves while `running()` says so: the sockets on their threads, the physics paced at its
/// control rate on this one. Returns the controller as it ended.
pub fn serve(
    controller: SimController,
    config: &ServeConfig,
    mut running: impl FnMut() -> bool,
) -> Result<Arc<Mutex<SimController>>, ServeError> {
    let period = Duration::from_secs_f64(controller.arm.period());
    let controller = Arc::new(Mutex::new(controller));
    let control = listen(&format!(
        "{}:{}",
        config.bind,
        port(CONTROL_PORT, config.port_offset)
    ))?;
    let mut report_listeners = Vec::new();
    for (base, hz) in [
        (REPORT_NORMAL_PORT, config.report_hz),
        (REPORT_RICH_PORT, config.report_hz),
        (REPORT_REAL_PORT, config.real_report_hz),
    ] {
        let p = port(base, config.port_offset);
        report_listeners.push((listen(&format!("{}:{p}", config.bind))?, base, hz));
    }
    tracing::info!(
        bind = %config.bind,
        control = port(CONTROL_PORT, config.port_offset),
        reports = format!(
            "{},{},{}",
            port(REPORT_NORMAL_PORT, config.port_offset),
            port(REPORT_RICH_PORT, config.port_offset),
            port(REPORT_REAL_PORT, config.port_offset)
        ),
        "serve-xarm: the simulated xArm7 is listening"
    );
    {
        let c = controller.clone();
        std::thread::spawn(move || {
            for s in control.incoming().flatten() {
                let c = c.clone();
                std::thread::spawn(move || serve_control(s, c));
            }
        });
    }
    for (listener, base, hz) in report_listeners {
        let c = controller.clone();
        std::thread::spawn(move || {
            for s in listener.incoming().flatten() {
                let c = c.clone();
                std::thread::spawn(move || serve_reports(s, base, hz, c));
            }
        });
    }
    let start = Instant::now();
    let mut ticks = 0u64;
    while running() {
        lock(&controller).step()?;
        ticks += 1;
        if ticks.is_multiple_of(1000) {
            let c = lock(&controller);
            tracing::info!(servo_frames = c.servo_frames(), "serve-xarm");
        }
        std::thread::sleep((start + period.mul_f64(ticks as f64)).saturating_duration_since(Instant::now()));
    }
    Ok(controller)
}
