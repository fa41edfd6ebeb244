//! Episodes while recording: marked from the console's HTTP API and `teleop episode`, exported
//! one LeRobot episode per kept take with its task text (lerobot-doctor clean, every frame of
//! every video decoded by PyAV), and a recorder killed mid-take leaving the kept takes readable.

use std::process::Command;
use std::time::Duration;
use system_tests::{binary, console_urls, http, scratch, Teleop};

const ADDR: &str = "127.0.0.1:7191";

fn episode_api(token: &str, action: &str, body: &str) {
    let bearer = format!("Bearer {token}");
    let (code, _, answer) = http(
        ADDR,
        "POST",
        &format!("/api/episode/{action}"),
        &[("Authorization", &bearer), ("Content-Type", "application/json")],
        body.as_bytes(),
    )
    .unwrap();
    assert_eq!(code, 202, "{action}: {}", String::from_utf8_lossy(&answer));
}

fn episode_cli(domain: &str, args: &[&str]) {
    let out = Command::new(binary("teleop"))
        .args(["episode"])
        .args(args)
        .args(["--domain", domain])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

fn export(dataset: &std::path::Path, recording: &std::path::Path) -> serde_json::Value {
    let out = Command::new(binary("teleop"))
        .args(["export", "lerobot", "--fps", "30", "--out"])
        .arg(dataset)
        .arg(recording)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    system_tests::json_of(&out)
}

#[test]
fn three_takes_one_discarded_make_two_dataset_episodes_and_a_killed_recorder_keeps_the_kept() {
    let _one = system_tests::one_pipeline_at_a_time();
    let domain = "test_episodes";
    let dir = scratch("episodes");
    let cal = teleop::calibrate::scripted_calibration(&dir).unwrap();
    let config = dir.join("teleop.toml");
    std::fs::write(&config, format!("[supervisor]\ndomain = \"{domain}\"\n")).unwrap();
    let rec = dir.join("takes.mcap");
    let mut run = Teleop::start_with_env(
        &[
            "run",
            "--config",
            config.to_str().unwrap(),
            "--calibration",
            cal.to_str().unwrap(),
            "--record",
            rec.to_str().unwrap(),
            "--console",
            ADDR,
            "--seconds",
            "60",
        ],
        &[("RUST_LOG", "info")],
    );
    let line = run
        .wait_for(&format!("console on http://{ADDR}"), Duration::from_secs(20))
        .unwrap_or_else(|| panic!("no console: {:?}", run.seen));
    let (_, token, _, _) = console_urls(&line);
    run.wait_for("pipeline started", Duration::from_secs(20)).unwrap();
    std::thread::sleep(Duration::from_secs(2));
    // take 0 from the console, kept; take 1 from the command line, discarded; take 2 kept
    episode_api(&token, "start", r#"{"task": "reach over the cube"}"#);
    run.wait_for("episode 0 started", Duration::from_secs(5))
        .unwrap_or_else(|| panic!("{:?}", run.seen));
    // a second start while one is open is refused, and said so
    episode_api(&token, "start", r#"{"task": "too early"}"#);
    run.wait_for("refused: an episode is being recorded", Duration::from_secs(5))
        .unwrap_or_else(|| panic!("{:?}", run.seen));
    std::thread::sleep(Duration::from_secs(5));
    episode_api(&token, "stop", "{}");
    run.wait_for("episode 0 kept", Duration::from_secs(5)).unwrap();
    episode_cli(domain, &["start", "--task", "a fumbled take"]);
    run.wait_for("episode 1 started", Duration::from_secs(5)).unwrap();
    std::thread::sleep(Duration::from_secs(2));
    episode_cli(domain, &["discard"]);
    run.wait_for("episode 1 discarded", Duration::from_secs(5))
        .unwrap();
    episode_cli(domain, &["start", "--task", "put the cube down gently"]);
    run.wait_for("episode 2 started", Duration::from_secs(5)).unwrap();
    std::thread::sleep(Duration::from_secs(5));
    episode_cli(domain, &["stop"]);
    run.wait_for("episode 2 kept", Duration::from_secs(5)).unwrap();
    // a fourth take, open when the recorder dies
    episode_cli(domain, &["start", "--task", "never finished"]);
    run.wait_for("episode 3 started", Duration::from_secs(5)).unwrap();
    std::thread::sleep(Duration::from_secs(2));
    run.signal(rustix::process::Signal::KILL);
    let _ = run.child.wait();
    // the stages outlive a SIGKILLed supervisor only as long as their watchdog: let them go
    std::thread::sleep(Duration::from_secs(3));

    let dataset = dir.join("dataset");
    let summary = export(&dataset, &rec);
    assert_eq!(summary["episodes"], 2, "{summary}");
    let lengths: Vec<u64> = summary["episode_lengths"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    // 5 s and 5 s at 30 fps, give or take the steps' timing
    assert!(lengths.iter().all(|&n| (120..=200).contains(&n)), "{lengths:?}");
    system_tests::assert_lerobot_doctor_passes(&dataset);
    let check = system_tests::run_tools_script(
        "lerobot",
        "check_dataset.py",
        &[
            "--episodes-of-one",
            dataset.to_str().unwrap(),
            rec.to_str().unwrap(),
        ],
    );
    assert_eq!(check["problems"], serde_json::json!([]), "{check}");
    assert_eq!(
        check["tasks"],
        serde_json::json!(["reach over the cube", "put the cube down gently"]),
        "{check}"
    );
    let frames = summary["frames"].as_u64().unwrap();
    for (key, n) in check["videos"].as_object().unwrap() {
        assert_eq!(n.as_u64(), Some(frames), "{key}: {check}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
