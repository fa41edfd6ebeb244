//! The embedded demo end to end: the scripted operator calibrates and moves the cube through
//! the real pipeline; the recording opens in the Python mcap reader with every topic; replaying
//! its frames through the camera node's mcap source and the pose estimator reproduces the
//! recorded hand poses.

use camera_node::mcap_replay::McapSource;
use camera_node::source::FrameSource;
use pose_node::estimator::{Estimator, EstimatorConfig, Side};
use pose_node::image::{DepthImage, RgbImage};
use std::collections::HashMap;
use std::process::Command;

#[test]
fn the_demo_moves_the_cube_and_its_recording_replays_to_the_same_hands() {
    let record = std::env::temp_dir().join("teleop_demo_test.mcap");
    let config = std::env::temp_dir().join("teleop_demo_test.toml");
    let sheet = std::env::temp_dir().join("teleop_demo_test_sheet.png");
    let _ = std::fs::remove_file(&sheet);
    std::fs::write(&config, "[supervisor]\ndomain = \"test_demo\"\n").unwrap();
    let out = Command::new(system_tests::binary("teleop"))
        .args([
            "demo",
            "--config",
            config.to_str().unwrap(),
            "--record",
            record.to_str().unwrap(),
            "--console",
            "off",
            "--video",
            sheet.to_str().unwrap(),
        ])
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let summary: serde_json::Value = system_tests::json_of(&out);
    assert_eq!(summary["cube_moved"], true, "{summary:#}");
    // no stage died (a crash restarted by the supervisor is still a crash)
    assert_eq!(summary["stage_deaths"], serde_json::json!([]), "{summary:#}");
    assert!(
        summary["right_hand_tracking_rate"].as_f64().unwrap() > 0.9,
        "{summary:#}"
    );
    let q = &summary["calibration_quality"];
    assert!(
        q["inlier_ratio"]
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r.as_f64().unwrap() > 0.8),
        "{q}"
    );
    let alphas: Vec<f64> = summary["alphas_seen"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_f64().unwrap())
        .collect();
    assert!(
        alphas.contains(&0.02),
        "the lowered left hand switched to fine alpha: {alphas:?}"
    );
    // The clutch as the pose node sees it: of the frames on which the script holds the left
    // thumb-pinky pinch, the correspondence engaged the clutch on at least 90%.
    let clutch = summary["clutch_engaged_fraction"].as_f64().unwrap_or(0.0);
    assert!(
        clutch >= 0.9,
        "clutch engaged on {clutch:.2} of the clutch frames: {summary:#}"
    );
    assert!(alphas.contains(&0.0), "the clutch set alpha 0: {alphas:?}");
    // Alpha over time: from the first driving command, in time order, each entry a change,
    // fine and clutched among them; the clutch held for about the script's 2.1 s, once.
    let series: Vec<(f64, f64)> = summary["alpha_over_time"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect();
    assert_eq!(series.first().map(|p| p.0), Some(0.0), "{series:?}");
    assert!(
        series.windows(2).all(|w| w[1].0 >= w[0].0 && w[1].1 != w[0].1),
        "{series:?}"
    );
    assert!(series.iter().any(|p| (p.1 - 0.02).abs() < 1e-6) && series.iter().any(|p| p.1 == 0.0));
    let clutch_use = &summary["clutch_use"];
    assert!(clutch_use["engagements"].as_u64().unwrap() >= 1, "{clutch_use}");
    let held = clutch_use["seconds"].as_f64().unwrap();
    assert!(
        (1.5..4.0).contains(&held),
        "clutch engaged {held:.2} s: {clutch_use}"
    );

    // The contact sheet: pairs of operator view and tripod view, every few seconds, in two
    // columns; the operator moves and the arm moves between the first and the last pair.
    let img = pose_node::image::load_rgb(&sheet).unwrap_or_else(|e| panic!("the contact sheet: {e}"));
    assert_eq!(img.width, 1280, "two columns of operator + tripod pairs");
    let rows = img.height / 240;
    assert!(
        rows >= 4 && img.height.is_multiple_of(240),
        "{}x{}",
        img.width,
        img.height
    );
    let tile = |row: usize, col: usize, half: usize| -> Vec<u8> {
        let mut out = Vec::new();
        for y in row * 240..(row + 1) * 240 {
            let x0 = col * 640 + half * 320;
            let start = (y * 1280 + x0) * 3;
            out.extend_from_slice(&img.data[start..start + 320 * 3]);
        }
        out
    };
    for half in [0, 1] {
        let (first, last) = (tile(0, 0, half), tile(rows - 2, 0, half));
        let (mean, sd) = system_tests::image_stats(&last);
        assert!(sd > 10.0 && mean > 10.0, "half {half} looks blank: {mean} {sd}");
        let d = system_tests::image_difference(&first, &last);
        assert!(d > 1.0, "half {half} did not change over the demo: {d}");
    }
    let _ = std::fs::remove_file(&sheet);

    // A third-party reader: every topic is there.
    let python = stage_runtime::paths::home().join("venv-tools/bin/python");
    let script = r#"
import sys, json
from mcap.reader import make_reader
counts = {}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
print(json.dumps(counts))
"#;
    let out = Command::new(&python)
        .args(["-c", script])
        .arg(&record)
        .output()
        .unwrap_or_else(|e| panic!("{}: {e} (run scripts/setup.sh)", python.display()));
    let counts: HashMap<String, u64> = system_tests::json_of(&out);
    for topic in recording::topics::TOPICS {
        assert!(
            counts.get(topic.name).copied().unwrap_or(0) > 0,
            "topic {} missing: {counts:?}",
            topic.name
        );
    }

    // Replay: the recorded frames through the mcap source and the estimator, in order.
    let bytes = std::fs::read(&record).unwrap();
    let mut recorded: HashMap<u64, Vec<[f64; 2]>> = HashMap::new();
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        if msg.channel.topic == "/hand/right" {
            let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
            if v["present"] == true {
                let kp = v["keypoints_px"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
                    .collect();
                recorded.insert(msg.log_time, kp);
            }
        }
    }
    let mut source = McapSource::open(&record).unwrap();
    let f = source.format();
    let k = source.intrinsics();
    let mut est = Estimator::new(EstimatorConfig::default(), None).unwrap();
    let (mut color, mut depth) = (vec![0u8; f.color_bytes()], vec![0u16; f.pixels()]);
    let (mut compared, mut same) = (0, 0);
    let first_time = {
        let stream = mcap::MessageStream::new(&bytes).unwrap();
        stream
            .filter_map(Result::ok)
            .find(|m| m.channel.topic == "/camera/color")
            .map(|m| m.log_time)
            .unwrap()
    };
    while let Some(info) = source.next_frame(&mut color, Some(&mut depth)).unwrap() {
        let t = first_time + (info.source_time_s * 1e9).round() as u64;
        let img = RgbImage {
            width: f.width as usize,
            height: f.height as usize,
            data: &color,
        };
        let d = DepthImage {
            width: f.width as usize,
            height: f.height as usize,
            data: &depth,
            scale_m: source.depth_scale_m(),
        };
        let (hands, _) = est.estimate(&img, Some(&d), &k).unwrap();
        let Some(rec) = recorded
            .iter()
            .find(|(lt, _)| lt.abs_diff(t) < 2_000_000)
            .map(|(_, v)| v)
        else {
            continue;
        };
        let Some(right) = hands.iter().find(|h| h.side == Side::Right) else {
            continue;
        };
        compared += 1;
        let err: f64 = right
            .hand
            .keypoints_px
            .iter()
            .zip(rec)
            .map(|(a, b)| ((f64::from(a[0]) - b[0]).powi(2) + (f64::from(a[1]) - b[1]).powi(2)).sqrt())
            .sum::<f64>()
            / 21.0;
        if err < 1.0 {
            same += 1;
        }
    }
    assert!(compared > 500, "compared {compared} frames");
    assert!(
        same as f64 >= 0.9 * compared as f64,
        "{same}/{compared} replayed frames within 1 px of the recorded hand"
    );

    // The recording as a LeRobot v3 dataset: lerobot-doctor passes it with warnings as
    // failures, and it reads back (pyarrow, pandas, PyAV) to the recording's own commands and
    // arm states.
    let dataset = system_tests::scratch("demo_lerobot").join("dataset");
    let out = Command::new(system_tests::binary("teleop"))
        .args([
            "export",
            "lerobot",
            "--fps",
            "30",
            "--task",
            "pick up the cube",
            "--out",
        ])
        .arg(&dataset)
        .arg(&record)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let summary: serde_json::Value = system_tests::json_of(&out);
    assert_eq!(summary["episodes"], 1, "{summary}");
    assert_eq!(
        summary["videos"],
        serde_json::json!([
            "observation.images.operator",
            "observation.images.wrist",
            "observation.images.tripod"
        ])
    );
    system_tests::assert_lerobot_doctor_passes(&dataset);
    let check = system_tests::run_tools_script(
        "lerobot",
        "check_dataset.py",
        &[dataset.to_str().unwrap(), record.to_str().unwrap()],
    );
    assert_eq!(check["problems"], serde_json::json!([]), "{check}");
    assert_eq!(check["rows"], summary["frames"], "{check}");
    let _ = std::fs::remove_dir_all(dataset.parent().unwrap());
    let _ = std::fs::remove_file(&record);
}
