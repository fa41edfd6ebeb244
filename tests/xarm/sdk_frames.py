"""Frames and reports made by UFACTORY's own SDK (xarm-python-sdk 1.18.4), with no robot.

Prints one JSON object: "frames" maps a call to the hex bytes the SDK's encoder
(UxbusCmdTcp) wrote for it, on a fake port that answers every request with an empty
success; "reports" holds report frames built with the SDK's report structures
(xarm/x3/report.py) from known values. The Rust tests compare the bridge's encoder and
report parser with them.
"""
import ctypes
import json
import struct
import sys

from xarm.core.wrapper.uxbus_cmd_tcp import UxbusCmdTcp
from xarm.x3 import report as rp


class FakePort:
    """What UxbusCmdTcp writes to: records each frame, answers it with state 0."""

    def __init__(self):
        self.written = []
        self.pending = None

    def flush(self, *args, **kwargs):
        pass

    def write(self, data):
        data = bytes(data)
        self.written.append(data)
        tid, prot = data[0:2], data[2:4]
        # reply: same transaction, protocol and register, state 0, 64 zero bytes of data
        body = bytes([data[6], 0]) + bytes(64)
        self.pending = tid + prot + struct.pack(">H", len(body)) + body
        return 0

    def read(self, timeout=None):
        if self.pending is None:
            return -1
        out, self.pending = self.pending, None
        return out


def frames():
    port = FakePort()
    cmd = UxbusCmdTcp(port)
    calls = [
        ("motion_enable", lambda: cmd.motion_en(8, 1)),
        ("set_mode_1", lambda: cmd.set_mode(1)),
        ("set_state_0", lambda: cmd.set_state(0)),
        ("set_state_4", lambda: cmd.set_state(4)),
        ("clean_error", lambda: cmd.clean_err()),
        ("clean_warn", lambda: cmd.clean_war()),
        ("get_error", lambda: cmd.get_err_code()),
        ("servo_cartesian", lambda: cmd.move_servo_cartesian([312.5, -20.25, 180.0, 3.1, 0.05, -0.3], 200, 2000, 0)),
        ("gripper_enable", lambda: cmd.gripper_modbus_set_en(1)),
        ("gripper_mode_0", lambda: cmd.gripper_modbus_set_mode(0)),
        ("gripper_speed_3000", lambda: cmd.gripper_modbus_set_posspd(3000)),
        ("gripper_position_425", lambda: cmd.gripper_modbus_set_pos(425)),
    ]
    out = {}
    for name, call in calls:
        n = len(port.written)
        call()
        assert len(port.written) == n + 1, name
        out[name] = port.written[-1].hex()
    return out


def fill(struct_, values):
    struct_._data_size._value = ctypes.sizeof(struct_)
    struct_._state_mode = values["state"] | (values["mode"] << 4)
    struct_._cmd_num._value = values["cmd_num"]
    for i, v in enumerate(values["joints"]):
        struct_._actual_joint_angle[i]._value = v
    for i, v in enumerate(values["pose"]):
        struct_._actual_tcp_pose[i]._value = v
    if hasattr(struct_, "_error_code") or "_error_code" in dict(struct_._fields_):
        struct_._motor_brake_status = values["motor_brake"]
        struct_._motor_enable_status = values["motor_enable"]
        struct_._error_code = values["error_code"]
        struct_._warn_code = values["warn_code"]
    return bytes(struct_)


def reports():
    values = {
        "state": 1,
        "mode": 1,
        "cmd_num": 2,
        "joints": [0.1, -0.25, 0.5, 1.25, -0.75, 0.3, -1.5],
        "pose": [312.5, -20.25, 180.0, 3.0, 0.05, -0.3],
        "motor_brake": 0x7F,
        "motor_enable": 0x7F,
        "error_code": 22,
        "warn_code": 11,
    }
    out = {}
    for port in (30001, 30002, 30003):
        s = rp.ReportDataStructure.create(port)
        out[str(port)] = fill(s, values).hex()
    return {"values": values, "frames": out}


json.dump({"frames": frames(), "reports": reports()}, sys.stdout)
