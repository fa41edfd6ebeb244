//! Streams a source into shared memory: each frame is written in place in a loaned sample,
//! stamped with its capture time and the camera's session (a new one at every start), at the
//! source's rate or a fixed one. A scripted source's ground truth goes out beside each frame
//! on the operator stream, and the source is shown what the pipeline shows the operator.

use crate::source::{Feedback, FrameSource, OperatorTruth};
use shared_types::arm::ArmStates;
use shared_types::calibration::CalibrationStatus;
use shared_types::operator::OperatorStatus;
use shared_types::{FrameId, MessageHeader, Stage, StageStamps};
use stage_runtime::time::monotonic_ns;
use std::time::{Duration, Instant};
use transport::{FramePublisher, StreamPublisher, StreamSubscriber, TeleopNode};

/// How to publish.
#[derive(Debug, Clone, Copy)]
pub struct PublishOptions {
    /// Frames per second; `None` = the source's own rate.
    pub rate_hz: Option<f64>,
    /// Start again at the end.
    pub looping: bool,
    /// Stop after this many frames (0 = no limit).
    pub max_frames: u64,
    /// Seconds between log lines.
    pub log_every_s: f64,
    /// Mark the frames mirrored (a selfie-view camera), whatever the source says.
    pub mirrored: bool,
    /// The frame stream to publish on (`services::FRAMES` for the operator camera).
    pub service: &'static str,
}

/// What the scripted operator's frame says, as its stream message.
fn operator_message(header: MessageHeader, t: f64, truth: &OperatorTruth) -> OperatorStatus {
    let (phase, axis) = truth.phase.encode();
    OperatorStatus {
        header,
        phase,
        axis,
        right_visible: u8::from(truth.right_wrist.is_some()),
        left_visible: u8::from(truth.left_wrist.is_some()),
        right_pinch: truth.right_pinch as f32,
        left_pinch: truth.left_pinch as f32,
        reserved: 0,
        right_wrist_cam_m: truth.right_wrist.unwrap_or_default(),
        left_wrist_cam_m: truth.left_wrist.unwrap_or_default(),
        script_time_s: t,
    }
}

/// The streams a scripted source watches.
struct FeedbackPorts {
    wizard: StreamSubscriber<CalibrationStatus>,
    arm: StreamSubscriber<ArmStates>,
}

impl FeedbackPorts {
    fn show(&self, source: &mut dyn FrameSource) {
        if let Ok(Some(w)) = self.wizard.latest() {
            source.feedback(Feedback::Wizard(&w));
        }
        if let Ok(Some(a)) = self.arm.latest() {
            source.feedback(Feedback::Arm(&a));
        }
    }
}

/// Publishes until the source ends (without `looping`), `max_frames`, or SIGINT/SIGTERM.
pub fn run(node: &TeleopNode, source: &mut dyn FrameSource, opts: PublishOptions) -> anyhow::Result<u64> {
    let mut publisher = FramePublisher::on(node, opts.service, source.format())?
        .with_mirrored(opts.mirrored || source.mirrored());
    let operator = StreamPublisher::<OperatorStatus>::sole(node)?;
    let feedback = if source.wants_feedback() {
        Some(FeedbackPorts {
            wizard: StreamSubscriber::new(node)?,
            arm: StreamSubscriber::new(node)?,
        })
    } else {
        None
    };
    let rate = opts.rate_hz.unwrap_or_else(|| source.rate_hz()).max(0.1);
    let period = Duration::from_secs_f64(1.0 / rate);
    let (k, scale) = (source.intrinsics(), source.depth_scale_m());
    tracing::info!(
        width = source.format().width,
        height = source.format().height,
        depth = source.format().has_depth,
        mirrored = opts.mirrored || source.mirrored(),
        rate_hz = rate,
        epoch = format!("{:016x}", publisher.epoch()),
        "camera-node publishing"
    );
    let start = Instant::now();
    let mut sent = 0u64;
    let mut late = 0u64;
    let mut window = (Instant::now(), 0u64);
    loop {
        if opts.max_frames > 0 && sent >= opts.max_frames {
            break;
        }
        if let Some(f) = &feedback {
            f.show(source);
        }
        let mut frame = publisher.loan()?;
        let (color, depth) = frame.images_mut();
        let info = source.next_frame(color, depth)?;
        // The frame exists now (a camera's driver delivers it after exposure; the synthetic
        // source has just rendered it): that is its capture time.
        let capture = monotonic_ns();
        let Some(info) = info else {
            drop(frame);
            if opts.looping {
                source.rewind()?;
                continue;
            }
            break;
        };
        let sequence = publisher.send(frame, capture, k, scale)?;
        if let Some(truth) = &info.operator {
            let mut stamps = StageStamps::default();
            stamps.set(Stage::Camera, capture);
            let id = FrameId {
                epoch: publisher.epoch(),
                sequence,
            };
            operator.publish(&operator_message(
                MessageHeader::new(id, capture, stamps),
                info.source_time_s,
                truth,
            ))?;
        }
        sent += 1;
        window.1 += 1;
        if sent.is_multiple_of(30) {
            node.cleanup_dead_nodes();
        }
        if window.0.elapsed().as_secs_f64() >= opts.log_every_s {
            tracing::info!(
                rate_hz = format!("{:.1}", window.1 as f64 / window.0.elapsed().as_secs_f64()),
                late,
                "camera-node"
            );
            window = (Instant::now(), 0);
        }
        let next = start + period.mul_f64(sent as f64);
        let wait = match next.checked_duration_since(Instant::now()) {
            Some(wait) => wait,
            None => {
                late += 1;
                Duration::ZERO
            }
        };
        if !node.sleep(wait) {
            break; // SIGINT / SIGTERM
        }
    }
    tracing::info!(sent, late, "camera-node stopped");
    Ok(sent)
}
