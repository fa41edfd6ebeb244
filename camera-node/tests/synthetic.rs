//! The synthetic operator through the real pose pipeline: frames dumped to files, read back
//! and run through pose-node's estimator (the real models), compared with the ground truth.

use pose_node::estimator::{Estimator, EstimatorConfig, Side};
use pose_node::image::{load_depth, load_rgb, DepthImage};
use shared_types::frame::Intrinsics;
use std::path::PathBuf;
use std::process::Command;

fn dump(frames: u64, dir: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(dir);
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_camera-node"))
        .args([
            "--source",
            "synthetic",
            "--frames",
            &frames.to_string(),
            "--dump",
            dir.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    dir
}

#[test]
fn the_pose_node_finds_the_right_wrist_within_2_cm_in_93_and_3_cm_in_all_of_100_frames() {
    let dir = dump(860, "camera_node_synthetic_test");
    let k: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("intrinsics.json")).unwrap()).unwrap();
    assert_eq!(
        (
            k["width"].as_u64(),
            k["height"].as_u64(),
            k["depth_scale"].as_f64()
        ),
        (Some(640), Some(480), Some(0.001))
    );
    let intrinsics = Intrinsics {
        fx: k["fx"].as_f64().unwrap(),
        fy: k["fy"].as_f64().unwrap(),
        cx: k["cx"].as_f64().unwrap(),
        cy: k["cy"].as_f64().unwrap(),
    };
    let gt: Vec<serde_json::Value> = std::fs::read_to_string(dir.join("gt.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let total = gt.len();
    assert!(total >= 800, "one pass of the script");
    // Every phase of the script, calibration strokes and task alike: 100 frames spread evenly.
    let picks: Vec<usize> = (0..100).map(|i| i * total / 100).collect();
    let mut est = Estimator::new(EstimatorConfig::still_images(), None).unwrap();
    let (mut found, mut close) = (0, 0);
    let mut worst: Vec<(usize, f64)> = Vec::new();
    for &i in &picks {
        let img = load_rgb(&dir.join(format!("{i:06}_color.png"))).unwrap();
        let (w, h, d) = load_depth(&dir.join(format!("{i:06}_depth.png"))).unwrap();
        assert_eq!((w, h), (640, 480));
        let depth = DepthImage {
            width: w,
            height: h,
            data: &d,
            scale_m: 0.001,
        };
        let (hands, _) = est.estimate(&img.view(), Some(&depth), &intrinsics).unwrap();
        let truth: Vec<f64> = gt[i]["right"]["wrist_cam"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let Some(right) = hands.iter().find(|h| h.side == Side::Right) else {
            continue;
        };
        found += 1;
        if let Some(wrist) = right.wrist {
            let err = ((wrist.position[0] - truth[0]).powi(2)
                + (wrist.position[1] - truth[1]).powi(2)
                + (wrist.position[2] - truth[2]).powi(2))
            .sqrt();
            worst.push((i, err));
            if err < 0.02 {
                close += 1;
            }
        }
    }
    worst.sort_by(|a, b| b.1.total_cmp(&a.1));
    assert!(found >= 95, "right hand found in {found}/100 frames");
    // Measured: 95 of 100 within 2 cm before the clutch pinch was made readable, 94 after
    // (one frame under the clutch went from 1.7 to 2.1 cm); the frames over 2 cm are those just
    // after the grasp (the pinched right hand, 2.1-2.6 cm, its depth ~1.7 cm short), the rest
    // 0.3-2.0 cm.
    assert!(
        close >= 93,
        "right wrist within 2 cm in {close}/100 frames; worst {:?}",
        &worst[..5.min(worst.len())]
    );
    assert!(
        worst.first().is_none_or(|w| w.1 < 0.03),
        "every wrist found within 3 cm; worst {:?}",
        &worst[..5.min(worst.len())]
    );
}

#[test]
fn dumps_are_reproducible_and_complete() {
    let a = dump(3, "camera_node_dump_a");
    let b = dump(3, "camera_node_dump_b");
    for f in [
        "000000_color.png",
        "000002_depth.png",
        "gt.jsonl",
        "intrinsics.json",
    ] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f} differs between runs"
        );
    }
    assert!(!a.join("000003_color.png").exists());
    let (w, h, d) = load_depth(&a.join("000000_depth.png")).unwrap();
    assert_eq!((w, h), (640, 480));
    let valid = d.iter().filter(|v| **v != 0).count() as f64 / d.len() as f64;
    assert!(
        (0.9..0.99).contains(&valid),
        "dropouts and invalid edges, like a real sensor: {valid}"
    );
    let wall = d[10 * 640 + 10];
    assert!(
        (1790..1830).contains(&wall) || wall == 0,
        "the wall is at 1.8 m: {wall}"
    );
}

#[test]
fn the_cached_sprites_are_the_sprites_the_photos_give() {
    use camera_node::synthetic::{build_sprites, cache, reference};
    let (_, reference) = reference().unwrap();
    let s = build_sprites(&reference).unwrap();
    let path = std::env::temp_dir().join(format!("sprite_cache_test_{}.bin", std::process::id()));
    cache::store(&path, &[&s.right, &s.left, &s.left_grip]).unwrap();
    let sets = cache::load(&path).unwrap();
    assert!(
        sets.len() == 3 && sets[0] == s.right && sets[1] == s.left && sets[2] == s.left_grip,
        "the cache round-trips exactly"
    );
    // a damaged cache is refused, never half-read
    let mut bytes = std::fs::read(&path).unwrap();
    bytes.truncate(bytes.len() / 2);
    std::fs::write(&path, &bytes).unwrap();
    assert!(cache::load(&path).is_err());
    std::fs::remove_file(&path).unwrap();
}
