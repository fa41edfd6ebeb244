//! A Robotiq gripper on a UR through the Robotiq URCap's socket (TCP 63352 on the controller):
//! text commands `SET ACT 1`, `SET GTO 1`, `SET SPE n`, `SET FOR n`, `SET POS n` (0 open ..
//! 255 closed), each answered `ack`; `GET POS` answered `POS n`. The driver's side runs on its
//! own thread (the socket answers in milliseconds, but never on the bridge's thread);
//! `serve-ur` serves the same commands for its simulated 2F-85.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The URCap's port.
pub const PORT: u16 = 63352;

/// The answer to one command line, for `position` (0..255) as the gripper stands; `SET POS`
/// returns the new position.
pub fn answer(line: &str, position: &mut u8) -> String {
    let mut words = line.split_whitespace();
    match (words.next(), words.next(), words.next()) {
        (Some("SET"), Some("POS"), Some(v)) => match v.parse::<u8>() {
            Ok(p) => {
                *position = p;
                "ack".into()
            }
            Err(_) => "?".into(),
        },
        (Some("SET"), Some(_), Some(_)) => "ack".into(),
        (Some("GET"), Some(var), None) => match var {
            "POS" | "PRE" => format!("{var} {position}"),
            "ACT" | "GTO" => format!("{var} 1"),
            "STA" => format!("{var} 3"),
            _ => format!("{var} 0"),
        },
        _ => "?".into(),
    }
}

/// The driver's side: sends the operator's closure when it changes by more than 2%.
#[derive(Debug)]
pub struct Robotiq {
    wish: Arc<AtomicU32>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Robotiq {
    /// Starts the gripper's thread for the controller at `host`.
    pub fn start(host: &str, timeout: Duration) -> Self {
        let wish = Arc::new(AtomicU32::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (w, s, host) = (wish.clone(), stop.clone(), host.to_owned());
        let thread = std::thread::Builder::new()
            .name("ur-robotiq".into())
            .spawn(move || run(&host, timeout, &w, &s))
            .ok();
        Self { wish, stop, thread }
    }

    /// 0 open .. 1 closed.
    pub fn set(&self, closure: f64) {
        self.wish.store(
            (closure.clamp(0.0, 1.0) * 255.0).round() as u32,
            Ordering::Relaxed,
        );
    }
}

impl Drop for Robotiq {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn command(w: &mut TcpStream, r: &mut BufReader<TcpStream>, c: &str) -> Result<String, String> {
    w.write_all(format!("{c}\n").as_bytes())
        .map_err(|e| e.to_string())?;
    let mut line = String::new();
    r.read_line(&mut line).map_err(|e| e.to_string())?;
    Ok(line.trim().to_owned())
}

fn run(host: &str, timeout: Duration, wish: &AtomicU32, stop: &AtomicBool) {
    let mut reported = false;
    while !stop.load(Ordering::Relaxed) {
        let link = crate::backend::resolve("ur", host, PORT)
            .map_err(|e| e.to_string())
            .and_then(|a| TcpStream::connect_timeout(&a, timeout).map_err(|e| e.to_string()));
        let s = match link {
            Ok(s) => s,
            Err(e) => {
                if !reported {
                    tracing::warn!(error = %e, "ur: no Robotiq URCap socket at {host}:{PORT}; the gripper does nothing (install the Robotiq URCap, or drive the gripper another way)");
                    reported = true;
                }
                for _ in 0..60 {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    std::thread::sleep(Duration::from_millis(50));
                }
                continue;
            }
        };
        let _ = s.set_read_timeout(Some(timeout));
        let (Ok(mut w), mut r) = (s.try_clone(), BufReader::new(s)) else {
            continue;
        };
        let setup = ["SET ACT 1", "SET GTO 1", "SET SPE 255", "SET FOR 150"];
        if setup
            .iter()
            .any(|c| command(&mut w, &mut r, c).map_or(true, |a| a != "ack"))
        {
            tracing::warn!("ur: the Robotiq URCap did not acknowledge its set-up");
            continue;
        }
        tracing::info!("ur: the Robotiq gripper is connected");
        reported = false;
        let mut sent: Option<u32> = None;
        while !stop.load(Ordering::Relaxed) {
            let want = wish.load(Ordering::Relaxed);
            if sent.is_none_or(|s| s.abs_diff(want) > 5) {
                match command(&mut w, &mut r, &format!("SET POS {want}")) {
                    Ok(a) if a == "ack" => sent = Some(want),
                    Ok(a) => tracing::warn!(answer = %a, "ur: the Robotiq URCap refused a position"),
                    Err(e) => {
                        tracing::warn!(error = %e, "ur: lost the Robotiq URCap socket; reconnecting");
                        break;
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_urcaps_commands_are_answered() {
        let mut p = 0u8;
        assert_eq!(answer("SET ACT 1", &mut p), "ack");
        assert_eq!(answer("SET POS 200", &mut p), "ack");
        assert_eq!(p, 200);
        assert_eq!(answer("GET POS", &mut p), "POS 200");
        assert_eq!(answer("SET POS 300", &mut p), "?");
        assert_eq!(answer("HELLO", &mut p), "?");
    }
}
