//! The master's boot of its devices (CiA 301 with CiA 302's order), sans-I/O:
//! every node is reset (NMT reset communication) and its boot-up awaited,
//! then over SDO its identity checked against its description (device type
//! 0x1000, vendor and product 0x1018, where the file gives them), its
//! heartbeat set (0x1017), its SYNC counter overflow (0x1019, the bus's,
//! where it has the object), a DCF's values written (`ParameterValue` of
//! every writable object), its PDOs mapped as configured (disabled, count
//! cleared, entries, count, transmission type, event timer, enabled; a PDO
//! shipped disabled, mapping nothing or unusable is left disabled), its
//! profile's settings written and read back (a drive's mode, target torque
//! 0, its state machine to Operation enabled, each transition awaited on
//! the statusword until a deadline), its scaling objects read (what the
//! device says, not its file, is what the chair computes with), and it is
//! started (NMT start) and heard operational. Nodes boot side by side,
//! each on its own SDO channel; the first failure of a node ends its boot
//! with an error naming it and the object.

mod operation;
mod profile;
pub use operation::{Heard, Master, NodeEvent, REBOOT_RETRY_FIRST_S, REBOOT_RETRY_MAX_S};
pub use profile::{cst_drive_profile, read_profile};

use crate::eds::Device;
use crate::heartbeat::{self, Consumer};
use crate::nmt::{self, State};
use crate::pdo::{COB_ID_INVALID, Pdo, mapping_entry};
use crate::sdo::{Client, Done, Object, SdoError};
use crate::{CanFrame, NodeId, cia402};
use std::collections::BTreeMap;

/// What is checked in a value read back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expect {
    Equals(i64),
    /// A CiA 402 statusword showing this state.
    Drive(cia402::State),
}

impl Expect {
    fn holds(self, value: i64) -> bool {
        match self {
            Self::Equals(v) => v == value,
            Self::Drive(s) => cia402::State::from_statusword(value as u16) == Some(s),
        }
    }
}

impl std::fmt::Display for Expect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Equals(v) => write!(f, "0x{v:X}"),
            Self::Drive(s) => write!(f, "a statusword of {s:?}"),
        }
    }
}

/// One step of a node's boot.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// Its boot-up message (after the reset the master sent at the start).
    AwaitBootUp,
    /// Read `object` and check it.
    Check {
        object: Object,
        expect: Expect,
        what: String,
    },
    /// Write `value` to `object` in `bytes` bytes.
    Write {
        object: Object,
        value: i64,
        bytes: usize,
    },
    /// Read `object` until it holds `expect`, every [`AWAIT_POLL_S`], for
    /// at most `within_s` (a drive's state machine takes its time).
    Await {
        object: Object,
        expect: Expect,
        what: String,
        within_s: f64,
    },
    /// Read `object` and keep what the device says (its scaling): the
    /// node's report carries it, and the chair computes with it.
    Read { object: Object, what: String },
    /// NMT start, then its heartbeat's word that it is operational.
    Start,
}

/// How often an awaited object is read again.
pub const AWAIT_POLL_S: f64 = 0.01;

/// How long a CiA 402 transition is awaited. CiA 402 sets no bound; 0.5 s
/// is an assumption: ten times the 50 ms the strict simulated drives take.
pub const DRIVE_TRANSITION_S: f64 = 0.5;

/// What the master expects of a node and sets up at its boot.
#[derive(Debug, Clone)]
pub struct NodeConfig {
    /// The chair's name for it (`drive_left`), in errors.
    pub name: String,
    pub node: NodeId,
    pub device: Device,
    /// Its producer heartbeat time (ms), written to 0x1017.
    pub heartbeat_ms: u16,
    /// The SYNC counter's overflow written to 0x1019 (the bus's; 0: SYNCs
    /// without a counter), where the device has the object.
    pub sync_counter_overflow: u8,
    /// Profile steps after the PDOs and before the start.
    pub profile: Vec<Step>,
}

const fn o(index: u16, sub: u8) -> Object {
    Object { index, sub }
}

/// Why a node's boot failed.
#[derive(Debug, Clone, PartialEq)]
pub struct BootError {
    pub name: String,
    pub node: NodeId,
    pub object: Option<Object>,
    pub what: String,
}

