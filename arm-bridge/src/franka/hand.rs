//! The Franka Hand through its own server (TCP 1338, state over UDP), on its own thread: the
//! hand's commands block until it has moved (a second or so), so they never run on the
//! bridge's thread. The operator's gripper value is taken as open or closed with hysteresis
//! (the hand is a slow two-finger gripper; peers drive it the same way): closing is a Grasp
//! that holds anything from 0 to 8 cm wide at 40 N, opening a Move to the full width. A new
//! wish while a command runs stops it first. A hand that is not there is reported once and
//! looked for again every few seconds; the arm runs without it.

use super::protocol::{self as p, GripperCommand, GripperState, ReplyBuffer, GRIPPER_VERSION};
use std::io::{ErrorKind, Read, Write};
use std::net::{TcpStream, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Close above this gripper value, open below [`OPEN_BELOW`].
const CLOSE_ABOVE: f64 = 0.6;
/// Open below this gripper value.
const OPEN_BELOW: f64 = 0.4;
/// The hand's full opening, m.
const MAX_WIDTH: f64 = 0.08;
/// Finger speed, m/s (the hand's limit is 0.1).
const SPEED: f64 = 0.08;
/// Grasping force, N (the hand holds up to 70 N continuously).
const FORCE: f64 = 40.0;
/// A missing hand is looked for again this often.
const RETRY: Duration = Duration::from_secs(3);

const WISH_NONE: u8 = 0;
const WISH_OPEN: u8 = 1;
const WISH_CLOSED: u8 = 2;

#[derive(Debug, Default)]
struct Shared {
    wish: AtomicU8,
    width: AtomicU64,
    max_width: AtomicU64,
    grasping: AtomicBool,
    stop: AtomicBool,
}

/// The hand's driver.
#[derive(Debug)]
pub struct Hand {
    shared: Arc<Shared>,
    thread: Option<std::thread::JoinHandle<()>>,
    closed: bool,
}

impl Hand {
    /// Starts the hand's thread (it connects, and reconnects, by itself).
    pub fn start(host: &str, port: u16, timeout: Duration) -> Self {
        let shared = Arc::new(Shared::default());
        shared.width.store(MAX_WIDTH.to_bits(), Ordering::Relaxed);
        shared.max_width.store(MAX_WIDTH.to_bits(), Ordering::Relaxed);
        let (host, s) = (host.to_owned(), shared.clone());
        let thread = std::thread::Builder::new()
            .name("franka-hand".into())
            .spawn(move || run(&host, port, timeout, &s))
            .ok();
        Self {
            shared,
            thread,
            closed: false,
        }
    }

    /// The operator's gripper value, 0 open .. 1 closed.
    pub fn set(&mut self, gripper: f64) {
        if gripper > CLOSE_ABOVE {
            self.closed = true;
        } else if gripper < OPEN_BELOW {
            self.closed = false;
        }
        let wish = if self.closed { WISH_CLOSED } else { WISH_OPEN };
        self.shared.wish.store(wish, Ordering::Relaxed);
    }

    /// The fingers' opening, m.
    pub fn width(&self) -> f64 {
        f64::from_bits(self.shared.width.load(Ordering::Relaxed))
    }

    /// 0 open .. 1 closed, from the measured width.
    pub fn closure(&self) -> f64 {
        let max = f64::from_bits(self.shared.max_width.load(Ordering::Relaxed)).max(1e-3);
        (1.0 - self.width() / max).clamp(0.0, 1.0)
    }

    /// Whether the hand holds something.
    pub fn grasping(&self) -> bool {
        self.shared.grasping.load(Ordering::Relaxed)
    }

    /// Ends the hand's thread.
    pub fn stop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Hand {
    fn drop(&mut self) {
        self.stop();
    }
}

/// One connection to the hand.
struct Link {
    tcp: TcpStream,
    udp: UdpSocket,
    replies: ReplyBuffer,
    next_id: u32,
}

impl Link {
    fn open(host: &str, port: u16, timeout: Duration) -> Result<Self, String> {
        let addr = (host, port)
            .to_socket_addrs()
            .map_err(|e| e.to_string())?
            .next()
            .ok_or("no address")?;
        let mut tcp = TcpStream::connect_timeout(&addr, timeout).map_err(|e| format!("{addr}: {e}"))?;
        tcp.set_nodelay(true).map_err(|e| e.to_string())?;
        let udp = UdpSocket::bind(("0.0.0.0", 0)).map_err(|e| e.to_string())?;
        udp.set_read_timeout(Some(Duration::from_millis(10)))
            .map_err(|e| e.to_string())?;
        let udp_port = udp.local_addr().map_err(|e| e.to_string())?.port();
        tcp.write_all(&p::gripper_message(
            GripperCommand::Connect,
            1,
            &p::connect_payload(GRIPPER_VERSION, udp_port),
        ))
        .map_err(|e| e.to_string())?;
        tcp.set_read_timeout(Some(timeout)).map_err(|e| e.to_string())?;
        let mut replies = ReplyBuffer::new(true);
        let mut bytes = [0u8; 256];
        let reply = loop {
            if let Some(r) = replies.next_reply()? {
                break r;
            }
            let n = tcp
                .read(&mut bytes)
                .map_err(|e| format!("no answer to Connect: {e}"))?;
            if n == 0 {
                return Err("the hand's server closed the connection".into());
            }
            replies.push(&bytes[..n]);
        };
        let (status, version) = p::parse_connect_reply(&reply.2).ok_or("a short Connect reply")?;
        if status != 0 || version != GRIPPER_VERSION {
            return Err(format!(
                "the hand's server speaks version {version} (status {status}); this bridge speaks {GRIPPER_VERSION}"
            ));
        }
        tcp.set_read_timeout(Some(Duration::from_millis(1)))
            .map_err(|e| e.to_string())?;
        Ok(Self {
            tcp,
            udp,
            replies,
            next_id: 2,
        })
    }

    fn send(&mut self, command: GripperCommand, payload: &[u8]) -> Result<u32, String> {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1).max(2);
        self.tcp
            .write_all(&p::gripper_message(command, id, payload))
            .map_err(|e| e.to_string())?;
        Ok(id)
    }

    /// Replies that have arrived: (command, id, status).
    fn replies(&mut self) -> Result<Vec<(u32, u32, u16)>, String> {
        let mut bytes = [0u8; 256];
        match self.tcp.read(&mut bytes) {
            Ok(0) => return Err("the hand's server closed the connection".into()),
            Ok(n) => self.replies.push(&bytes[..n]),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => return Err(e.to_string()),
        }
        let mut out = Vec::new();
        while let Some((command, id, payload)) = self.replies.next_reply()? {
            let status = match payload[..] {
                [lo, hi, ..] => u16::from_le_bytes([lo, hi]),
                [lo] => u16::from(lo),
                [] => u16::MAX,
            };
            out.push((command, id, status));
        }
        Ok(out)
    }
}

fn run(host: &str, port: u16, timeout: Duration, shared: &Shared) {
    let mut reported_missing = false;
    while !shared.stop.load(Ordering::Relaxed) {
        let mut link = match Link::open(host, port, timeout) {
            Ok(l) => {
                tracing::info!("franka: the hand is connected");
                reported_missing = false;
                l
            }
            Err(e) => {
                if !reported_missing {
                    tracing::warn!(error = %e, "franka: no Franka Hand at {host}:{port}; the arm runs without it (looking again every {} s)", RETRY.as_secs());
                    reported_missing = true;
                }
                let until = Instant::now() + RETRY;
                while Instant::now() < until && !shared.stop.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(50));
                }
                continue;
            }
        };
        if let Err(e) = follow(&mut link, shared) {
            tracing::warn!(error = %e, "franka: lost the hand; reconnecting");
        }
    }
}

