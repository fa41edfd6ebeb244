//! End-effector commands, the output of correspondence-node: per arm, a target pose in the
//! robot base frame, the gripper opening, and the teleoperation state that produced it.

use crate::message::Tag;
use crate::message::{MessageError, MessageHeader};
use crate::zero_copy::zero_copy_send;
use nalgebra::Isometry3;

/// Most arms one command message drives (the paper's dual-arm mode).
pub const MAX_ARMS: usize = 2;

/// What the arm should do with a command.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, bytemuck::CheckedBitPattern,
)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum CommandMode {
    /// Hold the current pose (tracking lost, clutch, calibrating, no calibration yet).
    Hold = 0,
    /// Track the target pose.
    Track = 1,
}

impl Tag for CommandMode {
    const FIELD: &'static str = "mode";
}

/// Which operator frame mapped the wrist to the target.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    bytemuck::CheckedBitPattern,
)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum FrameKind {
    /// The Cartesian operator frame (the fitted axes projected onto SO(3)).
    Cartesian = 0,
    /// The non-Cartesian oblique frame (the fitted axes as they are): the default, since
    /// repeating a calibration stroke then moves the arm along exactly that axis.
    #[default]
    Oblique = 1,
}

impl Tag for FrameKind {
    const FIELD: &'static str = "frame";
}

/// The command for one arm.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct ArmCommand {
    /// [`CommandMode`] tag.
    pub mode: u8,
    /// [`FrameKind`] tag.
    pub frame: u8,
    /// 1 while the clutch (left thumb-pinky pinch) holds the arm.
    pub clutch: u8,
    /// 1 when the right hand is tracked this frame.
    pub tracking: u8,
    /// Number of origin resets so far (alpha changes, re-acquisitions); a change means a reset.
    pub origin_resets: u32,
    /// Target end-effector position in the robot base frame, metres.
    pub target_pos_m: [f64; 3],
    /// Target end-effector orientation in the robot base frame, unit quaternion [w, x, y, z].
    pub target_quat_wxyz: [f64; 4],
    /// Gripper command: 0 = open, 1 = closed.
    pub gripper: f32,
    /// Motion scaling alpha in force for this command.
    pub alpha: f32,
    /// Id of the operator-frame calibration that produced the target (0 = none).
    pub calibration_id: u64,
}

zero_copy_send!(ArmCommand {
    mode,
    frame,
    clutch,
    tracking,
    origin_resets,
    target_pos_m,
    target_quat_wxyz,
    gripper,
    alpha,
    calibration_id
});

impl ArmCommand {
    /// A command that holds the arm where it is.
    pub const HOLD: ArmCommand = ArmCommand {
        mode: CommandMode::Hold as u8,
        frame: FrameKind::Oblique as u8,
        clutch: 0,
        tracking: 0,
        origin_resets: 0,
        target_pos_m: [0.0; 3],
        target_quat_wxyz: [1.0, 0.0, 0.0, 0.0],
        gripper: 0.0,
        alpha: 0.0,
        calibration_id: 0,
    };

    /// The decoded mode.
    pub fn mode(&self) -> Result<CommandMode, MessageError> {
        CommandMode::from_u8(self.mode)
    }

    /// The decoded frame kind.
    pub fn frame(&self) -> Result<FrameKind, MessageError> {
        FrameKind::from_u8(self.frame)
    }

    /// The target end-effector pose in the robot base frame, if it is one (finite, its
    /// quaternion a rotation: see [`crate::geometry::pose`]).
    pub fn target(&self) -> Option<Isometry3<f64>> {
        crate::geometry::pose(self.target_pos_m, self.target_quat_wxyz)
    }

    /// Sets the target end-effector pose.
    pub fn set_target(&mut self, target: &Isometry3<f64>) {
        self.target_pos_m = target.translation.vector.into();
        self.target_quat_wxyz = crate::geometry::wxyz(&target.rotation);
    }
}

impl Default for ArmCommand {
    fn default() -> Self {
        Self::HOLD
    }
}

/// Commands for every arm, derived from one frame's hand poses.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct ArmCommands {
    /// Frame sequence, capture time and stage stamps (camera, pose, correspondence set).
    pub header: MessageHeader,
    /// How many entries of `arms` are in use (1 or 2).
    pub arm_count: u32,
    /// The arm bridge run whose state these targets were computed from
    /// ([`crate::arm::ArmState::bridge_session`]); 0: any (a producer that does not follow the
    /// arm's state, such as a policy). A bridge holds on commands meant for another run: a
    /// restarted bridge never follows motion computed from where its predecessor was.
    pub bridge_session: u32,
    /// Arm 0 is driven by the right hand; arm 1, in dual-arm mode, by the left.
    pub arms: [ArmCommand; MAX_ARMS],
}

zero_copy_send!(ArmCommands { header, arm_count, bridge_session, arms } as "rgbd_teleop::ArmCommands::v2");

impl ArmCommands {
    /// Checks version, count and tags.
    pub fn validate(&self) -> Result<(), MessageError> {
        self.header.validate()?;
        if self.arm_count == 0 || self.arm_count as usize > MAX_ARMS {
            return Err(MessageError::InvalidField {
                field: "arm_count",
                value: u64::from(self.arm_count),
            });
        }
        for arm in &self.arms[..self.arm_count as usize] {
            arm.mode()?;
            arm.frame()?;
        }
        Ok(())
    }

    /// Whether a bridge in run `session` may follow these commands: they were computed from
    /// its state, or from no bridge's in particular.
    pub fn meant_for(&self, session: u32) -> bool {
        self.bridge_session == 0 || self.bridge_session == session
    }

    /// The commands in use.
    pub fn active(&self) -> &[ArmCommand] {
        &self.arms[..(self.arm_count as usize).min(MAX_ARMS)]
    }
}