/// The objects a DCF sets that the master writes in its own steps (the
/// PDOs, the heartbeat, the SYNC counter), or that no device takes.
fn written_elsewhere(object: Object) -> bool {
    matches!(object.index, 0x1017 | 0x1019 | 0x1400..=0x1BFF)
}

impl std::fmt::Display for BootError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({})", self.name, self.node)?;
        if let Some(o) = self.object {
            write!(f, ", object {o}")?;
        }
        write!(f, ": {}", self.what)
    }
}

impl std::error::Error for BootError {}

/// The steps that boot `cfg`'s node, in order.
pub fn steps(cfg: &NodeConfig) -> Vec<Step> {
    let d = &cfg.device;
    let mut s = vec![Step::AwaitBootUp];
    let identity = |object: Object, what: &str| -> Option<Step> {
        d.entry(object)
            .and_then(|e| e.default)
            .map(|v| Step::Check {
                object,
                expect: Expect::Equals(v),
                what: format!("{what} ({})", d.file),
            })
    };
    s.extend(identity(o(0x1000, 0), "device type"));
    for (sub, id, what) in [
        (1, d.vendor_id, "vendor id"),
        (2, d.product_code, "product code"),
    ] {
        if let Some(v) = id {
            s.push(Step::Check {
                object: o(0x1018, sub),
                expect: Expect::Equals(i64::from(v)),
                what: format!("{what} ({})", d.file),
            });
        }
    }
    s.push(Step::Write {
        object: o(0x1017, 0),
        value: i64::from(cfg.heartbeat_ms),
        bytes: 2,
    });
    if d.entry(o(0x1019, 0)).is_some() {
        s.push(Step::Write {
            object: o(0x1019, 0),
            value: i64::from(cfg.sync_counter_overflow),
            bytes: 1,
        });
    }
    // A DCF's values (python-canopen's `load_configuration`: every
    // writable object with a value; the PDOs in their own steps).
    for (object, e) in d.objects() {
        if let (Some(v), true, false) = (
            e.parameter_value,
            e.access.writable(),
            written_elsewhere(*object),
        ) {
            s.push(Step::Write {
                object: *object,
                value: v,
                bytes: e.data_type.bits().map_or(4, |b| b.div_ceil(8) as usize),
            });
        }
    }
    for transmit in [false, true] {
        for n in Pdo::numbers(d, transmit) {
            s.extend(pdo_steps(d, cfg.node, transmit, n));
        }
    }
    s.extend(cfg.profile.iter().cloned());
    s.push(Step::Start);
    s
}

/// CiA 301's order for (re)mapping PDO `n`: disabled, its count cleared,
/// its entries, its count, its transmission type and event timer, enabled.
/// One configured disabled, mapping nothing, or that cannot be used (its
/// description's error) is only disabled: a strict device refuses to
/// enable an empty PDO, and a PDO nobody reads must not load the bus.
fn pdo_steps(d: &Device, node: NodeId, transmit: bool, n: u16) -> Vec<Step> {
    let comm = Pdo::communication_index(transmit, n);
    let write = |object, value: i64, bytes| Step::Write {
        object,
        value,
        bytes,
    };
    let p = match Pdo::of(d, node, transmit, n) {
        Ok(Some(p)) if p.valid => p,
        _ => {
            // What the device holds after its reset, disabled (a strict
            // device refuses a new CAN id while valid, not a disabling).
            return match d.entry(o(comm, 1)).and_then(|e| e.default) {
                Some(held) if held as u32 & COB_ID_INVALID == 0 => {
                    let held = held as u32 & (0x7FF | crate::pdo::COB_ID_NO_RTR);
                    vec![write(o(comm, 1), i64::from(held | COB_ID_INVALID), 4)]
                }
                _ => Vec::new(),
            };
        }
    };
    let map = Pdo::mapping_index(p.transmit, p.number);
    let mut s = vec![
        write(o(comm, 1), i64::from(p.cob_word_valid(false)), 4),
        write(o(map, 0), 0, 1),
    ];
    for (i, &(object, bits)) in p.mapping.entries.iter().enumerate() {
        s.push(write(
            o(map, i as u8 + 1),
            i64::from(mapping_entry(object, bits)),
            4,
        ));
    }
    s.push(write(o(map, 0), p.mapping.entries.len() as i64, 1));
    s.push(write(o(comm, 2), i64::from(p.transmission_type), 1));
    if d.entry(o(comm, 5)).is_some() {
        s.push(write(o(comm, 5), i64::from(p.event_timer_ms), 2));
    }
    s.push(write(o(comm, 1), i64::from(p.cob_word_valid(true)), 4));
    s
}

