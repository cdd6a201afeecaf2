#!/usr/bin/env python3
"""The chair's seven CANopen devices played by python-canopen's LocalNode
(PyPI canopen 2.4.1, python-can's socketcan interface) from the chair's own
EDS files: the independent other side of the chair's master (issue 26).

python-canopen gives each device its object dictionary from the EDS, its
SDO server (CiA 301's expedited and segmented transfers and aborts), its
NMT state and its heartbeat producer (started when 0x1017 is written).
What a device does is written here, apart from the Rust simulated devices:
the CiA 402 state machine of a drive (controlword 0x6040 to statusword
0x6041), the mode display 0x6061 following 0x6060, the boot-up on a reset,
and the PDOs as the master mapped them (read from the dictionary at NMT
start: raw bytes of the mapped objects in mapping order) on SYNC.

Readings are fixed (given below), a drive's torque actual echoes its target
torque, so the master's side can check every value it reads; or, with
`--replay CANDUMP`, each SYNC's readings are those the devices of a recorded
run sent after the same SYNC (`candump -L` of a `chair run` with the lab's
simulated devices on this bus): the mapped objects of each TPDO are set
from the recorded frame, all but a drive's statusword (its own state
machine's), and a frame the recorded device did not send is not sent.

Faults (`--fault NAME:KIND:AT_S:DURATION_S`, timed from the device's NMT
start): `silent` (no heartbeat, no PDO, no SDO or NMT answered, no
command taken: a cut cable), `overcurrent` / `overtemp` (a drive goes to
Fault with python-canopen's EMCY producer sending 0x2310 / 0x4310; a
fault reset does not take while the cause lasts; one that takes sends the
EMCY error reset). Boot faults:
`--boot-delay NAME:S` (its boot-up message S seconds after each reset),
`--product NAME:CODE` (another product code in 0x1018 sub 2: a wrong
device), `--abort NAME:INDEX:SUB` (an SDO write there aborted with
0x08000022, "the present device state").

Usage: canopen-devices.py --bus config/canopen/bus.toml [--interface vcan0] [--seconds 60] [--fault ...] [--replay CANDUMP]
"""
import argparse
import os
import struct
import sys
import threading
import time
import tomllib

import canopen

# Readings the devices report: (index, sub) -> value.
READINGS = {
    "incl1": {(0x6010, 0): 250},          # 2.50 deg at resolution 0.01 deg
    "incl2": {(0x6010, 0): -100},         # -1.00 deg
    "torque_left": {(0x7130, 1): 1234},   # 12.34 N m at 2 decimal digits
    "torque_right": {(0x7130, 1): -567},  # -5.67 N m
    "drive_left": {(0x6064, 0): 123456, (0x606C, 0): 0},
    "drive_right": {(0x6064, 0): -654321, (0x606C, 0): 0},
}

# CiA 402 (IEC 61800-7-201) states and the statusword each reports.
STATUSWORD = {
    "switch_on_disabled": 0x0040,
    "ready_to_switch_on": 0x0021,
    "switched_on": 0x0023,
    "operation_enabled": 0x0027,
    "quick_stop_active": 0x0007,
    "fault": 0x0008,
}


# Emergency code and error register (0x1001: bit 1 current, bit 3 temperature) per fault.
EMCY = {"overcurrent": (0x2310, 0x03), "overtemp": (0x4310, 0x09)}


def next_state(state, cw, last_cw):
    """The drive's state after controlword `cw` (bits 0-3 and 7)."""
    if state == "fault":
        return "switch_on_disabled" if cw & 0x80 and not last_cw & 0x80 else "fault"
    if cw & 0x02 == 0:                      # disable voltage
        return "switch_on_disabled"
    if cw & 0x06 == 0x02:                   # quick stop
        return "quick_stop_active" if state in ("operation_enabled", "quick_stop_active") \
            else "switch_on_disabled"
    if cw & 0x07 == 0x06:                   # shutdown
        return "ready_to_switch_on" if state != "quick_stop_active" else state
    if cw & 0x0F == 0x07:                   # switch on (or disable operation)
        return "switched_on" if state in ("ready_to_switch_on", "switched_on", "operation_enabled") else state
    if cw & 0x0F == 0x0F:                   # enable operation
        return "operation_enabled" if state in ("ready_to_switch_on", "switched_on", "operation_enabled") else state
    return state


