//! `arm-bridge serve-ur` against ur-rtde 1.6.5 (PyPI; the UR client most users run, written by
//! others): its RTDEReceiveInterface reads the simulated TCP pose and joints at the
//! controller's 500 Hz and they are the simulation's; its RTDEControlInterface uploads its
//! control script, which serve-ur runs by meaning, and drives the arm (moveL to a target within
//! 3 mm, servoL along a 5 cm path, stopScript), as the simulation itself reports on exit.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use system_tests::{binary, kill, run_tools_script};

fn xyz(v: &serde_json::Value) -> [f64; 3] {
    let a = v.as_array().expect("a pose");
    [0, 1, 2].map(|i| a[i].as_f64().unwrap())
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn ur_rtdes_own_clients_read_and_drive_serve_ur() {
    let _one = one_controller();
    let served = Served::start("rtde", &["--bind", "127.0.0.1"]);
    let target = [0.45, 0.05, 0.35];
    let out = run_tools_script(
        "ur",
        "rtde_drive.py",
        &[
            "127.0.0.1",
            &target[0].to_string(),
            &target[1].to_string(),
            &target[2].to_string(),
        ],
    );
    let sim = served.stop();
    // the receive interface: the controller's 500 Hz, the modes of a robot ready to run
    let rate = out["states_per_s"].as_f64().unwrap();
    assert!(rate > 300.0, "{rate} states/s: {out}");
    assert_eq!(out["robot_mode"], 7, "{out}");
    assert_eq!(out["safety_mode"], 1, "{out}");
    assert!(out["start_q"].as_array().unwrap().len() == 6, "{out}");
    // the control interface: its script runs, moveL arrives, servoL follows the path
    assert_eq!(out["program_running"], true, "{out}");
    assert_eq!(out["movel"], true, "{out}");
    let after = xyz(&out["after_movel"]);
    assert!(distance(after, target) < 0.003, "moveL ended at {after:?}: {out}");
    let end = xyz(&out["path_end"]);
    let reached = xyz(&out["after_servol"]);
    assert!(
        distance(end, reached) < 0.003,
        "servoL ended at {reached:?}, the path at {end:?}: {out}"
    );
    assert_eq!(out["program_running_after_stop"], false, "{out}");
    // what the simulation says: where the arm ended is where ur-rtde last saw it
    let ee = xyz(&sim["ee_m"]);
    assert!(
        distance(ee, reached) < 0.002,
        "the simulation's arm is at {ee:?}: {sim}"
    );
    assert!(
        sim["scripts"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s == "rtde_control"),
        "{sim}"
    );
}

/// `arm-bridge serve-ur` on 127.0.0.1 with `extra` arguments; its summary on exit.
struct Served {
    child: std::process::Child,
    summary: std::path::PathBuf,
}

impl Served {
    fn start(name: &str, extra: &[&str]) -> Self {
        let dir = system_tests::scratch(&format!("serve_ur_{name}"));
        let summary = dir.join("summary.json");
        let mut child = Command::new(binary("arm-bridge"))
            .args(["serve-ur", "--json"])
            .arg(&summary)
            .args(extra)
            .env("RUST_LOG", "info")
            .env("RGBD_TELEOP_DOMAIN", format!("test_serve_ur_{name}"))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("serve-ur starts");
        let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
        assert!(
            lines
                .by_ref()
                .map_while(Result::ok)
                .any(|l| l.contains("is listening")),
            "serve-ur did not start"
        );
        std::thread::spawn(move || lines.for_each(drop));
        Self { child, summary }
    }

    fn stop(mut self) -> serde_json::Value {
        kill(self.child.id(), rustix::process::Signal::TERM);
        let _ = self.child.wait();
        serde_json::from_str(&std::fs::read_to_string(&self.summary).expect("serve-ur wrote its summary"))
            .unwrap()
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        kill(self.child.id(), rustix::process::Signal::KILL);
        let _ = self.child.wait();
    }
}

/// serve-ur binds the controller's fixed ports: one at a time.
fn one_controller() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|p| p.into_inner())
}

#[test]
fn the_ur_backend_drives_serve_ur_to_targets_through_its_follower() {
    let _one = one_controller();
    let served = Served::start("goto", &[]);
    // ur-rtde's moveL target and its servoL path's end (the test above), then another
    let targets = [[0.45, 0.05, 0.35], [0.45, 0.10, 0.35], [0.40, 0.0, 0.40]];
    for t in targets {
        let out = Command::new(binary("arm-bridge"))
            .args([
                "goto",
                "--backend",
                "ur",
                "--host",
                "127.0.0.1",
                "--robot",
                "ur5e",
            ])
            .args([
                "--x",
                &t[0].to_string(),
                "--y",
                &t[1].to_string(),
                "--z",
                &t[2].to_string(),
            ])
            .args(["--timeout", "5"])
            .env("RUST_LOG", "info")
            .output()
            .unwrap();
        let log = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{log}");
        let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(r["reached"], true, "{t:?}: {r}\n{log}");
        assert!(
            log.contains("the follower runs") && log.contains("told to stop"),
            "{log}"
        );
    }
    let sim = served.stop();
    let miss = distance(xyz(&sim["ee_m"]), targets[2]);
    assert!(
        miss < 0.003,
        "the simulated arm ended {:.1} mm from {:?}: {sim}",
        miss * 1e3,
        targets[2]
    );
    let followers = sim["scripts"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| *s == "rgbd_teleop_follow")
        .count();
    assert_eq!(followers, 3, "{sim}");
}

#[test]
fn teleop_demo_drives_serve_ur_through_the_ur_backend() {
    let _one = one_controller();
    let [x, y, z] = teleop::demo::DEMO_START_EE_M;
    let served = Served::start("demo", &["--start-ee", &format!("{x},{y},{z}")]);
    let dir = system_tests::scratch("ur_demo");
    let config = dir.join("ur.toml");
    std::fs::write(
        &config,
        "[supervisor]\ndomain = \"test_ur_demo\"\n[arm]\nrobot = \"ur5e\"\nbackend = \"ur\"\nur_host = \"127.0.0.1\"\n",
    )
    .unwrap();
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
    let sim = served.stop();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(sim["rtde_inputs_taken"].as_u64().unwrap() > 2000, "{sim}");
    let cube = sim["cube_moved_m"].as_f64().unwrap();
    assert!(
        cube > 0.01,
        "the cube moved {cube:.3} m in the simulated UR5e: {sim}\n{demo:#}"
    );
}
