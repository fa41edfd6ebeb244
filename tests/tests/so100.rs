//! The SO-100 backend against Feetech's own software (no arm here): the driver's packets byte
//! for byte against Feetech's SDK, the SDK's PortHandler and PacketHandler driving
//! `arm-bridge serve-so100` (the simulated arm behind simulated STS3215 servos on a
//! pseudo-terminal), the driver moving the simulated arm to targets (as the simulation itself
//! says), LeRobot calibration files read and a malformed one refused, and the whole pipeline
//! (`teleop demo --robot so100` with `arm.backend = "so100"`) moving the cube through the bus.

use arm_bridge::feetech::protocol::{self as p, reg};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::{binary, kill, run_tools_script};

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

#[test]
fn the_drivers_packets_are_byte_for_byte_feetechs_sdks() {
    let sdk = run_tools_script("so100", "sdk_packets.py", &[]);
    let goals: Vec<u16> = sdk["goals"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g.as_u64().unwrap() as u16)
        .collect();
    let goal_bytes: Vec<(u8, [u8; 2])> = (1..=6).zip(goals.iter().map(|g| p::word(*g))).collect();
    let goal_data: Vec<(u8, &[u8])> = goal_bytes.iter().map(|(i, b)| (*i, &b[..])).collect();
    let offset = p::word(p::encode_sign_magnitude(-1470, 11));
    let ours = [
        ("ping_1", p::ping(1)),
        ("read_3_present_position", p::read(3, reg::PRESENT_POSITION.0, 2)),
        ("write_1_torque_enable", p::write(1, reg::TORQUE_ENABLE.0, &[1])),
        (
            "write_2_goal_2048",
            p::write(2, reg::GOAL_POSITION.0, &p::word(2048)),
        ),
        (
            "write_5_homing_offset_minus_1470",
            p::write(5, reg::HOMING_OFFSET.0, &offset),
        ),
        (
            "sync_read_present_position",
            p::sync_read(reg::PRESENT_POSITION.0, 2, &[1, 2, 3, 4, 5, 6]),
        ),
        (
            "sync_write_goals",
            p::sync_write(reg::GOAL_POSITION.0, &goal_data),
        ),
    ];
    for (name, packet) in ours {
        let theirs = unhex(
            sdk["packets"][name]
                .as_str()
                .unwrap_or_else(|| panic!("{name} missing: {sdk}")),
        );
        assert_eq!(packet, theirs, "{name}");
    }
}

/// `arm-bridge serve-so100`, its bus linked at a path of its own; stopped (SIGTERM) on drop.
struct Served {
    child: Child,
    json: PathBuf,
    link: PathBuf,
    calibration: PathBuf,
}

impl Served {
    fn start(name: &str, extra: &[&str]) -> Self {
        let dir = system_tests::scratch(&format!("serve_so100_{name}"));
        let (json, link, calibration) = (
            dir.join("summary.json"),
            dir.join("bus"),
            dir.join("calibration.json"),
        );
        let mut child = Command::new(binary("arm-bridge"))
            .arg("serve-so100")
            .arg("--link")
            .arg(&link)
            .arg("--write-calibration")
            .arg(&calibration)
            .arg("--json")
            .arg(&json)
            .args(extra)
            .env("RUST_LOG", "info")
            .env("RGBD_TELEOP_DOMAIN", format!("test_so100_{name}"))
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("serve-so100 starts");
        let mut line = String::new();
        let mut out = BufReader::new(child.stdout.take().unwrap());
        out.read_line(&mut line).unwrap();
        assert!(line.contains("servo bus is"), "serve-so100 said {line:?}");
        assert!(link.exists(), "{} was not made", link.display());
        // the rest of its output (the summary goes to --json too)
        std::thread::spawn(move || std::io::copy(&mut out, &mut std::io::sink()));
        Self {
            child,
            json,
            link,
            calibration,
        }
    }

    /// Stops it and reads what it wrote.
    fn stop(mut self) -> serde_json::Value {
        kill(self.child.id(), rustix::process::Signal::TERM);
        let _ = self.child.wait();
        let text = std::fs::read_to_string(&self.json).expect("serve-so100 wrote its summary");
        serde_json::from_str(&text).unwrap()
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        kill(self.child.id(), rustix::process::Signal::KILL);
        let _ = self.child.wait();
    }
}

#[test]
fn feetechs_sdk_drives_the_simulated_servos_behind_serve_so100() {
    let served = Served::start("sdk", &[]);
    let out = run_tools_script("so100", "sdk_drive.py", &[served.link.to_str().unwrap()]);
    assert_eq!(out["errors"], serde_json::json!([]), "{out}");
    assert_eq!(
        out["models"],
        serde_json::json!([777, 777, 777, 777, 777, 777]),
        "{out}"
    );
    let ticks = |k: &str| -> Vec<i64> {
        out[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap())
            .collect()
    };
    let (start, goals, end) = (ticks("start"), ticks("goals"), ticks("end"));
    for j in 0..6 {
        // the simulated joints went where the goals said (a few ticks of sag under gravity)
        assert!(
            (end[j] - goals[j]).abs() <= 12,
            "servo {}: start {} goal {} end {}: {out}",
            j + 1,
            start[j],
            goals[j],
            end[j]
        );
    }
    assert!(
        (end[0] - start[0]).abs() > 100,
        "the shoulder did not turn: {out}"
    );
    let summary = served.stop();
    assert!(summary["bus"]["goal_writes"].as_u64().unwrap() >= 1, "{summary}");
    assert_eq!(summary["bus"]["ignored"], 0, "{summary}");
}

