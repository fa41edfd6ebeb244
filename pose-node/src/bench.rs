//! The pose benchmark: per-frame time of the Rust pipeline on real photos, detection frames
//! (palm detector + landmark model) and tracking frames (landmark model only) apart, for both
//! model pairs; and, in the same run, MediaPipe's own Python pipeline on the same frames, with
//! the ratio and the mean landmark difference in pixels. MediaPipe and the backends take turns
//! ([`ROUNDS`] rounds, each timing a share of the frames), so that a host busy for a while
//! slows them all alike.

use crate::estimator::{Estimator, EstimatorConfig};
use crate::image::OwnedRgb;
use crate::models::{openvino_available, Chosen, CpuInfo, Inference, ModelKind};
use metrics::stats::Percentiles;
use serde::Serialize;
use shared_types::config::value_name;
use shared_types::frame::Intrinsics;
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

/// One row of the table.
#[derive(Debug, Serialize)]
pub struct Row {
    /// Backend as decided (`ort`, `openvino`, `openvino-bf16`, `openvino-bf16/f32`).
    pub backend: String,
    /// Model pair.
    pub model: ModelKind,
    /// "detection" or "tracking".
    pub frames: &'static str,
    /// Rust pipeline, ms per frame.
    pub rust_ms: Percentiles,
    /// MediaPipe Python, ms per frame (when it could run).
    pub mediapipe_ms: Option<Percentiles>,
}

/// How many turns MediaPipe and each backend take, each timing its share of the frames.
const ROUNDS: usize = 4;

/// Times `n` frames per image of `estimator`; with tracking, only frames that did not run the
/// palm detector count.
fn time_rust(
    estimator: &mut Estimator,
    images: &[OwnedRgb],
    n: usize,
    tracking: bool,
) -> anyhow::Result<Vec<f64>> {
    let mut times = Vec::with_capacity(n * images.len());
    for img in images {
        let k = Intrinsics::d435_like(img.width as u32, img.height as u32);
        estimator.estimate(&img.view(), None, &k)?; // warm-up, and the first detection
        let mut counted = 0;
        while counted < n {
            let t = Instant::now();
            let (_, detected) = estimator.estimate(&img.view(), None, &k)?;
            let ms = t.elapsed().as_secs_f64() * 1e3;
            if detected != tracking {
                times.push(ms);
                counted += 1;
            } else if tracking {
                anyhow::bail!("the hand was lost while tracking a still image");
            }
        }
    }
    Ok(times)
}

/// MediaPipe's Python pipeline on the same images: (tracking ms, detection ms), or why not.
fn time_mediapipe(model: ModelKind, paths: &[PathBuf], n: usize) -> Result<(Vec<f64>, Vec<f64>), String> {
    let python = stage_runtime::paths::home().join("venv-mediapipe/bin/python");
    let script = stage_runtime::paths::repo_scripts_dir().join("mediapipe_reference.py");
    if !python.is_file() {
        return Err(format!(
            "{} not found (scripts/setup.sh installs it)",
            python.display()
        ));
    }
    let name = match model {
        ModelKind::Full => "full",
        ModelKind::Lite => "lite",
    };
    let out = Command::new(&python)
        .arg(&script)
        .args(["bench", &n.to_string(), name])
        .args(paths)
        .env("TF_CPP_MIN_LOG_LEVEL", "3")
        .env("GLOG_minloglevel", "2")
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if !out.status.success() {
        return Err(format!(
            "MediaPipe failed: {}",
            String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("")
        ));
    }
    #[derive(serde::Deserialize)]
    struct Times {
        tracking_ms: Vec<f64>,
        detection_ms: Vec<f64>,
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().unwrap_or("");
    let t: Times = serde_json::from_str(line).map_err(|e| format!("MediaPipe printed no timings ({e})"))?;
    Ok((t.tracking_ms, t.detection_ms))
}

/// Mean distance in pixels between the Rust keypoints and MediaPipe's reference keypoints for
/// the same images (static mode), or `None` without a reference.
fn landmark_difference(
    model: ModelKind,
    inference: Inference,
    images: &[(String, OwnedRgb)],
) -> anyhow::Result<Option<f64>> {
    let path = stage_runtime::paths::data_dir().join("reference/mediapipe_hands.json");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(None);
    };
    let reference: serde_json::Value = serde_json::from_str(&text)?;
    let key = match model {
        ModelKind::Full => "full",
        ModelKind::Lite => "lite",
    };
    let mut estimator = Estimator::new(
        EstimatorConfig {
            model,
            track: false,
            inference,
            ..Default::default()
        },
        None,
    )?;
    let (mut total, mut count) = (0.0, 0usize);
    for (name, img) in images {
        let k = Intrinsics::d435_like(img.width as u32, img.height as u32);
        let (hands, _) = estimator.estimate(&img.view(), None, &k)?;
        let Some(ref_hand) = reference[name][key]["hands"].get(0) else {
            continue;
        };
        let Some(hand) = hands.first() else { continue };
        for (i, kp) in hand.hand.keypoints_px.iter().enumerate() {
            let rx = ref_hand["keypoints_px"][i][0].as_f64().unwrap_or(f64::NAN);
            let ry = ref_hand["keypoints_px"][i][1].as_f64().unwrap_or(f64::NAN);
            total += ((f64::from(kp[0]) - rx).powi(2) + (f64::from(kp[1]) - ry).powi(2)).sqrt();
            count += 1;
        }
    }
    Ok((count > 0).then(|| total / count as f64))
}

