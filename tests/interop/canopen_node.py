"""An EPOS2-like CANopen node in python `canopen`, on the pkmctl slcan hub: the
independent CANopen implementation tests/canopen_interop.rs talks to.

Usage: python canopen_node.py PORT [--node-id N] [--eds FILE] [--time-limit S]

Connects python-can's slcan interface to socket://127.0.0.1:PORT (pyserial opens
the URL, the hub plays the adapter), puts a `canopen.LocalNode` with the EPOS2-like
EDS on it, sends the boot-up message and prints READY. From then on python canopen
serves SDO (expedited and segmented), follows NMT and produces heartbeats once
0x1017 is written. Exits when stdin closes, or after --time-limit seconds (exit
status 2), so a test that dies cannot leave it running.

Needs canopen 2.4.1, python-can 4.6.1, pyserial 3.5 (.ci/interop-deps.sh).
"""
import argparse
import os
import sys
import threading

import can
import canopen

HERE = os.path.dirname(os.path.abspath(__file__))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("port", type=int, help="TCP port of the slcan hub on 127.0.0.1")
    ap.add_argument("--node-id", type=int, default=1)
    ap.add_argument("--eds", default=os.path.join(HERE, "epos_like.eds"))
    ap.add_argument("--time-limit", type=float, default=30.0, help="seconds before giving up")
    args = ap.parse_args()

    bus = can.Bus(
        interface="slcan",
        channel=f"socket://127.0.0.1:{args.port}",
        bitrate=1_000_000,
        sleep_after_open=0,
    )
    network = canopen.Network(bus)
    network.connect()
    try:
        node = canopen.LocalNode(args.node_id, args.eds)
        network.add_node(node)
        # INITIALISING sends the boot-up message 700+id#00; PRE-OPERATIONAL then starts
        # the heartbeat with the EDS value of 0x1017 (0: none until pkmctl writes it).
        node.nmt.state = "INITIALISING"
        node.nmt.state = "PRE-OPERATIONAL"
        print("READY", flush=True)

        stdin_closed = threading.Event()

        def wait_for_eof() -> None:
            # Raw reads on fd 0: a daemon thread blocked in sys.stdin's buffered
            # reader holds its lock and aborts the interpreter at exit.
            try:
                while os.read(0, 4096):
                    pass
            except OSError:
                pass
            stdin_closed.set()

        threading.Thread(target=wait_for_eof, daemon=True).start()
        if not stdin_closed.wait(args.time_limit):
            print(f"canopen node: time limit of {args.time_limit} s reached", file=sys.stderr, flush=True)
            return 2
        print("canopen node: stdin closed, exiting", flush=True)
        return 0
    finally:
        if "node" in locals():
            node.nmt.stop_heartbeat()
        network.disconnect()


if __name__ == "__main__":
    sys.exit(main())
