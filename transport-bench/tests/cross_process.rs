//! Two OS processes on the real transport: a publisher of patterned frames and a subscriber
//! that checks every byte; then the subscriber is killed with SIGKILL and replaced.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const PROBE: &str = env!("CARGO_BIN_EXE_transport-probe");

fn probe(domain: &str, args: &[&str]) -> Command {
    let mut cmd = Command::new(PROBE);
    cmd.args(args)
        .env("RGBD_TELEOP_DOMAIN", domain)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    cmd
}

/// Starts a subscriber and waits for its "ready" line.
fn start_subscriber(domain: &str, frames: u64) -> (Child, BufReader<std::process::ChildStdout>) {
    let mut child = probe(
        domain,
        &[
            "subscribe",
            "--frames",
            &frames.to_string(),
            "--idle-timeout",
            "10",
        ],
    )
    .spawn()
    .expect("start subscriber");
    let mut out = BufReader::new(child.stdout.take().expect("stdout"));
    let mut line = String::new();
    out.read_line(&mut line).expect("read ready line");
    assert!(line.contains("ready"), "subscriber said {line:?}");
    (child, out)
}

fn summary(child: Child, mut out: BufReader<std::process::ChildStdout>) -> serde_json::Value {
    let mut line = String::new();
    out.read_line(&mut line).expect("read summary");
    let output = child.wait_with_output().expect("subscriber exit");
    assert!(
        output.status.success(),
        "subscriber failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_str(&line).expect("summary is JSON")
}

#[test]
fn a_subscriber_process_verifies_a_thousand_frames_and_a_replacement_gets_fresh_ones() {
    let domain = "test_cross_process".to_owned();

    let (sub, sub_out) = start_subscriber(&domain, 1000);
    // 1000 frames to verify, then the publisher goes on so a replacement can join.
    let mut publisher = probe(&domain, &["publish", "--frames", "0", "--rate", "150"])
        .spawn()
        .expect("start publisher");

    let first = summary(sub, sub_out);
    assert_eq!(first["received"], 1000, "{first}");
    assert_eq!(first["verified"], true);
    assert!(first["last_seq"].as_u64().unwrap() > first["first_seq"].as_u64().unwrap());

    // A second subscriber is killed hard in the middle of the stream...
    let (mut doomed, _out) = start_subscriber(&domain, 1_000_000);
    std::thread::sleep(Duration::from_millis(300));
    doomed.kill().expect("SIGKILL the subscriber");
    doomed.wait().expect("reap");
    let last_before = first["last_seq"].as_u64().unwrap();

    // ...and a new one, started after it, receives fresh frames from the same publisher.
    let start = Instant::now();
    let (fresh, fresh_out) = start_subscriber(&domain, 50);
    let after = summary(fresh, fresh_out);
    assert_eq!(after["received"], 50, "{after}");
    assert!(after["first_seq"].as_u64().unwrap() > last_before, "{after}");
    assert!(start.elapsed() < Duration::from_secs(10));

    assert!(
        publisher.try_wait().expect("poll publisher").is_none(),
        "the publisher must keep running"
    );
    publisher.kill().expect("stop publisher");
    publisher.wait().expect("reap publisher");

    // The killed processes' resources are removed by the next node that starts.
    let cleaner = transport::TeleopNode::in_domain("cleaner", &domain).expect("node");
    drop(cleaner);
    let leftovers: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&domain) && !n.ends_with("global_mgmt"))
        .collect();
    assert!(leftovers.is_empty(), "stale shared memory: {leftovers:?}");
}