fn goto(served: &Served, xyz: [f64; 3]) -> serde_json::Value {
    let out = Command::new(binary("arm-bridge"))
        .args(["goto", "--backend", "so100", "--port"])
        .arg(&served.link)
        .arg("--calibration")
        .arg(&served.calibration)
        .args([
            "--x",
            &xyz[0].to_string(),
            "--y",
            &xyz[1].to_string(),
            "--z",
            &xyz[2].to_string(),
        ])
        .args(["--timeout", "5"])
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    system_tests::json_of(&out)
}

#[test]
fn the_so100_backend_drives_serve_so100_to_targets() {
    let served = Served::start("goto", &[]);
    let targets = [[0.20, 0.05, 0.10], [0.24, -0.06, 0.06], [0.16, -0.04, 0.10]];
    for t in targets {
        let r = goto(&served, t);
        assert_eq!(r["reached"], true, "{t:?}: {r}");
    }
    // where the simulation says the end effector ended, not the driver
    let summary = served.stop();
    let ee: Vec<f64> = summary["ee_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let last = targets[2];
    let miss = ((ee[0] - last[0]).powi(2) + (ee[1] - last[1]).powi(2) + (ee[2] - last[2]).powi(2)).sqrt();
    assert!(
        miss < 0.003,
        "the simulated arm ended {:.1} mm from {last:?}: {summary}",
        miss * 1e3
    );
    assert!(summary["bus"]["goal_writes"].as_u64().unwrap() > 50, "{summary}");
}

#[test]
fn the_bus_benchmark_runs_cycles_on_serve_so100() {
    let served = Served::start("bench", &[]);
    let json = served.json.with_file_name("bench.json");
    let out = Command::new(binary("arm-bridge"))
        .args(["bench", "--so100-bus"])
        .arg(&served.link)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let b: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    // a sync read of six positions (14 + 6 x 8 bytes) and a sync write of six goals (26)
    assert_eq!(b["bytes_per_cycle"], 88, "{b}");
    assert!(b["cycles"].as_u64().unwrap() > 100, "{b}");
    let summary = served.stop();
    assert!(
        summary["bus"]["sync_reads"].as_u64().unwrap() >= b["cycles"].as_u64().unwrap(),
        "{summary} {b}"
    );
}

fn run_with_calibration(calibration: &Path, port: &Path) -> std::process::Output {
    Command::new(binary("arm-bridge"))
        .args([
            "run",
            "--backend",
            "so100",
            "--robot",
            "so100",
            "--seconds",
            "1",
            "--port",
        ])
        .arg(port)
        .arg("--calibration")
        .arg(calibration)
        .env("RGBD_TELEOP_DOMAIN", "test_so100_calibration")
        .output()
        .unwrap()
}

#[test]
fn a_lerobot_calibration_is_taken_and_a_malformed_one_refused_with_what_is_wrong() {
    let served = Served::start("calibration", &[]);
    let good = std::fs::read_to_string(&served.calibration).unwrap();
    let dir = system_tests::scratch("so100_calibration");
    // the simulated arm's file, as LeRobot writes one, drives the arm
    let out = run_with_calibration(&served.calibration, &served.link);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let cases = [
        (good.replace("\"gripper\"", "\"jaw\""), "no motor `gripper`"),
        (good.replacen("\"id\": 2", "\"id\": 1", 1), "two motors have id 1"),
        (
            good[..good.len() / 2].to_owned(),
            "is not a LeRobot calibration file",
        ),
    ];
    for (text, want) in cases {
        let path = dir.join("bad.json");
        std::fs::write(&path, text).unwrap();
        let out = run_with_calibration(&path, &served.link);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains(want), "{want}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    // and a device that is not there is named, with what to check
    let out = run_with_calibration(&served.calibration, Path::new("/dev/ttyACM97"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("/dev/ttyACM97") && stderr.contains("plugged in"),
        "{stderr}"
    );
    drop(served);
}

#[test]
fn teleop_demo_drives_serve_so100_through_the_so100_backend() {
    let scale = shared_types::config::RobotKind::So100.task_scale();
    let [x, y, z] = teleop::demo::DEMO_START_EE_M.map(|v| v * scale);
    let served = Served::start("demo", &["--start-ee", &format!("{x},{y},{z}")]);
    let dir = system_tests::scratch("so100_demo");
    let config = dir.join("so100.toml");
    std::fs::write(
        &config,
        format!(
            "[supervisor]\ndomain = \"test_so100_demo\"\n[arm]\nrobot = \"so100\"\nbackend = \"so100\"\nserial_port = \"{}\"\ncalibration = \"{}\"\n",
            served.link.display(),
            served.calibration.display()
        ),
    )
    .unwrap();
    let started = Instant::now();
    let out = Command::new(binary("teleop"))
        .args(["demo", "--console", "off", "--config"])
        .arg(&config)
        .arg("--record")
        .arg(dir.join("demo.mcap"))
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let demo: serde_json::Value = system_tests::json_of(&out);
    let summary = served.stop();
    let _ = std::fs::remove_dir_all(&dir);
    // the simulation behind the bus, not the bridge, says what happened
    assert!(
        summary["bus"]["goal_writes"].as_u64().unwrap() > 2000,
        "goal writes: {summary}"
    );
    let cube = summary["cube_moved_m"].as_f64().unwrap();
    assert!(
        cube > 0.01,
        "the cube moved {cube:.3} m in the simulated arm: {summary}\n{demo:#}"
    );
    assert!(started.elapsed() < Duration::from_secs(300));
}

#[test]
fn a_servo_that_stops_answering_is_named_the_arm_holds_and_it_is_taken_back() {
    let served = Served::start("silent", &["--silence", "3,2.5,4.5"]);
    let out = Command::new(binary("arm-bridge"))
        .args([
            "run",
            "--backend",
            "so100",
            "--robot",
            "so100",
            "--seconds",
            "7",
            "--port",
        ])
        .arg(&served.link)
        .arg("--calibration")
        .arg(&served.calibration)
        .env("RGBD_TELEOP_DOMAIN", "test_so100_silent")
        .env("RUST_LOG", "info")
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    let lost = log
        .lines()
        .find(|l| l.contains("stopped answering"))
        .unwrap_or_else(|| panic!("no servo reported silent:\n{log}"));
    assert!(lost.contains("servo=3") && lost.contains("elbow_flex"), "{lost}");
    assert!(
        log.lines()
            .any(|l| l.contains("answers again") && l.contains("servo=3")),
        "servo 3 was not taken back:\n{log}"
    );
    assert!(log.contains("torque off"), "{log}");
    drop(served);
}

#[test]
fn teleop_refuses_an_so100_configuration_whose_device_is_not_there_before_starting_anything() {
    let dir = system_tests::scratch("so100_preflight");
    let config = dir.join("so100.toml");
    let calibration = dir.join("calibration.json");
    std::fs::write(&calibration, "{}").unwrap();
    std::fs::write(
        &config,
        format!(
            "[supervisor]\ndomain = \"test_so100_preflight\"\n[arm]\nrobot = \"so100\"\nbackend = \"so100\"\nserial_port = \"/dev/ttyACM97\"\ncalibration = \"{}\"\n",
            calibration.display()
        ),
    )
    .unwrap();
    let out = Command::new(binary("teleop"))
        .args(["run", "--seconds", "5", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("`arm.serial_port` names /dev/ttyACM97, which does not exist"),
        "{stderr}"
    );
    // and without the keys at all, the configuration says which is missing
    std::fs::write(&config, "[arm]\nrobot = \"so100\"\nbackend = \"so100\"\n").unwrap();
    let out = Command::new(binary("teleop"))
        .args(["run", "--seconds", "5", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("arm.serial_port"),
        "{stderr}"
    );
}

#[test]
fn a_bridge_restarted_while_the_arm_holds_keeps_its_torque_on() {
    let served = Served::start("restart", &[]);
    let bridge = || {
        Command::new(binary("arm-bridge"))
            .args([
                "run",
                "--backend",
                "so100",
                "--robot",
                "so100",
                "--seconds",
                "20",
                "--port",
            ])
            .arg(&served.link)
            .arg("--calibration")
            .arg(&served.calibration)
            .env("RGBD_TELEOP_DOMAIN", "test_so100_restart")
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    // waits for the bridge to hold the arm; the rest of its log is kept for the failure message
    let wait_for_torque = |child: &mut Child| {
        let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
        let mut log = Vec::new();
        let held = lines.by_ref().map_while(Result::ok).find(|l| {
            log.push(l.clone());
            l.contains("torque on, holding")
        });
        assert!(
            held.is_some(),
            "the bridge never held the arm:\n{}",
            log.join("\n")
        );
        std::thread::spawn(move || {
            log.extend(lines.map_while(Result::ok));
            log.join("\n")
        })
    };
    // the first bridge sets the servos up, then dies without a word (SIGKILL: torque stays on)
    let mut first = bridge();
    drop(wait_for_torque(&mut first));
    kill(first.id(), rustix::process::Signal::KILL);
    let _ = first.wait();
    // its successor finds them set up and takes over without turning the torque off
    let mut second = bridge();
    let log = wait_for_torque(&mut second);
    kill(second.id(), rustix::process::Signal::TERM);
    let status = second.wait().unwrap();
    let log = log.join().unwrap_or_default();
    assert!(status.success(), "the successor ended with {status}:\n{log}");
    let summary = served.stop();
    // the only torque drops: the successor's six at its exit
    assert_eq!(summary["bus"]["torque_drops"], 6, "{summary}");
}
