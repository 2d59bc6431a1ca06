"""python-can on the pkmctl slcan hub: the peer side of tests/can_interop_python.rs.

Usage: python python_can_peer.py PORT
Needs python-can (tested with 4.6.1) and pyserial: python-can's slcan interface
opens socket://HOST:PORT through pyserial, so the hub plays its adapter.
"""
import sys

import can

port = int(sys.argv[1])
bus = can.Bus(
    interface="slcan",
    channel=f"socket://127.0.0.1:{port}",
    bitrate=1_000_000,
    sleep_after_open=0,
)
try:
    # Boot-up heartbeat of node 1: tells pkmctl this peer is open on the hub.
    bus.send(can.Message(arbitration_id=0x701, is_extended_id=False, data=[0x00]))
    while True:
        msg = bus.recv(timeout=5)
        if msg is None:
            sys.exit("python-can peer: no SDO request from pkmctl within 5 s")
        if msg.arbitration_id == 0x601:
            break
    expected = bytes([0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0])
    if bytes(msg.data) != expected or msg.is_extended_id or msg.is_remote_frame:
        sys.exit(f"python-can peer: unexpected request {msg}")
    # Expedited upload reply of 0x6041 (statusword 0x0237), then a remote frame.
    bus.send(can.Message(arbitration_id=0x581, is_extended_id=False, data=[0x4B, 0x41, 0x60, 0x00, 0x37, 0x02]))
    bus.send(can.Message(arbitration_id=0x701, is_extended_id=False, is_remote_frame=True, dlc=1))
    print("python-can peer: done", flush=True)
finally:
    bus.shutdown()
