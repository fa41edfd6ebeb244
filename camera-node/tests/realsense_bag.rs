//! Replaying a recording written by librealsense itself (scripts/setup.sh records one with
//! pyrealsense2's software device): pixels, depth values, intrinsics and depth scale must come
//! back exactly; truncated and corrupt files must be refused cleanly.

use camera_node::realsense_bag::RealSenseBag;
use camera_node::source::{FrameSource, SourceError};
use std::path::PathBuf;

fn recording() -> (PathBuf, serde_json::Value) {
    let path = stage_runtime::paths::data_dir().join("recordings/librealsense_software_device.bag");
    let meta = std::fs::read_to_string(path.with_extension("bag.json"))
        .unwrap_or_else(|e| panic!("{e}: run scripts/setup.sh"));
    (path, serde_json::from_str(&meta).unwrap())
}

#[test]
fn a_librealsense_recording_replays_pixel_for_pixel() {
    let (path, meta) = recording();
    let mut bag = RealSenseBag::open(&path).unwrap();
    let f = bag.format();
    assert_eq!((f.width, f.height, f.has_depth), (640, 480, true));
    let k = bag.intrinsics();
    assert_eq!(
        (k.fx, k.fy, k.cx, k.cy),
        (
            meta["fx"].as_f64().unwrap(),
            meta["fy"].as_f64().unwrap(),
            meta["cx"].as_f64().unwrap(),
            meta["cy"].as_f64().unwrap()
        )
    );
    assert!(
        (bag.depth_scale_m() - 0.001).abs() < 1e-9,
        "depth units {}",
        bag.depth_scale_m()
    );
    assert!(
        (bag.rate_hz() - 30.0).abs() < 0.5,
        "recorded at 30 Hz: {}",
        bag.rate_hz()
    );
    let frames = meta["frames"].as_u64().unwrap() as usize;
    assert_eq!(bag.frames(), frames);
    let mut color = vec![0u8; f.color_bytes()];
    let mut depth = vec![0u16; f.pixels()];
    for round in 0..2 {
        for i in 0..frames {
            let info = bag
                .next_frame(&mut color, Some(&mut depth))
                .unwrap()
                .unwrap_or_else(|| panic!("frame {i} missing"));
            assert!(
                (info.source_time_s - i as f64 / 30.0).abs() < 1e-3,
                "frame {i} at {}",
                info.source_time_s
            );
            for (y, x) in [(0usize, 0usize), (10, 600), (479, 639), (240, 321)] {
                let o = (y * 640 + x) * 3;
                let expected = [
                    ((x + i) % 256) as u8,
                    ((y * 2 + i) % 256) as u8,
                    ((x + y + 3 * i) % 256) as u8,
                ];
                assert_eq!(color[o..o + 3], expected, "frame {i} colour at ({x},{y})");
                assert_eq!(
                    depth[y * 640 + x],
                    (500 + 10 * i + (x + y) % 1000) as u16,
                    "frame {i} depth at ({x},{y})"
                );
            }
            // and every pixel
            assert!(color
                .chunks_exact(3)
                .enumerate()
                .all(|(p, c)| c[0] == ((p % 640 + i) % 256) as u8));
            assert!(depth
                .iter()
                .enumerate()
                .all(|(p, d)| *d == (500 + 10 * i + (p % 640 + p / 640) % 1000) as u16));
        }
        assert!(
            bag.next_frame(&mut color, Some(&mut depth)).unwrap().is_none(),
            "the end of the recording"
        );
        if round == 0 {
            bag.rewind().unwrap();
        }
    }
}

#[test]
fn truncated_and_corrupt_recordings_are_refused_cleanly() {
    let (path, _) = recording();
    let bytes = std::fs::read(&path).unwrap();
    let dir = std::env::temp_dir().join("camera_node_bad_bags");
    std::fs::create_dir_all(&dir).unwrap();
    let mut cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty.bag", Vec::new()),
        ("garbage.bag", b"this is not a bag at all".to_vec()),
        ("header_only.bag", bytes[..13].to_vec()),
        ("half.bag", bytes[..bytes.len() / 2].to_vec()),
        ("almost.bag", bytes[..bytes.len() - 100].to_vec()),
    ];
    let mut flipped = bytes.clone();
    for b in flipped[4096..4096 + 64].iter_mut() {
        *b ^= 0xA5;
    }
    cases.push(("flipped.bag", flipped));
    for (name, data) in cases {
        let p = dir.join(name);
        std::fs::write(&p, &data).unwrap();
        let result = std::panic::catch_unwind(|| {
            let mut bag = match RealSenseBag::open(&p) {
                Ok(b) => b,
                Err(e) => return Err(e),
            };
            let f = bag.format();
            let (mut c, mut d) = (vec![0u8; f.color_bytes()], vec![0u16; f.pixels()]);
            while bag.next_frame(&mut c, Some(&mut d))?.is_some() {}
            Ok(())
        });
        match result {
            Ok(Err(SourceError::Corrupt { .. } | SourceError::Open { .. })) => {}
            Ok(Err(other)) => panic!("{name}: unexpected error kind: {other}"),
            Ok(Ok(())) => panic!("{name}: a damaged recording was accepted"),
            Err(_) => panic!("{name}: the reader panicked"),
        }
    }
    assert!(matches!(
        RealSenseBag::open(&dir.join("missing.bag")),
        Err(SourceError::Open { .. })
    ));
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 48, ..Default::default() })]

    /// Fuzzing the bag reader with mutations of the real librealsense recording: whatever the
    /// damage, it returns frames or a clear error, never a panic.
    #[test]
    fn a_mutated_librealsense_recording_never_panics_the_reader(
        flips in proptest::collection::vec((0.0f64..1.0, proptest::prelude::any::<u8>()), 1..24),
        cut in proptest::option::of(0.0f64..1.0),
    ) {
        let (path, _) = recording();
        let mut bytes = std::fs::read(&path).unwrap();
        for (at, x) in &flips {
            let i = ((*at * bytes.len() as f64) as usize).min(bytes.len() - 1);
            bytes[i] ^= x | 1;
        }
        if let Some(c) = cut {
            bytes.truncate((c * bytes.len() as f64) as usize);
        }
        let p = std::env::temp_dir().join(format!("fuzz_bag_{}.bag", std::process::id()));
        std::fs::write(&p, &bytes).unwrap();
        let result = std::panic::catch_unwind(|| -> Result<usize, SourceError> {
            let mut bag = RealSenseBag::open(&p)?;
            let f = bag.format();
            let (mut c, mut d) = (vec![0u8; f.color_bytes()], vec![0u16; f.pixels()]);
            let mut n = 0;
            while bag.next_frame(&mut c, f.has_depth.then_some(&mut d[..]))?.is_some() {
                n += 1;
            }
            Ok(n)
        });
        match result {
            Ok(Ok(_)) => {}
            Ok(Err(e)) => proptest::prop_assert!(!e.to_string().is_empty()),
            Err(_) => proptest::prop_assert!(false, "the bag reader panicked on {flips:?} cut {cut:?}"),
        }
    }
}
