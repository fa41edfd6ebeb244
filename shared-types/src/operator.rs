//! The scripted (synthetic) operator's own account of what it does, frame by frame: camera-node
//! publishes it beside the frames it renders, so the supervisor, the console and the tests know
//! the ground truth (which phase, where the wrists really are, how far the pinches are closed)
//! without knowing the script.

use crate::calibration::Axis;
use crate::message::Tag;
use crate::message::{MessageError, MessageHeader};
use crate::zero_copy::zero_copy_send;
use serde::Serialize;

/// What the scripted operator is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Hands at rest.
    Rest,
    /// At rest, waiting for the calibration wizard's prompt.
    WaitForPrompt,
    /// Moving the right wrist to the start of a calibration stroke.
    ToStroke(Axis),
    /// Performing the calibration stroke along the robot's axis.
    Stroke(Axis),
    /// Back to rest after the strokes.
    BackToRest,
    /// Reaching towards the object.
    Reach,
    /// Lowering the left hand (fine motion scaling).
    LowerLeftHand,
    /// Fine approach to the object.
    FineApproach,
    /// Closing the gripper (right thumb-index pinch).
    Grasp,
    /// Raising the left hand (coarse scaling).
    RaiseLeftHand,
    /// Lifting the object.
    Lift,
    /// Engaging the clutch (left thumb-pinky pinch).
    Clutch,
    /// Bringing the right hand back while the clutch holds the arm.
    RecentreUnderClutch,
    /// Releasing the clutch.
    ReleaseClutch,
    /// Carrying the object.
    Move,
    /// Opening the gripper.
    Release,
    /// The script is over.
    Done,
    /// Lowering a carried object onto its target.
    Place,
    /// Lining the carried peg up over the hole, at fine alpha.
    Align,
    /// Pushing the peg into the hole.
    Insert,
    /// Moving the gripper up and away after letting go.
    Retreat,
    /// Pulling a drawer open by its handle.
    OpenDrawer,
    /// Pushing a drawer shut by its handle.
    CloseDrawer,
}

impl Phase {
    /// The phase's tag and axis as stored in a message.
    pub fn encode(self) -> (u8, u8) {
        match self {
            Phase::Rest => (0, 0),
            Phase::WaitForPrompt => (1, 0),
            Phase::ToStroke(a) => (2, a as u8),
            Phase::Stroke(a) => (3, a as u8),
            Phase::BackToRest => (4, 0),
            Phase::Reach => (5, 0),
            Phase::LowerLeftHand => (6, 0),
            Phase::FineApproach => (7, 0),
            Phase::Grasp => (8, 0),
            Phase::RaiseLeftHand => (9, 0),
            Phase::Lift => (10, 0),
            Phase::Clutch => (11, 0),
            Phase::RecentreUnderClutch => (12, 0),
            Phase::ReleaseClutch => (13, 0),
            Phase::Move => (14, 0),
            Phase::Release => (15, 0),
            Phase::Done => (16, 0),
            Phase::Place => (17, 0),
            Phase::Align => (18, 0),
            Phase::Insert => (19, 0),
            Phase::Retreat => (20, 0),
            Phase::OpenDrawer => (21, 0),
            Phase::CloseDrawer => (22, 0),
        }
    }

    /// The phase of a tag and axis stored in a message.
    pub fn decode(tag: u8, axis: u8) -> Result<Self, MessageError> {
        Ok(match tag {
            0 => Phase::Rest,
            1 => Phase::WaitForPrompt,
            2 => Phase::ToStroke(Axis::from_u8(axis)?),
            3 => Phase::Stroke(Axis::from_u8(axis)?),
            4 => Phase::BackToRest,
            5 => Phase::Reach,
            6 => Phase::LowerLeftHand,
            7 => Phase::FineApproach,
            8 => Phase::Grasp,
            9 => Phase::RaiseLeftHand,
            10 => Phase::Lift,
            11 => Phase::Clutch,
            12 => Phase::RecentreUnderClutch,
            13 => Phase::ReleaseClutch,
            14 => Phase::Move,
            15 => Phase::Release,
            16 => Phase::Done,
            17 => Phase::Place,
            18 => Phase::Align,
            19 => Phase::Insert,
            20 => Phase::Retreat,
            21 => Phase::OpenDrawer,
            22 => Phase::CloseDrawer,
            _ => {
                return Err(MessageError::InvalidField {
                    field: "phase",
                    value: u64::from(tag),
                })
            }
        })
    }

    /// The phase as the logs print it ("stroke x", "fine approach").
    pub fn describe(self) -> String {
        match self {
            Phase::ToStroke(a) => format!("to stroke {a}"),
            Phase::Stroke(a) => format!("stroke {a}"),
            other => serde_json::to_value(other)
                .ok()
                .and_then(|v| v.as_str().map(|s| s.replace('_', " ")))
                .unwrap_or_default(),
        }
    }
}

/// One frame of the scripted operator.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct OperatorStatus {
    /// The frame this describes (its epoch, sequence and capture time).
    pub header: MessageHeader,
    /// [`Phase`] tag.
    pub phase: u8,
    /// [`Phase`] axis (strokes).
    pub axis: u8,
    /// 1 when the right hand is drawn in the frame.
    pub right_visible: u8,
    /// 1 when the left hand is drawn in the frame.
    pub left_visible: u8,
    /// Right thumb-index pinch, 0 open .. 1 closed (the gripper gesture).
    pub right_pinch: f32,
    /// Left thumb-pinky pinch, 0 open .. 1 closed (the clutch gesture).
    pub left_pinch: f32,
    /// Reserved, 0.
    pub reserved: u32,
    /// Right wrist, camera frame, metres.
    pub right_wrist_cam_m: [f64; 3],
    /// Left wrist, camera frame, metres.
    pub left_wrist_cam_m: [f64; 3],
    /// Time since the script (or its current part) started, seconds.
    pub script_time_s: f64,
}

zero_copy_send!(OperatorStatus { header, phase, axis, right_visible, left_visible, right_pinch, left_pinch, reserved, right_wrist_cam_m, left_wrist_cam_m, script_time_s } as "rgbd_teleop::OperatorStatus::v1");

impl OperatorStatus {
    /// The decoded phase.
    pub fn phase(&self) -> Result<Phase, MessageError> {
        Phase::decode(self.phase, self.axis)
    }

    /// Checks version and tags.
    pub fn validate(&self) -> Result<(), MessageError> {
        self.header.validate()?;
        self.phase().map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_phase_survives_its_encoding() {
        let phases = [
            Phase::Rest,
            Phase::WaitForPrompt,
            Phase::ToStroke(Axis::Y),
            Phase::Stroke(Axis::Z),
            Phase::BackToRest,
            Phase::Reach,
            Phase::LowerLeftHand,
            Phase::FineApproach,
            Phase::Grasp,
            Phase::RaiseLeftHand,
            Phase::Lift,
            Phase::Clutch,
            Phase::RecentreUnderClutch,
            Phase::ReleaseClutch,
            Phase::Move,
            Phase::Release,
            Phase::Done,
            Phase::Place,
            Phase::Align,
            Phase::Insert,
            Phase::Retreat,
            Phase::OpenDrawer,
            Phase::CloseDrawer,
        ];
        for p in phases {
            let (tag, axis) = p.encode();
            assert_eq!(Phase::decode(tag, axis).unwrap(), p);
        }
        assert_eq!(Phase::Stroke(Axis::X).describe(), "stroke x");
        assert_eq!(Phase::FineApproach.describe(), "fine approach");
        assert!(Phase::decode(99, 0).is_err());
    }
}
