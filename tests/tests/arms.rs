//! The four simulated arms (xArm7, UR5e with a Robotiq 2F-85, FR3 with the Franka Hand,
//! SO-100), each from its vendor's model as the set-up installs it: `arm-bridge goto` reaches
//! targets inside each arm's reach, the scripted pick lifts the cube with each gripper, inverse
//! kinematics solves poses made by forward kinematics, the whole pipeline moves the cube with
//! each new arm (the xArm7's demo is tests/demo.rs), and the scripted operator inserts the peg
//! with the FR3.

use std::process::Command;

/// Runs arm-bridge with `args` and reads the JSON it prints last.
fn arm_bridge(args: &[&str]) -> serde_json::Value {
    let out = Command::new(system_tests::binary("arm-bridge"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("arm-bridge runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "arm-bridge {args:?}: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    match stdout.lines().rev().find(|l| l.starts_with('{')) {
        Some(last) => serde_json::from_str(last)
            .unwrap_or_else(|e| panic!("arm-bridge {args:?} printed {stdout:?}: {e}")),
        None => serde_json::Value::Null,
    }
}

#[test]
fn every_arm_reaches_targets_inside_its_reach_within_3_mm_in_2_s() {
    let targets: [(&str, [[f64; 3]; 2]); 4] = [
        ("xarm7", [[0.40, 0.10, 0.15], [0.30, -0.20, 0.30]]),
        ("ur5e", [[0.50, 0.15, 0.10], [0.35, -0.25, 0.35]]),
        ("fr3", [[0.45, 0.10, 0.10], [0.35, -0.20, 0.40]]),
        ("so100", [[0.20, 0.05, 0.08], [0.25, -0.08, 0.00]]),
    ];
    for (robot, points) in targets {
        for p in points {
            let [x, y, z] = p.map(|v| v.to_string());
            let r = arm_bridge(&[
                "goto",
                "--robot",
                robot,
                "--x",
                &x,
                "--y",
                &y,
                "--z",
                &z,
                "--timeout",
                "5",
            ]);
            assert_eq!(r["reached"], true, "{robot} to {p:?}: {r}");
            assert!(
                r["pos_error_m"].as_f64().unwrap() < 0.003,
                "{robot} to {p:?}: {r}"
            );
            assert!(r["time_s"].as_f64().unwrap() <= 2.0, "{robot} to {p:?}: {r}");
        }
    }
    // beyond the small arm's reach it says so instead of flailing
    let r = arm_bridge(&[
        "goto",
        "--robot",
        "so100",
        "--x",
        "0.5",
        "--y",
        "0",
        "--z",
        "0.2",
        "--timeout",
        "2",
    ]);
    assert_eq!(
        (r["reached"].as_bool(), r["status"].as_str()),
        (Some(false), Some("unreachable")),
        "{r}"
    );
}

#[test]
fn every_gripper_lifts_the_cube_in_the_scripted_pick() {
    for robot in ["xarm7", "ur5e", "fr3", "so100"] {
        let r = arm_bridge(&["pick-demo", "--robot", robot]);
        assert_eq!(r["success"], true, "{robot}: {r}");
        assert!(r["lifted_m"].as_f64().unwrap() > 0.05, "{robot}: {r}");
    }
}

#[test]
fn inverse_kinematics_solves_poses_made_by_forward_kinematics_on_every_arm() {
    for robot in ["xarm7", "ur5e", "fr3", "so100"] {
        let file = std::env::temp_dir().join(format!("rgbd_teleop_ik_{robot}.json"));
        let path = file.to_str().unwrap();
        arm_bridge(&[
            "bench", "--robot", robot, "--ik", "--poses", "200", "--json", path,
        ]);
        let b: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
        assert_eq!(b["poses"], 200, "{b}");
        // measured on 1000 poses: 89-99 % (README); a solver that lost its way would be far off
        assert!(b["solved_share"].as_f64().unwrap() >= 0.8, "{robot}: {b}");
        assert!(b["position_error_p50_mm"].as_f64().unwrap() < 1.0, "{robot}: {b}");
    }
}

#[test]
fn the_whole_pipeline_moves_the_cube_with_the_ur5e_the_fr3_and_the_so100() {
    let _one = system_tests::one_pipeline_at_a_time();
    for robot in ["ur5e", "fr3", "so100"] {
        let summary = demo_through_the_pipeline(robot, None);
        assert_eq!(summary["cube_moved"], true, "{robot}: {summary:#}");
    }
    // the small arm has the lift only: a task is refused up front, with what to do
    let out = Command::new(system_tests::binary("teleop"))
        .args([
            "demo",
            "--robot",
            "so100",
            "--task",
            "peg-in-hole",
            "--console",
            "off",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("arm.robot"), "{err}");
}

/// `teleop demo --robot R [--task T]` through the whole pipeline with the scripted operator
/// (no console, no images recorded); its summary, after checking that no stage died.
fn demo_through_the_pipeline(robot: &str, task: Option<&str>) -> serde_json::Value {
    let dir = system_tests::scratch(&format!("arms_{robot}_{}", task.unwrap_or("lift")));
    let config = dir.join("config.toml");
    std::fs::write(&config, format!("[supervisor]\ndomain = \"test_arms_{robot}\"\n")).unwrap();
    let json = dir.join("summary.json");
    let out = Command::new(system_tests::binary("teleop"))
        .args(["demo", "--robot", robot, "--console", "off", "--no-images"])
        .args(task.map(|t| ["--task", t]).into_iter().flatten())
        .arg("--config")
        .arg(&config)
        .arg("--record")
        .arg(dir.join("run.mcap"))
        .arg("--json")
        .arg(&json)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{robot} {task:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(summary["stage_deaths"], serde_json::json!([]), "{summary:#}");
    let _ = std::fs::remove_dir_all(&dir);
    summary
}

#[test]
fn the_operator_inserts_the_peg_with_the_fr3_through_the_whole_pipeline() {
    let _one = system_tests::one_pipeline_at_a_time();
    let summary = demo_through_the_pipeline("fr3", Some("peg-in-hole"));
    let task = &summary["task"];
    assert_eq!(task["success"], true, "{summary:#}");
    // judged by the simulation: the peg's bottom at least 2 cm inside the socket
    assert!(
        task["progress"]["insertion_m"].as_f64().unwrap() >= 0.02,
        "{task:#}"
    );
}

#[test]
fn the_operator_carries_three_objects_into_their_zones_with_the_ur5e_through_the_whole_pipeline() {
    let _one = system_tests::one_pipeline_at_a_time();
    let summary = demo_through_the_pipeline("ur5e", Some("pick-and-place"));
    let task = &summary["task"];
    assert_eq!(task["success"], true, "{summary:#}");
    assert_eq!(task["progress"]["objects_done"], 3, "{task:#}");
}
