//! The live RealSense process (scripts/realsense-camera, Python on pyrealsense2 + iceoryx2)
//! against the Rust frame contract: its ctypes mirror of the header matches the Rust
//! definition field by field, and playing the librealsense-written test recording through
//! librealsense's own pipeline reaches a Rust subscriber pixel-identical to what camera-node's
//! own .bag reader makes of the same file, with the recording's intrinsics.

use camera_node::realsense_bag::RealSenseBag;
use camera_node::source::FrameSource;
use iceoryx2::prelude::ZeroCopySend;
use shared_types::frame::{FrameHeader, FLAG_HAS_DEPTH, FLAG_MIRRORED, FLAG_POSE_KNOWN};
use shared_types::{Stage, MESSAGE_VERSION};
use std::mem::{align_of, offset_of, size_of};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use transport::{services, FrameSubscriber, TeleopNode};

fn realsense_python() -> std::path::PathBuf {
    let p = stage_runtime::paths::home().join("venv-realsense/bin/python");
    assert!(p.is_file(), "{} missing: run scripts/setup.sh", p.display());
    p
}

fn test_bag() -> std::path::PathBuf {
    let p = stage_runtime::paths::home().join("data/recordings/librealsense_software_device.bag");
    assert!(p.is_file(), "{} missing: run scripts/setup.sh", p.display());
    p
}

#[test]
fn the_python_frame_header_matches_the_rust_one_field_by_field() {
    let script = stage_runtime::paths::repo_scripts_dir().join("../realsense/frame_layout.py");
    let out = Command::new(realsense_python()).arg(&script).output().unwrap();
    let py: serde_json::Value = system_tests::json_of(&out);
    // SAFETY: type_name only returns the name given in #[type_name(...)]; calling it has no
    // precondition (the trait is unsafe to implement, not to call).
    let type_name = unsafe { <FrameHeader as ZeroCopySend>::type_name() };
    assert_eq!(py["type_name"], type_name);
    assert_eq!(py["size"], size_of::<FrameHeader>());
    assert_eq!(py["align"], align_of::<FrameHeader>());
    let offsets = [
        ("version", offset_of!(FrameHeader, version)),
        ("camera_id", offset_of!(FrameHeader, camera_id)),
        ("epoch", offset_of!(FrameHeader, epoch)),
        ("sequence", offset_of!(FrameHeader, sequence)),
        ("capture_time_ns", offset_of!(FrameHeader, capture_time_ns)),
        ("stamps", offset_of!(FrameHeader, stamps)),
        ("width", offset_of!(FrameHeader, width)),
        ("height", offset_of!(FrameHeader, height)),
        ("intrinsics", offset_of!(FrameHeader, intrinsics)),
        ("depth_scale_m", offset_of!(FrameHeader, depth_scale_m)),
        ("flags", offset_of!(FrameHeader, flags)),
        ("reserved", offset_of!(FrameHeader, reserved)),
        ("base_from_camera", offset_of!(FrameHeader, base_from_camera)),
    ];
    let py_offsets = py["offsets"].as_object().unwrap();
    assert_eq!(
        py_offsets.len(),
        offsets.len(),
        "a field added on one side only: {py_offsets:?}"
    );
    for (name, offset) in offsets {
        assert_eq!(py_offsets[name], offset, "offset of {name}");
    }
    let c = &py["constants"];
    assert_eq!(c["MESSAGE_VERSION"], MESSAGE_VERSION);
    assert_eq!(c["FLAG_HAS_DEPTH"], FLAG_HAS_DEPTH);
    assert_eq!(c["FLAG_MIRRORED"], FLAG_MIRRORED);
    assert_eq!(c["FLAG_POSE_KNOWN"], FLAG_POSE_KNOWN);
    assert_eq!(c["STAGE_CAMERA"], Stage::Camera as usize);
    assert_eq!(c["FRAMES"], services::FRAMES);
    assert_eq!(c["ROBOT_WRIST_FRAMES"], services::ROBOT_WRIST_FRAMES);
    assert_eq!(c["ROBOT_TRIPOD_FRAMES"], services::ROBOT_TRIPOD_FRAMES);
    assert_eq!(c["EVENT_SUFFIX"], services::EVENT_SUFFIX);
    assert_eq!(c["MAX_SUBSCRIBERS"], services::MAX_SUBSCRIBERS);
    assert_eq!(c["MAX_PUBLISHERS"], services::MAX_PUBLISHERS);
    assert_eq!(c["MAX_FRAME_BUFFER"], services::MAX_FRAME_BUFFER);
    assert_eq!(c["MAX_BORROWED_FRAMES"], services::MAX_BORROWED_FRAMES);
    assert_eq!(c["DOMAIN_ENV"], transport::DOMAIN_ENV);
    assert_eq!(c["PAYLOAD_WORD"], transport::PAYLOAD_WORD);
}

