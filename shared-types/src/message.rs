//! The header every stream message starts with: format version, the frame it derives from
//! (the camera's session and sequence number), the frame's capture time, and one publish
//! stamp per pipeline stage.

use crate::zero_copy::zero_copy_send;
use serde::{Deserialize, Serialize};

/// A field-less enum that a message stores as its `u8` tag: decoded through bytemuck's checked
/// cast (the derive `CheckedBitPattern` knows the valid tags), a wrong tag named with its field.
pub trait Tag: bytemuck::CheckedBitPattern<Bits = u8> {
    /// The message field that holds the tag, as errors name it.
    const FIELD: &'static str;

    /// Decodes the tag stored in a message.
    fn from_u8(v: u8) -> Result<Self, MessageError> {
        bytemuck::checked::try_cast(v).map_err(|_| MessageError::InvalidField {
            field: Self::FIELD,
            value: u64::from(v),
        })
    }
}

/// Version of the message layouts in this crate. A reader rejects any other value, so a stage
/// built from an older checkout can never misread a newer one's bytes.
pub const MESSAGE_VERSION: u32 = 2;

/// The pipeline stages, in order. Used to index [`StageStamps`], to name a stage in the
/// supervisor's configuration, status and requests, and in logs.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    bytemuck::CheckedBitPattern,
)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum Stage {
    /// The camera (camera-node, or the RealSense process): the frame was written and published.
    Camera = 0,
    /// pose-node: hand poses for the frame were published.
    Pose = 1,
    /// correspondence-node: end-effector commands were published.
    Correspondence = 2,
    /// arm-bridge: the command was applied to the arm (the controller took it as its target).
    Arm = 3,
}

impl crate::message::Tag for Stage {
    const FIELD: &'static str = "stage";
}

impl Stage {
    /// All stages, in pipeline order.
    pub const ALL: [Stage; 4] = [Stage::Camera, Stage::Pose, Stage::Correspondence, Stage::Arm];

    /// The stage's name as the processes, configs and logs spell it.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Camera => "camera",
            Stage::Pose => "pose",
            Stage::Correspondence => "correspondence",
            Stage::Arm => "arm",
        }
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Stage {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|st| st.name() == s)
            .ok_or_else(|| format!("`{s}` is not a stage (camera, pose, correspondence, arm)"))
    }
}

/// Publish time of each stage a message passed, CLOCK_MONOTONIC ns; 0 = did not pass it yet.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[repr(C)]
pub struct StageStamps {
    /// Indexed by `Stage as usize`.
    pub publish_ns: [u64; 4],
}

zero_copy_send!(StageStamps { publish_ns });

impl StageStamps {
    /// The stamp of `stage`, 0 when it has not been stamped.
    pub fn get(&self, stage: Stage) -> u64 {
        self.publish_ns[stage as usize]
    }

    /// Stamps `stage` with `ns`.
    pub fn set(&mut self, stage: Stage, ns: u64) {
        self.publish_ns[stage as usize] = ns;
    }
}

/// Which camera frame a message derives from: the camera's session and the frame's number in
/// it. A camera picks a new epoch every time it starts, so a restarted camera's frames (whose
/// sequence starts again at 1) are never taken for old ones.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct FrameId {
    /// The camera session; 0 = the message derives from no frame (e.g. a Hold on a timeout).
    pub epoch: u64,
    /// The frame's number within its session, from 1.
    pub sequence: u64,
}

impl FrameId {
    /// Whether the message derives from a camera frame at all.
    pub fn is_frame(&self) -> bool {
        self.epoch != 0 && self.sequence != 0
    }
}

impl std::fmt::Display for FrameId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:08x}/{}", self.epoch & 0xffff_ffff, self.sequence)
    }
}

/// The header at the start of every hands, command and arm-state message.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[repr(C)]
pub struct MessageHeader {
    /// Must equal [`MESSAGE_VERSION`].
    pub version: u32,
    /// Reserved, 0.
    pub reserved: u32,
    /// Session of the camera whose frame this message derives from (see [`FrameId`]).
    pub camera_epoch: u64,
    /// Sequence number of the camera frame this message derives from (0 = none).
    pub frame_sequence: u64,
    /// Capture time of that frame, CLOCK_MONOTONIC ns (for recordings: the original capture time
    /// mapped onto the replay clock).
    pub capture_time_ns: u64,
    /// Publish time of each stage this message, or the frame it derives from, passed.
    pub stamps: StageStamps,
}

zero_copy_send!(MessageHeader {
    version,
    reserved,
    camera_epoch,
    frame_sequence,
    capture_time_ns,
    stamps
});

impl MessageHeader {
    /// A header for a message derived from frame `frame` captured at `capture_time_ns`.
    pub fn new(frame: FrameId, capture_time_ns: u64, stamps: StageStamps) -> Self {
        Self {
            version: MESSAGE_VERSION,
            reserved: 0,
            camera_epoch: frame.epoch,
            frame_sequence: frame.sequence,
            capture_time_ns,
            stamps,
        }
    }

    /// A header for a message that derives from no frame (a timeout, a request).
    pub fn unframed() -> Self {
        Self::new(FrameId::default(), 0, StageStamps::default())
    }

    /// The frame this message derives from.
    pub fn frame(&self) -> FrameId {
        FrameId {
            epoch: self.camera_epoch,
            sequence: self.frame_sequence,
        }
    }

    /// Checks that the message was written by this layout version.
    pub fn validate(&self) -> Result<(), MessageError> {
        if self.version != MESSAGE_VERSION {
            return Err(MessageError::UnknownVersion {
                found: self.version,
                expected: MESSAGE_VERSION,
            });
        }
        Ok(())
    }
}

/// Why a received message was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MessageError {
    /// The publisher was built with another message layout.
    #[error(
        "message version {found} is not the version this build reads ({expected}); \
         rebuild every node from the same checkout"
    )]
    UnknownVersion {
        /// Version found in the message.
        found: u32,
        /// Version this build reads.
        expected: u32,
    },
    /// A field holds a value outside its range (an enum tag, a count).
    #[error("field `{field}` holds {value}, which is not a valid value")]
    InvalidField {
        /// The field's name.
        field: &'static str,
        /// The value found.
        value: u64,
    },
    /// A number that must be finite (a position, a scale) is NaN or infinite.
    #[error("field `{field}` is not a finite number")]
    NotFinite {
        /// The field's name.
        field: &'static str,
    },
}
