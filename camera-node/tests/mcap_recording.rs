//! The project's MCAP recordings: what is recorded replays identically, one frame at a time; a
//! recording cut short (a killed recorder) replays what its complete chunks hold and says how
//! much was lost; corrupt files are refused cleanly.

use camera_node::mcap_replay::McapSource;
use camera_node::source::{FrameSource, SourceError};
use camera_node::synthetic::script::Script;
use camera_node::synthetic::SyntheticSource;
use recording::ReadError;
use shared_types::config::Performance;
use std::path::Path;
use std::process::Command;

fn record(frames: u64, name: &str) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(name);
    let out = Command::new(env!("CARGO_BIN_EXE_camera-node"))
        .args([
            "--source",
            "synthetic",
            "--frames",
            &frames.to_string(),
            "--record",
            path.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    path
}

/// Every frame of a recording (or the error that stopped the replay).
fn replay_all(path: &Path) -> Result<usize, SourceError> {
    let mut replay = McapSource::open(path)?;
    let f = replay.format();
    let (mut c, mut d) = (vec![0u8; f.color_bytes()], vec![0u16; f.pixels()]);
    let mut n = 0;
    while replay
        .next_frame(&mut c, f.has_depth.then_some(&mut d[..]))?
        .is_some()
    {
        n += 1;
    }
    Ok(n)
}

#[test]
fn a_recording_replays_the_frames_that_were_recorded() {
    let path = record(12, "camera_node_replay.mcap");
    let mut replay = McapSource::open(&path).unwrap();
    let mut live = SyntheticSource::new(Script::new(), Performance::Fixed, None).unwrap();
    assert_eq!(replay.format(), live.format());
    assert_eq!(replay.intrinsics(), live.intrinsics());
    assert_eq!(replay.depth_scale_m(), live.depth_scale_m());
    assert!((replay.rate_hz() - 30.0).abs() < 0.1);
    let f = live.format();
    let (mut c1, mut d1, mut c2, mut d2) = (
        vec![0u8; f.color_bytes()],
        vec![0u16; f.pixels()],
        vec![0u8; f.color_bytes()],
        vec![0u16; f.pixels()],
    );
    for i in 0..12 {
        let a = live.next_frame(&mut c1, Some(&mut d1)).unwrap().unwrap();
        let b = replay.next_frame(&mut c2, Some(&mut d2)).unwrap().unwrap();
        assert!(c1 == c2 && d1 == d2, "frame {i} differs");
        assert!((a.source_time_s - b.source_time_s).abs() < 1e-6);
    }
    assert!(replay.next_frame(&mut c2, Some(&mut d2)).unwrap().is_none());
    assert_eq!(replay.frames_read(), 12);
}

#[test]
fn a_recording_cut_short_replays_what_its_complete_chunks_hold() {
    let path = record(6, "camera_node_cut_me.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let dir = std::env::temp_dir().join("camera_node_cut_mcaps");
    std::fs::create_dir_all(&dir).unwrap();
    // what a killed recorder leaves: the index at the end missing
    let tail = dir.join("tail.mcap");
    std::fs::write(&tail, &bytes[..bytes.len() - 100]).unwrap();
    assert_eq!(replay_all(&tail).unwrap(), 6, "every frame is before the index");
    let mut reader = recording::RecordingReader::open(&tail).unwrap();
    while reader.next_message().unwrap().is_some() {}
    let cut = reader.truncation().expect("the cut is reported").clone();
    assert!(cut.summary_only, "{cut}");
    assert!(
        cut.to_string().contains("all") && cut.to_string().contains("recovered"),
        "{cut}"
    );
    // cut in the middle of the frames: the complete chunks before the cut replay
    let half = dir.join("half.mcap");
    std::fs::write(&half, &bytes[..bytes.len() / 2]).unwrap();
    let n = replay_all(&half).unwrap();
    assert!((1..6).contains(&n), "{n} frames recovered from half a file");
    let mut reader = recording::RecordingReader::open(&half).unwrap();
    while reader.next_message().unwrap().is_some() {}
    let cut = reader.truncation().expect("the cut is reported").clone();
    assert!(!cut.summary_only && cut.bytes_used < cut.file_bytes, "{cut:?}");
    assert!(cut.to_string().contains("were lost"), "{cut}");
}

#[test]
fn corrupt_recordings_are_refused_cleanly() {
    let path = record(4, "camera_node_damage_me.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let dir = std::env::temp_dir().join("camera_node_bad_mcaps");
    std::fs::create_dir_all(&dir).unwrap();
    let mut flipped = bytes.clone();
    let mid = flipped.len() / 2;
    flipped[mid..mid + 256].iter_mut().for_each(|b| *b ^= 0x5A);
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty.mcap", Vec::new(), "no /camera/calibration"),
        (
            "garbage.mcap",
            b"definitely not an mcap file".to_vec(),
            "not a valid MCAP",
        ),
        ("magic_only.mcap", bytes[..8].to_vec(), "no /camera/calibration"),
        ("flipped.mcap", flipped, "not a valid MCAP"),
    ];
    for (name, data, needle) in cases {
        let p = dir.join(name);
        std::fs::write(&p, &data).unwrap();
        let result = std::panic::catch_unwind(|| replay_all(&p));
        match result {
            Ok(Err(e @ SourceError::Recording(ReadError::Corrupt { .. } | ReadError::Unusable { .. }))) => {
                assert!(e.to_string().contains(needle), "{name}: {e}")
            }
            Ok(Err(other)) => panic!("{name}: unexpected error kind: {other}"),
            Ok(Ok(n)) => panic!("{name}: a damaged recording was accepted ({n} frames)"),
            Err(_) => panic!("{name}: the reader panicked"),
        }
    }
    assert!(matches!(
        McapSource::open(&dir.join("missing.mcap")),
        Err(SourceError::Recording(ReadError::Io { .. }))
    ));
}
