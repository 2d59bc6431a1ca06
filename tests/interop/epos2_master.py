"""An EPOS2 master in python `canopen` (RemoteNode), driving the simulated rig that
`pkmctl sim --serve` puts on an slcan TCP hub: the peer tests/sim_serve_interop.rs runs.

Usage: python epos2_master.py PORT [--node N] [--time-limit S]

Connects python-can's slcan interface to socket://127.0.0.1:PORT and, as a master of
real EPOS2 drives would (CANOPEN.md), checks: boot-up on NMT reset and the NMT states
in the heartbeat; expedited and segmented SDO and the aborts a drive gives; PDO mapping
by the CiA 301 sequence (python canopen's PdoMap.save) and its refusal while
operational; the CiA 402 state machine; homing (method 35) with the home position, in
the SYNC-driven position TPDO; IPM PVT records (0x20C1) to a clean end and to an
underflow (EMCY 0xFF0C, fault); quick stop; the heartbeat consumer fault (0x1016 armed,
master silent: EMCY 0x8130, fault). Prints `ok: STEP ...` per step and DONE at the end;
any failure raises (exit 1). Gives up after --time-limit seconds (exit 2).

Every wait is generous (seconds): the machine may be busy; nothing here measures speed.
Needs canopen 2.4.1, python-can 4.6.1, pyserial 3.5 (tests/interop/requirements.txt).
"""
import argparse
import os
import struct
import sys
import threading
import time

import can
import canopen
from canopen import objectdictionary as odx

NODES = range(1, 7)
MASTER_ID = 127
MAXON_VENDOR_ID = 0x000000FB
WAIT_S = 10.0


def var(name, index, sub, data_type, access):
    v = odx.ODVariable(name, index, sub)
    v.data_type = data_type
    v.access_type = access
    return v


def record(od, name, index, members):
    r = odx.ODRecord(name, index)
    for sub, (mname, dt, access) in members.items():
        r.add_member(var(mname, index, sub, dt, access))
    od.add_object(r)


def epos2_od():
    """The objects of an EPOS2 this master uses, as its EDS would give them."""
    od = odx.ObjectDictionary()
    U8, U16, U32, U64 = odx.UNSIGNED8, odx.UNSIGNED16, odx.UNSIGNED32, odx.UNSIGNED64
    I8, I16, I32 = odx.INTEGER8, odx.INTEGER16, odx.INTEGER32
    for name, index, dt, access in [
        ("Device type", 0x1000, U32, "ro"),
        ("Error register", 0x1001, U8, "ro"),
        ("Manufacturer device name", 0x1008, odx.VISIBLE_STRING, "const"),
        ("Producer heartbeat time", 0x1017, U16, "rw"),
        ("Abort connection option code", 0x6007, I16, "rw"),
        ("Controlword", 0x6040, U16, "rw"),
        ("Statusword", 0x6041, U16, "ro"),
        ("Modes of operation", 0x6060, I8, "rw"),
        ("Modes of operation display", 0x6061, I8, "ro"),
        ("Position actual value", 0x6064, I32, "ro"),
        ("Velocity actual value", 0x606C, I32, "ro"),
        ("Profile acceleration", 0x6083, U32, "rw"),
        ("Quick stop deceleration", 0x6085, U32, "rw"),
        ("Homing method", 0x6098, I8, "rw"),
        ("Target velocity", 0x60FF, I32, "rw"),
        ("Home position", 0x2081, I32, "rw"),
        ("Interpolation data record", 0x20C1, U64, "wo"),
    ]:
        od.add_object(var(name, index, 0, dt, access))
    record(od, "Consumer heartbeat time", 0x1016,
           {0: ("Number of entries", U8, "ro"),
            **{s: (f"Consumer heartbeat time {s}", U32, "rw") for s in range(1, 5)}})
    record(od, "Identity", 0x1018,
           {0: ("Number of entries", U8, "ro"), 1: ("Vendor-ID", U32, "ro"),
            2: ("Product code", U32, "ro"), 3: ("Revision number", U32, "ro"),
            4: ("Serial number", U32, "ro")})
    record(od, "Interpolation buffer", 0x20C4,
           {0: ("Number of entries", U8, "ro"), 1: ("Interpolation buffer status", U16, "ro"),
            2: ("Underflow warning", U16, "rw"), 3: ("Overflow warning", U16, "rw")})
    record(od, "Interpolation data configuration", 0x60C4,
           {0: ("Number of entries", U8, "ro"), 1: ("Maximum buffer size", U32, "ro"),
            2: ("Actual buffer size", U32, "rw"), 4: ("Buffer position", U16, "ro"),
            5: ("Size of data record", U8, "ro"), 6: ("Buffer clear", U8, "wo")})
    for n in range(4):
        record(od, f"Receive PDO {n + 1} parameter", 0x1400 + n,
               {0: ("Highest sub-index", U8, "ro"), 1: ("COB-ID", U32, "rw"),
                2: ("Transmission type", U8, "rw")})
        record(od, f"Transmit PDO {n + 1} parameter", 0x1800 + n,
               {0: ("Highest sub-index", U8, "ro"), 1: ("COB-ID", U32, "rw"),
                2: ("Transmission type", U8, "rw"), 3: ("Inhibit time", U16, "rw"),
                5: ("Event timer", U16, "rw")})
        for base, kind in [(0x1600, "Receive"), (0x1A00, "Transmit")]:
            record(od, f"{kind} PDO {n + 1} mapping", base + n,
                   {0: ("Number of mapped objects", U8, "rw"),
                    **{s: (f"Mapped object {s}", U32, "rw") for s in range(1, 9)}})
    return od