/// Commands the hand as the wish changes, until the link fails or the driver stops.
fn follow(link: &mut Link, shared: &Shared) -> Result<(), String> {
    let mut done = WISH_NONE;
    // (command id, the wish it serves, whether it is a Stop)
    let mut running: Option<(u32, u8, bool)> = None;
    let mut buf = [0u8; 64];
    let mut last_state = Instant::now();
    while !shared.stop.load(Ordering::Relaxed) {
        match link.udp.recv_from(&mut buf) {
            Ok((n, _)) => {
                if let Some(s) = GripperState::parse(&buf[..n]) {
                    shared.width.store(s.width.to_bits(), Ordering::Relaxed);
                    if s.max_width > 0.0 {
                        shared.max_width.store(s.max_width.to_bits(), Ordering::Relaxed);
                    }
                    shared.grasping.store(s.is_grasping, Ordering::Relaxed);
                    last_state = Instant::now();
                }
            }
            Err(_) if last_state.elapsed() > Duration::from_secs(1) => {
                return Err("no state from the hand for 1 s".into())
            }
            Err(_) => {}
        }
        for (command, id, status) in link.replies()? {
            if running.is_some_and(|(rid, _, _)| rid == id) {
                let (_, wish, _) = running.take().unwrap_or_default();
                if command != GripperCommand::Stop as u32 {
                    if status == 0 {
                        done = wish;
                    } else {
                        // a grasp that closed on nothing: the hand is closed all the same
                        tracing::info!(
                            status = p::gripper_status_name(status),
                            "franka: hand command ended"
                        );
                        done = wish;
                    }
                }
            }
        }
        let wish = shared.wish.load(Ordering::Relaxed);
        match running {
            None if wish != WISH_NONE && wish != done => {
                let id = if wish == WISH_CLOSED {
                    link.send(
                        GripperCommand::Grasp,
                        &p::grasp_payload(0.0, 0.0, MAX_WIDTH, SPEED, FORCE),
                    )?
                } else {
                    link.send(GripperCommand::Move, &p::gripper_move_payload(MAX_WIDTH, SPEED))?
                };
                tracing::debug!(closed = wish == WISH_CLOSED, "franka: hand command sent");
                running = Some((id, wish, false));
            }
            Some((_, serving, false)) if serving != wish => {
                let id = link.send(GripperCommand::Stop, &[])?;
                running = Some((id, WISH_NONE, true));
                done = WISH_NONE;
            }
            _ => {}
        }
    }
    Ok(())
}
