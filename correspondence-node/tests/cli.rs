//! The offline CLIs as a user runs them, and the streaming node as its own process.

mod common;

use common::{stroke, Rng};
use nalgebra::Vector3;
use std::path::PathBuf;
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_correspondence-node");

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join("correspondence_cli_test");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn cli(args: &[&str], stdin: Option<&str>) -> std::process::Output {
    let mut child = Command::new(BIN)
        .args(args)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    if let Some(text) = stdin {
        use std::io::Write;
        // A command that refuses its arguments exits before reading its input: the pipe
        // breaking then is the behaviour under test, not a failure of the harness.
        match child.stdin.take().unwrap().write_all(text.as_bytes()) {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
            other => other.unwrap(),
        }
    }
    drop(child.stdin.take());
    child.wait_with_output().unwrap()
}

fn samples(dirs: [Vector3<f64>; 3], p: Vector3<f64>, seed: u64) -> String {
    let mut rng = Rng::new(seed);
    let s: Vec<Vec<[f64; 3]>> = dirs
        .iter()
        .map(|d| stroke(p, *d, 0.3, 50, 0.002, 0.05, &mut rng))
        .collect();
    serde_json::json!({ "x": s[0], "y": s[1], "z": s[2] }).to_string()
}

#[test]
fn calibrate_writes_the_frame_and_map_applies_the_papers_equations() {
    let p = Vector3::new(0.1, -0.05, 0.8);
    let dirs = [
        Vector3::new(1.0, 0.0, 0.2).normalize(),
        Vector3::new(0.0, -1.0, 0.1).normalize(),
        Vector3::new(0.1, 0.0, -1.0).normalize(),
    ];
    let samples_path = tmp("samples.json");
    std::fs::write(&samples_path, samples(dirs, p, 11)).unwrap();
    let cal_path = tmp("cal.json");
    let out = cli(
        &[
            "calibrate",
            "--samples",
            samples_path.to_str().unwrap(),
            "--out",
            cal_path.to_str().unwrap(),
        ],
        None,
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let cal: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&cal_path).unwrap()).unwrap();
    let origin: Vec<f64> = cal["origin_cam"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!((Vector3::new(origin[0], origin[1], origin[2]) - p).norm() < 0.005);
    let m = |key: &str, r: usize, c: usize| cal[key][r][c].as_f64().unwrap();
    for (axis, dir) in dirs.iter().enumerate() {
        let fitted = Vector3::new(
            m("axes_cam", 0, axis),
            m("axes_cam", 1, axis),
            m("axes_cam", 2, axis),
        );
        assert!(
            fitted.dot(dir) > 0.999,
            "axes_cam columns are the fitted directions"
        );
    }
    let r = nalgebra::Matrix3::from_fn(|i, j| m("rotation_cam_cf", i, j));
    assert!(
        (r.determinant() - 1.0).abs() < 1e-9
            && (r.transpose() * r - nalgebra::Matrix3::identity()).norm() < 1e-9
    );
    assert_eq!(cal["inlier_ratio"].as_array().unwrap().len(), 3);

    // Moving 10 cm along the fitted y stroke from p: oblique gives exactly alpha * 0.1 along y.
    let y = Vector3::new(m("axes_cam", 0, 1), m("axes_cam", 1, 1), m("axes_cam", 2, 1));
    let w = Vector3::new(origin[0], origin[1], origin[2]) + y * 0.1;
    let input = format!(
        "{{\"t\":0.0,\"wrist_cam\":[{},{},{}]}}\n{{\"t\":0.5,\"wrist_cam\":{:?}}}\n",
        origin[0],
        origin[1],
        origin[2],
        [w.x, w.y, w.z]
    );
    let out = cli(
        &[
            "map",
            "--calibration",
            cal_path.to_str().unwrap(),
            "--frame",
            "oblique",
            "--alpha",
            "0.5",
            "--input",
            "-",
        ],
        Some(&input),
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[1]["t"], 0.5);
    let p1: Vec<f64> = lines[1]["p_wcf"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        p1[0].abs() < 1e-9 && (p1[1] - 0.05).abs() < 1e-9 && p1[2].abs() < 1e-9,
        "{p1:?}"
    );
    let p0: Vec<f64> = lines[0]["p_wcf"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(p0.iter().all(|v| v.abs() < 1e-12), "the origin p maps to 0");
    // The Cartesian frame moves the same motion off the y axis (the strokes are not orthogonal).
    let out = cli(
        &[
            "map",
            "--calibration",
            cal_path.to_str().unwrap(),
            "--frame",
            "cartesian",
            "--alpha",
            "0.5",
            "--input",
            "-",
        ],
        Some(&input),
    );
    let line: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().nth(1).unwrap()).unwrap();
    let c: Vec<f64> = line["p_wcf"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(c[0].abs() > 1e-4 || c[2].abs() > 1e-4, "{c:?}");
}

#[test]
fn bad_input_gives_a_clear_message_and_a_non_zero_exit() {
    let p = Vector3::new(0.0, 0.0, 0.8);
    let parallel = [
        Vector3::x(),
        Vector3::new(1.0, 0.1, 0.0).normalize(),
        Vector3::z(),
    ];
    let cases: Vec<(&str, String, &str)> = vec![
        ("degenerate.json", samples(parallel, p, 3), "strokes are only"),
        (
            "missing.json",
            r#"{"x":[[0,0,0]],"y":[[0,0,0]]}"#.to_owned(),
            "must be {\"x\"",
        ),
        ("malformed.json", "{not json".to_owned(), "must be {\"x\""),
        (
            "short.json",
            r#"{"x":[[0,0,0],[0.01,0,0]],"y":[[0,0,0]],"z":[[0,0,0]]}"#.to_owned(),
            "x stroke has 2 samples",
        ),
    ];
    for (name, text, expected) in cases {
        let path = tmp(name);
        std::fs::write(&path, text).unwrap();
        let out = cli(
            &[
                "calibrate",
                "--samples",
                path.to_str().unwrap(),
                "--out",
                tmp("never.json").to_str().unwrap(),
            ],
            None,
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {stderr}");
        assert!(stderr.contains(expected), "{name}: {stderr}");
        assert!(!stderr.contains("panicked"));
    }
    let good = tmp("good_samples.json");
    std::fs::write(&good, samples([Vector3::x(), -Vector3::y(), -Vector3::z()], p, 5)).unwrap();
    let cal = tmp("good_cal.json");
    assert!(cli(
        &[
            "calibrate",
            "--samples",
            good.to_str().unwrap(),
            "--out",
            cal.to_str().unwrap()
        ],
        None
    )
    .status
    .success());
    for (input, expected) in [
        ("{\"t\":0,\"wrist_cam\":[1,2]}\n", "line 1"),
        ("not json\n", "line 1: expected"),
        (
            "{\"t\":0,\"wrist_cam\":[0,0,0]}\n{\"t\":1,\"wrist\":[0,0,0]}\n",
            "line 2",
        ),
    ] {
        let out = cli(
            &[
                "map",
                "--calibration",
                cal.to_str().unwrap(),
                "--alpha",
                "1",
                "--input",
                "-",
            ],
            Some(input),
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{input}: {stderr}");
        assert!(stderr.contains(expected), "{input}: {stderr}");
    }
    let out = cli(
        &[
            "map",
            "--calibration",
            tmp("nope.json").to_str().unwrap(),
            "--input",
            "-",
        ],
        Some(""),
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read the calibration"));
}

#[test]
fn the_streaming_node_turns_hand_poses_into_commands_and_holds_when_they_stop() {
    use shared_types::command::{ArmCommands, CommandMode};
    use shared_types::hands::{DepthSource, HandPose, HandPoses};
    use std::time::{Duration, Instant};
    use transport::{StreamPublisher, StreamSubscriber, TeleopNode};

    let p = Vector3::new(0.0, 0.0, 0.8);
    let good = tmp("stream_samples.json");
    std::fs::write(&good, samples([Vector3::x(), -Vector3::y(), -Vector3::z()], p, 9)).unwrap();
    let cal = tmp("stream_cal.json");
    assert!(cli(
        &[
            "calibrate",
            "--samples",
            good.to_str().unwrap(),
            "--out",
            cal.to_str().unwrap()
        ],
        None
    )
    .status
    .success());
    let domain = "test_correspondence_stream";
    let mut child = Command::new(BIN)
        .args(["run", "--calibration", cal.to_str().unwrap()])
        .env("RGBD_TELEOP_DOMAIN", domain)
        .env("RUST_LOG", "warn")
        .spawn()
        .unwrap();
    let node = TeleopNode::in_domain("test-pose", domain).unwrap();
    let publisher = StreamPublisher::<HandPoses>::new(&node).unwrap();
    let arm = StreamPublisher::<shared_types::arm::ArmStates>::new(&node).unwrap();
    let commands = StreamSubscriber::<ArmCommands>::with_buffer(&node, 16).unwrap();
    // The arm says where it is: the correspondence continues from there.
    let mut state = shared_types::arm::ArmStates {
        header: shared_types::MessageHeader::unframed(),
        arm_count: 1,
        ..Default::default()
    };
    state.arms[0].ee_pos_m = [0.4, 0.0, 0.25];
    state.arms[0].ee_quat_wxyz = [0.0, 1.0, 0.0, 0.0];
    let mut right = HandPose::ABSENT;
    right.present = 1;
    right.depth_source = DepthSource::Depth as u8;
    right.keypoints_px[9] = [0.0, -100.0];
    let start = Instant::now();
    let mut tracked = Vec::new();
    let mut i = 0u64;
    while tracked.len() < 10 && start.elapsed() < Duration::from_secs(20) {
        i += 1;
        right.wrist_cam_m = [0.002 * i as f64, 0.0, 0.8];
        let mut msg = HandPoses {
            right,
            ..Default::default()
        };
        msg.header = shared_types::MessageHeader::new(
            shared_types::FrameId {
                epoch: 7,
                sequence: i,
            },
            stage_runtime::time::monotonic_ns(),
            Default::default(),
        );
        arm.publish(&state).unwrap();
        publisher.publish(&msg).unwrap();
        std::thread::sleep(Duration::from_millis(30));
        while let Some(c) = commands.next().unwrap() {
            if c.arms[0].mode == CommandMode::Track as u8 {
                tracked.push(c);
            }
        }
    }
    assert!(tracked.len() >= 10, "got {} tracking commands", tracked.len());
    assert!(
        tracked
            .iter()
            .all(|c| c.header.stamps.get(shared_types::Stage::Correspondence) > 0
                && c.header.frame_sequence > 0)
    );
    // Poses stop: within the stale timeout (0.3 s) plus a tick, a Hold arrives.
    let stop = Instant::now();
    let mut held = false;
    while stop.elapsed() < Duration::from_secs(3) && !held {
        if let Some(c) = commands.wait_latest(Duration::from_millis(100)).unwrap() {
            held = c.arms[0].mode == CommandMode::Hold as u8;
        }
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(held, "stale poses make the node command a hold");
}

#[test]
fn live_calibration_prompts_each_stroke_and_fits_what_the_hand_stream_shows() {
    use shared_types::hands::{DepthSource, HandPose, HandPoses};
    use std::io::{BufRead, BufReader};
    use std::time::{Duration, Instant};
    use transport::{StreamPublisher, TeleopNode};

    let domain = "test_correspondence_live";
    let out_path = tmp("live_cal.json");
    let _ = std::fs::remove_file(&out_path);
    let mut child = Command::new(BIN)
        .args([
            "calibrate",
            "--live",
            "--stroke-seconds",
            "1.5",
            "--countdown",
            "1",
            "--out",
            out_path.to_str().unwrap(),
        ])
        .env("RGBD_TELEOP_DOMAIN", domain)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let node = TeleopNode::in_domain("test-operator", domain).unwrap();
    let publisher = StreamPublisher::<HandPoses>::new(&node).unwrap();
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let stdout = child.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line + "\n");
        }
    });
    let p = Vector3::new(0.0, 0.05, 0.8);
    let dirs = [
        Vector3::new(0.0, 0.0, -1.0),
        Vector3::new(1.0, 0.05, 0.0).normalize(),
        Vector3::new(0.0, -1.0, 0.1).normalize(),
    ];
    let mut transcript = String::new();
    for (axis, d) in dirs.iter().enumerate() {
        // wait for the prompt that starts this axis's recording
        let letter = ['x', 'y', 'z'][axis];
        let start = Instant::now();
        loop {
            if let Ok(text) = rx.recv_timeout(Duration::from_millis(50)) {
                transcript.push_str(&text);
                if transcript.contains(&format!("along +{letter} now")) {
                    break;
                }
            }
            assert!(
                start.elapsed() < Duration::from_secs(15),
                "no prompt for stroke {axis}: {transcript}"
            );
        }
        // the operator moves 24 cm along the axis during the stroke, at 30 Hz
        let t0 = Instant::now();
        let mut seq = 0;
        while t0.elapsed() < Duration::from_millis(1400) {
            seq += 1;
            let s = -0.12 + 0.24 * (t0.elapsed().as_secs_f64() / 1.4);
            let w = p + d * s;
            let mut right = HandPose::ABSENT;
            right.present = 1;
            right.depth_source = DepthSource::Depth as u8;
            right.wrist_cam_m = [w.x, w.y, w.z];
            let mut msg = HandPoses {
                right,
                ..Default::default()
            };
            msg.header = shared_types::MessageHeader::new(
                shared_types::FrameId {
                    epoch: 3,
                    sequence: seq,
                },
                1,
                Default::default(),
            );
            publisher.publish(&msg).unwrap();
            std::thread::sleep(Duration::from_millis(33));
        }
    }
    let status = child.wait().unwrap();
    while let Ok(t) = rx.try_recv() {
        transcript.push_str(&t);
    }
    assert!(status.success(), "{transcript}");
    for axis in ['x', 'y', 'z'] {
        assert!(
            transcript.contains(&format!("Axis {axis}: get ready to move your RIGHT wrist"))
                && transcript.contains(&format!("along +{axis} now")),
            "{transcript}"
        );
    }
    let cal: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out_path).unwrap()).unwrap();
    for (axis, d) in dirs.iter().enumerate() {
        let fitted = Vector3::new(
            cal["axes_cam"][0][axis].as_f64().unwrap(),
            cal["axes_cam"][1][axis].as_f64().unwrap(),
            cal["axes_cam"][2][axis].as_f64().unwrap(),
        );
        assert!(fitted.dot(d) > 0.99, "axis {axis}: fitted {fitted} vs moved {d}");
    }
}

