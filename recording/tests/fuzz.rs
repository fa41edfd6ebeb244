//! The recording reader against damaged files: a real recording written by the writer (a few
//! RGB-D frames and the other topics), mutated (bytes flipped, spliced, cut); the reader yields
//! messages and frames or a clear error, never a panic.

use recording::{FrameReplay, McapWriter, RecordingReader};
use shared_types::frame::{FrameHeader, FrameView, Intrinsics, FLAG_HAS_DEPTH};
use shared_types::hands::HandPoses;
use std::path::PathBuf;

/// The recording every case starts from, written once per test process (the tests run in
/// parallel: none may read it half written).
fn real_recording() -> PathBuf {
    static PATH: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    PATH.get_or_init(write_real_recording).clone()
}

fn write_real_recording() -> PathBuf {
    let path = std::env::temp_dir().join(format!("fuzz_source_{}.mcap", std::process::id()));
    let (w, h) = (64u32, 48u32);
    let mut out = McapWriter::create(&path, 0.001).unwrap();
    for i in 0..8u64 {
        let header = FrameHeader {
            version: shared_types::MESSAGE_VERSION,
            sequence: i + 1,
            width: w,
            height: h,
            intrinsics: Intrinsics::d435_like(w, h),
            depth_scale_m: 0.001,
            flags: FLAG_HAS_DEPTH,
            ..Default::default()
        };
        let color: Vec<u8> = (0..w * h * 3).map(|k| (k as u64 * 7 + i) as u8).collect();
        let depth: Vec<u16> = (0..w * h).map(|k| 500 + (k as u16 % 300)).collect();
        let view = FrameView {
            header: &header,
            color: &color,
            depth: Some(&depth),
        };
        let t = 1_000_000_000 + i * 33_000_000;
        out.write_frame(&view, t).unwrap();
        let mut poses = HandPoses::default();
        poses.header.capture_time_ns = t;
        out.write_hands(&poses).unwrap();
    }
    out.finish().unwrap();
    path
}

fn read_everything(path: &std::path::Path) -> Result<(u64, u64), recording::ReadError> {
    let mut reader = RecordingReader::open(path)?;
    let mut messages = 0;
    while reader.next_message()?.is_some() {
        messages += 1;
    }
    let mut replay = FrameReplay::open(path)?;
    let mut frames = 0;
    while replay.next_frame()?.is_some() {
        frames += 1;
    }
    Ok((messages, frames))
}

#[test]
fn the_undamaged_recording_reads_back_whole() {
    assert_eq!(read_everything(&real_recording()).unwrap(), (8 * 5, 8));
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 96, ..Default::default() })]

    #[test]
    fn a_damaged_recording_never_panics_the_reader(
        flips in proptest::collection::vec((0.0f64..1.0, proptest::prelude::any::<u8>()), 0..16),
        splice in proptest::option::of((0.0f64..1.0, proptest::collection::vec(proptest::prelude::any::<u8>(), 1..64))),
        cut in proptest::option::of(0.0f64..1.0),
    ) {
        let mut bytes = std::fs::read(real_recording()).unwrap();
        for (at, x) in &flips {
            let i = ((*at * bytes.len() as f64) as usize).min(bytes.len() - 1);
            bytes[i] ^= x | 1;
        }
        if let Some((at, junk)) = &splice {
            let i = ((*at * bytes.len() as f64) as usize).min(bytes.len());
            bytes.splice(i..i, junk.iter().copied());
        }
        if let Some(c) = cut {
            bytes.truncate((c * bytes.len() as f64) as usize);
        }
        let p = std::env::temp_dir().join(format!("fuzz_mcap_{}.mcap", std::process::id()));
        std::fs::write(&p, &bytes).unwrap();
        match std::panic::catch_unwind(|| read_everything(&p)) {
            Ok(Ok((messages, frames))) => proptest::prop_assert!(messages <= 60 && frames <= 8),
            Ok(Err(e)) => proptest::prop_assert!(!e.to_string().is_empty()),
            Err(_) => proptest::prop_assert!(false, "the reader panicked"),
        }
    }
}
