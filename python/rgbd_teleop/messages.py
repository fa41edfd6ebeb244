"""ctypes mirrors of the messages in shared-types (Rust, #[repr(C)]): what crosses the shared
memory between the stages. tests/tests/python.rs checks every size, alignment and field offset
here against the Rust definitions, and the type names iceoryx2 matches services by."""
import ctypes

MESSAGE_VERSION = 2
KEYPOINTS = 21
MAX_ARMS = 2
MAX_JOINTS = 8
MAX_OBJECTS = 4

# Stage tags (shared_types::Stage), indices into StageStamps.publish_ns
STAGE_CAMERA, STAGE_POSE, STAGE_CORRESPONDENCE, STAGE_ARM = 0, 1, 2, 3
# CommandMode
HOLD, TRACK = 0, 1
# FrameKind
CARTESIAN, OBLIQUE = 0, 1
# ArmStatus names by tag (shared_types::arm::ArmStatus)
# RequestKind (shared_types::control)
SWAP_POSE_DEPTH, SWAP_POSE_MONO, SHUTDOWN, RESTART_STAGE, HAND_OVER, TAKE_BACK = 1, 2, 3, 4, 5, 6


class StageStamps(ctypes.Structure):
    _fields_ = [("publish_ns", ctypes.c_uint64 * 4)]


class MessageHeader(ctypes.Structure):
    _fields_ = [
        ("version", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("camera_epoch", ctypes.c_uint64),
        ("frame_sequence", ctypes.c_uint64),
        ("capture_time_ns", ctypes.c_uint64),
        ("stamps", StageStamps),
    ]


class HandPose(ctypes.Structure):
    _fields_ = [
        ("present", ctypes.c_uint8),
        ("mediapipe_label", ctypes.c_uint8),
        ("depth_source", ctypes.c_uint8),
        ("rotation_valid", ctypes.c_uint8),
        ("reserved", ctypes.c_uint32),
        ("handedness_score", ctypes.c_float),
        ("presence", ctypes.c_float),
        ("detection_score", ctypes.c_float),
        ("wrist_confidence", ctypes.c_float),
        ("keypoints_px", (ctypes.c_float * 2) * KEYPOINTS),
        ("world_m", (ctypes.c_float * 3) * KEYPOINTS),
        ("wrist_cam_m", ctypes.c_double * 3),
        ("wrist_rot_cam", (ctypes.c_double * 3) * 3),
    ]


class HandPoses(ctypes.Structure):
    """rgbd-teleop/pose/hands: both hands of one frame."""

    _fields_ = [
        ("header", MessageHeader),
        ("image_width", ctypes.c_uint32),
        ("image_height", ctypes.c_uint32),
        ("left", HandPose),
        ("right", HandPose),
    ]

    @staticmethod
    def type_name():
        return "rgbd_teleop::HandPoses::v2"


class ArmCommand(ctypes.Structure):
    _fields_ = [
        ("mode", ctypes.c_uint8),
        ("frame", ctypes.c_uint8),
        ("clutch", ctypes.c_uint8),
        ("tracking", ctypes.c_uint8),
        ("origin_resets", ctypes.c_uint32),
        ("target_pos_m", ctypes.c_double * 3),
        ("target_quat_wxyz", ctypes.c_double * 4),
        ("gripper", ctypes.c_float),
        ("alpha", ctypes.c_float),
        ("calibration_id", ctypes.c_uint64),
    ]


class ArmCommands(ctypes.Structure):
    """rgbd-teleop/correspondence/commands: a target per arm."""

    _fields_ = [
        ("header", MessageHeader),
        ("arm_count", ctypes.c_uint32),
        # the arm bridge run the targets were computed from (ArmState.bridge_session); 0: any
        ("bridge_session", ctypes.c_uint32),
        ("arms", ArmCommand * MAX_ARMS),
    ]

    @staticmethod
    def type_name():
        return "rgbd_teleop::ArmCommands::v2"


class ArmState(ctypes.Structure):
    _fields_ = [
        ("status", ctypes.c_uint8),
        ("joint_count", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8 * 2),
        ("error_code", ctypes.c_uint16),
        ("warning_code", ctypes.c_uint16),
        ("joint_pos_rad", ctypes.c_double * MAX_JOINTS),
        ("ee_pos_m", ctypes.c_double * 3),
        ("ee_quat_wxyz", ctypes.c_double * 4),
        ("gripper", ctypes.c_float),
        ("tracking_error_m", ctypes.c_float),
        ("clamped_m", ctypes.c_float),
        ("bridge_session", ctypes.c_uint32),
        ("applied_frame_sequence", ctypes.c_uint64),
    ]


class CommandCounts(ctypes.Structure):
    _fields_ = [("applied", ctypes.c_uint64), ("held", ctypes.c_uint64), ("rejected", ctypes.c_uint64)]


class ObjectPose(ctypes.Structure):
    _fields_ = [("pos_m", ctypes.c_double * 3), ("quat_wxyz", ctypes.c_double * 4)]


class ArmStates(ctypes.Structure):
    """rgbd-teleop/arm/state: every arm's state, published at the control rate."""

    _fields_ = [
        ("header", MessageHeader),
        ("controller_time_ns", ctypes.c_uint64),
        ("arm_count", ctypes.c_uint32),
        ("object_count", ctypes.c_uint32),
        ("arms", ArmState * MAX_ARMS),
        ("objects", ObjectPose * MAX_OBJECTS),
        ("counts", CommandCounts),
        ("last_rejection", ctypes.c_uint8 * 96),
        ("backend", ctypes.c_uint8 * 16),
        ("fault", ctypes.c_uint8 * 96),
    ]

    @staticmethod
    def type_name():
        return "rgbd_teleop::ArmStates::v3"


class SupervisorRequest(ctypes.Structure):
    """rgbd-teleop/supervisor/requests: swap, restart, stop, hand over, take back, episodes."""

    _fields_ = [
        ("header", MessageHeader),
        ("kind", ctypes.c_uint8),
        ("stage", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8 * 6),
        ("request_id", ctypes.c_uint64),
        ("task", ctypes.c_uint8 * 192),
    ]

    @staticmethod
    def type_name():
        return "rgbd_teleop::SupervisorRequest::v3"


def text(field):
    """A Text<N> field as a str."""
    raw = bytes(field)
    return raw.split(b"\0", 1)[0].decode("utf-8", "replace")


MESSAGES = [StageStamps, MessageHeader, HandPose, HandPoses, ArmCommand, ArmCommands, ArmState,
            CommandCounts, ObjectPose, ArmStates, SupervisorRequest]


def layout():
    """Sizes, alignments and field offsets of every mirror (what the Rust test compares)."""
    return {
        c.__name__: {
            "size": ctypes.sizeof(c),
            "align": ctypes.alignment(c),
            "offsets": {name: getattr(c, name).offset for name, _ in c._fields_},
            "type_name": c.type_name() if hasattr(c, "type_name") else None,
        }
        for c in MESSAGES
    }


if __name__ == "__main__":
    import json

    print(json.dumps(layout()))
