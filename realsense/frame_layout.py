"""ctypes mirror of the frame contract in shared-types (src/frame.rs, src/transport/*.rs):
the iceoryx2 user header of every frame sample, the service names and the service settings
that every publisher and subscriber of a frame stream must agree on.

tests/tests/realsense.rs checks this file against the Rust definitions (size, alignment,
every field's offset, the type name, the constants), so the two cannot drift apart.
"""
import ctypes
import os
import sys

# the stream messages' mirrors live in the rgbd_teleop package (python/)
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
from rgbd_teleop.messages import MESSAGE_VERSION, STAGE_CAMERA, StageStamps  # noqa: E402
from rgbd_teleop.transport import (  # noqa: E402
    DEFAULT_DOMAIN,
    DOMAIN_ENV,
    EVENT_SUFFIX,
    MAX_PUBLISHERS,
    MAX_SUBSCRIBERS,
)

TYPE_NAME = "rgbd_teleop::FrameHeader::v2"

FLAG_HAS_DEPTH = 1
FLAG_MIRRORED = 2
FLAG_POSE_KNOWN = 4

FRAMES = "rgbd-teleop/camera/frames"
ROBOT_WRIST_FRAMES = "rgbd-teleop/robot/wrist/frames"
ROBOT_TRIPOD_FRAMES = "rgbd-teleop/robot/tripod/frames"

MAX_FRAME_BUFFER = 4
MAX_BORROWED_FRAMES = 2
PAYLOAD_WORD = 8


class Intrinsics(ctypes.Structure):
    _fields_ = [
        ("fx", ctypes.c_double),
        ("fy", ctypes.c_double),
        ("cx", ctypes.c_double),
        ("cy", ctypes.c_double),
    ]


class FrameHeader(ctypes.Structure):
    """shared_types::frame::FrameHeader (#[repr(C)])."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("camera_id", ctypes.c_uint32),
        ("epoch", ctypes.c_uint64),
        ("sequence", ctypes.c_uint64),
        ("capture_time_ns", ctypes.c_uint64),
        ("stamps", StageStamps),
        ("width", ctypes.c_uint32),
        ("height", ctypes.c_uint32),
        ("intrinsics", Intrinsics),
        ("depth_scale_m", ctypes.c_double),
        ("flags", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("base_from_camera", ctypes.c_double * 7),
    ]

    @staticmethod
    def type_name():
        """The iceoryx2 type name (the Rust #[type_name(...)])."""
        return TYPE_NAME


def layout():
    """What the Rust test compares: size, alignment, each field's offset."""
    return {
        "type_name": TYPE_NAME,
        "size": ctypes.sizeof(FrameHeader),
        "align": ctypes.alignment(FrameHeader),
        "offsets": {name: getattr(FrameHeader, name).offset for name, _ in FrameHeader._fields_},
        "constants": {
            "MESSAGE_VERSION": MESSAGE_VERSION,
            "FLAG_HAS_DEPTH": FLAG_HAS_DEPTH,
            "FLAG_MIRRORED": FLAG_MIRRORED,
            "FLAG_POSE_KNOWN": FLAG_POSE_KNOWN,
            "STAGE_CAMERA": STAGE_CAMERA,
            "FRAMES": FRAMES,
            "ROBOT_WRIST_FRAMES": ROBOT_WRIST_FRAMES,
            "ROBOT_TRIPOD_FRAMES": ROBOT_TRIPOD_FRAMES,
            "EVENT_SUFFIX": EVENT_SUFFIX,
            "MAX_SUBSCRIBERS": MAX_SUBSCRIBERS,
            "MAX_PUBLISHERS": MAX_PUBLISHERS,
            "MAX_FRAME_BUFFER": MAX_FRAME_BUFFER,
            "MAX_BORROWED_FRAMES": MAX_BORROWED_FRAMES,
            "DOMAIN_ENV": DOMAIN_ENV,
            "PAYLOAD_WORD": PAYLOAD_WORD,
        },
    }


if __name__ == "__main__":
    import json

    print(json.dumps(layout()))