class Failure(Exception):
    pass


def check(cond, what):
    if not cond:
        raise Failure(what)


def wait_until(pred, what, timeout=WAIT_S):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(0.01)
    raise Failure(f"{what}: not within {timeout} s")


def expect_abort(fn, code, what):
    try:
        fn()
    except canopen.SdoAbortedError as e:
        check(e.code == code, f"{what}: abort 0x{e.code:08X}, expected 0x{code:08X}")
        return
    raise Failure(f"{what}: no abort, expected 0x{code:08X}")


def pvt(position_qc, velocity_rpm, time_ms):
    """0x20C1: position i32, velocity i24, time u8, little endian."""
    return struct.pack("<i", position_qc) + (velocity_rpm & 0xFFFFFF).to_bytes(3, "little") \
        + bytes([time_ms])


class Master:
    def __init__(self, network, node_id):
        self.network = network
        self.heartbeats = {n: [] for n in NODES}  # (time, state byte) per node
        self.nodes = {}
        for n in NODES:
            node = canopen.RemoteNode(n, epos2_od())
            # Generous for a busy machine; the drives answer in a millisecond.
            node.sdo.RESPONSE_TIMEOUT = 3.0
            network.add_node(node)
            node.nmt.add_heartbeat_callback(lambda s, n=n: self.heartbeats[n].append((time.monotonic(), s)))
            self.nodes[n] = node
        self.sdo_replies = []  # command byte of every SDO response of the motion node
        self.statuswords = []  # (time, statusword) from TPDO1 of the motion node
        self.lock = threading.Lock()

    def hb_since(self, n, t0, state):
        return any(t >= t0 and s == state for t, s in self.heartbeats[n])

    def all_hb_since(self, t0, state, what):
        wait_until(lambda: all(self.hb_since(n, t0, state) for n in NODES), what)