/// The benchmark's outcome: the table's rows and, per backend and model pair, the mean landmark
/// difference from MediaPipe (px; `None` without the reference landmarks).
#[derive(Debug)]
pub struct Report {
    /// The rows, in the table's order.
    pub rows: Vec<Row>,
    /// Mean landmark difference per (backend, model pair).
    pub landmark_px: Vec<(String, ModelKind, Option<f64>)>,
    /// The backend the top-level figures are for (the first measured).
    pub primary: String,
    /// Why that backend and precision (how `auto` was decided, or "as configured").
    pub why: String,
    /// What a pose node runs here by default (`auto` decided on this machine).
    pub default: String,
    /// The CPU measured on.
    pub machine: CpuInfo,
}

impl Report {
    /// One backend's `{"full": {"detection": {"rust_p50_ms", "mediapipe_p50_ms", "speedup"},
    /// "tracking": {...}, "mean_landmark_px"}, "lite": {...}}`.
    fn backend_json(&self, backend: &str) -> serde_json::Map<String, serde_json::Value> {
        let mut out = serde_json::Map::new();
        for (_, model, px) in self.landmark_px.iter().filter(|(b, ..)| b == backend) {
            let mut m = serde_json::Map::new();
            for r in self
                .rows
                .iter()
                .filter(|r| r.model == *model && r.backend == backend)
            {
                m.insert(
                    r.frames.to_owned(),
                    serde_json::json!({
                        "rust_p50_ms": r.rust_ms.p50,
                        "rust_p99_ms": r.rust_ms.p99,
                        "mediapipe_p50_ms": r.mediapipe_ms.map(|p| p.p50),
                        "mediapipe_p99_ms": r.mediapipe_ms.map(|p| p.p99),
                        "speedup": r.mediapipe_ms.map(|p| p.p50 / r.rust_ms.p50),
                    }),
                );
            }
            m.insert("mean_landmark_px".to_owned(), serde_json::json!(px));
            out.insert(value_name(model), serde_json::Value::Object(m));
        }
        out
    }

    /// The first backend's figures at the top level (`"full"`, `"lite"`, `"backend"` naming it
    /// and `"backend_why"` saying why), MediaPipe's null when it could not run, the p99s beside
    /// the p50s; every backend measured under `"backends"`; `"default_backend"` (what a pose
    /// node runs here by default) and `"machine"` (the CPU).
    pub fn to_json(&self) -> serde_json::Value {
        let mut out = self.backend_json(&self.primary);
        out.insert("backend".to_owned(), serde_json::json!(self.primary));
        out.insert("backend_why".to_owned(), serde_json::json!(self.why));
        out.insert("default_backend".to_owned(), serde_json::json!(self.default));
        out.insert("machine".to_owned(), self.machine.summary().into());
        let mut all = serde_json::Map::new();
        for (backend, ..) in &self.landmark_px {
            if !all.contains_key(backend) {
                all.insert(
                    backend.clone(),
                    serde_json::Value::Object(self.backend_json(backend)),
                );
            }
        }
        out.insert("backends".to_owned(), serde_json::Value::Object(all));
        serde_json::Value::Object(out)
    }
}

