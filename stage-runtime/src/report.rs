//! How a stage tells its supervisor why it failed, as data: one JSON line ([`StageFailure`]) in
//! a file the supervisor names in [`REPORT_ENV`], written when `run` returns an error, when a
//! thread panics, and when the process faults in native code ([`crate::crash`]). The supervisor
//! reads the last line when the stage dies, so what it shows never depends on the wording of
//! a log line.
//!
//! The file is opened once, at start-up, and kept open, so the crash handler can write to it
//! without allocating or opening anything.

use serde::{Deserialize, Serialize};
use std::os::fd::IntoRawFd;
use std::path::Path;
use std::sync::atomic::{AtomicI32, Ordering};

/// Set by the supervisor for the stages it starts: where a stage writes its failure report.
pub const REPORT_ENV: &str = "RGBD_TELEOP_STAGE_REPORT";

/// The report file's descriptor, -1 when there is none.
static FD: AtomicI32 = AtomicI32::new(-1);

/// What kind of failure a report is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FailureKind {
    /// The stage returned an error (bad input, a device it could not open, ...).
    Error,
    /// A thread panicked (a bug).
    Panic,
    /// The process faulted in native code (SIGSEGV, SIGBUS, SIGILL, SIGFPE).
    Crash,
}

/// Why a stage failed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StageFailure {
    /// The program (`arm-bridge`, ...).
    pub program: String,
    /// Error, panic or crash.
    pub kind: FailureKind,
    /// What went wrong, with its causes (`{err:#}`), or the crash's one-line summary.
    pub message: String,
}

/// Opens the report file the supervisor named (nothing without [`REPORT_ENV`]).
pub fn open_from_env() {
    let Some(path) = std::env::var_os(REPORT_ENV) else {
        return;
    };
    match std::fs::OpenOptions::new().create(true).append(true).open(&path) {
        Ok(file) => FD.store(file.into_raw_fd(), Ordering::SeqCst),
        Err(e) => {
            tracing::warn!(path = %Path::new(&path).display(), "cannot open the failure report file: {e}")
        }
    }
}

/// Writes `failure` as one line, if there is a report file.
pub fn write(failure: &StageFailure) {
    if let Ok(mut line) = serde_json::to_vec(failure) {
        line.push(b'\n');
        write_raw(&line);
    }
}

/// Writes bytes to the report file with `write(2)` alone (the crash handler's way).
pub(crate) fn write_raw(bytes: &[u8]) {
    let fd = FD.load(Ordering::SeqCst);
    if fd < 0 {
        return;
    }
    let mut done = 0;
    while done < bytes.len() {
        // SAFETY: writes initialised bytes of our own slice to a descriptor this module opened.
        let n = unsafe { libc::write(fd, bytes[done..].as_ptr().cast(), bytes.len() - done) };
        if n <= 0 {
            break;
        }
        done += n as usize;
    }
}

/// Whether a report file is open (the crash handler then writes its summary there too).
pub(crate) fn is_open() -> bool {
    FD.load(Ordering::SeqCst) >= 0
}

/// The last report in a file, if it holds one.
pub fn read_last(path: &Path) -> Option<StageFailure> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines().rev().find_map(|l| serde_json::from_str(l).ok())
}

/// Reports panics (then runs the hook that was there: the message still reaches stderr).
pub fn report_panics(program: &str) {
    let program = program.to_owned();
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let thread = std::thread::current().name().unwrap_or("unnamed").to_owned();
        let what = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| (*s).to_owned())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic without a message".to_owned());
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        write(&StageFailure {
            program: program.clone(),
            kind: FailureKind::Panic,
            message: format!("thread '{thread}' panicked{at}: {what}"),
        });
        previous(info);
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_reads_back_as_written_and_the_last_one_wins() {
        let dir = std::env::temp_dir().join(format!("stage-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.jsonl");
        let first = StageFailure {
            program: "arm-bridge".into(),
            kind: FailureKind::Error,
            message: "cannot reach the arm: connection refused".into(),
        };
        let second = StageFailure {
            kind: FailureKind::Crash,
            message: "arm-bridge: crashed with SIGSEGV in thread 'render' at x".into(),
            ..first.clone()
        };
        let text = format!(
            "{}\nnot json\n{}\n",
            serde_json::to_string(&first).unwrap(),
            serde_json::to_string(&second).unwrap()
        );
        std::fs::write(&path, text).unwrap();
        assert_eq!(read_last(&path), Some(second));
        assert_eq!(read_last(&dir.join("none.jsonl")), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
