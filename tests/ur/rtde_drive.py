"""ur-rtde 1.6.5 (the client most UR users run; its own librtde.so) against `arm-bridge
serve-ur`: RTDEReceiveInterface reads the TCP pose and the joints at the controller's rate,
RTDEControlInterface uploads its control script and drives the arm (moveL to a target,
servoL along a 5 cm path at 500 Hz, stopScript). Prints one JSON line of what it saw.

Usage: rtde_drive.py HOST X Y Z
"""

import json
import sys
import time

import rtde_control
import rtde_receive

host = sys.argv[1]
target_xyz = [float(v) for v in sys.argv[2:5]]
out = {}

recv = rtde_receive.RTDEReceiveInterface(
    host, -1.0, ["timestamp", "actual_q", "actual_TCP_pose", "robot_mode", "safety_mode", "runtime_state"]
)
t0 = recv.getTimestamp()
time.sleep(1.0)
t1 = recv.getTimestamp()
out["start_pose"] = recv.getActualTCPPose()
out["start_q"] = recv.getActualQ()
out["robot_mode"] = recv.getRobotMode()
out["safety_mode"] = recv.getSafetyMode()

# how many distinct states arrived in 0.5 s (the controller's rate)
seen, last, start = 0, None, time.time()
while time.time() - start < 0.5:
    t = recv.getTimestamp()
    if t != last:
        seen += 1
        last = t
    time.sleep(0.0002)
out["states_per_s"] = seen / 0.5
out["timestamp_advance_s"] = t1 - t0

ctrl = rtde_control.RTDEControlInterface(host)
out["program_running"] = ctrl.isProgramRunning()
pose = list(out["start_pose"])
goal = target_xyz + pose[3:]
out["movel"] = ctrl.moveL(goal, 0.25, 1.0)
time.sleep(0.3)
out["after_movel"] = recv.getActualTCPPose()

# servoL: 5 cm along y in 1 s, at 500 Hz
path_end = None
for i in range(500):
    t_start = ctrl.initPeriod()
    p = list(goal)
    p[1] = goal[1] + 0.05 * (i + 1) / 500
    path_end = p
    ctrl.servoL(p, 0.5, 0.5, 0.002, 0.1, 300)
    ctrl.waitPeriod(t_start)
ctrl.servoStop()
time.sleep(1.0)
out["path_end"] = path_end
out["after_servol"] = recv.getActualTCPPose()
ctrl.stopScript()
time.sleep(0.2)
out["program_running_after_stop"] = recv.getRuntimeState() == 2
ctrl.disconnect()
recv.disconnect()
print(json.dumps(out))
