"""franky-sim 1.0.4 (PyPI, Apache-2.0) serving one simulated FR3 with its hand on HOST, as
the robot would (libfranka's protocol: TCP 1337/1338, UDP state at 1 kHz).

The tests read what the simulation itself says, not what the bridge believes: every 50 ms this
writes STATUS (JSON, replaced atomically) with the robot's pose from franky-sim's own
kinematics (O_T_EE), its joints, the hand's width, how many commands arrived, and the largest
velocity, acceleration and jerk of the commanded poses (O_T_EE_c, differentiated over the
message ids as the robot checks an external motion generator).

Usage: franky_server.py HOST STATUS [--cube X,Y,Z]
"""

import json
import math
import os
import signal
import sys
import time
import xml.etree.ElementTree as ET

import franky_sim
from franky_sim.franka_robot_protocol import UDPCommand
from franky_sim.franka_robot_server import FrankaRobotServer
from franky_sim.mujoco_simulator import MujocoSimulator

host, status_path = sys.argv[1], sys.argv[2]
cube = None
if "--cube" in sys.argv:
    cube = [float(v) for v in sys.argv[sys.argv.index("--cube") + 1].split(",")]

# the commanded translation per message id, differentiated as it arrives
stats = {"commands": 0, "max_v": 0.0, "max_a": 0.0, "max_j": 0.0, "finished": 0}
history = []  # (message_id, position) of the last four commands


def record(message_id, o_t_ee_c, finished):
    stats["commands"] += 1
    if finished:
        stats["finished"] += 1
    p = (o_t_ee_c[12], o_t_ee_c[13], o_t_ee_c[14])
    if history and message_id != history[-1][0] + 1:
        history.clear()  # a gap: start over (the robot would see a lost command)
    history.append((message_id, p))
    del history[:-4]
    dt = 0.001
    pts = [h[1] for h in history]
    diff = lambda a, b: [(x - y) / dt for x, y in zip(a, b)]
    norm = lambda v: math.sqrt(sum(x * x for x in v))
    if len(pts) >= 2:
        v = [diff(pts[i + 1], pts[i]) for i in range(len(pts) - 1)]
        stats["max_v"] = max(stats["max_v"], norm(v[-1]))
        if len(v) >= 2:
            a = [diff(v[i + 1], v[i]) for i in range(len(v) - 1)]
            stats["max_a"] = max(stats["max_a"], norm(a[-1]))
            if len(a) >= 2:
                stats["max_j"] = max(stats["max_j"], norm(diff(a[-1], a[-2])))


original = FrankaRobotServer._handle_udp_command


def handle(self, data):
    cmd = UDPCommand.from_bytes(data)
    if cmd.message_id > 0:
        record(cmd.message_id, cmd.O_T_EE_c, cmd.motion_generation_finished)
    return original(self, data)


FrankaRobotServer._handle_udp_command = handle

running = True


def stop(*_):
    global running
    running = False


signal.signal(signal.SIGTERM, stop)
signal.signal(signal.SIGINT, stop)

sim = MujocoSimulator()
if cube is not None:
    body = ET.SubElement(sim.worldbody, "body", name="cube", pos=" ".join(map(str, cube)))
    ET.SubElement(body, "freejoint", name="cube_joint")
    ET.SubElement(body, "geom", type="box", size="0.025 0.025 0.025", mass="0.1", rgba="0.8 0.2 0.2 1")
sim.__enter__()
robot = sim.add_robot()
server = franky_sim.SimulationServer(sim, hostname_candidates=[host])
server.__enter__()
print(f"franky-sim serving an FR3 on {robot.hostname}", flush=True)


def write_status(ticks):
    s = robot.state
    m = s.O_T_EE
    out = dict(stats)
    out.update(
        ticks=ticks,
        ee_m=[m[12], m[13], m[14]],
        # rotation, row-major (O_T_EE is column-major)
        ee_rotation=[[m[0], m[4], m[8]], [m[1], m[5], m[9]], [m[2], m[6], m[10]]],
        q=list(s.q),
        hand_width_m=robot.hand_width,
    )
    if cube is not None:
        out["cube_m"] = [float(x) for x in sim.data.body("cube").xpos]
    tmp = status_path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(out, f)
    os.replace(tmp, status_path)


ticks = 0
while running:
    server.run_once()
    ticks += 1
    if ticks % 50 == 0:
        write_status(ticks)
write_status(ticks)
server.__exit__(None, None, None)
