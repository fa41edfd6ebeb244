//! The streaming bridge: commands in (latest wins, taken the moment they arrive), the arm
//! stepped at its control rate, arm state out at the same rate with the counts of applied, held
//! and rejected commands; with `scene_hz`, the simulated scene's joint coordinates out at that
//! rate for the render node.

use crate::backend::ArmBackend;
use crate::bridge::Bridge;
use shared_types::arm::ArmStates;
use shared_types::command::{ArmCommand, ArmCommands, CommandMode};
use shared_types::scene::SceneState;
use shared_types::{MessageHeader, Stage};
use stage_runtime::time::monotonic_ns;
use std::time::{Duration, Instant};
use transport::{StreamPublisher, StreamSubscriber, TeleopNode, TransportError};

/// Why the bridge stopped.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The backend failed.
    #[error(transparent)]
    Backend(#[from] crate::backend::BackendError),
}

/// Runs until SIGINT/SIGTERM, or for `max_s` seconds when given; publishes the scene
/// `scene_hz` times a second when given (a simulation rendered by the render node).
pub fn run<B: ArmBackend>(
    node: &TeleopNode,
    bridge: &mut Bridge<B>,
    max_s: Option<f64>,
    scene_hz: Option<f64>,
) -> Result<(), NodeError> {
    let commands = StreamSubscriber::<ArmCommands>::new(node)?;
    let states = StreamPublisher::<ArmStates>::sole(node)?;
    let scene = match scene_hz {
        Some(hz) if bridge.backend.scene().is_some() => Some((
            StreamPublisher::<SceneState>::sole(node)?,
            Duration::from_secs_f64(1.0 / hz),
        )),
        _ => None,
    };
    let mut last_scene: Option<Instant> = None;
    let period = Duration::from_secs_f64(bridge.backend.period());
    let start = Instant::now();
    let mut header = MessageHeader::unframed();
    let mut ticks = 0u64;
    let mut reported_rejections = 0u64;
    let mut foreign_reported = false;
    tracing::info!(
        backend = bridge.backend.name(),
        arms = bridge.backend.arm_count(),
        period_ms = period.as_secs_f64() * 1e3,
        "arm-bridge running"
    );
    loop {
        // Until the next control tick, take every command the moment it arrives.
        let next_tick = start + period.mul_f64((ticks + 1) as f64);
        loop {
            let left = next_tick.saturating_duration_since(Instant::now());
            let wait = if bridge.backend.paced() {
                left
            } else {
                Duration::ZERO
            };
            match commands.wait_latest(wait) {
                Ok(Some(msg)) => {
                    bridge.backend.command_captured(msg.header.capture_time_ns);
                    // Computed from an earlier bridge's state (this one restarted before the
                    // correspondence saw it): where that arm was is no target for this one.
                    let foreign = !msg.meant_for(bridge.session());
                    if foreign && !foreign_reported {
                        tracing::warn!(
                            session = msg.bridge_session,
                            mine = bridge.session(),
                            "commands computed from an earlier arm-bridge's state: holding until they follow this one's"
                        );
                    }
                    foreign_reported = foreign;
                    for (i, cmd) in msg.active().iter().enumerate().take(bridge.backend.arm_count()) {
                        let hold = ArmCommand {
                            mode: CommandMode::Hold as u8,
                            ..*cmd
                        };
                        let cmd = if foreign { &hold } else { cmd };
                        if let Err(e) = bridge.command(i, cmd, msg.header.frame_sequence) {
                            let n = bridge.counts().rejected;
                            if n.is_power_of_two() {
                                tracing::warn!(arm = i, error = %e, rejected = n, "command rejected");
                            }
                        }
                    }
                    header = msg.header;
                    header.stamps.set(Stage::Arm, monotonic_ns());
                }
                Ok(None) => {}
                Err(e) if e.is_rejection() => {}
                Err(e) => return Err(e.into()),
            }
            if commands.rejected() > reported_rejections {
                reported_rejections = commands.rejected();
                let why = commands
                    .last_rejection()
                    .map(|e| e.to_string())
                    .unwrap_or_default();
                bridge.reject_message(&why);
                if reported_rejections.is_power_of_two() {
                    tracing::warn!(rejected = reported_rejections, error = %why, "rejected a command message");
                }
            }
            if Instant::now() >= next_tick || !bridge.backend.paced() {
                break;
            }
        }
        if node.raw().wait(Duration::ZERO).is_err() {
            tracing::info!("arm-bridge stopped");
            return Ok(());
        }
        bridge.step()?;
        ticks += 1;
        states.publish(&bridge.states_message(header, commands.rejected()))?;
        if let Some((publisher, every)) = &scene {
            if last_scene.is_none_or(|t| t.elapsed() >= *every) {
                last_scene = Some(Instant::now());
                if let Some((id, qpos)) = bridge.backend.scene() {
                    let t = (bridge.backend.time() * 1e9) as u64;
                    match SceneState::new(id, t, monotonic_ns(), qpos) {
                        Some(s) => publisher.publish(&s)?,
                        None => tracing::warn!(
                            nq = qpos.len(),
                            "the scene has too many joint coordinates to publish"
                        ),
                    }
                }
            }
        }
        if ticks.is_multiple_of(500) {
            node.cleanup_dead_nodes();
            let wall = start.elapsed().as_secs_f64();
            let c = bridge.counts();
            tracing::info!(
                applied = c.applied,
                held = c.held,
                rejected = c.rejected + commands.rejected(),
                realtime_factor = format!("{:.2}", bridge.backend.time() / wall),
                "arm-bridge"
            );
        }
        if max_s.is_some_and(|m| start.elapsed().as_secs_f64() >= m) {
            return Ok(());
        }
    }
}
