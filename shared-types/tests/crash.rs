//! A process that faults in native code says where before it dies: the real handler, a real
//! SIGSEGV, in a child copy of this test binary.

use std::os::unix::process::ExitStatusExt;
use std::process::Command;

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
    shared_types::crash::install("crash-test");
    std::thread::Builder::new()
        .name("faulting".into())
        .spawn(|| println!("{}", a_function_that_reads_unmapped_memory()))
        .unwrap()
        .join()
        .unwrap();
}

#[test]
fn a_segfault_is_reported_with_its_thread_and_backtrace_and_still_kills_with_sigsegv() {
    let out = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "crash_child", "--nocapture", "--test-threads=1"])
        .env(CHILD, "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.signal(),
        Some(libc::SIGSEGV),
        "{:?}\n{err}",
        out.status
    );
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
}
