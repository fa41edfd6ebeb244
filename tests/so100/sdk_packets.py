"""The packets Feetech's own SDK (scservo_sdk, feetech-servo-sdk 1.0.0) sends for the calls the
SO-100 driver makes: ping, read, write, sync read, sync write. The SDK writes to a port that
records what it is given and answers nothing (so its reads time out at once, after sending).

Usage: sdk_packets.py   (prints a JSON object: call name -> packet in hex)
"""
import json

import scservo_sdk as scs


class Recorder(scs.PortHandler):
    def __init__(self):
        super().__init__("/dev/null")
        self.sent = []

    def clearPort(self):
        pass

    def writePort(self, packet):
        self.sent.append(bytes(packet))
        return len(packet)

    def readPort(self, length):
        return b""

    def isPacketTimeout(self):
        return True


port = Recorder()
ph = scs.PacketHandler(0)  # 0: the STS series' little-endian words
packets = {}


def record(name, call):
    port.is_using = False  # a send that waits for no answer leaves the port marked busy
    before = len(port.sent)
    call()
    packets[name] = port.sent[before].hex()


record("ping_1", lambda: ph.ping(port, 1))
record("read_3_present_position", lambda: ph.readTxRx(port, 3, 56, 2))
record("write_1_torque_enable", lambda: ph.write1ByteTxRx(port, 1, 40, 1))
record("write_2_goal_2048", lambda: ph.write2ByteTxRx(port, 2, 42, 2048))
record("write_5_homing_offset_minus_1470", lambda: ph.write2ByteTxRx(port, 5, 31, scs.SCS_TOSCS(-1470, 11)))
sync_read = scs.GroupSyncRead(port, ph, 56, 2)
for i in range(1, 7):
    sync_read.addParam(i)
record("sync_read_present_position", sync_read.txPacket)
sync_write = scs.GroupSyncWrite(port, ph, 42, 2)
goals = [2047, 1024, 3000, 100, 4095, 2500]
for i, g in zip(range(1, 7), goals):
    sync_write.addParam(i, [scs.SCS_LOBYTE(g), scs.SCS_HIBYTE(g)])
record("sync_write_goals", sync_write.txPacket)
print(json.dumps({"packets": packets, "goals": goals}))