def run(network, motion_node):
    m = Master(network, motion_node)
    d = m.nodes[motion_node]
    network.subscribe(0x580 + motion_node, lambda cid, data, ts: m.sdo_replies.append(data[0]))

    # Boot-up: reset every node; each answers 700+id#00 and is pre-operational.
    t0 = time.monotonic()
    network.send_message(0, [0x81, 0])
    m.all_hb_since(t0, 0x00, "boot-up of every node after NMT reset node")
    print(f"ok: bootup nodes {list(NODES)} answer NMT reset node with 700+id#00", flush=True)

    # Expedited uploads: what a master checks before it trusts the drive.
    for n, node in m.nodes.items():
        check(node.sdo[0x1000].raw == 0x00020192, f"node {n}: 0x1000 device type")
        check(node.sdo[0x1018][1].raw == MAXON_VENDOR_ID, f"node {n}: 0x1018:1 maxon vendor id")
    print("ok: sdo expedited upload 0x1000 = 0x00020192, 0x1018:1 = maxon on every node", flush=True)

    # Segmented upload: the device name is longer than 4 bytes.
    m.sdo_replies.clear()
    name = d.sdo[0x1008].raw
    check(name.startswith("EPOS2"), f"0x1008 device name {name!r}")
    check(m.sdo_replies[:1] == [0x41], f"segmented initiate reply 0x41, got {m.sdo_replies}")
    print(f"ok: sdo segmented upload 0x1008 = {name!r} (replies {[hex(b) for b in m.sdo_replies]})", flush=True)

    # The aborts a drive gives.
    expect_abort(lambda: d.sdo.upload(0x1234, 0), 0x06020000, "upload of a missing object")
    expect_abort(lambda: d.sdo.upload(0x20C1, 0), 0x06010001, "upload of write-only 0x20C1")
    expect_abort(lambda: d.sdo.download(0x6041, 0, b"\x00\x00"), 0x06010002,
                 "download to read-only 0x6041")
    expect_abort(lambda: d.sdo.download(0x1000, 0, b"\x00\x00\x00\x00"), 0x06010002,
                 "download to constant 0x1000")
    expect_abort(lambda: d.sdo.upload(0x6041, 7), 0x06090011, "upload of a missing sub-index")
    print("ok: sdo aborts 0x06020000 0x06010001 0x06010002 0x06090011", flush=True)

    # Heartbeat producers: pre-operational (0x7F).
    t0 = time.monotonic()
    for node in m.nodes.values():
        node.sdo[0x1017].raw = 100
    m.all_hb_since(t0, 0x7F, "pre-operational heartbeat (0x7F) of every node")
    print("ok: heartbeat 0x1017 = 100 ms, every node pre-operational (0x7F)", flush=True)

    # PDO mapping by the CiA 301 sequence, in pre-operational (PdoMap.save: COB-ID
    # invalid, transmission type, count 0, entries, count, COB-ID valid).
    tp1 = d.tpdo[1]
    tp1.clear()
    tp1.add_variable(0x6041)
    tp1.cob_id, tp1.trans_type, tp1.enabled = 0x180 + motion_node, 255, True
    tp2 = d.tpdo[2]
    tp2.clear()
    tp2.add_variable(0x6041)
    tp2.add_variable(0x6064)
    tp2.cob_id, tp2.trans_type, tp2.enabled = 0x280 + motion_node, 1, True
    tp3 = d.tpdo[3]
    tp3.clear()
    tp3.add_variable(0x6041)
    tp3.add_variable(0x20C4, 1)
    tp3.cob_id, tp3.trans_type, tp3.enabled = 0x380 + motion_node, 255, True
    rp1 = d.rpdo[1]
    rp1.clear()
    rp1.add_variable(0x20C1)
    rp1.cob_id, rp1.trans_type, rp1.enabled = 0x200 + motion_node, 255, True
    for p in (tp1, tp2, tp3, rp1):
        p.save()
    check(d.sdo[0x1A01][0].raw == 2, "0x1A01:0 = 2 entries")
    check(d.sdo[0x1A01][1].raw == 0x60410010, "0x1A01:1 = statusword")
    check(d.sdo[0x1A01][2].raw == 0x60640020, "0x1A01:2 = position actual")
    check(d.sdo[0x1A02][2].raw == 0x20C40110, "0x1A02:2 = buffer status")
    check(d.sdo[0x1600][1].raw == 0x20C10040, "0x1600:1 = PVT record")
    check(d.sdo[0x1801][1].raw & 0x800007FF == 0x280 + motion_node, "TPDO2 valid at 0x280+id")
    tp1.add_callback(lambda pdo: m.statuswords.append((time.monotonic(), pdo[0x6041].raw)))
    print("ok: pdo mapping TPDO1 sw, TPDO2 sw+0x6064 on SYNC, TPDO3 sw+0x20C4:1, RPDO1 0x20C1", flush=True)

    # CiA 301 holds the master to the PDO length and to "invalid first".
    other = m.nodes[2 if motion_node != 2 else 3]
    other.sdo[0x1401][1].raw = 0x80000300 + other.id
    other.sdo[0x1601][0].raw = 0
    other.sdo[0x1601][1].raw = 0x20C10040
    other.sdo[0x1601][2].raw = 0x60400010
    expect_abort(lambda: other.sdo.download(0x1601, 0, b"\x02"), 0x06040042,
                 "a mapping of 80 bits")
    other.sdo[0x1601][1].raw = 0x60400010
    other.sdo[0x1601][2].raw = 0x60600008
    other.sdo[0x1601][0].raw = 2
    other.sdo[0x1401][1].raw = 0x300 + other.id
    expect_abort(lambda: other.sdo.download(0x1401, 1, struct.pack("<I", 0x310 + other.id)),
                 0x06090030, "a new CAN-ID for a valid RPDO")
    check(other.sdo[0x1401][1].raw == 0x300 + other.id, "the RPDO keeps its CAN-ID")
    print("ok: pdo rules: 80 bits abort 0x06040042, CAN-ID of a valid PDO aborts 0x06090030", flush=True)

    # Operational, every node.
    t0 = time.monotonic()
    network.send_message(0, [0x01, 0])
    m.all_hb_since(t0, 0x05, "operational heartbeat (0x05) of every node")
    print("ok: nmt start, every node operational (0x05)", flush=True)

    # The mapping cannot change while operational (maxon: wrong NMT state).
    expect_abort(lambda: d.sdo.download(0x1A01, 0, b"\x00"), 0x0F00FFC0,
                 "mapping count while operational")
    expect_abort(lambda: d.sdo.download(0x1600, 1, struct.pack("<I", 0x60400010)), 0x0F00FFC0,
                 "mapping entry while operational")
    check(d.sdo[0x1A01][0].raw == 2, "the mapping stays as it was")
    print("ok: pdo mapping while operational aborts 0x0F00FFC0 (wrong NMT state)", flush=True)

    network.sync.start(0.02)
    check(tp2.wait_for_reception(WAIT_S) is not None, "TPDO2 on SYNC")
    print("ok: sync 20 ms, TPDO2 arrives on SYNC", flush=True)

    def sw():
        return d.sdo[0x6041].raw

    def state_is(mask, value, what):
        wait_until(lambda: sw() & mask == value, f"statusword {what} (0x{mask:02X}&sw == 0x{value:02X})")

    def enable():
        d.sdo[0x6040].raw = 0x0006
        state_is(0x6F, 0x21, "ready to switch on")
        d.sdo[0x6040].raw = 0x0007
        state_is(0x6F, 0x23, "switched on")
        d.sdo[0x6040].raw = 0x000F
        state_is(0x6F, 0x27, "operation enabled")

    # CiA 402 state machine.
    state_is(0x4F, 0x40, "switch on disabled after boot")
    enable()
    print("ok: cia402 shutdown, switch on, enable operation (0x21, 0x23, 0x27)", flush=True)

    # Homing, method 35 (actual position): the position becomes the home position 0x2081,
    # by SDO and in the next SYNC-driven TPDO2 after "attained".
    home = 100_000
    d.sdo[0x6060].raw = 6
    wait_until(lambda: d.sdo[0x6061].raw == 6, "mode display 6")
    d.sdo[0x6098].raw = 35
    d.sdo[0x2081].raw = home
    d.sdo[0x6040].raw = 0x001F
    wait_until(lambda: any(s & 0x1400 == 0x1400 for _, s in m.statuswords),
               "homing attained (bit 12) and target reached (bit 10) in TPDO1")
    pos = d.sdo[0x6064].raw
    check(abs(pos - home) <= 2, f"0x6064 = {pos} after homing, expected {home}")
    # The SYNC-driven TPDO2 reports it too: the second one from now was sampled after
    # "attained" whatever the order of arrival.
    tp2.wait_for_reception(WAIT_S)
    check(tp2.wait_for_reception(WAIT_S) is not None, "TPDO2 after homing")
    check(abs(tp2[0x6064].raw - home) <= 2, f"TPDO2 position {tp2[0x6064].raw}, expected {home}")
    d.sdo[0x6040].raw = 0x000F
    print(f"ok: homing method 35, 0x6064 = {pos} (home {home}) by SDO and in TPDO2", flush=True)

    # IPM: PVT records, the first by SDO (8 bytes: a segmented download), the rest by
    # RPDO1; a final record (time 0) ends the motion cleanly.
    d.sdo[0x6060].raw = 7
    wait_until(lambda: d.sdo[0x6061].raw == 7, "mode display 7")
    d.sdo[0x60C4][6].raw = 0
    d.sdo[0x60C4][6].raw = 1
    m.sdo_replies.clear()
    d.sdo.download(0x20C1, 0, pvt(home, 0, 100))
    check(m.sdo_replies == [0x60, 0x20, 0x30],
          f"segmented download acks 60 20 30, got {[hex(b) for b in m.sdo_replies]}")
    for rec in [pvt(home + 20, 3, 100), pvt(home + 40, 3, 100), pvt(home + 60, 0, 0)]:
        rp1[0x20C1].raw = int.from_bytes(rec, "little")
        rp1.transmit()
    wait_until(lambda: d.sdo[0x60C4][4].raw == 4, "4 records in the buffer (0x60C4:4)")
    emcys_before = len(d.emcy.log)
    m.statuswords.clear()
    d.sdo[0x6040].raw = 0x001F
    wait_until(lambda: any(s & 0x1000 for _, s in m.statuswords), "IPM active (bit 12)")
    wait_until(lambda: m.statuswords[-1][1] & 0x1400 == 0x0400,
               "IPM ended: target reached, not active")
    pos = d.sdo[0x6064].raw
    check(abs(pos - (home + 60)) <= 3, f"0x6064 = {pos} after the PVT run, expected {home + 60}")
    check(len(d.emcy.log) == emcys_before, f"no EMCY in a clean run: {d.emcy.log[emcys_before:]}")
    check(sw() & 0x6F == 0x27, "still operation enabled after a clean end")
    print(f"ok: ipm pvt records (segmented SDO + RPDO1) to a clean end at {pos}", flush=True)

    # IPM underflow: the records stop without a final one.
    d.sdo[0x6040].raw = 0x000F
    d.sdo[0x60C4][6].raw = 0
    d.sdo[0x60C4][6].raw = 1
    p = home + 60
    for rec in [pvt(p, 0, 100), pvt(p + 20, 3, 100), pvt(p + 40, 3, 100)]:
        rp1[0x20C1].raw = int.from_bytes(rec, "little")
        rp1.transmit()
    wait_until(lambda: d.sdo[0x60C4][4].raw == 3, "3 records in the buffer")
    d.emcy.reset()
    d.sdo[0x6040].raw = 0x001F
    emcy = d.emcy.wait(0xFF0C, WAIT_S)
    check(emcy is not None, f"EMCY 0xFF0C on underflow, got {d.emcy.log}")
    state_is(0x4F, 0x08, "fault after underflow")
    bs = d.sdo[0x20C4][1].raw
    check(bs & 0x3F00 != 0, f"0x20C4:1 = 0x{bs:04X} has an error bit")
    d.sdo[0x6040].raw = 0x0000
    d.sdo[0x6040].raw = 0x0080
    state_is(0x4F, 0x40, "switch on disabled after fault reset")
    check(d.emcy.wait(0x0000, WAIT_S) is not None or any(e.code == 0 for e in d.emcy.log),
          "EMCY 0x0000 (error reset)")
    print(f"ok: ipm underflow, EMCY 0x{emcy.code:04X} reg 0x{emcy.register:02X}, fault, reset", flush=True)

    # Quick stop while moving (profile velocity): quick stop active, then switch on disabled.
    d.sdo[0x6060].raw = 3
    wait_until(lambda: d.sdo[0x6061].raw == 3, "mode display 3")
    d.sdo[0x6083].raw = 100
    d.sdo[0x6085].raw = 20
    d.sdo[0x60FF].raw = 10
    d.emcy.reset()
    enable()
    wait_until(lambda: d.sdo[0x606C].raw >= 8, "moving at 10 rpm")
    m.statuswords.clear()
    d.sdo[0x6040].raw = 0x0002
    wait_until(lambda: any(s & 0x4F == 0x40 for _, s in m.statuswords), "switch on disabled after quick stop")
    seen = [s for _, s in m.statuswords]
    check(any(s & 0x6F == 0x07 for s in seen), f"quick stop active (0x07) on the way: {[hex(s) for s in seen]}")
    check(d.sdo[0x606C].raw == 0, "at rest after the quick stop")
    check(not d.emcy.log, f"no EMCY in a quick stop: {d.emcy.log}")
    print(f"ok: quick stop: {[hex(s) for s in seen[:3]]}... to switch on disabled, at rest", flush=True)

    # Heartbeat consumer: the drive watches the master (0x1016), the master falls silent.
    d.sdo[0x60FF].raw = 0
    enable()
    hb = network.send_periodic(0x700 + MASTER_ID, [0x05], 0.1)
    d.emcy.reset()
    d.sdo[0x1016][1].raw = MASTER_ID << 16 | 1000
    time.sleep(2.0)
    check(sw() & 0x6F == 0x27, "still enabled while the master's heartbeat comes")
    check(not any(e.code == 0x8130 for e in d.emcy.log), "no heartbeat EMCY while it comes")
    hb.stop()
    emcy = d.emcy.wait(0x8130, WAIT_S)
    check(emcy is not None, f"EMCY 0x8130 once the master is silent, got {d.emcy.log}")
    state_is(0x4F, 0x08, "fault after the master's heartbeat stopped")
    other = m.nodes[1 if motion_node != 1 else 2]
    check(other.sdo[0x6041].raw & 0x4F != 0x08, "a node not watching the master does not fault")
    d.sdo[0x1016][1].raw = 0
    d.sdo[0x6040].raw = 0x0000
    d.sdo[0x6040].raw = 0x0080
    state_is(0x4F, 0x40, "switch on disabled after fault reset")
    print("ok: heartbeat consumer 1000 ms: EMCY 0x8130 and fault after the master stops", flush=True)

    # NMT stopped: heartbeat 0x04, no SDO; pre-operational again: SDO answers.
    network.sync.stop()
    t0 = time.monotonic()
    network.send_message(0, [0x02, motion_node])
    wait_until(lambda: m.hb_since(motion_node, t0, 0x04), "stopped heartbeat (0x04)")
    d.sdo.RESPONSE_TIMEOUT = 0.5
    try:
        d.sdo.upload(0x1000, 0)
        raise Failure("a stopped node answered SDO")
    except canopen.SdoCommunicationError:
        pass
    d.sdo.RESPONSE_TIMEOUT = 3.0
    t0 = time.monotonic()
    network.send_message(0, [0x80, motion_node])
    wait_until(lambda: m.hb_since(motion_node, t0, 0x7F), "pre-operational heartbeat (0x7F)")
    check(d.sdo[0x1000].raw == 0x00020192, "SDO answers again in pre-operational")
    print("ok: nmt stop (0x04, no SDO) and pre-operational (0x7F, SDO)", flush=True)

    # Reset node: defaults back (TPDO2 disabled, its mapping the default).
    t0 = time.monotonic()
    network.send_message(0, [0x81, motion_node])
    wait_until(lambda: m.hb_since(motion_node, t0, 0x00), "boot-up after reset node")
    check(d.sdo[0x1801][1].raw & 0x80000000, "TPDO2 invalid again after reset node")
    check(d.sdo[0x1017].raw == 0, "0x1017 back to 0 after reset node")
    print("ok: nmt reset node restores the defaults", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("port", type=int, help="TCP port of `pkmctl sim --serve` on 127.0.0.1")
    ap.add_argument("--node", type=int, default=4, help="the node that moves (a carriage: mm at most)")
    ap.add_argument("--time-limit", type=float, default=120.0)
    args = ap.parse_args()

    def give_up():
        print(f"epos2 master: time limit of {args.time_limit} s reached", file=sys.stderr, flush=True)
        os._exit(2)

    timer = threading.Timer(args.time_limit, give_up)
    timer.daemon = True
    timer.start()
    bus = can.Bus(interface="slcan", channel=f"socket://127.0.0.1:{args.port}",
                  bitrate=1_000_000, sleep_after_open=0)
    network = canopen.Network(bus)
    network.connect()
    try:
        run(network, args.node)
    except Failure as e:
        print(f"FAILED: {e}", flush=True)
        return 1
    finally:
        network.sync.stop()
        network.disconnect()
    print("DONE", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
