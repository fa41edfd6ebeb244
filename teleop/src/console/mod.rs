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

pub mod draw;
mod server;
pub mod state;
pub mod views;

use shared_types::calibration::WizardAction;
use shared_types::config::PoseVariant;
use shared_types::Stage;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use tokio::sync::watch;

/// What a console button asks the supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConsoleCommand {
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
}

impl Console {
    /// Serves the console on `addr` for the pipeline on `domain`, the views at `views_hz`.
    pub fn start(addr: SocketAddr, domain: &str, views_hz: f64) -> Result<Self, ConsoleError> {
        let listener =
            std::net::TcpListener::bind(addr).map_err(|source| ConsoleError::Bind { addr, source })?;
        let addr = listener.local_addr().unwrap_or(addr);
        listener
            .set_nonblocking(true)
            .map_err(|source| ConsoleError::Bind { addr, source })?;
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
        threads.push(std::thread::spawn(move || server::serve(listener, s)));
        let (s, d) = (shared.clone(), domain.to_owned());
        threads.push(std::thread::spawn(move || views::run(d, s, views_hz)));
        Ok(Self {
            shared,
            commands: rx,
            threads,
            addr,
        })
    }

    /// Where it is served.
    pub fn addr(&self) -> SocketAddr {
        self.addr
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
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