#[derive(Debug, Clone)]
struct NodeBoot {
    cfg: NodeConfig,
    steps: Vec<Step>,
    at: usize,
    /// When the present step began (its request sent).
    since_s: f64,
    sdo: Client,
    heartbeat: Consumer,
    outcome: Option<Result<f64, BootError>>,
    reboots: u32,
    /// An awaited object's next read (none in flight until then).
    read_again_s: Option<f64>,
    /// What [`Step::Read`] read.
    read: BTreeMap<Object, i64>,
}

/// Boot-ups during its configuration after which a node is given up.
const MAX_REBOOTS: u32 = 3;

/// Timeouts of the boot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BootTimes {
    /// How long a node's boot-up message is awaited after the reset.
    pub boot_up_s: f64,
    /// How long an SDO answer is awaited.
    pub sdo_s: f64,
    /// How long the word that it is operational is awaited after NMT start.
    pub start_s: f64,
}

/// A node's boot as it ended.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeReport {
    pub name: String,
    pub node: NodeId,
    /// From the reset to its start (s), or why it did not boot.
    pub outcome: Result<f64, BootError>,
    /// The scaling objects read at its boot, as the device holds them.
    pub read: BTreeMap<Object, i64>,
}

/// The boot of every node.
#[derive(Debug, Clone)]
pub struct Boot {
    nodes: Vec<NodeBoot>,
    times: BootTimes,
    started_s: f64,
}

impl Boot {
    /// Begin at `now_s`: every node reset (one NMT reset communication to all).
    pub fn new(
        configs: Vec<NodeConfig>,
        times: BootTimes,
        now_s: f64,
        out: &mut dyn FnMut(CanFrame),
    ) -> Self {
        out(nmt::command(nmt::Command::ResetCommunication, None));
        Self::after_reset(configs, times, now_s)
    }

    /// Boot one node again while the others run (it restarted and lost its
    /// configuration): its communication reset (NMT addressed to it alone),
    /// then its whole boot.
    pub fn node(
        cfg: NodeConfig,
        times: BootTimes,
        now_s: f64,
        out: &mut dyn FnMut(CanFrame),
    ) -> Self {
        out(nmt::command(
            nmt::Command::ResetCommunication,
            Some(cfg.node),
        ));
        Self::after_reset(vec![cfg], times, now_s)
    }

    fn after_reset(configs: Vec<NodeConfig>, times: BootTimes, now_s: f64) -> Self {
        let nodes = configs
            .into_iter()
            .map(|cfg| NodeBoot {
                steps: steps(&cfg),
                at: 0,
                since_s: now_s,
                sdo: Client::new(cfg.node, times.sdo_s),
                // Only its boot-up and state are read here; losing it is
                // the cyclic watch's (its consumer time is not polled).
                heartbeat: Consumer::new(cfg.node, f64::INFINITY),
                outcome: None,
                reboots: 0,
                read_again_s: None,
                read: BTreeMap::new(),
                cfg,
            })
            .collect();
        Self {
            nodes,
            times,
            started_s: now_s,
        }
    }

    /// Whether every node's boot has ended (started or failed).
    pub fn finished(&self) -> bool {
        self.nodes.iter().all(|n| n.outcome.is_some())
    }

    /// Each node's outcome, once [`Self::finished`].
    pub fn reports(&self) -> Vec<NodeReport> {
        self.nodes
            .iter()
            .map(|n| NodeReport {
                name: n.cfg.name.clone(),
                node: n.cfg.node,
                outcome: n
                    .outcome
                    .clone()
                    .unwrap_or_else(|| Err(n.error(None, "boot not finished".into()))),
                read: n.read.clone(),
            })
            .collect()
    }

