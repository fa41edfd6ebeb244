//! Arm state, the output of arm-bridge: what each arm is doing, published at the control rate,
//! with the counts of commands applied, held and rejected (and why the last was rejected), and
//! enough of the simulation's state (joints, gripper, objects) for a restarted simulated arm to
//! continue where the last one stopped.

use crate::command::MAX_ARMS;
use crate::message::Tag;
use crate::message::{MessageError, MessageHeader};
use crate::text::Text;
use crate::zero_copy::zero_copy_send;
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

/// Most joints an arm state reports (a 7-DoF arm plus its gripper).
pub const MAX_JOINTS: usize = 8;
/// Most task objects an arm state reports.
pub const MAX_OBJECTS: usize = 4;

/// What the arm controller is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, bytemuck::CheckedBitPattern)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum ArmStatus {
    /// Holding: no command yet, a Hold command, or commands went stale.
    Holding = 0,
    /// Tracking a fresh target.
    Tracking = 1,
    /// The last target could not be reached (beyond the arm's reach): it holds.
    Unreachable = 2,
    /// The last command was rejected (NaN, absurd, invalid); the arm holds.
    Rejected = 3,
    /// The backend reports a fault (a real arm's error state).
    Fault = 4,
    /// Tracking a target that was moved into the workspace box ([`ArmState::clamped_m`] says how far).
    Clamped = 5,
}

impl crate::message::Tag for ArmStatus {
    const FIELD: &'static str = "status";
}

impl ArmStatus {
    /// The status as the status line and the console print it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Holding => "holding",
            Self::Tracking => "tracking",
            Self::Unreachable => "unreachable",
            Self::Rejected => "rejected",
            Self::Fault => "fault",
            Self::Clamped => "clamped",
        }
    }
}

/// One arm's state.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[repr(C)]
pub struct ArmState {
    /// [`ArmStatus`] tag.
    pub status: u8,
    /// Number of valid entries in `joint_pos_rad`.
    pub joint_count: u8,
    /// Reserved, 0.
    pub reserved: [u8; 2],
    /// A real arm's controller error code (0 = none).
    pub error_code: u16,
    /// A real arm's controller warning code (0 = none).
    pub warning_code: u16,
    /// Joint positions, radians (metres for prismatic joints); the last valid entry is the
    /// gripper's drive joint.
    pub joint_pos_rad: [f64; MAX_JOINTS],
    /// End-effector position in the robot base frame, metres.
    pub ee_pos_m: [f64; 3],
    /// End-effector orientation, unit quaternion [w, x, y, z].
    pub ee_quat_wxyz: [f64; 4],
    /// Gripper opening: 0 = open, 1 = closed.
    pub gripper: f32,
    /// Distance from the end effector to the commanded target, metres (for `unreachable`: what
    /// is left when the arm gave up).
    pub tracking_error_m: f32,
    /// How far the last target was moved to bring it into the workspace box, metres (0 = not).
    pub clamped_m: f32,
    /// The arm bridge's run: a number it picks when it starts, never 0, the same for every arm
    /// of a message (0: a producer that does not say). Commands name the run they were
    /// computed against ([`crate::command::ArmCommands::bridge_session`]).
    pub bridge_session: u32,
    /// Frame sequence of the command currently applied (0 = none).
    pub applied_frame_sequence: u64,
}

zero_copy_send!(ArmState {
    status,
    joint_count,
    reserved,
    error_code,
    warning_code,
    joint_pos_rad,
    ee_pos_m,
    ee_quat_wxyz,
    gripper,
    tracking_error_m,
    clamped_m,
    bridge_session,
    applied_frame_sequence
});

impl ArmState {
    /// The decoded status.
    pub fn status(&self) -> Result<ArmStatus, MessageError> {
        ArmStatus::from_u8(self.status)
    }

    /// The end effector's pose in the arm's base frame, if the state holds one (finite, a
    /// rotation).
    pub fn ee_pose(&self) -> Option<Isometry3<f64>> {
        crate::geometry::pose(self.ee_pos_m, self.ee_quat_wxyz)
    }

