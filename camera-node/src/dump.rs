//! Writes frames to files: `NNNNNN_color.png` (RGB8), `NNNNNN_depth.png` (16-bit, the stream's
//! units), `intrinsics.json`, and for the synthetic source `gt.jsonl` (the operator's truth);
//! or into an MCAP recording.

use crate::source::{FrameInfo, FrameSource};
use opencv::core::{Mat, MatTraitConst, Vector};
use shared_types::frame::{FrameHeader, FrameView, FLAG_HAS_DEPTH, FLAG_MIRRORED};
use std::io::Write;
use std::path::Path;

/// One ground-truth line of `gt.jsonl`.
pub fn ground_truth_json(
    frame: u64,
    info: &FrameInfo,
    k: &shared_types::frame::Intrinsics,
) -> Option<serde_json::Value> {
    let truth = info.operator?;
    let hand = |wrist: Option<[f64; 3]>, pinch: f64| {
        wrist.map(|w| {
            serde_json::json!({
                "wrist_cam": w,
                "wrist_px": k.project(w).unwrap_or([f64::NAN; 2]),
                "pinch": pinch,
            })
        })
    };
    Some(serde_json::json!({
        "frame": frame, "t": info.source_time_s, "phase": truth.phase.describe(),
        "right": hand(truth.right_wrist, truth.right_pinch),
        "left": hand(truth.left_wrist, truth.left_pinch),
    }))
}

/// Dumps up to `frames` frames of `source` into `dir`; returns how many were written.
pub fn dump(source: &mut dyn FrameSource, frames: u64, dir: &Path) -> anyhow::Result<u64> {
    std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
    let format = source.format();
    let k = source.intrinsics();
    let intrinsics = serde_json::json!({
        "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
        "width": format.width, "height": format.height,
        "depth_scale": if format.has_depth { source.depth_scale_m() } else { 0.0 },
    });
    std::fs::write(
        dir.join("intrinsics.json"),
        serde_json::to_string_pretty(&intrinsics)? + "\n",
    )?;
    let mut color = vec![0u8; format.color_bytes()];
    let mut depth = vec![0u16; format.pixels()];
    let mut gt: Option<std::fs::File> = None;
    let h = format.height as i32;
    let mut written = 0;
    while written < frames {
        let info = source.next_frame(&mut color, format.has_depth.then_some(&mut depth[..]))?;
        let Some(info) = info else { break };
        // PNG wants BGR.
        let mut bgr = color.clone();
        bgr.chunks_exact_mut(3).for_each(|p| p.swap(0, 2));
        let flat = Mat::from_slice(&bgr)?;
        let m = flat.reshape(3, h)?;
        let name = dir.join(format!("{written:06}_color.png"));
        opencv::imgcodecs::imwrite(name.to_str().unwrap_or_default(), &m, &Vector::new())?;
        if format.has_depth {
            let flat = Mat::from_slice(&depth)?;
            let d = flat.reshape(1, h)?;
            debug_assert_eq!(d.cols() as u32, format.width);
            let name = dir.join(format!("{written:06}_depth.png"));
            opencv::imgcodecs::imwrite(name.to_str().unwrap_or_default(), &d, &Vector::new())?;
        }
        if let Some(line) = ground_truth_json(written, &info, &k) {
            let f = match &mut gt {
                Some(f) => f,
                None => gt.insert(std::fs::File::create(dir.join("gt.jsonl"))?),
            };
            writeln!(f, "{line}")?;
        }
        written += 1;
    }
    Ok(written)
}

/// Records up to `frames` frames of `source` into an MCAP file, timed at the source's times.
pub fn record(source: &mut dyn FrameSource, frames: u64, path: &Path) -> anyhow::Result<u64> {
    let format = source.format();
    let mut out = recording::McapWriter::create(path, source.depth_scale_m())?;
    let mut color = vec![0u8; format.color_bytes()];
    let mut depth = vec![0u16; format.pixels()];
    let start = stage_runtime::time::monotonic_ns();
    let mut written = 0;
    while written < frames {
        let Some(info) = source.next_frame(&mut color, format.has_depth.then_some(&mut depth[..]))? else {
            break;
        };
        let mut flags = if format.has_depth { FLAG_HAS_DEPTH } else { 0 };
        if source.mirrored() {
            flags |= FLAG_MIRRORED;
        }
        let header = FrameHeader {
            version: shared_types::MESSAGE_VERSION,
            sequence: written + 1,
            width: format.width,
            height: format.height,
            intrinsics: source.intrinsics(),
            depth_scale_m: source.depth_scale_m(),
            flags,
            ..Default::default()
        };
        let view = FrameView {
            header: &header,
            color: &color,
            depth: format.has_depth.then_some(&depth[..]),
        };
        out.write_frame(&view, start + (info.source_time_s * 1e9) as u64)?;
        written += 1;
    }
    out.finish()?;
    Ok(written)
}
