//! Stopping is stopping: SIGTERM (what `timeout` sends) or SIGINT to a long command ends the
//! whole run, its pipeline and its recorder, not just the part it came in.

use std::time::{Duration, Instant};
use system_tests::{scratch, Teleop};

/// The pids of the processes whose environment names the transport domain `domain`.
fn processes_in_domain(domain: &str) -> Vec<u32> {
    let needle = format!("RGBD_TELEOP_DOMAIN={domain}");
    let mut pids = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if pid == std::process::id() {
            continue;
        }
        let Ok(env) = std::fs::read(entry.path().join("environ")) else {
            continue;
        };
        if env.split(|b| *b == 0).any(|v| v == needle.as_bytes()) {
            pids.push(pid);
        }
    }
    pids
}

#[test]
fn sigterm_ends_the_whole_ablation_not_only_the_trial_it_came_in() {
    let _one = system_tests::one_pipeline_at_a_time();
    let dir = scratch("ablation_stop");
    let domain = "test_ablation_stop";
    let json = dir.join("ablation.json");
    let mut run = Teleop::start_with_env(
        &[
            "ablation",
            "--task",
            "peg-in-hole",
            "--trials",
            "2",
            "--alphas",
            "0.3",
            "--json",
            json.to_str().unwrap(),
        ],
        &[("RGBD_TELEOP_DOMAIN", domain)],
    );
    run.wait_for("trial 1 of 2", Duration::from_secs(30))
        .unwrap_or_else(|| panic!("the first trial starts: {:?}", run.seen));
    // the trial's pipeline is up and working
    let up = Instant::now();
    while processes_in_domain(domain).len() < 4 && up.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(processes_in_domain(domain).len() >= 4, "{:?}", run.seen);
    // well into the trial: models loaded, the wizard calibrating
    std::thread::sleep(Duration::from_secs(8));
    run.signal(rustix::process::Signal::TERM);
    let sent = Instant::now();
    let status = loop {
        if let Some(status) = run.child.try_wait().unwrap() {
            break status;
        }
        assert!(
            sent.elapsed() < Duration::from_secs(15),
            "teleop ablation still runs 15 s after SIGTERM: {:?}",
            run.seen
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let took = sent.elapsed();
    run.drain();
    eprintln!("teleop ablation ended {:.2} s after SIGTERM", took.as_secs_f64());
    assert!(
        !status.success(),
        "a stopped ablation reports it did not finish: {:?}",
        run.seen
    );
    let said = run.seen.join("\n");
    assert!(said.contains("stopped by a signal"), "{said}");
    assert!(!said.contains("trial 2 of 2"), "the next trial began: {said}");
    assert!(!json.exists(), "an interrupted ablation wrote a result");
    // and nothing of its pipeline runs on
    let left = processes_in_domain(domain);
    assert!(
        left.is_empty(),
        "still running in the ablation's domain: {left:?}"
    );
}
