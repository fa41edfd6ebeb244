//! The streaming node: frames in, hand poses out, at the camera's rate, newest frame first.

use crate::estimator::{Estimator, Variant};
use crate::image::{DepthImage, RgbImage};
use crate::output::fill_poses;
use metrics::stats::Percentiles;
use shared_types::hands::HandPoses;
use shared_types::{MessageHeader, Stage};
use stage_runtime::time::monotonic_ns;
use std::ops::ControlFlow;
use std::time::{Duration, Instant};
use transport::{
    run_event_loop, FrameSubscriber, LoopExit, StreamPublisher, TeleopNode, TransportError, Wake,
};

/// Why the node stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// Inference failed.
    #[error(transparent)]
    Model(#[from] crate::models::ModelError),
}

/// Runs until SIGINT/SIGTERM: each new frame goes through the estimator and its hand poses are
/// published. Frames that arrive while one is processed are skipped, never queued.
pub fn run(node: &TeleopNode, estimator: &mut Estimator, log_every: Duration) -> Result<LoopExit, NodeError> {
    let frames = FrameSubscriber::new(node)?;
    let publisher = StreamPublisher::<HandPoses>::sole(node)?;
    let variant = estimator.config().variant;
    tracing::info!(
        ?variant,
        model = ?estimator.config().model,
        inference = estimator.chosen().label(),
        why = estimator.chosen().why,
        "pose-node ready, waiting for frames"
    );
    // (ms, whether the palm detector ran) per frame of the log window
    let mut times_ms: Vec<(f64, bool)> = Vec::new();
    let mut rejected = 0u64;
    let mut window = Instant::now();
    let mut published = 0u64;
    let mut warned_no_depth = false;
    let exit = run_event_loop::<NodeError, _>(
        node,
        &[frames.listener()],
        Duration::from_millis(500),
        |wake| {
            match wake {
                Wake::Stream(_) => {
                    let Some(sample) = frames.latest()? else {
                        return Ok(ControlFlow::Continue(()));
                    };
                    let t0 = Instant::now();
                    let view = match sample.view() {
                        Ok(v) => v,
                        Err(e) => {
                            rejected += 1;
                            if rejected.is_power_of_two() {
                                tracing::warn!(error = %e, rejected, "rejected a malformed frame");
                            }
                            return Ok(ControlFlow::Continue(()));
                        }
                    };
                    let h = view.header;
                    estimator.set_mirrored(h.mirrored());
                    let image = RgbImage {
                        width: h.width as usize,
                        height: h.height as usize,
                        data: view.color,
                    };
                    let depth = view.depth.map(|d| DepthImage {
                        width: h.width as usize,
                        height: h.height as usize,
                        data: d,
                        scale_m: h.depth_scale_m,
                    });
                    if variant == Variant::Depth && depth.is_none() && !warned_no_depth {
                        tracing::warn!("the depth variant got an RGB-only frame: no wrist positions (use --variant mono)");
                        warned_no_depth = true;
                    }
                    let (estimates, detected) = estimator.estimate(&image, depth.as_ref(), &h.intrinsics)?;
                    let mut msg = HandPoses {
                        header: MessageHeader::new(h.frame_id(), h.capture_time_ns, h.stamps),
                        image_width: h.width,
                        image_height: h.height,
                        ..Default::default()
                    };
                    fill_poses(&mut msg, &estimates);
                    msg.header.stamps.set(Stage::Pose, monotonic_ns());
                    publisher.publish(&msg)?;
                    published += 1;
                    times_ms.push((t0.elapsed().as_secs_f64() * 1e3, detected));
                }
                Wake::Tick => {
                    if window.elapsed() >= log_every && !times_ms.is_empty() {
                        let rate = times_ms.len() as f64 / window.elapsed().as_secs_f64();
                        let all: Vec<f64> = times_ms.iter().map(|t| t.0).collect();
                        let p = Percentiles::of(&all).expect("non-empty");
                        // the palm detector runs while a wanted hand is not tracked: a share
                        // near 1 with two hands wanted means one is out of view
                        let detecting: Vec<f64> = times_ms.iter().filter(|t| t.1).map(|t| t.0).collect();
                        let tracking: Vec<f64> = times_ms.iter().filter(|t| !t.1).map(|t| t.0).collect();
                        let p50 = |v: &[f64]| {
                            Percentiles::of(v).map_or("-".to_owned(), |p| format!("{:.1}", p.p50))
                        };
                        tracing::info!(
                            rate_hz = format!("{rate:.1}"),
                            p50_ms = format!("{:.1}", p.p50),
                            p99_ms = format!("{:.1}", p.p99),
                            detection_share = format!("{:.2}", detecting.len() as f64 / all.len() as f64),
                            detection_p50_ms = p50(&detecting),
                            tracking_p50_ms = p50(&tracking),
                            skipped = frames.skipped(),
                            "pose-node"
                        );
                        times_ms.clear();
                        window = Instant::now();
                    }
                }
            }
            Ok(ControlFlow::Continue(()))
        },
    )?;
    Ok(exit)
}
