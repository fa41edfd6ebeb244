//! The streaming node: hand poses in, commands out at the pose rate; Hold when poses go stale,
//! while the calibration wizard runs, while the arm is silent, and until the arm's pose is
//! known (so a restarted correspondence continues from where the arm is). The wizard's
//! requests come in and its state goes out on the calibration streams; a finished calibration
//! is saved and switched to at once, without restarting any stage.

use crate::arm_watch::{ArmNews, ArmWatch};
use crate::mapping::OperatorFrame;
use crate::teleop::Teleop;
use crate::wizard::{Wizard, WizardEvent};
use shared_types::arm::ArmStates;
use shared_types::calibration::{CalibrationRequest, CalibrationStatus, WizardAction};
use shared_types::command::{ArmCommand, ArmCommands, MAX_ARMS};
use shared_types::hands::HandPoses;
use shared_types::text::Text;
use shared_types::{MessageHeader, Stage};
use stage_runtime::time::monotonic_ns;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use transport::{
    run_event_loop, LoopExit, StreamPublisher, StreamSubscriber, TeleopNode, TransportError, Wake,
};

/// Builds the message for one step, computed from bridge run `bridge_session`'s state.
pub fn commands_message(header: MessageHeader, commands: &[ArmCommand], bridge_session: u32) -> ArmCommands {
    let mut msg = ArmCommands {
        header,
        arm_count: commands.len().min(MAX_ARMS) as u32,
        bridge_session,
        ..Default::default()
    };
    for (slot, c) in msg.arms.iter_mut().zip(commands) {
        *slot = *c;
    }
    msg
}

/// Why the node stopped.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A finished calibration could not be saved.
    #[error(transparent)]
    Save(#[from] shared_types::calibration::CalibrationFileError),
}

/// Where the node keeps what it calibrates.
#[derive(Debug, Clone)]
pub struct NodeOptions {
    /// Where a calibration made with the wizard is saved (its strokes beside it).
    pub calibration_out: PathBuf,
    /// Path of the calibration in use at start, for the status.
    pub calibration_in: Option<PathBuf>,
}

/// The node's counters for its periodic log line.
#[derive(Default)]
struct Counters {
    published: u64,
    window: Option<Instant>,
}

/// Runs the correspondence until SIGINT/SIGTERM.
pub fn run(
    node: &TeleopNode,
    teleop: &mut Teleop,
    wizard: &mut Wizard,
    opts: &NodeOptions,
) -> Result<LoopExit, NodeError> {
    let poses = StreamSubscriber::<HandPoses>::new(node)?;
    let requests = StreamSubscriber::<CalibrationRequest>::with_buffer(node, 8)?;
    let arm_states = StreamSubscriber::<ArmStates>::new(node)?;
    let publisher = StreamPublisher::<ArmCommands>::sole(node)?;
    let status = StreamPublisher::<CalibrationStatus>::new(node)?;
    let stale_after = Duration::from_secs_f64(teleop.config().stale_after_s);
    let start = Instant::now();
    let mut last_pose: Option<Instant> = None;
    let mut stale_reported = false;
    let mut waiting_reported: Option<Instant> = None;
    let mut last_header = MessageHeader::unframed();
    let mut arm = ArmWatch::new(stale_after.as_secs_f64());
    let mut silence_reported = false;
    let mut calibration_path = opts.calibration_in.clone();
    let mut counters = Counters::default();
    tracing::info!(frame = ?teleop.config().frame, dual_arm = teleop.config().dual_arm.enabled, "correspondence-node ready");
    let exit = run_event_loop::<NodeError, _>(
        node,
        &[poses.listener(), requests.listener()],
        Duration::from_millis(50),
        |wake| {
            let t = start.elapsed().as_secs_f64();
            if let Ok(Some(s)) = arm_states.latest() {
                // A restarted arm (its clock starts again) or one that was silent: whatever the
                // hands did meanwhile must not be applied as motion; continue from where it is.
                if arm.observe(s.controller_time_ns, s.bridge_session(), t) == ArmNews::Back {
                    tracing::warn!("the arm restarted or was silent: continuing from where it is");
                    teleop.lose_all();
                }
                silence_reported = false;
                teleop.observe_arms(&s);
            }
            match wake {
                Wake::Stream(0) => {
                    let msg = match poses.latest() {
                        Ok(Some(m)) => m,
                        Ok(None) => return Ok(ControlFlow::Continue(())),
                        Err(e) => return Err(e.into()),
                    };
                    report_rejections(&poses);
                    last_pose = Some(Instant::now());
                    stale_reported = false;
                    last_header = msg.header;
                    wizard.observe(&msg);
                    let commands = if wizard.is_active() {
                        // The right hand is calibrating: it must not drive the arm.
                        teleop.lose_all();
                        teleop.hold_seeing(&msg)
                    } else if arm.silent(t) {
                        // Its bridge died or stalled: the motion of the hands meanwhile would
                        // reach a restarted bridge as fresh commands towards where the old arm
                        // never got (1.6 cm ahead, seen), so nothing tracks until it speaks.
                        if !silence_reported {
                            tracing::warn!(
                                after_s = stale_after.as_secs_f64(),
                                "no arm state: holding until the arm is back"
                            );
                            silence_reported = true;
                        }
                        teleop.lose_all();
                        teleop.hold_seeing(&msg)
                    } else if !teleop.knows_arms() {
                        if waiting_reported.is_none_or(|w| w.elapsed() > Duration::from_secs(5)) {
                            tracing::warn!("no arm state yet: holding until the arm says where it is");
                            waiting_reported = Some(Instant::now());
                        }
                        teleop.hold_seeing(&msg)
                    } else {
                        let step = teleop.step(&msg, t);
                        for e in teleop.take_events() {
                            tracing::info!(event = %serde_json::to_string(&e).unwrap_or_default(), "teleop");
                        }
                        step.commands
                    };
                    let mut header = msg.header;
                    header.stamps.set(Stage::Correspondence, monotonic_ns());
                    publisher.publish(&commands_message(header, &commands, arm.session()))?;
                    counters.published += 1;
                }
                Wake::Stream(_) => {
                    while let Some(req) = next_request(&requests) {
                        let action = req.action().expect("validated");
                        let event = if action == WizardAction::Accept {
                            wizard.accept(req.request_id, t)
                        } else {
                            wizard.request(
                                action,
                                req.request_id,
                                f64::from(req.countdown_s),
                                f64::from(req.stroke_s),
                                t,
                            );
                            None
                        };
                        if let Some(e) = event {
                            handle(e, teleop, wizard, opts, &mut calibration_path)?;
                        }
                        publish_status(&status, wizard, teleop, &last_header, &calibration_path, t)?;
                    }
                }
                Wake::Tick => {
                    if let Some(e) = wizard.tick(t) {
                        handle(e, teleop, wizard, opts, &mut calibration_path)?;
                    }
                    publish_status(&status, wizard, teleop, &last_header, &calibration_path, t)?;
                    if last_pose.is_some_and(|l| l.elapsed() > stale_after) {
                        // No fresh poses: tell the arm to hold; the next pose resets the origin.
                        teleop.lose_all();
                        let mut header = MessageHeader::unframed();
                        header.stamps.set(Stage::Correspondence, monotonic_ns());
                        publisher.publish(&commands_message(header, &teleop.hold(), arm.session()))?;
                        if !stale_reported {
                            tracing::warn!(
                                after_s = stale_after.as_secs_f64(),
                                "no hand poses: commanding hold"
                            );
                            stale_reported = true;
                        }
                    }
                    let window = *counters.window.get_or_insert_with(Instant::now);
                    if window.elapsed() > Duration::from_secs(5) {
                        if counters.published > 0 {
                            tracing::info!(
                                rate_hz = format!(
                                    "{:.1}",
                                    counters.published as f64 / window.elapsed().as_secs_f64()
                                ),
                                "correspondence-node"
                            );
                        }
                        counters = Counters::default();
                    }
                }
            }
            Ok(ControlFlow::Continue(()))
        },
    )?;
    Ok(exit)
}