def read_candump(path):
    """A `candump -L` log as events: ("nmt", command, node), ("sync",) and
    ("frame", cob, data), in order (remote and error frames left out)."""
    events = []
    with open(path) as f:
        for line in f:
            parts = line.split()
            if len(parts) < 3 or "#" not in parts[2]:
                continue
            ident, _, data = parts[2].partition("#")
            if len(ident) != 3 or data.startswith("R"):
                continue
            cob, payload = int(ident, 16), bytes.fromhex(data)
            if cob == 0 and len(payload) == 2:
                events.append(("nmt", payload[0], payload[1]))
            elif cob == 0x80:
                events.append(("sync",))
            else:
                events.append(("frame", cob, payload))
    return events


def recorded_cycles(events, node, start, cobs):
    """The payloads of `cobs` after each SYNC of the `start`-th (0-based)
    NMT start of `node` in `events`, up to its next reset: a list, one
    {cob: payload} per SYNC."""
    starts = 0
    cycles = None
    for e in events:
        if e[0] == "nmt":
            if e[2] not in (0, node):
                continue
            if cycles is not None and e[1] in (0x81, 0x82, 0x01):
                break
            if e[1] == 0x01:
                if starts == start:
                    cycles = []
                starts += 1
        elif cycles is None:
            continue
        elif e[0] == "sync":
            cycles.append({})
        elif e[1] in cobs and cycles:
            cycles[-1][e[1]] = e[2]
    return cycles or []


