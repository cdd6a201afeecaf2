#!/usr/bin/env python3
"""The chair's seven CANopen devices played by python-canopen's LocalNode
(PyPI canopen 2.4.1, python-can's socketcan interface) from the chair's own
EDS files: the independent other side of the chair's master (issue 26).

python-canopen gives each device its object dictionary from the EDS, its
SDO server (CiA 301's expedited and segmented transfers and aborts), its
NMT state, its heartbeat producer (started when 0x1017 is written) and its
PDOs (`node.tpdo`, `node.rpdo`: read from the dictionary as the master
mapped them, at each NMT start). What a device does is written here, apart
from the Rust simulated devices: the CiA 402 state machine of a drive
(controlword 0x6040 to statusword 0x6041, each transition shown after
`--transition-s`), the mode display 0x6061 following 0x6060, the boot-up
on a reset, its synchronous TPDOs on SYNC.

The devices are as strict as CANopenNode (301/CO_SYNC.c, 301/CO_PDO.c),
which python-canopen's LocalNode is not: a SYNC whose length is not what
0x1019 asks for is dropped and told once by EMCY 0x8240; 0x1019 takes 0 or
2..=240 only while 0x1006 is 0; a PDO's COB-ID keeps bits 11..=29 clear,
avoids CiA 301's reserved ids, changes its CAN id only while disabled and
is enabled only with something mapped; a mapping changes only while its
PDO is disabled, its entries only while its count is 0, each an existing
mappable object of at least its length in whole bytes, 8 bytes in all; an
RPDO of the wrong length is dropped; reset communication restores
0x1000-0x1FFF to the description's values. A drive may be rated otherwise
than its file says (`--rated NAME:MNM`, 0x6076): the master must read it.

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
`--rated NAME:MNM` (its rated torque 0x6076, mN m, not the file's),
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

# CiA 301 abort codes a strict device gives.
UNSUPPORTED_ACCESS = 0x06010000
NO_OBJECT = 0x06020000
NOT_MAPPABLE = 0x06040041
PDO_TOO_LONG = 0x06040042
INVALID_VALUE = 0x06090030
DEVICE_STATE = 0x08000022
# A SYNC of the wrong length (CiA 301 Table 21), with the error register's
# generic and communication bits.
EMCY_SYNC_LENGTH = (0x8240, 0x11)


def restricted_can_id(can_id):
    """An id CiA 301 reserves for other services (CANopenNode's
    CO_IS_RESTRICTED_CAN_ID): no PDO may use it."""
    return (can_id <= 0x7F or 0x101 <= can_id <= 0x180 or 0x581 <= can_id <= 0x5FF
            or 0x601 <= can_id <= 0x67F or 0x6E0 <= can_id <= 0x6FF or can_id >= 0x701)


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
                 recording=None, transition_s=0.0, rated=None):
        self.name = name
        self.transition_s = transition_s
        self.rated = rated
        # The statusword's pending change (each write of a new state bumps it).
        self.shown = 0
        self.sync_length_told = False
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
        self.syncs = 0
        self.product = None
        self.power_on()

    def power_on(self):
        """The application's values at power-on and after a reset node: the
        readings, a drive's state, the device's own rating and identity."""
        self.node.data_store.clear()
        for (index, sub), value in READINGS.get(self.name, {}).items():
            self.set(index, sub, value)
        if self.drive:
            self.state = "switch_on_disabled"
            self.set(0x6041, 0, STATUSWORD[self.state])
        if self.rated is not None:
            self.node.data_store.setdefault(0x6076, {})[0] = struct.pack("<I", self.rated)
        if self.product is not None:
            self.set(0x1018, 2, self.product)

    def od(self, index, sub):
        obj = self.node.object_dictionary[index]
        return obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[sub]

    def set(self, index, sub, value):
        self.node.set_data(index, sub, self.od(index, sub).encode_raw(value))

    def get(self, index, sub):
        return self.od(index, sub).decode_raw(self.node.get_data(index, sub))

    def has(self, index, sub=0):
        try:
            self.od(index, sub)
            return True
        except KeyError:
            return False

    def strict(self, index, sub, value):
        """What CANopenNode refuses: the abort code, or None."""
        if index == 0x1019:
            if value == 1 or value > 240:
                return INVALID_VALUE
            if self.has(0x1006) and self.get(0x1006, 0) != 0:
                return DEVICE_STATE
        if (0x1400 <= index <= 0x15FF or 0x1800 <= index <= 0x19FF) and sub == 1:
            mapping = index + 0x200
            old = self.get(index, 1)
            valid = value & 0x80000000 == 0
            if value & 0x3FFFF800:
                return INVALID_VALUE
            if valid:
                moved = old & 0x80000000 == 0 and old & 0x7FF != value & 0x7FF
                empty = not self.has(mapping) or self.get(mapping, 0) == 0
                if restricted_can_id(value & 0x7FF) or moved or empty:
                    return INVALID_VALUE
        if 0x1600 <= index <= 0x17FF or 0x1A00 <= index <= 0x1BFF:
            comm = index - 0x200
            if self.has(comm, 1) and self.get(comm, 1) & 0x80000000 == 0:
                return UNSUPPORTED_ACCESS
            if sub != 0:
                if self.get(index, 0) != 0:
                    return UNSUPPORTED_ACCESS
                return self.entry_refused(value)
            if value > 64:
                return PDO_TOO_LONG
            bits = 0
            for k in range(1, value + 1):
                if not self.has(index, k):
                    return PDO_TOO_LONG
                raw = self.get(index, k)
                refused = self.entry_refused(raw)
                if refused:
                    return refused
                bits += raw & 0xFF
            if bits > 64:
                return PDO_TOO_LONG
            if value > 0 and bits == 0:
                return INVALID_VALUE
        return None

    def entry_refused(self, raw):
        index, sub, bits = raw >> 16, (raw >> 8) & 0xFF, raw & 0xFF
        if bits > 64:
            return PDO_TOO_LONG
        if index < 0x20 and sub == 0:
            return None
        if not self.has(index, sub):
            return NO_OBJECT
        od = self.od(index, sub)
        if not od.pdo_mappable or bits > len(od) or bits % 8:
            return NOT_MAPPABLE
        return None

    def on_write(self, index, subindex, od, data):
        if (index, subindex) in self.aborts:
            raise canopen.SdoAbortedError(0x08000022)
        if 0x1000 <= index <= 0x1FFF:
            refused = self.strict(index, subindex, od.decode_raw(data))
            if refused:
                raise canopen.SdoAbortedError(refused)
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
            if self.state != was:
                self.show(STATUSWORD[self.state])
        elif index == 0x6071:
            # The torque it gives is the torque it was told (an ideal drive).
            self.node.data_store.setdefault(0x6077, {})[0] = bytes(data)

    def show(self, statusword):
        """The statusword a transition ends in, `transition_s` from now (a
        real drive takes its time); a later transition supersedes it."""
        self.shown += 1
        mine = self.shown

        def now():
            if self.shown == mine:
                self.node.data_store.setdefault(0x6041, {})[0] = struct.pack("<H", statusword)
        if self.transition_s > 0:
            threading.Timer(self.transition_s, now).start()
        else:
            now()

    def on_nmt(self, can_id, data, timestamp):
        if self.silent or len(data) != 2 or data[1] not in (0, self.node.id):
            return
        command = data[0]
        if command in (0x81, 0x82):
            self.started = False
            self.stop_pdos()
            if command == 0x81:
                self.power_on()
            else:
                # Reset communication: the communication area back to the
                # description's values (CiA 301); the application's kept.
                for index in [i for i in self.node.data_store if 0x1000 <= i <= 0x1FFF]:
                    del self.node.data_store[index]
                if self.product is not None:
                    self.set(0x1018, 2, self.product)
            if self.boot_delay > 0:
                threading.Timer(self.boot_delay, self.boot).start()
            else:
                self.boot()
        elif command == 0x01:
            self.map_pdos()
            if self.recording is not None:
                cobs = {m.cob_id for m in self.tpdos}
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

    def stop_pdos(self):
        for m in self.node.rpdo.map.values():
            if m.enabled and m.cob_id is not None:
                self.network.unsubscribe(m.cob_id, m.on_message)
                m.enabled = False

    def map_pdos(self):
        """The PDOs as the master has mapped them over SDO, read by
        python-canopen from the dictionary (its own PdoMap.read)."""
        self.stop_pdos()
        self.node.tpdo.read()
        self.node.rpdo.read()
        self.tpdos = [m for m in self.node.tpdo.map.values() if m.enabled]
        for m in self.node.rpdo.map.values():
            if m.enabled and self.on_rpdo not in m.callbacks:
                m.add_callback(self.on_rpdo)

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

    def on_rpdo(self, m):
        """A receive PDO python-canopen took: its objects written, if it is
        whole (one of another length is dropped, as CANopenNode does)."""
        if not self.started or self.silent or len(m.data) * 8 != m.length:
            return
        for var in m.map:
            self.node.set_data(var.index, var.subindex, var.get_data())

    def on_sync(self, can_id, data, timestamp):
        if self.started:
            self.apply_faults()
        if self.silent or self.node.nmt.state not in ("PRE-OPERATIONAL", "OPERATIONAL"):
            return
        # A counter exactly where 0x1019 asks for one (CO_SYNC.c).
        overflow = self.get(0x1019, 0) if self.has(0x1019) else 0
        if len(data) != (1 if overflow else 0):
            if not self.sync_length_told:
                self.sync_length_told = True
                print(f"canopen-devices: {self.name}: a SYNC of {len(data)} byte(s), 0x1019 = {overflow}: EMCY 0x8240", flush=True)
                self.node.emcy.send(*EMCY_SYNC_LENGTH, bytes([len(data), 0, 0, 0, 0]))
            return
        self.sync_length_told = False
        if not self.started:
            return
        self.syncs += 1
        recorded = None
        if self.recording is not None:
            recorded = self.cycles[self.syncs - 1] if self.syncs <= len(self.cycles) else {}
        for m in self.tpdos:
            if recorded is not None:
                # The recorded device's SYNCs (every one, every 10th).
                if m.cob_id not in recorded:
                    continue
                self.replay(m, recorded[m.cob_id])
            elif not (1 <= m.trans_type <= 240 and self.syncs % m.trans_type == 0):
                continue
            for var in m.map:
                var.set_data(self.node.get_data(var.index, var.subindex)[:var.length // 8])
            m.transmit()

    def replay(self, m, data):
        """A recorded TPDO's values into the mapped objects (a drive's
        statusword stays its own)."""
        at = 0
        for var in m.map:
            size = var.length // 8
            if (var.index, var.subindex) != (0x6041, 0):
                self.node.set_data(var.index, var.subindex, bytes(data[at:at + size]))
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
    ap.add_argument("--rated", action="append", default=[], metavar="NAME:MNM",
                    help="a drive's rated torque 0x6076 (mN m), not its file's")
    ap.add_argument("--transition-s", type=float, default=0.05,
                    help="how long a drive takes to show each CiA 402 transition (s)")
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
    rated = pairs("rated", args.rated, lambda v: int(v, 0))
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
                      aborts=aborts.get(d["name"], []), recording=recording,
                      transition_s=args.transition_s if d.get("profile") == "cst-drive" else 0.0,
                      rated=(rated.get(d["name"]) or [None])[-1])
               for d in bus["device"] if d["name"] not in args.skip]
    for d in devices:
        for code in products.get(d.name, []):
            d.product = code
        d.power_on()
    unknown = (set(faults) | set(delays) | set(products) | set(aborts) | set(rated)) - {d.name for d in devices}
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