fn report_rejections<T: transport::Stream>(sub: &StreamSubscriber<T>) {
    let n = sub.rejected();
    if n > 0 && n.is_power_of_two() {
        if let Some(why) = sub.last_rejection() {
            tracing::warn!(rejected = n, error = %why, "rejected a message on {}", T::SERVICE);
        }
    }
}

/// The next valid request (rejected ones are logged and skipped).
fn next_request(requests: &StreamSubscriber<CalibrationRequest>) -> Option<CalibrationRequest> {
    loop {
        match requests.next() {
            Ok(r) => return r,
            Err(e) if e.is_rejection() => report_rejections(requests),
            Err(e) => {
                tracing::warn!(error = %format!("{e:#}"), "calibration requests unreadable");
                return None;
            }
        }
    }
}

fn handle(
    event: WizardEvent,
    teleop: &mut Teleop,
    wizard: &Wizard,
    opts: &NodeOptions,
    calibration_path: &mut Option<PathBuf>,
) -> Result<(), NodeError> {
    match event {
        WizardEvent::StrokeFitted(axis, fit) => tracing::info!(
            %axis, samples = fit.samples, inliers = fit.inlier_ratio, length_m = fit.length_m, "stroke fitted"
        ),
        WizardEvent::Refused(why) => tracing::warn!(%why, "calibration refused"),
        WizardEvent::Calibrated(cal) => {
            cal.save(&opts.calibration_out)?;
            let [x, y, z] = wizard.samples();
            let strokes = opts.calibration_out.with_extension("strokes.json");
            if let Err(e) = std::fs::write(
                &strokes,
                serde_json::json!({ "x": x, "y": y, "z": z }).to_string(),
            ) {
                tracing::warn!(path = %strokes.display(), error = %e, "could not save the strokes");
            }
            tracing::info!(id = format!("{:016x}", cal.id), path = %opts.calibration_out.display(), "calibrated: operator frame in use");
            teleop.set_frame(OperatorFrame::new(&cal));
            *calibration_path = Some(opts.calibration_out.clone());
        }
    }
    Ok(())
}

fn publish_status(
    status: &StreamPublisher<CalibrationStatus>,
    wizard: &Wizard,
    teleop: &Teleop,
    header: &MessageHeader,
    calibration_path: &Option<PathBuf>,
    t: f64,
) -> Result<(), TransportError> {
    status.publish(&CalibrationStatus {
        header: *header,
        phase: wizard.phase() as u8,
        axis: wizard.axis() as u8,
        reserved: [0; 6],
        request_id: wizard.last_request(),
        seconds_left: wizard.seconds_left(t) as f32,
        stroke_s: wizard.timing().stroke_s as f32,
        strokes: wizard.summaries(),
        calibration_id: teleop.calibration_id(),
        message: Text::new(wizard.message()),
        path: Text::new(
            &calibration_path
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
        ),
    })
}
