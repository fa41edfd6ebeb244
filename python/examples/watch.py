"""Watch a running pipeline from Python: hand poses and arm state over shared memory.

    python watch.py [--seconds 5]        (RGBD_TELEOP_DOMAIN selects the pipeline)

Prints one line a second, then a JSON summary line.
"""
import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from rgbd_teleop import Node, messages  # noqa: E402

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--seconds", type=float, default=5.0)
args = ap.parse_args()

node = Node()
hands = node.subscriber(messages.HandPoses, buffer=64)
arm = node.subscriber(messages.ArmStates)
start = time.monotonic()
n_hands = n_arm = right_seen = 0
latencies_ms = []
first_ee = last_ee = None
last_print = start
while time.monotonic() - start < args.seconds:
    h = hands.wait(0.1)
    while h is not None:
        n_hands += 1
        right_seen += h.right.present
        h = hands._take()
    a = arm.latest()
    if a is not None and a.arm_count >= 1:
        n_arm += 1
        ee = list(a.arms[0].ee_pos_m)
        first_ee = first_ee or ee
        last_ee = ee
        s = a.header.stamps.publish_ns
        if a.header.capture_time_ns and s[messages.STAGE_ARM]:
            latencies_ms.append((s[messages.STAGE_ARM] - a.header.capture_time_ns) / 1e6)
    if time.monotonic() - last_print >= 1.0:
        last_print = time.monotonic()
        ee = ", ".join(f"{v:+.3f}" for v in (last_ee or [0, 0, 0]))
        print(f"hands {n_hands}  right seen {right_seen}  arm states {n_arm}  ee [{ee}] m", file=sys.stderr)
latencies_ms.sort()
print(json.dumps({
    "hand_messages": n_hands,
    "right_hand_seen": right_seen,
    "arm_states": n_arm,
    "ee_first_m": first_ee,
    "ee_last_m": last_ee,
    "capture_to_arm_p50_ms": latencies_ms[len(latencies_ms) // 2] if latencies_ms else None,
    "rejected": hands.rejected + arm.rejected,
}))
