//! The Franka backend against franky-sim 1.0.4 (PyPI; a MuJoCo FR3 behind libfranka's protocol,
//! written by others; no robot here): `arm-bridge goto --backend franka` to targets, checked
//! from franky-sim's own state; a 5 cm teleoperation path streamed through the command gate
//! with the commanded motion's velocity, acceleration and jerk (as the robot differentiates
//! them) inside the FR3's limits; the hand opened and closed; franky-sim killed and started
//! again while the bridge runs (it holds, reports the lost connection, and reconnects); and
//! the whole pipeline (`teleop demo --robot fr3` with `arm.backend = "franka"`) driving it.
//!
//! Each test serves its own franky-sim on its own loopback address (127.0.0.N), so they run
//! side by side.

use arm_bridge::backend::ArmBackend;
use arm_bridge::bridge::Bridge;
use arm_bridge::franka::client::{Franka, FrankaConfig, ERROR_CONNECTION_LOST};
use arm_bridge::robot::Robot;
use shared_types::command::ArmCommand;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::{binary, kill, test_script, tools_python};

/// The FR3's limits on a commanded Cartesian translation (Franka's documentation).
const FR3_V: f64 = 3.0;
const FR3_A: f64 = 9.0;
const FR3_J: f64 = 4500.0;

/// franky-sim serving on `host`; killed on drop.
struct Franky {
    child: Child,
    status: PathBuf,
}

impl Franky {
    fn start(host: &str, extra: &[&str]) -> Self {
        let dir = system_tests::scratch(&format!("franky_{}", host.replace('.', "_")));
        let status = dir.join("status.json");
        let _ = std::fs::remove_file(&status);
        let mut child = Command::new(tools_python())
            .arg(test_script("franka", "franky_server.py"))
            .arg(host)
            .arg(&status)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("franky-sim starts");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        assert!(line.contains("serving an FR3"), "franky-sim said {line:?}");
        let f = Self { child, status };
        f.wait_status(|_| true);
        f
    }