    /// The first failure, if any node failed.
    pub fn first_error(&self) -> Option<BootError> {
        self.nodes
            .iter()
            .find_map(|n| n.outcome.clone().and_then(Result::err))
    }

    /// A frame from the bus.
    pub fn on_frame(&mut self, f: &CanFrame, now_s: f64, out: &mut dyn FnMut(CanFrame)) {
        let started = self.started_s;
        for n in &mut self.nodes {
            n.on_frame(f, now_s, started, out);
        }
    }

    /// The passing of time: timeouts.
    pub fn poll(&mut self, now_s: f64, out: &mut dyn FnMut(CanFrame)) {
        let times = self.times;
        for n in &mut self.nodes {
            n.poll(now_s, &times, out);
        }
    }
}

impl NodeBoot {
    fn error(&self, object: Option<Object>, what: String) -> BootError {
        BootError {
            name: self.cfg.name.clone(),
            node: self.cfg.node,
            object,
            what,
        }
    }

    fn fail(&mut self, object: Option<Object>, what: String) {
        self.outcome = Some(Err(self.error(object, what)));
    }

    /// Take the next step: send what it sends.
    fn advance(&mut self, now_s: f64, started_s: f64, out: &mut dyn FnMut(CanFrame)) {
        self.at += 1;
        self.since_s = now_s;
        self.read_again_s = None;
        let request = match self.steps.get(self.at) {
            None => {
                self.outcome = Some(Ok(now_s - started_s));
                return;
            }
            Some(Step::AwaitBootUp) => return,
            Some(
                Step::Check { object, .. } | Step::Await { object, .. } | Step::Read { object, .. },
            ) => self.sdo.upload(*object, now_s),
            Some(Step::Write {
                object,
                value,
                bytes,
            }) => {
                let data = value.to_le_bytes();
                self.sdo.download(*object, &data[..*bytes], now_s)
            }
            Some(Step::Start) => {
                out(nmt::command(nmt::Command::Start, Some(self.cfg.node)));
                return;
            }
        };
        match request {
            Ok(frame) => out(frame),
            Err(e) => self.fail(sdo_object(&e), sdo_what(&e)),
        }
    }

    fn on_frame(
        &mut self,
        f: &CanFrame,
        now_s: f64,
        started_s: f64,
        out: &mut dyn FnMut(CanFrame),
    ) {
        if self.outcome.is_some() {
            return;
        }
        if let Some(event) = self.heartbeat.on_frame(f, now_s) {
            match (self.steps.get(self.at), event) {
                (Some(Step::AwaitBootUp), heartbeat::Event::BootUp) => {
                    self.advance(now_s, started_s, out)
                }
                (Some(Step::Start), heartbeat::Event::State(State::Operational)) => {
                    self.advance(now_s, started_s, out)
                }
                (Some(Step::AwaitBootUp), _) => {}
                // Booted again (its own power-up crossing the master's
                // reset, or a reset of its own): configured from the start,
                // a few times at most.
                (_, heartbeat::Event::BootUp) => {
                    self.reboots += 1;
                    if self.reboots > MAX_REBOOTS {
                        self.fail(
                            None,
                            format!("rebooted {} times during its configuration", self.reboots),
                        );
                    } else {
                        self.sdo = Client::new(self.cfg.node, self.sdo.timeout_s());
                        self.read.clear();
                        self.at = 0;
                        self.advance(now_s, started_s, out);
                    }
                }
                _ => {}
            }
            return;
        }
        let Some((result, reply)) = self.sdo.on_frame(f) else {
            return;
        };
        if let Some(r) = reply {
            out(r);
        }
        match (result, self.steps.get(self.at).cloned()) {
            (Ok(Done::Uploaded { object, data }), Some(Step::Check { expect, what, .. })) => {
                let value = value_of(&data);
                if expect.holds(value) {
                    self.advance(now_s, started_s, out);
                } else {
                    self.fail(
                        Some(object),
                        format!("{what} is 0x{value:X}, expected {expect}"),
                    );
                }
            }
            (Ok(Done::Uploaded { data, .. }), Some(Step::Await { expect, .. })) => {
                if expect.holds(value_of(&data)) {
                    self.advance(now_s, started_s, out);
                } else {
                    // Not there yet: read again (poll tells the deadline).
                    self.read_again_s = Some(now_s + AWAIT_POLL_S);
                }
            }
            (Ok(Done::Uploaded { object, data }), Some(Step::Read { .. })) => {
                let signed = self
                    .cfg
                    .device
                    .entry(object)
                    .is_some_and(|e| e.data_type.signed());
                self.read.insert(object, signed_value_of(&data, signed));
                self.advance(now_s, started_s, out);
            }
            (Ok(Done::Downloaded { .. }), Some(Step::Write { .. })) => {
                self.advance(now_s, started_s, out)
            }
            (Ok(done), _) => {
                let object = match done {
                    Done::Uploaded { object, .. } | Done::Downloaded { object } => object,
                };
                self.fail(Some(object), "an SDO answer out of turn".into())
            }
            (Err(e), _) => self.fail(sdo_object(&e), sdo_what(&e)),
        }
    }

