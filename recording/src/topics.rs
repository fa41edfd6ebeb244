//! The topics of a recording, in one table: what the writers write and the readers (replay, the
//! LeRobot export, the tests, Foxglove) expect.

/// How a topic's messages are encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// A Foxglove protobuf schema (the name).
    Foxglove(&'static str),
    /// Schemaless JSON objects.
    Json,
}

/// One topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    /// Its name.
    pub name: &'static str,
    /// Its encoding.
    pub encoding: Encoding,
    /// What it holds.
    pub what: &'static str,
}

/// Operator camera colour (foxglove.CompressedVideo h264 by default; CompressedImage jpeg or
/// RawImage rgb8 by configuration).
pub const CAMERA_COLOR: &str = "/camera/color";
/// Operator camera depth (foxglove.CompressedImage "16UC1; compressedDepth rvl" by default,
/// RawImage 16UC1 by configuration; channel metadata `depth_scale_m`).
pub const CAMERA_DEPTH: &str = "/camera/depth";
/// Operator camera intrinsics (foxglove.CameraCalibration).
pub const CAMERA_CALIBRATION: &str = "/camera/calibration";
/// The operator's left hand (JSON).
pub const HAND_LEFT: &str = "/hand/left";
/// The operator's right hand (JSON).
pub const HAND_RIGHT: &str = "/hand/right";
/// The correspondence's state per command (JSON: alpha, clutch, gripper, tracking, resets).
pub const TELEOP_STATE: &str = "/teleop/state";
/// Arm 0's target pose (foxglove.PoseInFrame, arm base frame).
pub const ROBOT_COMMAND: &str = "/robot/command";
/// The arms' state (JSON: joints, end effector, gripper, status, counts, objects).
pub const ROBOT_STATE: &str = "/robot/state";
/// Arm 0's end effector (foxglove.FrameTransform base -> end effector).
pub const ROBOT_EE: &str = "/robot/ee";
/// Per applied command, each stage's latency (JSON, ms).
pub const LATENCY: &str = "/latency";
/// The Cartesian operator frame (foxglove.FrameTransform camera -> operator frame), per calibration.
pub const OPERATOR_FRAME: &str = "/operator/frame";
/// The wrist camera's colour (coded as the operator camera's), when the arm renders it.
pub const ROBOT_WRIST_COLOR: &str = "/robot/wrist/color";
/// The tripod camera's colour (coded as the operator camera's), when the arm renders it.
pub const ROBOT_TRIPOD_COLOR: &str = "/robot/tripod/color";

/// Episodes: one JSON message as each starts and as it ends (kept or discarded), with its
/// index, task text and time range.
pub const EPISODE: &str = "/episode";

/// The optical frame's name in the operator camera's messages.
pub const CAMERA_FRAME: &str = "camera_color_optical_frame";
/// Arm 0's base frame.
pub const ARM0_BASE: &str = "arm0_base";
/// Arm 0's end effector.
pub const ARM0_EE: &str = "arm0_ee";
/// The Cartesian operator frame.
pub const OPERATOR_FRAME_ID: &str = "operator_frame";

/// Every topic a full recording (`teleop record`, `teleop demo`) holds, in the README's order
/// (the robot cameras' when they are rendered or a camera-node publishes them).
pub const TOPICS: [Topic; 14] = [
    Topic {
        name: CAMERA_COLOR,
        encoding: Encoding::Foxglove("foxglove.CompressedVideo"),
        what: "operator camera: H.264 (CompressedVideo), JPEG (CompressedImage) or rgb8 (RawImage)",
    },
    Topic {
        name: CAMERA_DEPTH,
        encoding: Encoding::Foxglove("foxglove.CompressedImage"),
        what: "operator camera depth: RVL (CompressedImage \"16UC1; compressedDepth rvl\") or 16UC1 (RawImage); channel metadata depth_scale_m",
    },
    Topic {
        name: CAMERA_CALIBRATION,
        encoding: Encoding::Foxglove("foxglove.CameraCalibration"),
        what: "operator camera intrinsics",
    },
    Topic {
        name: HAND_LEFT,
        encoding: Encoding::Json,
        what: "left hand: keypoints, world landmarks, wrist position and rotation",
    },
    Topic {
        name: HAND_RIGHT,
        encoding: Encoding::Json,
        what: "right hand",
    },
    Topic {
        name: TELEOP_STATE,
        encoding: Encoding::Json,
        what: "alpha, clutch, gripper, tracking, origin resets, calibration id, per arm",
    },
    Topic {
        name: ROBOT_COMMAND,
        encoding: Encoding::Foxglove("foxglove.PoseInFrame"),
        what: "arm 0's target, base frame",
    },
    Topic {
        name: ROBOT_STATE,
        encoding: Encoding::Json,
        what: "joints, end effector, gripper, status, command counts, objects",
    },
    Topic {
        name: ROBOT_EE,
        encoding: Encoding::Foxglove("foxglove.FrameTransform"),
        what: "arm 0 base -> end effector",
    },
    Topic {
        name: LATENCY,
        encoding: Encoding::Json,
        what: "per applied command, each stage's latency (ms)",
    },
    Topic {
        name: OPERATOR_FRAME,
        encoding: Encoding::Foxglove("foxglove.FrameTransform"),
        what: "camera -> Cartesian operator frame, per calibration",
    },
    Topic {
        name: ROBOT_WRIST_COLOR,
        encoding: Encoding::Foxglove("foxglove.CompressedVideo"),
        what: "the robot's wrist camera, as the operator camera's colour (rendered in simulation)",
    },
    Topic {
        name: ROBOT_TRIPOD_COLOR,
        encoding: Encoding::Foxglove("foxglove.CompressedVideo"),
        what: "the robot's tripod camera, as the operator camera's colour (rendered in simulation)",
    },
    Topic {
        name: EPISODE,
        encoding: Encoding::Json,
        what: "episodes: start and end (kept or discarded), index, task text, time range",
    },
];
