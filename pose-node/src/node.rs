//! The streaming node: frames in, hand poses out, at the camera's rate, newest frame first.

use crate::estimator::{Estimator, Variant};
use crate::image::{DepthImage, RgbImage};
use crate::output::fill_poses;
use crate::pace::Pace;
use metrics::stats::Percentiles;
use shared_types::hands::HandPoses;
use shared_types::sequence::SequenceTracker;
use shared_types::{MessageHeader, Stage};
use stage_runtime::time::monotonic_ns;
use std::ops::ControlFlow;
use std::time::{Duration, Instant};
use transport::{
    run_event_loop, FrameSample, FrameSubscriber, LoopExit, StreamPublisher, TeleopNode, TransportError, Wake,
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
/// published. While the node keeps up with the camera ([`Pace`]), frames that arrive while one
/// is processed wait their turn, in order, for at most `max_wait`, and a longer backlog is
/// skipped for the newest frame; while it cannot keep up, and with `max_wait` 0, the newest
/// frame is always taken and the others skipped.
pub fn run(
    node: &TeleopNode,
    estimator: &mut Estimator,
    max_wait: Duration,
    log_every: Duration,
) -> Result<LoopExit, NodeError> {
    // A buffer of one keeps only the newest frame; the most the transport keeps, for a backlog.
    let frames = if max_wait.is_zero() {
        FrameSubscriber::new(node)?
    } else {
        FrameSubscriber::with_buffer(node, transport::services::MAX_FRAME_BUFFER)?
    };
    let publisher = StreamPublisher::<HandPoses>::sole(node)?;
    let variant = estimator.config().variant;
    tracing::info!(
        ?variant,
        model = ?estimator.config().model,
        inference = estimator.chosen().label(),
        why = estimator.chosen().why,
        max_wait_ms = max_wait.as_secs_f64() * 1e3,
        "pose-node ready, waiting for frames"
    );
    let mut state = Posing {
        variant,
        times_ms: Vec::new(),
        rejected: 0,
        warned_no_depth: false,
        sequence: SequenceTracker::new(),
        lost: 0,
        pace: Pace::new(),
        keeping_up: true,
        keep_up_logged: None,
    };
    let mut window = Instant::now();
    let exit =
        run_event_loop::<NodeError, _>(node, &[frames.listener()], Duration::from_millis(500), |wake| {
            match wake {
                Wake::Stream(_) => {
                    // What is waiting, oldest first: the backlog of a slow frame is posed now,
                    // not at the next frame's wake-up. Bounded by the buffer, so that the loop
                    // returns to the wait set (signals, the log) however fast frames come; a
                    // frame sent meanwhile has a wake-up of its own pending.
                    for _ in 0..=transport::services::MAX_FRAME_BUFFER {
                        let next = if max_wait.is_zero() || !state.keeps_up() {
                            frames.latest()?
                        } else {
                            frames.oldest_within(max_wait)?
                        };
                        let Some(sample) = next else { break };
                        state.pose(&sample, estimator, &publisher)?;
                    }
                }
                Wake::Tick => {
                    if window.elapsed() >= log_every && !state.times_ms.is_empty() {
                        state.log_window(window.elapsed());
                        window = Instant::now();
                    }
                }
            }
            Ok(ControlFlow::Continue(()))
        })?;
    Ok(exit)
}

/// What the posing loop keeps between frames.
struct Posing {
    variant: Variant,
    /// (ms, whether the palm detector ran) per frame of the log window
    times_ms: Vec<(f64, bool)>,
    rejected: u64,
    warned_no_depth: bool,
    /// The frames posed, to count the ones that never were (skipped here, or overwritten in
    /// the buffer while the backlog was full).
    sequence: SequenceTracker,
    lost: u64,
    pace: Pace,
    /// What [`Pace::keeps_up`] said last, to log its changes.
    keeping_up: bool,
    keep_up_logged: Option<Instant>,
}

/// The shortest time between two "cannot keep up" warnings.
const KEEP_UP_LOG_EVERY: Duration = Duration::from_secs(30);

impl Posing {
    /// Whether the node keeps up with the camera; logs when that changes (a warning at most
    /// every [`KEEP_UP_LOG_EVERY`]; the window's log line says it too).
    fn keeps_up(&mut self) -> bool {
        let now = self.pace.keeps_up();
        if now != self.keeping_up {
            self.keeping_up = now;
            let due = self
                .keep_up_logged
                .is_none_or(|t| t.elapsed() >= KEEP_UP_LOG_EVERY);
            if !now && due {
                self.keep_up_logged = Some(Instant::now());
                let (busy, period) = self.pace.busy_and_period_ms();
                let ms = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.1}"));
                tracing::warn!(
                    busy_ms = ms(busy),
                    period_ms = ms(period),
                    "pose-node cannot keep up with the camera: posing the newest frame and skipping the others until it can (a busy machine? `[pose] model = \"lite\"` or a lower camera rate help)"
                );
            }
        }
        now
    }

    /// Estimates the hands in one frame and publishes them.
    fn pose(
        &mut self,
        sample: &FrameSample,
        estimator: &mut Estimator,
        publisher: &StreamPublisher<HandPoses>,
    ) -> Result<(), NodeError> {
        let t0 = Instant::now();
        let view = match sample.view() {
            Ok(v) => v,
            Err(e) => {
                self.rejected += 1;
                if self.rejected.is_power_of_two() {
                    tracing::warn!(error = %e, rejected = self.rejected, "rejected a malformed frame");
                }
                return Ok(());
            }
        };
        let h = view.header;
        self.lost += self.sequence.observe(h.frame_id()).skipped();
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
        if self.variant == Variant::Depth && depth.is_none() && !self.warned_no_depth {
            tracing::warn!(
                "the depth variant got an RGB-only frame: no wrist positions (use --variant mono)"
            );
            self.warned_no_depth = true;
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
        let busy = t0.elapsed();
        self.pace.posed(h.frame_id(), h.capture_time_ns, busy);
        self.times_ms.push((busy.as_secs_f64() * 1e3, detected));
        Ok(())
    }

    /// Logs the window's rate and times, and starts a new window.
    fn log_window(&mut self, elapsed: Duration) {
        let times = std::mem::take(&mut self.times_ms);
        let rate = times.len() as f64 / elapsed.as_secs_f64();
        let all: Vec<f64> = times.iter().map(|t| t.0).collect();
        let Some(p) = Percentiles::of(&all) else {
            return;
        };
        // the palm detector runs while a wanted hand is not tracked: a share near 1 with two
        // hands wanted means one is out of view
        let detecting: Vec<f64> = times.iter().filter(|t| t.1).map(|t| t.0).collect();
        let tracking: Vec<f64> = times.iter().filter(|t| !t.1).map(|t| t.0).collect();
        let p50 = |v: &[f64]| Percentiles::of(v).map_or("-".to_owned(), |p| format!("{:.1}", p.p50));
        tracing::info!(
            rate_hz = format!("{rate:.1}"),
            p50_ms = format!("{:.1}", p.p50),
            p99_ms = format!("{:.1}", p.p99),
            detection_share = format!("{:.2}", detecting.len() as f64 / all.len() as f64),
            detection_p50_ms = p50(&detecting),
            tracking_p50_ms = p50(&tracking),
            lost = self.lost,
            keeps_up = self.keeping_up,
            "pose-node"
        );
    }
}