    /// franky-sim's own account, once `ready` says it is what the test waits for (20 s).
    fn wait_status(&self, ready: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(v) = std::fs::read_to_string(&self.status)
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            {
                if ready(&v) || Instant::now() > deadline {
                    return v;
                }
            } else {
                assert!(Instant::now() < deadline, "franky-sim wrote no status");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn status(&self) -> serde_json::Value {
        self.wait_status(|_| true)
    }

    fn kill(mut self) {
        kill(self.child.id(), rustix::process::Signal::KILL);
        let _ = self.child.wait();
    }
}

impl Drop for Franky {
    fn drop(&mut self) {
        kill(self.child.id(), rustix::process::Signal::TERM);
        let _ = self.child.wait();
    }
}

fn xyz(v: &serde_json::Value) -> [f64; 3] {
    let a = v.as_array().expect("a point");
    [0, 1, 2].map(|i| a[i].as_f64().unwrap())
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The commanded motion stayed inside the FR3's limits (what the robot checks).
fn assert_smooth(status: &serde_json::Value) {
    let (v, a, j) = (
        status["max_v"].as_f64().unwrap(),
        status["max_a"].as_f64().unwrap(),
        status["max_j"].as_f64().unwrap(),
    );
    assert!(
        v < FR3_V && a < FR3_A && j < FR3_J,
        "the commanded motion reached {v:.2} m/s, {a:.1} m/s², {j:.0} m/s³ (FR3: {FR3_V}, {FR3_A}, {FR3_J}): {status}"
    );
}

#[test]
fn goto_drives_franky_sim_to_targets_as_franky_sim_measures_them() {
    let franky = Franky::start("127.0.0.1", &[]);
    for target in [[0.45, 0.10, 0.40], [0.55, -0.15, 0.32], [0.40, 0.0, 0.55]] {
        let out = Command::new(binary("arm-bridge"))
            .args(["goto", "--backend", "franka", "--host", "127.0.0.1"])
            .args(["--x", &target[0].to_string(), "--y", &target[1].to_string()])
            .args(["--z", &target[2].to_string(), "--timeout", "5"])
            .env("RUST_LOG", "info")
            .output()
            .unwrap();
        let log = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{log}");
        let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        for key in ["reached", "pos_error_m", "time_s"] {
            assert!(r.get(key).is_some(), "goto's JSON lacks {key}: {r}");
        }
        assert_eq!(r["reached"], true, "{target:?}: {r}\n{log}");
        assert!(log.contains("connected") && log.contains("motion ended"), "{log}");
        // franky-sim's own kinematics, once its arm has settled
        let s = franky.wait_status(|s| distance(xyz(&s["ee_m"]), target) < 0.003);
        let miss = distance(xyz(&s["ee_m"]), target);
        assert!(
            miss < 0.003,
            "franky-sim's arm is {:.1} mm from {target:?}: {s}",
            miss * 1e3
        );
        // gripper down: the hand's z axis along the base's -z
        assert!(s["ee_rotation"][2][2].as_f64().unwrap() < -0.99, "{s}");
    }
    let s = franky.wait_status(|s| s["finished"] == 3);
    assert_smooth(&s);
    // every motion ended as libfranka ends one
    assert_eq!(s["finished"], 3, "{s}");
}

fn franka(host: &str) -> Bridge<Franka> {
    let config = FrankaConfig {
        host: host.into(),
        ..Default::default()
    };
    let fr3 = Robot::of(shared_types::config::RobotKind::Fr3);
    Bridge::new(
        Franka::connect(config).expect("connects to franky-sim"),
        fr3.gate_config(),
    )
}

fn track(p: [f64; 3], gripper: f64) -> ArmCommand {
    let down = Robot::of(shared_types::config::RobotKind::Fr3).gripper_down();
    arm_bridge::demos::track(nalgebra::Vector3::from(p), down, gripper)
}

/// Streams commands at 30 Hz for `seconds`, the bridge stepping at its rate between them.
fn stream(arm: &mut Bridge<Franka>, seconds: f64, command: impl Fn(f64) -> ArmCommand, sequence: &mut u64) {
    let start = Instant::now();
    let mut next = Duration::ZERO;
    while start.elapsed().as_secs_f64() < seconds {
        if start.elapsed() >= next {
            *sequence += 1;
            let _ = arm.command(0, &command(start.elapsed().as_secs_f64()), *sequence);
            next += Duration::from_millis(33);
        }
        arm.step().unwrap();
    }
}

#[test]
fn a_streamed_5_cm_path_and_the_hand_follow_without_a_reflex() {
    let franky = Franky::start("127.0.0.2", &[]);
    let mut arm = franka("127.0.0.2");
    let start = arm.ee(0).position;
    let start = [start.x, start.y, start.z];
    let mut seq = 0;
    // a hand moving 5 cm along y in 1 s, then still; the gripper closing halfway
    stream(
        &mut arm,
        3.0,
        |t| {
            let y = (0.05 * t).min(0.05);
            track(
                [start[0], start[1] + y, start[2]],
                if t > 1.5 { 1.0 } else { 0.0 },
            )
        },
        &mut seq,
    );
    let end = [start[0], start[1] + 0.05, start[2]];
    let s = franky.wait_status(|s| {
        distance(xyz(&s["ee_m"]), end) < 0.003 && s["hand_width_m"].as_f64().unwrap() < 0.01
    });
    assert!(
        distance(xyz(&s["ee_m"]), end) < 0.003,
        "the path's end {end:?}: {s}"
    );
    assert!(
        s["hand_width_m"].as_f64().unwrap() < 0.01,
        "the hand did not close: {s}"
    );
    assert_smooth(&s);
    assert_eq!(arm.backend.state(0).error_code, 0);
    assert!(arm.backend.fault(0).is_empty());
    // the loop answered franky-sim's states, about one a millisecond
    let periods = arm.backend.periods();
    assert!(
        periods.count > 2000 && periods.p50_ms > 0.5 && periods.p50_ms < 2.0,
        "{periods:?}"
    );
    // open again
    stream(&mut arm, 2.0, |_| track(end, 0.0), &mut seq);
    let s = franky.wait_status(|s| s["hand_width_m"].as_f64().unwrap() > 0.07);
    assert!(
        s["hand_width_m"].as_f64().unwrap() > 0.07,
        "the hand did not open: {s}"
    );
    drop(arm);
    let s = franky.wait_status(|s| s["finished"] == 1);
    assert_eq!(s["finished"], 1, "the motion was not ended at rest: {s}");
}

#[test]
fn the_bridge_holds_and_reconnects_when_franky_sim_is_killed_and_started_again() {
    let franky = Franky::start("127.0.0.3", &[]);
    let mut arm = franka("127.0.0.3");
    let p = arm.ee(0).position;
    let mut seq = 0;
    stream(&mut arm, 1.0, |_| track([p.x, p.y, p.z], 0.0), &mut seq);
    franky.kill();
    // the connection is lost (no state for a second): the arm's state says so, by name
    let killed = Instant::now();
    while arm.backend.state(0).error_code == 0 && killed.elapsed() < Duration::from_secs(5) {
        stream(&mut arm, 0.1, |_| track([p.x, p.y, p.z], 0.0), &mut seq);
    }
    assert_eq!(arm.backend.state(0).error_code, ERROR_CONNECTION_LOST);
    assert_eq!(arm.status(0), shared_types::arm::ArmStatus::Fault);
    let msg = arm.states_message(shared_types::MessageHeader::unframed(), 0);
    assert!(
        msg.fault
            .as_str()
            .contains("connection to the robot at 127.0.0.3 is lost"),
        "{}",
        msg.fault.as_str()
    );
    // franky-sim again (its arm back at its start pose): the bridge reconnects by itself
    let franky = Franky::start("127.0.0.3", &[]);
    let deadline = Instant::now() + Duration::from_secs(10);
    while arm.backend.state(0).error_code != 0 && Instant::now() < deadline {
        stream(&mut arm, 0.2, |_| track([p.x, p.y, p.z], 0.0), &mut seq);
    }
    assert_eq!(
        arm.backend.state(0).error_code,
        0,
        "no reconnection: {}",
        arm.backend.fault(0)
    );
    // and drives the new one: 4 cm down
    let target = [p.x, p.y, p.z - 0.04];
    stream(&mut arm, 2.5, |_| track(target, 0.0), &mut seq);
    let s = franky.wait_status(|s| distance(xyz(&s["ee_m"]), target) < 0.003);
    assert!(distance(xyz(&s["ee_m"]), target) < 0.003, "{target:?}: {s}");
    assert_smooth(&s);
}

#[test]
fn teleop_demo_drives_franky_sim_through_the_franka_backend() {
    let franky = Franky::start("127.0.0.4", &[]);
    let dir = system_tests::scratch("franka_demo");
    let config = dir.join("franka.toml");
    std::fs::write(
        &config,
        "[supervisor]\ndomain = \"test_franka_demo\"\n[arm]\nrobot = \"fr3\"\nbackend = \"franka\"\nfranka_host = \"127.0.0.4\"\n",
    )
    .unwrap();
    let before = franky.status();
    let out = Command::new(binary("teleop"))
        .args(["demo", "--console", "off", "--no-images", "--config"])
        .arg(&config)
        // into the scratch folder, not the user's runs folder (a demo's default recording)
        .arg("--record")
        .arg(dir.join("demo.mcap"))
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let demo: serde_json::Value = system_tests::json_of(&out);
    let s = franky.status();
    let _ = std::fs::remove_dir_all(&dir);
    // franky-sim's arm, not the bridge, says the pipeline moved it: thousands of commands,
    // and an end effector that went somewhere
    assert!(s["commands"].as_u64().unwrap() > 5000, "{s}\n{demo:#}");
    let moved = distance(xyz(&before["ee_m"]), xyz(&s["ee_m"]));
    assert!(s["max_v"].as_f64().unwrap() > 0.05, "the arm never moved: {s}");
    assert_smooth(&s);
    assert_eq!(demo["stage_deaths"].as_array().map(Vec::len), Some(0), "{demo:#}");
    eprintln!("franky-sim's arm ended {moved:.3} m from where it started");
}
