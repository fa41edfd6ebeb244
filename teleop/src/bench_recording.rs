//! `teleop bench-recording`: what each recording setting costs on disk and in CPU, on the
//! demo's three views (the operator camera's colour and depth at 30 Hz, the wrist and tripod
//! cameras at 12 Hz). The demo is recorded raw once, then its images are encoded again with
//! each setting through the recorder's own encoder threads, paced at their recorded times;
//! each result is read back (depth bit for bit) and its colour decoded by FFmpeg through PyAV
//! against the raw frames (PSNR).

use crate::config::TeleopConfig;
use recording::codec::{ColorCodec, DepthCodec, ImageSettings};
use std::path::{Path, PathBuf};

/// The settings compared, by name.
fn settings(base: ImageSettings) -> [(&'static str, ImageSettings); 4] {
    let with = |color, depth| ImageSettings { color, depth, ..base };
    [
        ("raw", with(ColorCodec::Raw, DepthCodec::Raw)),
        ("jpeg + rvl", with(ColorCodec::Jpeg, DepthCodec::Rvl)),
        ("h264 + rvl (default)", with(ColorCodec::H264, DepthCodec::Rvl)),
        ("h264, no depth", with(ColorCodec::H264, DepthCodec::Off)),
    ]
}

/// The PyAV check of `coded`'s operator colour against `raw`'s (the set-up's tools).
fn psnr(raw: &Path, coded: &Path) -> serde_json::Value {
    let home = stage_runtime::paths::home();
    let python = home.join("venv-tools/bin/python");
    // the checkout's script (the benchmark is run from one)
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/recording/psnr.py");
    match std::process::Command::new(&python)
        .arg(&script)
        .arg(raw)
        .arg(coded)
        .output()
    {
        Ok(o) if o.status.success() => serde_json::from_slice(&o.stdout).unwrap_or_default(),
        Ok(o) => serde_json::json!({ "error": String::from_utf8_lossy(&o.stderr).trim().to_string() }),
        Err(e) => {
            serde_json::json!({ "error": format!("{}: {e} (scripts/setup.sh installs it)", python.display()) })
        }
    }
}

/// Runs the benchmark: records the demo raw unless `raw` is given, then each setting; prints a
/// table, returns (and writes to `json`) the figures.
pub fn run(
    config: TeleopConfig,
    raw: Option<PathBuf>,
    json: Option<&Path>,
) -> anyhow::Result<serde_json::Value> {
    let dir = crate::run_dir("bench-recording");
    std::fs::create_dir_all(&dir)?;
    let raw = match raw {
        Some(p) => p,
        None => {
            let p = dir.join("demo-raw.mcap");
            let mut c = config.clone();
            c.recording.color = ColorCodec::Raw;
            c.recording.depth = DepthCodec::Raw;
            tracing::info!("recording the demo raw into {}", p.display());
            crate::demo::run(c, &p, true, None, None, true)?;
            p
        }
    };
    let mut rows = Vec::new();
    println!(
        "{:<22} {:>9} {:>10} {:>9} {:>8} {:>12} {:>14}",
        "setting", "MB/s", "CPU %core", "dropped", "depth", "colour", "PSNR mean/min"
    );
    for (name, s) in settings(config.recording) {
        let out = dir.join(format!("{}.mcap", name.replace([' ', ',', '+', '(', ')'], "_")));
        let r = recording::reencode::reencode(&raw, &out, s)?;
        let check = if s.color == ColorCodec::Raw {
            serde_json::Value::Null
        } else {
            psnr(&raw, &out)
        };
        let per_topic: serde_json::Map<String, serde_json::Value> = r
            .topics
            .iter()
            .map(|(t, c)| {
                (
                    t.to_string(),
                    serde_json::json!({
                        "mb_s": c.bytes as f64 / r.seconds / 1e6, "cpu_share": c.cpu_ns as f64 / 1e9 / r.seconds,
                        "frames": c.encoded, "dropped": c.dropped, "failed": c.failed,
                    }),
                )
            })
            .collect();
        let f = |k: &str| check[k].as_f64().map_or("-".to_owned(), |v| format!("{v:.1}"));
        println!(
            "{:<22} {:>9.2} {:>10.1} {:>9} {:>8} {:>12} {:>14}",
            name,
            r.rate_bytes_s() / 1e6,
            r.cpu_share() * 100.0,
            r.dropped(),
            format!("{}/{}", r.depth_exact.0, r.depth_exact.1),
            format!("{}/{}", r.color_frames.1, r.color_frames.0),
            format!("{}/{}", f("psnr_mean_db"), f("psnr_min_db")),
        );
        rows.push(serde_json::json!({
            "setting": name, "color": s.color, "depth": s.depth, "seconds": r.seconds, "bytes": r.bytes,
            "mb_s": r.rate_bytes_s() / 1e6, "encoder_cpu_share": r.cpu_share(), "dropped": r.dropped(),
            "depth_exact": r.depth_exact.0, "depth_frames": r.depth_exact.1,
            "color_frames_in": r.color_frames.0, "color_frames_back": r.color_frames.1,
            "pyav": check, "topics": per_topic,
        }));
    }
    let report = serde_json::json!({
        "machine": crate::bench::machine(), "source": raw, "runs": rows,
    });
    if let Some(p) = json {
        std::fs::write(p, serde_json::to_string_pretty(&report)? + "\n")?;
    }
    Ok(report)
}
