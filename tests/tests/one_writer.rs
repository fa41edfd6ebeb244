//! One writer per stream: a second camera, or a second correspondence, started on a domain
//! whose stream already has a live writer is refused at start with the pid that holds it; the
//! first goes on, and once it is gone the stream can be taken.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::binary;

/// `bin ARGS` on `domain`, its output to files in a scratch folder.
fn start(bin: &str, args: &[&str], domain: &str) -> Child {
    Command::new(binary(bin))
        .args(args)
        .env("RGBD_TELEOP_DOMAIN", domain)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Runs `bin ARGS` to its end (at most 20 s): its exit code and standard error.
fn refused(bin: &str, args: &[&str], domain: &str) -> (Option<i32>, String) {
    let child = start(bin, args, domain);
    let started = Instant::now();
    let out = child.wait_with_output().unwrap();
    assert!(started.elapsed() < Duration::from_secs(20));
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Waits until `child` has run `secs` seconds (it must still run).
fn running_after(child: &mut Child, secs: u64) {
    std::thread::sleep(Duration::from_secs(secs));
    assert!(child.try_wait().unwrap().is_none(), "the first writer died");
}

fn stop(mut child: Child) {
    let _ = child.kill();
    let _ = child.wait();
}

#[test]
fn a_second_camera_on_a_domain_is_refused_naming_the_first_and_the_first_goes_on() {
    let domain = "test_one_camera";
    let mut first = start("camera-node", &["--loop"], domain);
    running_after(&mut first, 3);
    let (code, err) = refused("camera-node", &["--loop"], domain);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "already has a writer: process {} (camera-node)",
            first.id()
        )),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    running_after(&mut first, 1);
    stop(first);
    // the holder gone, a camera starts again
    let mut again = start("camera-node", &["--loop"], domain);
    running_after(&mut again, 3);
    stop(again);
}

#[test]
fn a_second_correspondence_is_refused_so_no_stray_writer_commands_the_arm() {
    let domain = "test_one_correspondence";
    let mut first = start("correspondence-node", &["run"], domain);
    running_after(&mut first, 2);
    let (code, err) = refused("correspondence-node", &["run"], domain);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "rgbd-teleop/correspondence/commands` already has a writer: process {} (correspondence-node)",
            first.id()
        )),
        "{err}"
    );
    stop(first);
}