/// Runs the benchmark on `paths` with `n` timed frames per image and kind for each of
/// `backends` (MediaPipe once per model pair, in the same run), prints the table and returns it.
pub fn run(paths: &[PathBuf], n: usize, backends: &[Inference]) -> anyhow::Result<Report> {
    // Each asked-for backend as this machine decides it, each decision measured once.
    let cpu = CpuInfo::this_machine();
    let mut decided: Vec<(Inference, Chosen)> = Vec::new();
    for b in backends {
        let chosen = b.choose(&cpu, openvino_available())?;
        if !decided.iter().any(|(_, c)| c.label() == chosen.label()) {
            decided.push((*b, chosen));
        }
    }
    let Some((_, primary)) = decided.first().cloned() else {
        anyhow::bail!("no backend to measure");
    };
    let default = Inference::threads(1).choose(&cpu, openvino_available())?;
    println!("machine: {} ({})", cpu.model, cpu.vector_isa());
    println!("default inference here: {} ({})", default.label(), default.why);
    let mut images = Vec::new();
    for p in paths {
        let name = p
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        images.push((name, crate::image::load_rgb(p)?));
    }
    let owned: Vec<OwnedRgb> = images
        .iter()
        .map(|(_, i)| OwnedRgb {
            width: i.width,
            height: i.height,
            data: i.data.clone(),
        })
        .collect();
    let mut rows = Vec::new();
    let mut landmark_px = Vec::new();
    println!(
        "{:<18} {:<6} {:<10} {:>12} {:>12} {:>14} {:>14} {:>8} {:>9}",
        "backend",
        "model",
        "frames",
        "rust p50 ms",
        "rust p99 ms",
        "mediapipe p50",
        "mediapipe p99",
        "speedup",
        "vs mp px"
    );
    for model in [ModelKind::Full, ModelKind::Lite] {
        // Every backend's estimators first, then ROUNDS rounds of MediaPipe and each backend in
        // turn: a host busy for a while slows all of them alike, not whichever ran then.
        let mut estimators = Vec::with_capacity(decided.len());
        for (inference, _) in &decided {
            // One hand per photo, so both pipelines look for one: then tracking frames skip the
            // palm detector (with two wanted and one seen, both would detect on every frame).
            let config = EstimatorConfig {
                model,
                max_hands: 1,
                inference: *inference,
                ..Default::default()
            };
            let detect = Estimator::new(
                EstimatorConfig {
                    track: false,
                    ..config
                },
                None,
            )?;
            let track = Estimator::new(
                EstimatorConfig {
                    track: true,
                    ..config
                },
                None,
            )?;
            estimators.push((detect, track, Vec::new(), Vec::new()));
        }
        let per_round = n.div_ceil(ROUNDS).max(1);
        let mut mp: Result<(Vec<f64>, Vec<f64>), String> = Ok((Vec::new(), Vec::new()));
        for _ in 0..ROUNDS {
            if let Ok((trk, det)) = &mut mp {
                match time_mediapipe(model, paths, per_round) {
                    Ok((t, d)) => {
                        trk.extend(t);
                        det.extend(d);
                    }
                    Err(why) => mp = Err(why),
                }
            }
            for (detect, track, det, trk) in &mut estimators {
                det.extend(time_rust(detect, &owned, per_round, false)?);
                trk.extend(time_rust(track, &owned, per_round, true)?);
            }
        }
        if let Err(why) = &mp {
            println!("(MediaPipe Python not measured: {why})");
        }
        for ((inference, chosen), (_, _, det, trk)) in decided.iter().zip(estimators) {
            let px = landmark_difference(model, *inference, &images)?;
            let backend = chosen.label();
            for (frames, rust, mp_times) in [
                ("detection", det, mp.as_ref().ok().map(|m| m.1.clone())),
                ("tracking", trk, mp.as_ref().ok().map(|m| m.0.clone())),
            ] {
                let r = Percentiles::of(&rust).expect("timed frames");
                let m = mp_times.as_deref().and_then(Percentiles::of);
                let cell = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.2}"));
                println!(
                    "{:<18} {:<6} {:<10} {:>12.2} {:>12.2} {:>14} {:>14} {:>8} {:>9}",
                    backend,
                    value_name(&model),
                    frames,
                    r.p50,
                    r.p99,
                    cell(m.map(|m| m.p50)),
                    cell(m.map(|m| m.p99)),
                    m.map_or_else(|| "-".to_owned(), |m| format!("{:.2}x", m.p50 / r.p50)),
                    cell(px),
                );
                rows.push(Row {
                    backend: backend.clone(),
                    model,
                    frames,
                    rust_ms: r,
                    mediapipe_ms: m,
                });
            }
            landmark_px.push((backend, model, px));
        }
    }
    if landmark_px.iter().all(|(.., px)| px.is_none()) {
        println!("(no MediaPipe reference landmarks: run scripts/setup.sh)");
    } else {
        println!("vs mp px: mean keypoint distance from MediaPipe's own landmarks (static mode)");
    }
    Ok(Report {
        rows,
        landmark_px,
        primary: primary.label(),
        why: primary.why,
        default: default.label(),
        machine: cpu,
    })
}
