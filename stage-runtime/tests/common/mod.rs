//! What the crash tests share.

use std::process::{Command, ExitStatus, Stdio};

/// Runs `command` (a copy of the test binary, set up to crash) to its end: its exit status,
/// its stderr and its pid.
pub fn run_to_its_end(command: &mut Command) -> (ExitStatus, String, u32) {
    let child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let out = child.wait_with_output().unwrap();
    (out.status, String::from_utf8_lossy(&out.stderr).into_owned(), pid)
}
