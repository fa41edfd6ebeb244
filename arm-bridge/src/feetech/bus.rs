//! The host's side of a Feetech bus: the serial device (a USB adapter, or `serve-so100`'s
//! pseudo-terminal) in raw mode at 1 Mbaud, and the transactions the driver needs, each with
//! a deadline: a request's status packet, a sync read's one per servo in turn. A servo that
//! does not answer in time is named; bytes with a bad sum are dropped and counted.

use super::protocol::{self as p, error_names, reg, Packet, PacketBuffer, PacketError};
use std::io::{Read, Write};
use std::os::fd::AsFd;
use std::path::Path;
use std::time::{Duration, Instant};

/// The SO-100's bus speed.
pub const BAUD: u32 = 1_000_000;

/// Why a transaction failed.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The device could not be opened or set up.
    #[error("cannot open the servo bus {path}: {source} ({hint})")]
    Open {
        /// The device.
        path: String,
        /// Why.
        source: std::io::Error,
        /// What to check.
        hint: &'static str,
    },
    /// Reading or writing the device failed (the adapter unplugged).
    #[error("the servo bus failed: {0} (is the USB adapter still plugged in?)")]
    Io(#[from] std::io::Error),
    /// A servo did not answer in time.
    #[error("servo {id} did not answer within {ms} ms (its power, its cable, its id)")]
    Timeout {
        /// The servo.
        id: u8,
        /// How long it was waited for.
        ms: u64,
    },
    /// A packet came with a bad sum.
    #[error(transparent)]
    Packet(#[from] PacketError),
    /// The servo answered with its error bits set.
    #[error("servo {id} reports {}", error_names(*error).join(", "))]
    Status {
        /// The servo.
        id: u8,
        /// Its error byte.
        error: u8,
    },
}

/// FTDI adapters (ttyUSB*) hold received bytes up to their latency timer, 16 ms by default:
/// every answer then waits for it, and the bus runs at a fraction of its rate.
fn warn_of_latency_timer(path: &Path) {
    let Some(name) = std::fs::canonicalize(path)
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
    else {
        return;
    };
    let timer = format!("/sys/bus/usb-serial/devices/{name}/latency_timer");
    if let Some(ms) = std::fs::read_to_string(&timer)
        .ok()
        .and_then(|t| t.trim().parse::<u32>().ok())
    {
        if ms > 1 {
            tracing::warn!(
                latency_timer_ms = ms,
                "so100: the adapter holds each answer up to {ms} ms: `echo 1 | sudo tee {timer}` (or a udev rule setting ATTR{{latency_timer}}=\"1\")"
            );
        }
    }
}

/// One servo's answer to a sync read: its error byte and the bytes asked for.
pub type SyncAnswer = Result<(u8, Vec<u8>), BusError>;

/// An open bus.
pub struct Bus {
    port: std::fs::File,
    rx: PacketBuffer,
    timeout: Duration,
    /// Status packets dropped for a bad sum.
    pub corrupt: u64,
}

impl Bus {
    /// Opens `path` raw at `baud`; each answer is waited for up to `timeout`.
    pub fn open(path: &Path, baud: u32, timeout: Duration) -> Result<Self, BusError> {
        use std::os::unix::fs::OpenOptionsExt;
        let open_err = |source: std::io::Error, hint| BusError::Open {
            path: path.display().to_string(),
            source,
            hint,
        };
        let port = std::fs::File::options()
            .read(true)
            .write(true)
            .custom_flags(rustix::fs::OFlags::NOCTTY.bits() as i32)
            .open(path)
            .map_err(|e| {
                let hint = match e.kind() {
                    std::io::ErrorKind::PermissionDenied => {
                        "add yourself to the `dialout` group, or install the udev rule in arm-bridge/README.md"
                    }
                    std::io::ErrorKind::NotFound => {
                        "is the adapter plugged in? `ls /dev/serial/by-id/` lists serial devices"
                    }
                    _ => "is another program (LeRobot, a serial monitor) using it?",
                };
                open_err(e, hint)
            })?;
        let setup = || -> std::io::Result<()> {
            let mut t = rustix::termios::tcgetattr(port.as_fd())?;
            t.make_raw();
            t.set_speed(baud)?;
            t.special_codes[rustix::termios::SpecialCodeIndex::VMIN] = 0;
            t.special_codes[rustix::termios::SpecialCodeIndex::VTIME] = 0;
            rustix::termios::tcsetattr(port.as_fd(), rustix::termios::OptionalActions::Now, &t)?;
            Ok(())
        };
        setup().map_err(|e| open_err(e, "not a serial device?"))?;
        warn_of_latency_timer(path);
        let _ = rustix::termios::tcflush(port.as_fd(), rustix::termios::QueueSelector::IFlush);
        Ok(Self {
            port,
            rx: PacketBuffer::default(),
            timeout,
            corrupt: 0,
        })
    }

    fn send(&mut self, packet: &[u8]) -> Result<(), BusError> {
        // what came late for an earlier request is of no use now
        let mut scratch = [0u8; 256];
        while self.poll(Duration::ZERO)? {
            if self.port.read(&mut scratch)? == 0 {
                break;
            }
        }
        self.rx.clear();
        self.port.write_all(packet)?;
        Ok(())
    }

    fn poll(&self, wait: Duration) -> Result<bool, BusError> {
        let mut fds = [rustix::event::PollFd::new(
            &self.port,
            rustix::event::PollFlags::IN,
        )];
        let ts = rustix::time::Timespec {
            tv_sec: wait.as_secs() as i64,
            tv_nsec: i64::from(wait.subsec_nanos()),
        };
        match rustix::event::poll(&mut fds, Some(&ts)) {
            Ok(n) => Ok(n > 0),
            Err(rustix::io::Errno::INTR) => Ok(false),
            Err(e) => Err(BusError::Io(e.into())),
        }
    }

    /// The next status packet from `id`, by `deadline`.
    fn receive(&mut self, id: u8, deadline: Instant) -> Result<Packet, BusError> {
        let mut bytes = [0u8; 256];
        loop {
            match self.rx.next_packet() {
                Ok(Some(pk)) if pk.id == id => return Ok(pk),
                Ok(Some(_)) => continue,
                Ok(None) => {}
                Err(e) => {
                    self.corrupt += 1;
                    return Err(e.into());
                }
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() || !self.poll(left)? {
                if Instant::now() >= deadline {
                    return Err(BusError::Timeout {
                        id,
                        ms: self.timeout.as_millis() as u64,
                    });
                }
                continue;
            }
            let n = self.port.read(&mut bytes)?;
            self.rx.push(&bytes[..n]);
        }
    }

    fn answer(&mut self, id: u8) -> Result<Packet, BusError> {
        let pk = self.receive(id, Instant::now() + self.timeout)?;
        if pk.code != 0 {
            return Err(BusError::Status { id, error: pk.code });
        }
        Ok(pk)
    }

    /// Pings `id`; returns its model number (read at address 3, as the SDK's ping does).
    pub fn ping(&mut self, id: u8) -> Result<u16, BusError> {
        self.send(&p::ping(id))?;
        self.answer(id)?;
        let m = self.read(id, reg::MODEL_NUMBER)?;
        Ok(u16::from_le_bytes([m[0], m.get(1).copied().unwrap_or(0)]))
    }

    /// Reads register `r` of `id`.
    pub fn read(&mut self, id: u8, (addr, len): reg::Reg) -> Result<Vec<u8>, BusError> {
        self.send(&p::read(id, addr, len))?;
        let pk = self.answer(id)?;
        if pk.params.len() != usize::from(len) {
            return Err(BusError::Timeout {
                id,
                ms: self.timeout.as_millis() as u64,
            });
        }
        Ok(pk.params)
    }

    /// Writes `value` to register `r` of `id` and waits for its status.
    pub fn write(&mut self, id: u8, (addr, len): reg::Reg, value: u16) -> Result<(), BusError> {
        let bytes = value.to_le_bytes();
        self.send(&p::write(id, addr, &bytes[..usize::from(len)]))?;
        self.answer(id).map(|_| ())
    }

    /// Writes each servo's value to register `r` at once (no answers).
    pub fn sync_write(&mut self, (addr, len): reg::Reg, values: &[(u8, u16)]) -> Result<(), BusError> {
        let bytes: Vec<(u8, [u8; 2])> = values.iter().map(|(id, v)| (*id, v.to_le_bytes())).collect();
        let data: Vec<(u8, &[u8])> = bytes
            .iter()
            .map(|(id, b)| (*id, &b[..usize::from(len)]))
            .collect();
        self.send(&p::sync_write(addr, &data))
    }

    /// Reads register `r` of each of `ids` at once: each servo's error byte and bytes, or why
    /// it gave none (after a servo misses its turn the rest are still waited for).
    pub fn sync_read(&mut self, (addr, len): reg::Reg, ids: &[u8]) -> Result<Vec<SyncAnswer>, BusError> {
        self.send(&p::sync_read(addr, len, ids))?;
        let deadline = Instant::now() + self.timeout;
        let mut out = Vec::with_capacity(ids.len());
        for &id in ids {
            out.push(match self.receive(id, deadline) {
                Ok(pk) if pk.params.len() == usize::from(len) => Ok((pk.code, pk.params)),
                Ok(_) => Err(BusError::Timeout {
                    id,
                    ms: self.timeout.as_millis() as u64,
                }),
                Err(BusError::Io(e)) => return Err(BusError::Io(e)),
                Err(e) => Err(e),
            });
        }
        Ok(out)
    }
}
