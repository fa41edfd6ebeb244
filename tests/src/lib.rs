//! System tests of rgbd-teleop (in `tests/`): the supervisor and the demo with the real stage
//! binaries. They run the binaries of the same build profile, which `scripts/test.sh` builds
//! first (`cargo build --release --workspace`). This library holds what the tests share: where
//! the binaries are, and a running `teleop` whose terminal output the test reads.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

/// The path of a workspace binary of the profile the tests were built with.
pub fn binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test's own path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe.parent().and_then(|d| d.parent()).expect("target/<profile>");
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is not built: run `cargo build --release --workspace` (scripts/test.sh does)",
        path.display()
    );
    path
}

/// Held by each test that runs a whole pipeline: the tests of one binary run in parallel, and
/// two pipelines at once on a 2-core machine starve each other (a 30 Hz operator that cannot
/// keep its rate is not what these tests test). Poisoning is ignored: a failed test must not
/// fail the next.
pub fn one_pipeline_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static PIPELINE: std::sync::Mutex<()> = std::sync::Mutex::new(());
    PIPELINE.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A scratch folder for one test, emptied first.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rgbd_teleop_{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a scratch folder");
    dir
}

/// A running `teleop` whose standard error the test reads line by line.
pub struct Teleop {
    /// The process.
    pub child: Child,
    lines: Receiver<String>,
    /// Every line read so far.
    pub seen: Vec<String>,
}

impl Teleop {
    /// Starts `teleop ARGS` with RUST_LOG=warn.
    pub fn start(args: &[&str]) -> Self {
        Self::start_with_env(args, &[])
    }

    /// Starts `teleop ARGS` with RUST_LOG=warn and the variables `env`.
    pub fn start_with_env(args: &[&str], env: &[(&str, &str)]) -> Self {
        let mut command = Command::new(binary("teleop"));
        command.args(args).env("RUST_LOG", "warn").stderr(Stdio::piped());
        for (k, v) in env {
            command.env(k, v);
        }
        let mut child = command.spawn().expect("teleop starts");
        let (tx, rx) = channel();
        let stderr = child.stderr.take().expect("piped");
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        Self {
            child,
            lines: rx,
            seen: Vec::new(),
        }
    }

    /// Reads what is waiting.
    pub fn drain(&mut self) {
        while let Ok(l) = self.lines.try_recv() {
            self.seen.push(l);
        }
    }

    /// Waits for a line containing `text` that was not there before (from line `from` on);
    /// returns it.
    pub fn wait_for_after(&mut self, from: usize, text: &str, timeout: Duration) -> Option<String> {
        let start = Instant::now();
        loop {
            if let Some(l) = self.seen.iter().skip(from).find(|l| l.contains(text)) {
                return Some(l.clone());
            }
            if start.elapsed() >= timeout {
                return None;
            }
            if let Ok(l) = self.lines.recv_timeout(Duration::from_millis(50)) {
                self.seen.push(l);
            }
        }
    }

    /// Waits for a line containing `text`; returns it.
    pub fn wait_for(&mut self, text: &str, timeout: Duration) -> Option<String> {
        self.wait_for_after(0, text, timeout)
    }

    /// The pid the supervisor printed for `program` when it started it.
    pub fn pid(&mut self, program: &str) -> u32 {
        let line = self
            .wait_for(&format!("{program} "), Duration::from_secs(10))
            .unwrap_or_else(|| panic!("no pid line for {program}: {:?}", self.seen));
        line.rsplit(' ').next().unwrap().parse().unwrap()
    }

    /// Sends `signal` to the supervisor.
    pub fn signal(&self, signal: rustix::process::Signal) {
        kill(self.child.id(), signal);
    }
}

impl Drop for Teleop {
    fn drop(&mut self) {
        kill(self.child.id(), rustix::process::Signal::TERM);
        let _ = self.child.wait();
    }
}

