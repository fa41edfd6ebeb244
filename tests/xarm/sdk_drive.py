"""UFACTORY's own SDK (xarm-python-sdk 1.18.4) drives `arm-bridge serve-xarm`, as a user's
script would drive a real xArm: connect, enable, servo mode, stream set_servo_cartesian to a
target 5 cm away, then move the gripper. Usage: sdk_drive.py PORT_OFFSET. Prints one JSON
line with what it measured; the Rust test checks it.
"""
import json
import sys
import time

from xarm.core.config.x_config import XCONF

offset = int(sys.argv[1])
# The SDK's ports are class constants: shift them to where serve-xarm listens.
conf = XCONF.SocketConf
conf.TCP_CONTROL_PORT += offset
conf.TCP_REPORT_NORM_PORT += offset
conf.TCP_REPORT_RICH_PORT += offset
conf.TCP_REPORT_REAL_PORT += offset

from xarm.wrapper import XArmAPI  # noqa: E402  (after the ports are set)
from xarm.x3.report import ReportDataStructure  # noqa: E402

# The SDK picks its report parser by port number: give it the vendor's port.
_create = ReportDataStructure.create.__func__
ReportDataStructure.create = classmethod(lambda cls, port, **kw: _create(cls, port - offset, **kw))

arm = XArmAPI("127.0.0.1", is_radian=True)
out = {"version": arm.version, "axis": arm.axis}
out["motion_enable"] = arm.motion_enable(enable=True)
out["set_mode"] = arm.set_mode(1)
out["set_state"] = arm.set_state(0)
time.sleep(0.5)
code, start = arm.get_position(is_radian=True)
out["start"] = start
target = list(start)
target[0] += 50.0  # 5 cm along x
# Stream servo targets at 100 Hz along a straight line for 1 s, as the SDK's examples do.
steps = 100
codes = set()
t0 = time.monotonic()
for i in range(1, steps + 1):
    pose = [start[k] + (target[k] - start[k]) * i / steps for k in range(6)]
    codes.add(arm.set_servo_cartesian(pose, speed=200, mvacc=2000))
    time.sleep(max(0.0, t0 + i * 0.01 - time.monotonic()))
time.sleep(1.0)
code, end = arm.get_position(is_radian=True)
out["servo_codes"] = sorted(codes)
out["end"] = end
out["target"] = target
out["error"] = sum((end[k] - target[k]) ** 2 for k in range(3)) ** 0.5
# The gripper: enable, close to 300 (850 is open), read its position back.
out["gripper_enable"] = arm.set_gripper_enable(True)
out["gripper_mode"] = arm.set_gripper_mode(0)
out["gripper_set"] = arm.set_gripper_position(300, wait=False)
time.sleep(1.5)
code, pos = arm.get_gripper_position()
out["gripper_position"] = pos
out["gripper_code"] = code
out["state"] = arm.state
out["error_code"] = arm.error_code
arm.disconnect()
print(json.dumps(out))
