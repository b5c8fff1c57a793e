"""python-can's slcan client against the rig's PtyEndpoint (tests/rig/test_pty_endpoint.cpp).

Opens the channel as python-can does (C, S6, O, O), sends one frame, prints the first frame it
receives, and closes (C). Usage: python_can_peer.py SLAVE_PATH
"""
import sys

import can

bus = can.Bus(interface="slcan", channel=sys.argv[1], bitrate=500000, sleep_after_open=0)
try:
    bus.send(can.Message(arbitration_id=0x123, data=[0x11, 0x22, 0x33], is_extended_id=False))
    print("sent", flush=True)
    msg = bus.recv(timeout=10)
    if msg is None:
        print("recv none", flush=True)
    else:
        print("recv %03X %d %s" % (msg.arbitration_id, msg.dlc, msg.data.hex().upper()), flush=True)
finally:
    bus.shutdown()