/// One HTTP/1.1 request to the server at `addr` (Host: `addr` unless `headers` gives one):
/// (status code, the response's head, its body).
pub fn http(
    addr: &str,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> std::io::Result<(u16, String, Vec<u8>)> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr)?;
    let upgrade = headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("upgrade"));
    s.set_read_timeout(Some(Duration::from_secs(10)))?;
    let mut req = format!("{method} {path} HTTP/1.1\r\n");
    if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("connection")) {
        req.push_str("Connection: close\r\n");
    }
    if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("host")) {
        req.push_str(&format!("Host: {addr}\r\n"));
    }
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    if !body.is_empty() || method == "POST" {
        req.push_str(&format!("Content-Length: {}\r\n", body.len()));
    }
    req.push_str("\r\n");
    s.write_all(req.as_bytes())?;
    s.write_all(body)?;
    let mut raw = Vec::new();
    if upgrade {
        // an accepted upgrade streams on: its head is the answer
        let mut buf = [0u8; 4096];
        while !raw.windows(4).any(|w| w == b"\r\n\r\n") {
            match s.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => raw.extend_from_slice(&buf[..n]),
                Err(e) if raw.is_empty() => return Err(e),
                Err(_) => break,
            }
        }
    } else if let Err(e) = s.read_to_end(&mut raw) {
        if raw.is_empty() {
            return Err(e);
        }
    }
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or_else(|| std::io::Error::other("no HTTP header"))?;
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let status = head.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = raw[split + 4..].to_vec();
    // chunked bodies (axum streams some): join the chunks
    if head.to_ascii_lowercase().contains("transfer-encoding: chunked") {
        let mut out = Vec::new();
        let mut rest = &body[..];
        while let Some(eol) = rest.windows(2).position(|w| w == b"\r\n") {
            let n = usize::from_str_radix(String::from_utf8_lossy(&rest[..eol]).trim(), 16).unwrap_or(0);
            if n == 0 || rest.len() < eol + 2 + n {
                break;
            }
            out.extend_from_slice(&rest[eol + 2..eol + 2 + n]);
            rest = &rest[(eol + 4 + n).min(rest.len())..];
        }
        return Ok((status, head, out));
    }
    Ok((status, head, body))
}

/// `GET path` from the console at `addr` with the token `token` (`Authorization: Bearer`):
/// (status code, body).
pub fn http_get(addr: &str, path: &str, token: &str) -> std::io::Result<(u16, Vec<u8>)> {
    let bearer = format!("Bearer {token}");
    http(addr, "GET", path, &[("Authorization", &bearer)], b"").map(|(s, _, b)| (s, b))
}

/// The console's URL and its token from the supervisor's line `console on URL (look only:
/// URL)`: (operator URL, operator token, viewer URL, viewer token).
pub fn console_urls(line: &str) -> (String, String, String, String) {
    let url_after = |key: &str| -> String {
        let at = line.find(key).unwrap_or_else(|| panic!("no `{key}` in {line:?}")) + key.len();
        line[at..]
            .split(|c: char| c.is_whitespace() || c == ')')
            .next()
            .unwrap_or_default()
            .to_owned()
    };
    let (url, viewer) = (url_after("console on "), url_after("look only: "));
    let token = |u: &str| u.split("token=").nth(1).unwrap_or_default().to_owned();
    let (t, v) = (token(&url), token(&viewer));
    assert_eq!(t.len(), 64, "a 256-bit token in {line:?}");
    (url, t, viewer, v)
}

/// The Python of the set-up's test tools (mcap, playwright).
pub fn tools_python() -> PathBuf {
    let python = std::env::var_os("RGBD_TELEOP_HOME")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var("HOME").unwrap_or_default()).join(".cache/rgbd-teleop")
        })
        .join("venv-tools/bin/python");
    assert!(
        python.is_file(),
        "{} missing: run scripts/setup.sh",
        python.display()
    );
    python
}

/// A script of tests/console.
pub fn console_script(name: &str) -> PathBuf {
    test_script("console", name)
}

