//! An arm backend behind its command gates: what the streaming node, the headless runs and the
//! tests drive. A command goes through the arm's [`CommandGate`] (refusal, hold, workspace,
//! speed limit) and only then to the backend; a refused command makes the arm hold.

use crate::backend::{ArmBackend, BackendError};
use crate::gate::{CommandError, CommandGate, GateConfig, Setpoint, Target};
use shared_types::arm::{ArmState, ArmStates, ArmStatus, CommandCounts, MAX_OBJECTS};
use shared_types::command::{ArmCommand, MAX_ARMS};
use shared_types::text::Text;
use shared_types::MessageHeader;

/// A backend with one gate per arm.
pub struct Bridge<B> {
    /// The arm(s).
    pub backend: B,
    gates: Vec<CommandGate>,
    last_rejection: Option<CommandError>,
    session: u32,
}

/// A number for this run of the bridge, never 0, different from run to run (std's hasher keys
/// are random per process).
fn new_session() -> u32 {
    use std::hash::BuildHasher;
    let h = std::collections::hash_map::RandomState::new().hash_one(std::process::id());
    ((h ^ (h >> 32)) as u32).max(1)
}

impl<B: ArmBackend> Bridge<B> {
    /// `backend` behind gates with `config`.
    pub fn new(backend: B, config: GateConfig) -> Self {
        let gates = (0..backend.arm_count())
            .map(|_| CommandGate::new(config))
            .collect();
        Self {
            backend,
            gates,
            last_rejection: None,
            session: new_session(),
        }
    }

    /// This run's number, in every state it publishes
    /// ([`shared_types::arm::ArmState::bridge_session`]).
    pub fn session(&self) -> u32 {
        self.session
    }

    /// Gives arm `arm` a command (from frame `sequence`); a refused command holds the arm.
    pub fn command(&mut self, arm: usize, cmd: &ArmCommand, sequence: u64) -> Result<(), CommandError> {
        let now = self.backend.time();
        let measured = self.backend.state(arm).ee;
        match self.gates[arm].take(cmd, sequence, now, &measured) {
            Ok(setpoint) => {
                let gripper = self.gates[arm].gripper();
                self.backend.set(arm, setpoint, gripper);
                Ok(())
            }
            Err(e) => {
                let gripper = self.gates[arm].gripper();
                self.backend.set(arm, Setpoint::Hold, gripper);
                self.last_rejection = Some(e.clone());
                Err(e)
            }
        }
    }

    /// One control period: stale commands make their arm hold, then the backend steps.
    pub fn step(&mut self) -> Result<(), BackendError> {
        let now = self.backend.time();
        for (arm, gate) in self.gates.iter_mut().enumerate() {
            if let Some(hold) = gate.tick(now) {
                tracing::warn!(
                    arm,
                    "no fresh command for {:.2} s: holding",
                    gate.config().stale_after_s
                );
                self.backend.set(arm, hold, gate.gripper());
            }
        }
        self.backend.step()
    }

    /// What arm `arm` is doing: the gate's view, unless the backend cannot reach the target or
    /// reports a fault.
    pub fn status(&self, arm: usize) -> ArmStatus {
        let s = self.backend.state(arm);
        if s.error_code != 0 {
            return ArmStatus::Fault;
        }
        match self.gates[arm].status() {
            ArmStatus::Tracking | ArmStatus::Clamped if s.unreachable => ArmStatus::Unreachable,
            other => other,
        }
    }

    /// Where arm `arm`'s end effector is.
    pub fn ee(&self, arm: usize) -> Target {
        self.backend.state(arm).ee
    }

    /// The commands applied, held and rejected, all arms together.
    pub fn counts(&self) -> CommandCounts {
        self.gates.iter().fold(CommandCounts::default(), |acc, g| {
            let c = g.counts();
            CommandCounts {
                applied: acc.applied + c.applied,
                held: acc.held + c.held,
                rejected: acc.rejected + c.rejected,
            }
        })
    }

    /// Counts a command message refused before it reached a gate (it failed validation).
    pub fn reject_message(&mut self, why: &str) {
        self.last_rejection = Some(CommandError::Invalid(why.to_owned()));
    }

    /// Arm `arm`'s state as the stream carries it.
    pub fn arm_state(&self, arm: usize) -> ArmState {
        let s = self.backend.state(arm);
        let gate = &self.gates[arm];
        ArmState {
            status: self.status(arm) as u8,
            joint_count: s.joint_count as u8,
            reserved: [0; 2],
            error_code: s.error_code,
            warning_code: s.warning_code,
            joint_pos_rad: s.joints,
            ee_pos_m: s.ee.position.into(),
            ee_quat_wxyz: shared_types::geometry::wxyz(&s.ee.rotation),
            gripper: s.gripper as f32,
            tracking_error_m: s.tracking_error_m as f32,
            clamped_m: gate.clamped_m() as f32,
            bridge_session: self.session,
            applied_frame_sequence: gate.applied_sequence(),
        }
    }

    /// The state of every arm as one message, under `header` (the applied command's).
    pub fn states_message(&self, header: MessageHeader, extra_rejected: u64) -> ArmStates {
        let mut msg = ArmStates {
            header,
            controller_time_ns: (self.backend.time() * 1e9) as u64,
            arm_count: self.backend.arm_count().min(MAX_ARMS) as u32,
            ..Default::default()
        };
        for i in 0..self.backend.arm_count().min(MAX_ARMS) {
            msg.arms[i] = self.arm_state(i);
        }
        let objects = self.backend.objects();
        msg.object_count = objects.len().min(MAX_OBJECTS) as u32;
        for (slot, o) in msg.objects.iter_mut().zip(objects) {
            *slot = o;
        }
        msg.counts = self.counts();
        msg.counts.rejected += extra_rejected;
        msg.last_rejection = Text::new(
            &self
                .last_rejection
                .as_ref()
                .map(|e| e.to_string())
                .unwrap_or_default(),
        );
        msg.backend = Text::new(self.backend.name());
        msg.fault = Text::new(&self.backend.fault(0));
        msg
    }
}
