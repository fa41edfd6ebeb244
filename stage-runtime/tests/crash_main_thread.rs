//! A stage's main thread signalled before it has done anything but install the handler (as
//! `arm-bridge`'s was, in MuJoCo, when a test killed it): the whole report is still written.
//! Its own `main` (no test harness), so that nothing has run in the process before.
//!
//! On an AMD EPYC with AVX-512 the report used to stop after its second line: the C library's
//! first `dladdr` binds a symbol lazily, which saves the CPU's whole extended state on the
//! 8 KiB signal stack and overflowed it.

use std::os::unix::process::ExitStatusExt;
use std::process::Command;

mod common;

const CHILD: &str = "RGBD_TELEOP_CRASH_MAIN_CHILD";

fn main() {
    if std::env::var_os(CHILD).is_some() {
        stage_runtime::crash::install("crash-main");
        // SAFETY: signals this very process, whose only thread is this one: its death is the point.
        unsafe { libc::kill(libc::getpid(), libc::SIGSEGV) };
        std::thread::sleep(std::time::Duration::from_secs(2));
        println!("survived");
        return;
    }
    if std::env::args().any(|a| a == "--list") {
        println!("a_sigsegv_on_a_fresh_main_thread_is_reported_in_full: test");
        return;
    }
    print!("test a_sigsegv_on_a_fresh_main_thread_is_reported_in_full ... ");
    let (status, err, pid) =
        common::run_to_its_end(Command::new(std::env::current_exe().unwrap()).env(CHILD, "1"));
    assert_eq!(status.signal(), Some(libc::SIGSEGV), "{status:?}\n{err}");
    assert!(
        err.contains(&format!("crash-main: fatal signal SIGSEGV sent by process {pid}")),
        "{err}"
    );
    let last = err.lines().rfind(|l| !l.trim().is_empty()).unwrap_or_default();
    assert!(
        last.starts_with("crash-main: crashed with SIGSEGV in thread 'crash_main_thre"),
        "the report stopped short:\n{err}"
    );
    println!("ok");
}
