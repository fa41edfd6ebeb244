//! A process that faults in native code says where before it dies: the real handler, a real
//! SIGSEGV, in a child copy of this test binary.

use std::os::unix::process::ExitStatusExt;
use std::process::Command;

mod common;

const CHILD: &str = "RGBD_TELEOP_CRASH_TEST_CHILD";

#[inline(never)]
fn a_function_that_reads_unmapped_memory() -> u64 {
    // SAFETY: it is not: address 8 is never mapped, and the fault is the point.
    unsafe { std::ptr::read_volatile(std::hint::black_box(8usize) as *const u64) }
}

/// The child: runs only when the parent test starts it.
#[test]
fn crash_child() {
    if std::env::var_os(CHILD).is_none() {
        return;
    }
    stage_runtime::report::open_from_env();
    stage_runtime::crash::install("crash-test");
    let sent = std::env::var(CHILD).unwrap() == "sent";
    std::thread::Builder::new()
        .name("faulting".into())
        .spawn(move || {
            if sent {
                // SAFETY: signals this very thread; its death is the point.
                unsafe { libc::pthread_kill(libc::pthread_self(), libc::SIGSEGV) };
                std::thread::sleep(std::time::Duration::from_secs(2));
                println!("survived");
            } else {
                println!("{}", a_function_that_reads_unmapped_memory());
            }
        })
        .unwrap()
        .join()
        .unwrap();
}

/// The failure report file of a child run `how`.
fn report_file(how: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("crash-test-{how}-{}.jsonl", std::process::id()))
}

/// Runs the child; its exit status, stderr and pid.
fn crash(how: &str) -> (std::process::ExitStatus, String, u32) {
    let report = report_file(how);
    let _ = std::fs::remove_file(&report);
    common::run_to_its_end(
        Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "crash_child", "--nocapture", "--test-threads=1"])
            .env(CHILD, how)
            .env(stage_runtime::report::REPORT_ENV, &report),
    )
}

#[test]
fn a_sigsegv_sent_by_another_process_is_reported_and_still_kills() {
    let (status, err, pid) = crash("sent");
    assert_eq!(status.signal(), Some(libc::SIGSEGV), "{status:?}\n{err}");
    assert!(
        err.contains(&format!("crash-test: fatal signal SIGSEGV sent by process {pid}")),
        "{err}"
    );
    assert!(
        err.contains("crash-test: crashed with SIGSEGV in thread 'faulting'"),
        "{err}"
    );
}

#[test]
fn a_segfault_is_reported_with_its_thread_and_backtrace_and_still_kills_with_sigsegv() {
    let (status, err, _) = crash("fault");
    assert_eq!(status.signal(), Some(libc::SIGSEGV), "{status:?}\n{err}");
    assert!(
        err.contains(
            "crash-test: fatal signal SIGSEGV (invalid memory access) in thread 'faulting': address 0x8"
        ),
        "{err}"
    );
    // the symbolised backtrace names the faulting function in frame 0 (with what was inlined
    // into it), with its source line
    let resolved = err.split("\nbacktrace:\n").nth(1).unwrap_or_default();
    assert!(
        resolved
            .lines()
            .filter(|l| l.trim_start().starts_with("0: "))
            .any(|l| l.ends_with(": a_function_that_reads_unmapped_memory")),
        "{err}"
    );
    assert!(resolved.contains("tests/crash.rs:"), "{err}");
    // the last line is the summary the supervisor shows
    let last = err
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or_default();
    assert!(
        last.starts_with("crash-test: crashed with SIGSEGV in thread 'faulting' at crash-")
            && last.ends_with("; the backtrace is above"),
        "{last}"
    );
    // and the supervisor gets the same summary as data
    let report = report_file("fault");
    let failure = stage_runtime::report::read_last(&report).expect("a crash report line");
    let _ = std::fs::remove_file(&report);
    assert_eq!(failure.kind, stage_runtime::report::FailureKind::Crash);
    assert_eq!(
        (failure.program.as_str(), failure.message.trim_end()),
        ("crash-test", last)
    );
}