#[test]
fn the_bag_played_through_librealsense_arrives_pixel_identical_to_camera_nodes_reader() {
    let bag_path = test_bag();
    // what camera-node's own reader makes of the recording
    let mut bag = RealSenseBag::open(&bag_path).unwrap();
    let format = bag.format();
    let (w, h) = (format.width as usize, format.height as usize);
    let mut expected = Vec::new();
    loop {
        let mut color = vec![0u8; w * h * 3];
        let mut depth = vec![0u16; w * h];
        match bag.next_frame(&mut color, Some(&mut depth)).unwrap() {
            Some(_) => expected.push((color, depth)),
            None => break,
        }
    }
    assert!(
        expected.len() >= 10,
        "{} frames in the test recording",
        expected.len()
    );

    let domain = "test_realsense_bag";
    let node = TeleopNode::in_domain("realsense-test", domain).unwrap();
    let frames = FrameSubscriber::on(&node, services::FRAMES, services::MAX_FRAME_BUFFER).unwrap();
    let mut child = Command::new(stage_runtime::paths::repo_scripts_dir().join("realsense-camera"))
        .arg("--bag")
        .arg(&bag_path)
        .env("RGBD_TELEOP_DOMAIN", domain)
        .stderr(Stdio::piped())
        .spawn()
        .expect("scripts/realsense-camera starts");
    let start = Instant::now();
    let mut got = Vec::new();
    loop {
        while let Some(sample) = frames.next().unwrap() {
            let v = sample.view().expect("a valid frame");
            got.push((*v.header, v.color.to_vec(), v.depth.expect("depth").to_vec()));
        }
        if let Some(status) = child.try_wait().unwrap() {
            if let Some(sample) = frames.next().unwrap() {
                let v = sample.view().unwrap();
                got.push((*v.header, v.color.to_vec(), v.depth.unwrap().to_vec()));
                continue;
            }
            let mut err = String::new();
            std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
            assert!(status.success(), "realsense-camera failed: {err}");
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "realsense-camera did not end"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(
        got.len() >= 10,
        "{} of {} frames arrived",
        got.len(),
        expected.len()
    );
    let mut next_expected = 0;
    for (i, (header, color, depth)) in got.iter().enumerate() {
        assert_eq!(header.sequence, i as u64 + 1, "sequence numbers count the frames");
        assert_eq!(header.flags & FLAG_HAS_DEPTH, FLAG_HAS_DEPTH);
        assert_eq!((header.width, header.height), (format.width, format.height));
        assert_eq!(header.intrinsics, bag.intrinsics(), "the recording's intrinsics");
        assert!((header.depth_scale_m - bag.depth_scale_m()).abs() < 1e-9);
        assert!(header.stamps.get(Stage::Camera) >= header.capture_time_ns);
        // the same pictures as camera-node's reader, in order (real-time playback may skip one)
        let k = (next_expected..expected.len())
            .find(|&k| expected[k].0 == *color)
            .unwrap_or_else(|| {
                panic!("frame {i}: colour matches no frame of the recording from {next_expected} on")
            });
        assert_eq!(
            expected[k].1, *depth,
            "frame {i}: depth differs from camera-node's reader"
        );
        next_expected = k + 1;
    }
}

#[test]
fn teleop_record_records_the_realsense_process_as_its_camera() {
    let dir = system_tests::scratch("realsense_record");
    let config = dir.join("realsense.toml");
    std::fs::write(
        &config,
        format!(
            "[supervisor]\ndomain = \"test_realsense_record\"\n[camera]\nsource = \"realsense\"\nfile = \"{}\"\nlooping = true\n",
            test_bag().display()
        ),
    )
    .unwrap();
    let out_path = dir.join("rs.mcap");
    let out = Command::new(system_tests::binary("teleop"))
        .args(["record", "--seconds", "4", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out_path)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // the recording replays through camera-node's MCAP reader: the recording's pictures
    let mut bag = RealSenseBag::open(&test_bag()).unwrap();
    let f = bag.format();
    let mut originals = Vec::new();
    let mut c = vec![0u8; f.color_bytes()];
    let mut d = vec![0u16; f.pixels()];
    while bag.next_frame(&mut c, Some(&mut d)).unwrap().is_some() {
        originals.push((c.clone(), d.clone()));
    }
    let mut replay = camera_node::mcap_replay::McapSource::open(&out_path).unwrap();
    assert_eq!(replay.format(), f);
    assert_eq!(replay.intrinsics(), bag.intrinsics());
    // recorded as the defaults say: depth lossless (RVL), so it names the bag frame exactly;
    // colour H.264, so it is that frame's picture to within the codec's loss
    let mut frames = 0;
    while replay.next_frame(&mut c, Some(&mut d)).unwrap().is_some() {
        let di = originals.iter().position(|(_, od)| *od == d);
        let Some(di) = di else {
            panic!("recorded frame {frames}: its depth is no bag frame's");
        };
        let psnr = |o: &[u8]| {
            let mse = c
                .iter()
                .zip(o)
                .map(|(a, b)| (f64::from(*a) - f64::from(*b)).powi(2))
                .sum::<f64>()
                / c.len() as f64;
            10.0 * (255.0f64.powi(2) / mse.max(1e-9)).log10()
        };
        let own = psnr(&originals[di].0);
        let best_other = originals
            .iter()
            .filter(|(oc, _)| *oc != originals[di].0)
            .map(|(oc, _)| psnr(oc))
            .fold(0.0, f64::max);
        assert!(
            own > 25.0 && own > best_other,
            "recorded frame {frames}: colour {own:.1} dB from its bag frame {di}, {best_other:.1} dB from another"
        );
        frames += 1;
    }
    let _ = std::fs::remove_dir_all(&dir);
    // the 12-frame bag loops at 30 Hz through librealsense for most of 4 s
    assert!(frames >= 30, "{frames} frames recorded");
}