/// A script of the tests folder `dir` (tests/console, tests/xarm).
pub fn test_script(dir: &str, name: &str) -> PathBuf {
    manifest_dir().join(dir).join(name)
}

/// Runs a script of the test tools' Python (`tests/<dir>/<name> ARGS`) and parses the JSON of
/// its last line of standard output; panics with its output when it fails.
pub fn run_tools_script(dir: &str, name: &str, args: &[&str]) -> serde_json::Value {
    let out = Command::new(tools_python())
        .arg(test_script(dir, name))
        .args(args)
        .output()
        .expect("the tools' python runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{name} failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let last = stdout.lines().rev().find(|l| l.starts_with('{')).unwrap_or("");
    serde_json::from_str(last).unwrap_or_else(|e| panic!("{name} printed no JSON line ({e}):\n{stdout}"))
}

/// The JSON a finished program printed on its standard output, parsed as `T`; panics with its
/// standard error when it failed, and with what it printed when that was not such JSON.
pub fn json_of<T: serde::de::DeserializeOwned>(out: &std::process::Output) -> T {
    assert!(
        out.status.success(),
        "it failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "it printed no {} ({e}):\n{}",
            std::any::type_name::<T>(),
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// Sends `signal` to process `pid`.
pub fn kill(pid: u32, signal: rustix::process::Signal) {
    if let Some(pid) = rustix::process::Pid::from_raw(pid as i32) {
        let _ = rustix::process::kill_process(pid, signal);
    }
}

/// Whether process `pid` exists (and is not a zombie).
pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| !s.rsplit(')').next().unwrap_or("").trim_start().starts_with('Z'))
        .unwrap_or(false)
}

/// The pid of a live child of process `parent` running `program` (by its command name).
pub fn child_named(parent: u32, program: &str) -> Option<u32> {
    let comm: String = program.chars().take(15).collect();
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: u32 = e.file_name().to_str()?.parse().ok()?;
        let stat = std::fs::read_to_string(e.path().join("stat")).ok()?;
        // pid (comm) state ppid ...
        let (name, rest) = stat.split_once(" (")?.1.rsplit_once(") ")?;
        let mut fields = rest.split(' ');
        let state = fields.next()?;
        let ppid: u32 = fields.next()?.parse().ok()?;
        (ppid == parent && name == comm && state != "Z").then_some(pid)
    })
}

/// The pid in a line ending "pid N".
pub fn pid_in(line: &str) -> u32 {
    line.rsplit(' ')
        .next()
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no pid in {line:?}"))
}

/// The mean and standard deviation of an image's bytes.
pub fn image_stats(rgb: &[u8]) -> (f64, f64) {
    let n = rgb.len() as f64;
    let mean = rgb.iter().map(|v| f64::from(*v)).sum::<f64>() / n;
    let var = rgb.iter().map(|v| (f64::from(*v) - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The mean absolute difference of two images' bytes (of the same size).
pub fn image_difference(a: &[u8], b: &[u8]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).abs())
        .sum::<f64>()
        / a.len() as f64
}

/// This crate's folder: cargo's run-time value (a shared target directory may hold a build
/// made from another checkout, whose compile-time path is gone), else the compile-time one.
pub fn manifest_dir() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
}

/// Asserts that lerobot-doctor (the set-up's test tools) passes the LeRobot dataset at
/// `dataset` with warnings counted as failures.
pub fn assert_lerobot_doctor_passes(dataset: &Path) {
    // the doctor beside the test tools' Python
    let doctor = Command::new(tools_python().with_file_name("lerobot-doctor"))
        .args(["check"])
        .arg(dataset)
        .args(["--ci", "--fail-on", "warn"])
        .env("HF_HUB_OFFLINE", "1")
        .output()
        .unwrap();
    assert!(
        doctor.status.success(),
        "lerobot-doctor:\n{}\n{}",
        String::from_utf8_lossy(&doctor.stdout),
        String::from_utf8_lossy(&doctor.stderr)
    );
}
