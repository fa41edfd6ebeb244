"""rgbd-teleop from Python: the pipeline's messages (ctypes mirrors of shared-types, checked
against the Rust definitions by the test suite) and its streams over iceoryx2 shared memory.

    from rgbd_teleop import Node, messages
    node = Node()                                   # RGBD_TELEOP_DOMAIN or rgbd_teleop
    hands = node.subscriber(messages.HandPoses)
    msg = hands.wait(1.0)                           # the newest hand poses, or None
"""
from . import messages
from .transport import Node, Publisher, Subscriber, monotonic_ns, request

__all__ = ["messages", "Node", "Publisher", "Subscriber", "monotonic_ns", "request"]
