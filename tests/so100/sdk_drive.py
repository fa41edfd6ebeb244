"""Feetech's SDK (scservo_sdk's PortHandler and PacketHandler) drives the servos behind
`arm-bridge serve-so100`: pings the six, turns torque on with each goal where its servo is,
sync-writes new goals and reads the positions back once the arm has moved.

Usage: sdk_drive.py DEVICE   (prints a JSON report)
"""
import json
import sys
import time

import scservo_sdk as scs

port = scs.PortHandler(sys.argv[1])
assert port.openPort(), "openPort failed"
assert port.setBaudRate(1000000), "setBaudRate failed"
ph = scs.PacketHandler(0)
ids = [1, 2, 3, 4, 5, 6]
report = {"models": [], "errors": []}


def check(what, result, error=0):
    if result != scs.COMM_SUCCESS or error != 0:
        report["errors"].append(f"{what}: {ph.getTxRxResult(result)} {ph.getRxPacketError(error)}")


def positions():
    reader = scs.GroupSyncRead(port, ph, 56, 2)
    for i in ids:
        reader.addParam(i)
    check("sync read", reader.txRxPacket())
    return [reader.getData(i, 56, 2) for i in ids]


for i in ids:
    model, result, error = ph.ping(port, i)
    check(f"ping {i}", result, error)
    report["models"].append(model)
start = positions()
for i, p in zip(ids, start):
    check(f"goal {i}", *ph.write2ByteTxRx(port, i, 42, p))
    check(f"torque {i}", *ph.write1ByteTxRx(port, i, 40, 1))
# shoulder pan +150 ticks (13 degrees), elbow -120, wrist flex -100, the jaw -80 (closing):
# from the ready pose, away from the joints' limits
moves = [150, 0, -120, -100, 0, -80]
goals = [p + m for p, m in zip(start, moves)]
writer = scs.GroupSyncWrite(port, ph, 42, 2)
for i, g in zip(ids, goals):
    writer.addParam(i, [scs.SCS_LOBYTE(g), scs.SCS_HIBYTE(g)])
check("sync write", writer.txPacket())
time.sleep(2.0)
end = positions()
report.update(start=start, goals=goals, end=end)
port.closePort()
print(json.dumps(report))