class Device:
    def __init__(self, network, name, node_id, eds, drive, faults, boot_delay=0.0, aborts=(),
                 recording=None):
        self.name = name
        # Replayed readings: the recording's events, this device's NMT
        # starts so far and the current start's cycles.
        self.recording = recording
        self.starts = 0
        self.cycles = []
        self.drive = drive
        self.boot_delay = boot_delay
        self.aborts = set(aborts)
        # (kind, at_s, duration_s), timed from the NMT start.
        self.faults = faults
        self.started_at = None
        self.silent = False
        self.cause = None
        self.network = network
        self.node = canopen.LocalNode(node_id, eds)
        network.add_node(self.node)
        self.node.add_write_callback(self.on_write)
        network.subscribe(0, self.on_nmt)
        network.subscribe(0x80, self.on_sync)
        self.state = "switch_on_disabled"
        self.last_cw = 0
        self.started = False
        self.tpdos = []
        self.rpdos = {}
        self.syncs = 0
        for (index, sub), value in READINGS.get(name, {}).items():
            self.set(index, sub, value)
        if drive:
            self.set(0x6041, 0, STATUSWORD[self.state])

    def od(self, index, sub):
        obj = self.node.object_dictionary[index]
        return obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[sub]

    def set(self, index, sub, value):
        self.node.set_data(index, sub, self.od(index, sub).encode_raw(value))

    def get(self, index, sub):
        return self.od(index, sub).decode_raw(self.node.get_data(index, sub))

    def on_write(self, index, subindex, od, data):
        if (index, subindex) in self.aborts:
            raise canopen.SdoAbortedError(0x08000022)
        if not self.drive:
            return
        if index == 0x6060:
            self.node.data_store.setdefault(0x6061, {})[0] = bytes(data)
        elif index == 0x6040:
            cw, = struct.unpack("<H", data)
            was = self.state
            self.state = next_state(self.state, cw, self.last_cw)
            self.last_cw = cw
            if was == "fault" and self.state != "fault":
                if self.cause:
                    self.state = "fault"
                else:
                    self.node.emcy.reset()
            self.node.data_store.setdefault(0x6041, {})[0] = struct.pack("<H", STATUSWORD[self.state])
        elif index == 0x6071:
            # The torque it gives is the torque it was told (an ideal drive).
            self.node.data_store.setdefault(0x6077, {})[0] = bytes(data)

    def on_nmt(self, can_id, data, timestamp):
        if self.silent or len(data) != 2 or data[1] not in (0, self.node.id):
            return
        command = data[0]
        if command in (0x81, 0x82):
            self.started = False
            if self.boot_delay > 0:
                threading.Timer(self.boot_delay, self.boot).start()
            else:
                self.boot()
        elif command == 0x01:
            self.map_pdos()
            if self.recording is not None:
                cobs = {cob for cob, _, _ in self.tpdos}
                self.cycles = recorded_cycles(self.recording, self.node.id, self.starts, cobs)
            self.starts += 1
            self.syncs = 0
            self.started = True
            self.started_at = time.monotonic()
        elif command in (0x02, 0x80):
            self.started = False

    def boot(self):
        """Boot-up message, then pre-operational (python-canopen starts
        the heartbeat there from 0x1017)."""
        self.node.nmt.send_command(0x82)
        self.node.nmt.send_command(0x80)

    def mapping(self, comm, mapping):
        cob = self.get(comm, 1)
        if cob & 0x80000000:
            return None
        entries = []
        for sub in range(1, self.get(mapping, 0) + 1):
            raw = self.get(mapping, sub)
            entries.append((raw >> 16, (raw >> 8) & 0xFF, (raw & 0xFF) // 8))
        return cob & 0x7FF, self.get(comm, 2), entries

    def map_pdos(self):
        """The PDOs as the master has mapped them over SDO."""
        self.tpdos, self.rpdos = [], {}
        for n in range(4):
            if 0x1800 + n in self.node.object_dictionary:
                m = self.mapping(0x1800 + n, 0x1A00 + n)
                if m:
                    self.tpdos.append(m)
            if 0x1400 + n in self.node.object_dictionary:
                m = self.mapping(0x1400 + n, 0x1600 + n)
                if m:
                    cob, _, entries = m
                    self.rpdos[cob] = entries
                    self.network.subscribe(cob, self.on_rpdo)

    def apply_faults(self):
        """The faults active now: silence starts and ends, a drive's fault begins."""
        t = time.monotonic() - self.started_at
        active = [k for k, at, d in self.faults if at <= t < at + d]
        silent = "silent" in active
        if silent != self.silent:
            self.silent = silent
            # A cut cable: neither SDO nor NMT reaches the device.
            sdo = (self.node.sdo.rx_cobid, self.node.sdo.on_request)
            if silent:
                self.node.nmt.stop_heartbeat()
                self.network.unsubscribe(*sdo)
                self.network.unsubscribe(0, self.node.nmt.on_command)
            else:
                self.network.subscribe(*sdo)
                self.network.subscribe(0, self.node.nmt.on_command)
                self.node.nmt.start_heartbeat(self.get(0x1017, 0))
        self.cause = next((k for k in active if k in EMCY), None)
        if self.drive and self.cause and self.state != "fault":
            self.state = "fault"
            self.set(0x6041, 0, STATUSWORD[self.state])
            self.node.emcy.send(*EMCY[self.cause])

    def on_rpdo(self, can_id, data, timestamp):
        entries = self.rpdos.get(can_id)
        if not self.started or self.silent or entries is None or len(data) != sum(e[2] for e in entries):
            return
        at = 0
        for index, sub, size in entries:
            self.node.set_data(index, sub, bytes(data[at:at + size]))
            at += size

    def on_sync(self, can_id, data, timestamp):
        if not self.started:
            return
        self.apply_faults()
        if self.silent:
            return
        self.syncs += 1
        recorded = None
        if self.recording is not None:
            recorded = self.cycles[self.syncs - 1] if self.syncs <= len(self.cycles) else {}
        for cob, kind, entries in self.tpdos:
            if recorded is not None:
                # The recorded device's SYNCs (every one, every 10th).
                if cob not in recorded:
                    continue
                self.replay(entries, recorded[cob])
            elif not (1 <= kind <= 240 and self.syncs % kind == 0):
                continue
            payload = b"".join(self.node.get_data(i, s)[:size] for i, s, size in entries)
            self.network.send_message(cob, payload)

    def replay(self, entries, data):
        """A recorded TPDO's values into the mapped objects (a drive's
        statusword stays its own)."""
        at = 0
        for index, sub, size in entries:
            if (index, sub) != (0x6041, 0):
                self.node.set_data(index, sub, bytes(data[at:at + size]))
            at += size


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bus", default="config/canopen/bus.toml")
    ap.add_argument("--interface", default="vcan0")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--skip", action="append", default=[],
                    help="a device (by name) not to play: missing from the bus")
    ap.add_argument("--fault", action="append", default=[], metavar="NAME:KIND:AT_S:DURATION_S",
                    help="a device's fault (KIND: silent, overcurrent, overtemp), timed from its start")
    ap.add_argument("--boot-delay", action="append", default=[], metavar="NAME:S",
                    help="a device's boot-up message S seconds after each reset")
    ap.add_argument("--product", action="append", default=[], metavar="NAME:CODE",
                    help="a device with another product code (0x1018 sub 2)")
    ap.add_argument("--abort", action="append", default=[], metavar="NAME:INDEX:SUB",
                    help="a device that aborts an SDO write to INDEX sub SUB")
    ap.add_argument("--replay", metavar="CANDUMP",
                    help="each SYNC's readings as a recorded run's devices sent them (candump -L)")
    args = ap.parse_args()

    def pairs(option, values, parse):
        out = {}
        for spec in values:
            try:
                name, rest = spec.split(":", 1)
                out.setdefault(name, []).append(parse(rest))
            except ValueError:
                ap.error(f"--{option} {spec}: expected {option.upper()} as its help says")
        return out

    delays = pairs("boot-delay", args.boot_delay, float)
    products = pairs("product", args.product, lambda v: int(v, 0))
    aborts = pairs("abort", args.abort, lambda v: tuple(int(x, 0) for x in v.split(":")))
    faults = {}
    for spec in args.fault:
        try:
            name, kind, at, duration = spec.split(":")
            at, duration = float(at), float(duration)
        except ValueError:
            ap.error(f"--fault {spec}: expected NAME:KIND:AT_S:DURATION_S")
        if kind not in ("silent", *EMCY):
            ap.error(f"--fault {spec}: kind {kind} is none of silent, overcurrent, overtemp")
        faults.setdefault(name, []).append((kind, at, duration))
    recording = None
    if args.replay:
        try:
            recording = read_candump(args.replay)
        except (OSError, ValueError) as e:
            ap.error(f"--replay {args.replay}: {e}")
        if not any(e[0] == "sync" for e in recording):
            ap.error(f"--replay {args.replay}: no SYNC in it: not a recorded run")
    bus = tomllib.load(open(args.bus, "rb"))
    folder = os.path.dirname(args.bus)
    network = canopen.Network()
    network.connect(interface="socketcan", channel=args.interface)
    devices = [Device(network, d["name"], d["node"], os.path.join(folder, d["eds"]),
                      d.get("profile") == "cst-drive", faults.get(d["name"], []),
                      boot_delay=sum(delays.get(d["name"], [])),
                      aborts=aborts.get(d["name"], []), recording=recording)
               for d in bus["device"] if d["name"] not in args.skip]
    for d in devices:
        for code in products.get(d.name, []):
            d.set(0x1018, 2, code)
    unknown = (set(faults) | set(delays) | set(products) | set(aborts)) - {d.name for d in devices}
    if unknown:
        ap.error(f"a fault option names no device played: {', '.join(sorted(unknown))}")
    for d in devices:
        # Power on: boot-up, pre-operational.
        d.node.nmt.send_command(0x82)
        d.node.nmt.send_command(0x80)
    print(f"canopen-devices: {len(devices)} devices on {args.interface}", flush=True)
    time.sleep(args.seconds)
    network.disconnect()


if __name__ == "__main__":
    sys.exit(main())
