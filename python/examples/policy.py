"""A policy takes the arm over from the operator, from Python: it asks the supervisor to hand
the arm over (the correspondence stops), waits for the operator's commands to end, then
publishes its own commands (here: move the end effector --dy metres sideways and back, 30 Hz),
and gives the arm back. The arm's command gate checks these commands as it checks the
operator's (speed and step limits, workspace, staleness).

    python policy.py [--dy 0.03] [--seconds 3]   (RGBD_TELEOP_DOMAIN selects the pipeline)

Prints one JSON line: how far the arm went, and the command counts before and after.
"""
import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from rgbd_teleop import Node, messages, monotonic_ns, request  # noqa: E402

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--dy", type=float, default=0.03, help="sideways motion, metres")
ap.add_argument("--seconds", type=float, default=3.0, help="how long the policy drives")
ap.add_argument("--keep", action="store_true", help="do not give the arm back at the end")
args = ap.parse_args()

node = Node()
arm = node.subscriber(messages.ArmStates)
commands_seen = node.subscriber(messages.ArmCommands, buffer=64)
state = arm.wait(5.0)
if state is None:
    sys.exit("policy: no arm state: is `teleop run` up in this domain?")
before = state.counts.applied

# 1. the supervisor's say-so: the operator's correspondence stops
request(node, messages.HAND_OVER)
quiet_since = time.monotonic()
deadline = time.monotonic() + 10
while time.monotonic() - quiet_since < 0.5:
    if commands_seen.latest() is not None:
        quiet_since = time.monotonic()
    if time.monotonic() > deadline:
        sys.exit("policy: the operator's commands did not stop: was the arm handed over?")
    time.sleep(0.02)

# 2. drive: start from where the arm is, move sideways and back
state = arm.wait(1.0)
start = list(state.arms[0].ee_pos_m)
quat = list(state.arms[0].ee_quat_wxyz)
pub = node.publisher(messages.ArmCommands)
cmd = messages.ArmCommands()
cmd.header.version = messages.MESSAGE_VERSION
cmd.header.camera_epoch = 0x706F6C696379  # this policy's own "session"
cmd.arm_count = 1
cmd.bridge_session = state.arms[0].bridge_session  # computed from this bridge's state
a = cmd.arms[0]
a.mode = messages.TRACK
a.frame = messages.CARTESIAN
a.tracking = 1
a.gripper = 0.0
a.alpha = 1.0
t0 = time.monotonic()
k = 0
furthest = 0.0
while (t := time.monotonic() - t0) < args.seconds:
    phase = min(t / (args.seconds / 2), 2.0)
    dy = args.dy * (phase if phase <= 1.0 else 2.0 - phase)
    k += 1
    cmd.header.frame_sequence = k
    cmd.header.capture_time_ns = monotonic_ns()
    a.target_pos_m[0], a.target_pos_m[1], a.target_pos_m[2] = start[0], start[1] + dy, start[2]
    for i in range(4):
        a.target_quat_wxyz[i] = quat[i]
    pub.send(cmd)
    s = arm.latest()
    if s is not None:
        furthest = max(furthest, abs(s.arms[0].ee_pos_m[1] - start[1]))
    time.sleep(max(0.0, t0 + k / 30.0 - time.monotonic()))
time.sleep(0.5)
state = arm.wait(1.0)
after = state.counts.applied

# 3. the operator takes the arm back: this program stops writing the command stream first
if not args.keep:
    pub.close()
    request(node, messages.TAKE_BACK)
print(json.dumps({
    "commands_sent": k,
    "furthest_sideways_m": furthest,
    "applied_during": after - before,
    "status": state.arms[0].status,
    "last_rejection": messages.text(state.last_rejection),
}))