#[test]
fn calibrations_that_cannot_work_are_refused_with_what_to_redo() {
    let p = Vector3::new(0.0, 0.05, 0.8);
    let s = std::f64::consts::FRAC_1_SQRT_2;
    // z = (x + y) / sqrt 2: each pair of strokes is 45 degrees apart, but all lie in one plane
    let coplanar = [Vector3::x(), Vector3::y(), Vector3::new(s, s, 0.0)];
    // the z stroke made downwards: a left-handed set of axes
    let reversed = [Vector3::x(), Vector3::y(), -Vector3::z()];
    for (name, dirs, expected) in [
        ("coplanar.json", coplanar, "nearly coplanar"),
        ("reversed.json", reversed, "left-handed frame"),
    ] {
        let path = tmp(name);
        std::fs::write(&path, samples(dirs, p, 17)).unwrap();
        let out = cli(
            &[
                "calibrate",
                "--samples",
                path.to_str().unwrap(),
                "--out",
                tmp("never.json").to_str().unwrap(),
            ],
            None,
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {err}");
        assert!(err.contains(expected) && err.contains("redo"), "{name}: {err}");
    }
    // A good calibration, then its file edited so that two axes coincide: `map` refuses it
    // instead of printing nulls.
    let good = tmp("to_edit.json");
    std::fs::write(&good, samples([Vector3::x(), Vector3::y(), Vector3::z()], p, 5)).unwrap();
    let cal = tmp("edited_cal.json");
    assert!(cli(
        &[
            "calibrate",
            "--samples",
            good.to_str().unwrap(),
            "--out",
            cal.to_str().unwrap()
        ],
        None
    )
    .status
    .success());
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&cal).unwrap()).unwrap();
    for row in 0..3 {
        v["axes_cam"][row][2] = v["axes_cam"][row][0].clone();
    }
    std::fs::write(&cal, v.to_string()).unwrap();
    let out = cli(
        &["map", "--calibration", cal.to_str().unwrap(), "--input", "-"],
        Some("{\"t\":0,\"wrist_cam\":[0,0,0.8]}\n"),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("cannot be used") && err.contains("coplanar"),
        "{err}"
    );
    assert!(
        out.stdout.is_empty(),
        "no nulls printed: {}",
        String::from_utf8_lossy(&out.stdout)
    );
}