    /// Sets the end effector's pose.
    pub fn set_ee_pose(&mut self, pose: &Isometry3<f64>) {
        self.ee_pos_m = pose.translation.vector.into();
        self.ee_quat_wxyz = crate::geometry::wxyz(&pose.rotation);
    }
}

/// Commands the bridge received, by what it did with them (since it started).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[repr(C)]
pub struct CommandCounts {
    /// Tracking commands taken as the arm's target.
    pub applied: u64,
    /// Hold commands (tracking lost, clutch, no calibration) and holds on stale commands.
    pub held: u64,
    /// Commands refused (invalid message, NaN, absurd target, bad quaternion).
    pub rejected: u64,
}

zero_copy_send!(CommandCounts {
    applied,
    held,
    rejected
});

/// A task object's pose in arm 0's base frame (simulation only).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[repr(C)]
pub struct ObjectPose {
    /// Position, metres.
    pub pos_m: [f64; 3],
    /// Orientation, unit quaternion [w, x, y, z].
    pub quat_wxyz: [f64; 4],
}

zero_copy_send!(ObjectPose { pos_m, quat_wxyz });

impl ObjectPose {
    /// The object's pose, from nalgebra's.
    pub fn new(pose: &Isometry3<f64>) -> Self {
        Self {
            pos_m: pose.translation.vector.into(),
            quat_wxyz: crate::geometry::wxyz(&pose.rotation),
        }
    }

    /// The object's pose, if the message holds one (finite, a rotation).
    pub fn pose(&self) -> Option<Isometry3<f64>> {
        crate::geometry::pose(self.pos_m, self.quat_wxyz)
    }
}

/// The state of every arm.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[repr(C)]
pub struct ArmStates {
    /// Header of the command currently applied (its stamps include [`crate::Stage::Arm`]).
    pub header: MessageHeader,
    /// Simulated or controller time, ns since the bridge started.
    pub controller_time_ns: u64,
    /// How many entries of `arms` are in use.
    pub arm_count: u32,
    /// How many entries of `objects` are in use (simulation only).
    pub object_count: u32,
    /// Per arm.
    pub arms: [ArmState; MAX_ARMS],
    /// The task's objects (the cube first), in arm 0's base frame.
    pub objects: [ObjectPose; MAX_OBJECTS],
    /// What the bridge did with the commands it received.
    pub counts: CommandCounts,
    /// Why the last command was rejected (empty if none was).
    pub last_rejection: Text<96>,
    /// Which backend drives the arm ("sim", "xarm").
    pub backend: Text<16>,
    /// What a real arm's controller reports as wrong, by name (a reflex's errors, a lost
    /// connection); empty when nothing is.
    pub fault: Text<96>,
}

zero_copy_send!(ArmStates { header, controller_time_ns, arm_count, object_count, arms, objects, counts, last_rejection, backend, fault } as "rgbd_teleop::ArmStates::v3");

impl ArmStates {
    /// Checks version, counts and tags.
    pub fn validate(&self) -> Result<(), MessageError> {
        self.header.validate()?;
        if self.arm_count as usize > MAX_ARMS {
            return Err(MessageError::InvalidField {
                field: "arm_count",
                value: u64::from(self.arm_count),
            });
        }
        if self.object_count as usize > MAX_OBJECTS {
            return Err(MessageError::InvalidField {
                field: "object_count",
                value: u64::from(self.object_count),
            });
        }
        for arm in self.active() {
            arm.status()?;
            if arm.joint_count as usize > MAX_JOINTS {
                return Err(MessageError::InvalidField {
                    field: "joint_count",
                    value: u64::from(arm.joint_count),
                });
            }
        }
        Ok(())
    }

    /// The bridge run that sent this (see [`ArmState::bridge_session`]; 0 if it does not say).
    pub fn bridge_session(&self) -> u32 {
        self.active().first().map_or(0, |a| a.bridge_session)
    }

    /// The arms in use.
    pub fn active(&self) -> &[ArmState] {
        &self.arms[..(self.arm_count as usize).min(MAX_ARMS)]
    }

    /// The objects in use.
    pub fn objects(&self) -> &[ObjectPose] {
        &self.objects[..(self.object_count as usize).min(MAX_OBJECTS)]
    }
}