    fn poll(&mut self, now_s: f64, times: &BootTimes, out: &mut dyn FnMut(CanFrame)) {
        if self.outcome.is_some() {
            return;
        }
        if let Some((e, abort)) = self.sdo.poll(now_s) {
            out(abort);
            self.fail(sdo_object(&e), sdo_what(&e));
            return;
        }
        let waited = now_s - self.since_s;
        match self.steps.get(self.at).cloned() {
            Some(Step::Await {
                object,
                expect,
                what,
                within_s,
            }) if self.read_again_s.is_some_and(|t| now_s >= t) => {
                self.read_again_s = None;
                if waited > within_s {
                    self.fail(
                        Some(object),
                        format!("{what} not {expect} within {within_s:.2} s"),
                    );
                    return;
                }
                match self.sdo.upload(object, now_s) {
                    Ok(frame) => out(frame),
                    Err(e) => self.fail(sdo_object(&e), sdo_what(&e)),
                }
                return;
            }
            _ => {}
        }
        match self.steps.get(self.at) {
            Some(Step::AwaitBootUp) if waited > times.boot_up_s => self.fail(
                None,
                format!(
                    "no boot-up message within {:.1} s: missing or not powered",
                    times.boot_up_s
                ),
            ),
            Some(Step::Start) if waited > times.start_s => self.fail(
                None,
                format!(
                    "started, but no heartbeat saying operational within {:.1} s",
                    times.start_s
                ),
            ),
            _ => {}
        }
    }
}

fn sdo_object(e: &SdoError) -> Option<Object> {
    match e {
        SdoError::Abort { object, .. }
        | SdoError::Timeout { object, .. }
        | SdoError::Unexpected { object, .. }
        | SdoError::Refused { object, .. } => Some(*object),
    }
}

/// What went wrong, without the node and object the boot error names.
fn sdo_what(e: &SdoError) -> String {
    match e {
        SdoError::Abort { code, .. } => format!(
            "SDO abort 0x{code:08X} ({})",
            crate::sdo::abort_meaning(*code)
        ),
        SdoError::Timeout { .. } => "no SDO answer in time".into(),
        SdoError::Unexpected { what, .. } => format!("unexpected SDO answer: {what}"),
        SdoError::Refused { what, .. } => format!("SDO transfer refused: {what}"),
    }
}

/// An uploaded value, little-endian, unsigned.
fn value_of(data: &[u8]) -> i64 {
    let mut raw = [0u8; 8];
    raw[..data.len().min(8)].copy_from_slice(&data[..data.len().min(8)]);
    u64::from_le_bytes(raw) as i64
}

/// An uploaded value, sign-extended from its length where `signed`.
fn signed_value_of(data: &[u8], signed: bool) -> i64 {
    let v = value_of(data);
    let bits = (data.len().min(8) * 8) as u32;
    if signed && bits > 0 && bits < 64 && (v >> (bits - 1)) & 1 == 1 {
        v | (-1i64 << bits)
    } else {
        v
    }
}

#[cfg(test)]
pub(crate) mod bench;
#[cfg(test)]
mod tests;
