//! A device's side of the bus (the simulated devices; CANopenNode's shape):
//! an object dictionary from the device's description, NMT states with the
//! boot-up message, a heartbeat producer (0x1017), an expedited SDO server
//! with CiA 301's aborts, PDO mapping written over SDO the way CiA 301 has
//! it done (disable the PDO, clear the count, write the entries, set the
//! count, enable), receive PDOs written into the dictionary and synchronous
//! transmit PDOs on SYNC. Sans-I/O: frames and time in, frames and events
//! out. What the device does with its objects (a drive's torque, its
//! state machine) is the caller's.
//!
//! It is as strict as CANopenNode (`301/CO_SYNC.c`, `301/CO_PDO.c`), so
//! the master is tested against what a strict device refuses: a SYNC
//! whose length is not what 0x1019 says is dropped with EMCY 0x8240;
//! 0x1019 takes 0 or 2..=240, and only while 0x1006 is 0; a PDO's COB-ID
//! keeps bits 11..=29 clear, avoids CiA 301's reserved ids, changes its
//! CAN id only while disabled and is enabled only with something mapped;
//! a mapping changes only while its PDO is disabled, its entries only
//! while its count is 0, each entry an existing, mappable object of at
//! least its length, whole bytes, within 8 bytes in all.

use crate::eds::{Access, DataType, Device};
use crate::emcy::Emergency;
use crate::nmt::{self, State};
use crate::pdo::{COB_ID_INVALID, Field, Pdo, layout, restricted_can_id};
use crate::sdo::Object;
use crate::{CanFrame, NodeId, cob};
use std::collections::BTreeMap;

/// One object's value and what the description says of it.
#[derive(Debug, Clone, PartialEq)]
struct Value {
    data_type: DataType,
    access: Access,
    mappable: bool,
    value: i64,
    default: i64,
}

/// What a frame did to the device, for its application.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// An NMT command for it (after the device has applied it).
    Nmt(nmt::Command),
    /// A SYNC (its counter, if the producer sends one); transmit PDOs follow
    /// from [`Slave::sync_frames`] once the application has updated its objects.
    Sync { counter: Option<u8> },
    /// Receive PDO `n` arrived and its objects were written.
    Rpdo(u16),
    /// An SDO download wrote this object.
    Written(Object),
}

/// CiA 301 abort codes the server gives.
pub mod abort {
    pub const COMMAND_UNKNOWN: u32 = 0x0504_0001;
    pub const UNSUPPORTED_ACCESS: u32 = 0x0601_0000;
    pub const WRITE_ONLY: u32 = 0x0601_0001;
    pub const READ_ONLY: u32 = 0x0601_0002;
    pub const NO_OBJECT: u32 = 0x0602_0000;
    pub const NOT_MAPPABLE: u32 = 0x0604_0041;
    pub const PDO_TOO_LONG: u32 = 0x0604_0042;
    pub const LENGTH_MISMATCH: u32 = 0x0607_0010;
    pub const NO_SUB: u32 = 0x0609_0011;
    pub const INVALID_VALUE: u32 = 0x0609_0030;
    /// Data cannot be transferred because of the device's present state.
    pub const DEVICE_STATE: u32 = 0x0800_0022;
}

/// The EMCY error code of a SYNC of the wrong length (CiA 301 Table 21).
pub const EMCY_SYNC_LENGTH: u16 = 0x8240;

#[derive(Debug, Clone)]
pub struct Slave {
    node: NodeId,
    objects: BTreeMap<Object, Value>,
    /// `None` before boot-up (initialising) and while powered off.
    state: Option<State>,
    next_heartbeat_s: Option<f64>,
    rpdos: Vec<Pdo>,
    tpdos: Vec<Pdo>,
    syncs: u32,
    /// Values accepted for an object (a drive's modes), where restricted.
    allowed: BTreeMap<Object, Vec<i64>>,
    /// A download to this object is answered with this abort (fault injection).
    refusals: BTreeMap<Object, u32>,
    /// A SYNC of the wrong length was told (EMCY) and no right one since.
    sync_length_told: bool,
}

fn bytes_of(t: DataType) -> Option<usize> {
    t.bits().map(|b| (b / 8) as usize)
}

fn sign_extend(raw: u64, t: DataType) -> i64 {
    let bits = t.bits().unwrap_or(64);
    if t.signed() && bits < 64 && (raw >> (bits - 1)) & 1 == 1 {
        (raw | u64::MAX << bits) as i64
    } else {
        raw as i64
    }
}

impl Slave {
    /// The device `description` as node `node`, not yet booted.
    pub fn new(description: &Device, node: NodeId) -> Self {
        let objects = description
            .objects()
            .filter(|(_, e)| e.data_type.bits().is_some())
            .map(|(o, e)| {
                let v = e.default.unwrap_or(0);
                (
                    *o,
                    Value {
                        data_type: e.data_type,
                        access: e.access,
                        mappable: e.pdo_mappable,
                        value: v,
                        default: v,
                    },
                )
            })
            .collect();
        let mut s = Self {
            node,
            objects,
            state: None,
            next_heartbeat_s: None,
            rpdos: Vec::new(),
            tpdos: Vec::new(),
            syncs: 0,
            allowed: BTreeMap::new(),
            refusals: BTreeMap::new(),
            sync_length_told: false,
        };
        s.rebuild_pdos();
        s
    }

    pub fn node(&self) -> NodeId {
        self.node
    }

    /// Its NMT state; `None` before it has booted.
    pub fn state(&self) -> Option<State> {
        self.state
    }

    pub fn get(&self, object: Object) -> Option<i64> {
        self.objects.get(&object).map(|v| v.value)
    }

    /// Set an object's value (the application's side: a reading, a state).
    pub fn set(&mut self, object: Object, value: i64) {
        if let Some(v) = self.objects.get_mut(&object) {
            v.value = value;
        }
    }

    /// Accept only `values` for `object` over SDO (others: abort 0x06090030).
    pub fn allow_only(&mut self, object: Object, values: &[i64]) {
        self.allowed.insert(object, values.to_vec());
    }

    /// Answer every download to `object` with abort `code` (a fault).
    pub fn refuse(&mut self, object: Object, code: u32) {
        self.refusals.insert(object, code);
    }

    /// Power on (or reset): the communication objects (0x1000..0x1FFF, all
    /// with `application` too) back to their defaults, the boot-up message
    /// sent, pre-operational; heartbeats from now, if 0x1017 says so.
    pub fn boot(&mut self, application: bool, now_s: f64, out: &mut dyn FnMut(CanFrame)) {
        for (o, v) in &mut self.objects {
            if application || (0x1000..0x2000).contains(&o.index) {
                v.value = v.default;
            }
        }
        self.rebuild_pdos();
        self.syncs = 0;
        self.state = Some(State::PreOperational);
        out(CanFrame::new(cob::heartbeat(self.node), &[0x00]));
        self.schedule_heartbeat(now_s);
    }

    fn heartbeat_period_s(&self) -> Option<f64> {
        let ms = self.get(Object {
            index: 0x1017,
            sub: 0,
        })?;
        (ms > 0).then_some(ms as f64 * 1e-3)
    }

    fn schedule_heartbeat(&mut self, now_s: f64) {
        self.next_heartbeat_s = self.heartbeat_period_s().map(|p| now_s + p);
    }

    /// The passing of time: the heartbeat when it is due.
    pub fn poll(&mut self, now_s: f64, out: &mut dyn FnMut(CanFrame)) {
        let (Some(state), Some(due)) = (self.state, self.next_heartbeat_s) else {
            return;
        };
        if now_s + 1e-9 < due {
            return;
        }
        let byte = match state {
            State::BootUp => 0x00,
            State::Stopped => 0x04,
            State::Operational => 0x05,
            State::PreOperational => 0x7F,
        };
        out(CanFrame::new(cob::heartbeat(self.node), &[byte]));
        let period = self.heartbeat_period_s().unwrap_or(f64::INFINITY);
        // On its own grid, not drifting by the poll's lateness.
        let mut next = due + period;
        if next <= now_s {
            next = now_s + period;
        }
        self.next_heartbeat_s = Some(next);
    }

    /// A frame from the bus: what it did, and any answer through `out`.
    pub fn on_frame(
        &mut self,
        f: &CanFrame,
        now_s: f64,
        out: &mut dyn FnMut(CanFrame),
    ) -> Option<Event> {
        let state = self.state?;
        let p = f.payload();
        if f.id == cob::NMT {
            return self.on_nmt(p, now_s, out);
        }
        if f.id == cob::SYNC {
            if state == State::Stopped {
                return None;
            }
            // A counter exactly where 0x1019 asks for one (CO_SYNC.c).
            let overflow = self.get(o(0x1019, 0)).unwrap_or(0);
            let expected = usize::from(overflow != 0);
            if p.len() != expected {
                if !self.sync_length_told {
                    self.sync_length_told = true;
                    let mut vendor = [0u8; 5];
                    vendor[0] = p.len() as u8;
                    out(Emergency {
                        node: self.node,
                        code: EMCY_SYNC_LENGTH,
                        // Generic and communication error.
                        register: 0x11,
                        vendor,
                    }
                    .frame());
                }
                return None;
            }
            self.sync_length_told = false;
            if state != State::Operational {
                return None;
            }
            self.syncs = self.syncs.wrapping_add(1);
            return Some(Event::Sync {
                counter: p.first().copied(),
            });
        }
        if f.id == cob::sdo_rx(self.node) && state != State::Stopped {
            return self.on_sdo(p, now_s, out);
        }
        if state == State::Operational {
            for pdo in &self.rpdos {
                if pdo.matches(f) == Ok(true) {
                    let n = pdo.number;
                    let writes: Vec<(Object, i64)> = pdo
                        .fields
                        .iter()
                        .map(|x: &Field| (x.object, x.read(p)))
                        .collect();
                    for (o, v) in writes {
                        self.set(o, v);
                    }
                    return Some(Event::Rpdo(n));
                }
            }
        }
        None
    }

    fn on_nmt(&mut self, p: &[u8], now_s: f64, out: &mut dyn FnMut(CanFrame)) -> Option<Event> {
        if p.len() != 2 || (p[1] != 0 && p[1] != self.node.get()) {
            return None;
        }
        let command = match p[0] {
            0x01 => nmt::Command::Start,
            0x02 => nmt::Command::Stop,
            0x80 => nmt::Command::EnterPreOperational,
            0x81 => nmt::Command::ResetNode,
            0x82 => nmt::Command::ResetCommunication,
            _ => return None,
        };
        let new = match command {
            nmt::Command::Start => State::Operational,
            nmt::Command::Stop => State::Stopped,
            nmt::Command::EnterPreOperational => State::PreOperational,
            nmt::Command::ResetNode => {
                self.boot(true, now_s, out);
                return Some(Event::Nmt(command));
            }
            nmt::Command::ResetCommunication => {
                self.boot(false, now_s, out);
                return Some(Event::Nmt(command));
            }
        };
        let changed = self.state != Some(new);
        self.state = Some(new);
        // A new state is told at once (as CANopenNode does), the period
        // counting from it: the master need not wait a period to hear it.
        if changed && self.next_heartbeat_s.is_some() {
            self.next_heartbeat_s = Some(now_s);
            self.poll(now_s, out);
        }
        Some(Event::Nmt(command))
    }

    fn on_sdo(&mut self, p: &[u8], now_s: f64, out: &mut dyn FnMut(CanFrame)) -> Option<Event> {
        if p.len() != 8 {
            return None;
        }
        let object = Object {
            index: u16::from_le_bytes([p[1], p[2]]),
            sub: p[3],
        };
        let tx = cob::sdo_tx(self.node);
        let reply = |cs: u8, data: [u8; 4]| {
            let mut b = [0u8; 8];
            b[0] = cs;
            b[1..4].copy_from_slice(&p[1..4]);
            b[4..].copy_from_slice(&data);
            CanFrame::new(tx, &b)
        };
        let cs = p[0];
        let outcome = match cs >> 5 {
            2 => self.upload(object).map(|(len, data)| {
                let n = (4 - len) as u8;
                (reply(0x43 | (n << 2), data), None)
            }),
            1 if cs & 0x02 != 0 => {
                let len = if cs & 0x01 != 0 {
                    4 - usize::from((cs >> 2) & 0x03)
                } else {
                    4
                };
                self.download(object, &p[4..4 + len])
                    .map(|()| (reply(0x60, [0; 4]), Some(Event::Written(object))))
            }
            // The client's abort ends nothing here (expedited only).
            4 => return None,
            _ => Err(abort::COMMAND_UNKNOWN),
        };
        match outcome {
            Ok((frame, event)) => {
                out(frame);
                if object.index == 0x1017 && event.is_some() {
                    // A new producer time counts from now.
                    self.schedule_heartbeat(now_s);
                }
                event
            }
            Err(code) => {
                out(reply(0x80, code.to_le_bytes()));
                None
            }
        }
    }

    fn missing(&self, object: Object) -> u32 {
        if self.objects.keys().any(|o| o.index == object.index) {
            abort::NO_SUB
        } else {
            abort::NO_OBJECT
        }
    }

    fn upload(&self, object: Object) -> Result<(usize, [u8; 4]), u32> {
        let v = self
            .objects
            .get(&object)
            .ok_or_else(|| self.missing(object))?;
        if v.access == Access::WriteOnly {
            return Err(abort::WRITE_ONLY);
        }
        let len = bytes_of(v.data_type).filter(|&n| n <= 4);
        let Some(len) = len else {
            return Err(abort::UNSUPPORTED_ACCESS);
        };
        let mut data = [0u8; 4];
        data[..len].copy_from_slice(&v.value.to_le_bytes()[..len]);
        Ok((len, data))
    }

    fn download(&mut self, object: Object, data: &[u8]) -> Result<(), u32> {
        if let Some(code) = self.refusals.get(&object) {
            return Err(*code);
        }
        let v = self
            .objects
            .get(&object)
            .ok_or_else(|| self.missing(object))?;
        if matches!(v.access, Access::ReadOnly | Access::Const) {
            return Err(abort::READ_ONLY);
        }
        if bytes_of(v.data_type) != Some(data.len()) {
            return Err(abort::LENGTH_MISMATCH);
        }
        let mut raw = [0u8; 8];
        raw[..data.len()].copy_from_slice(data);
        let value = sign_extend(u64::from_le_bytes(raw), v.data_type);
        if let Some(values) = self.allowed.get(&object)
            && !values.contains(&value)
        {
            return Err(abort::INVALID_VALUE);
        }
        self.check_sync_write(object, value)?;
        self.check_cob_write(object, value)?;
        self.check_pdo_write(object, value)?;
        self.set(object, value);
        if matches!(object.index, 0x1400..=0x15FF | 0x1800..=0x19FF)
            || matches!(object.index, 0x1600..=0x17FF | 0x1A00..=0x1BFF) && object.sub == 0
        {
            self.rebuild_pdos();
        }
        Ok(())
    }

    /// The SYNC counter's overflow: 0 (no counter) or 2..=240, written
    /// only while no communication cycle period runs (CO_SYNC.c).
    fn check_sync_write(&self, object: Object, value: i64) -> Result<(), u32> {
        if object != o(0x1019, 0) {
            return Ok(());
        }
        if value == 1 || value > 240 {
            return Err(abort::INVALID_VALUE);
        }
        if self.get(o(0x1006, 0)).unwrap_or(0) != 0 {
            return Err(abort::DEVICE_STATE);
        }
        Ok(())
    }

    /// A PDO's COB-ID (sub 1 of 0x1400.., 0x1800..) as CO_PDO.c takes it.
    fn check_cob_write(&self, object: Object, value: i64) -> Result<(), u32> {
        let (transmit, number) = match object.index {
            i @ 0x1400..=0x15FF => (false, i - 0x1400 + 1),
            i @ 0x1800..=0x19FF => (true, i - 0x1800 + 1),
            _ => return Ok(()),
        };
        if object.sub != 1 {
            return Ok(());
        }
        let new = value as u32;
        let old = self.get(object).map_or(COB_ID_INVALID, |v| v as u32);
        let valid = |c: u32| c & COB_ID_INVALID == 0;
        if new & 0x3FFF_F800 != 0 {
            return Err(abort::INVALID_VALUE);
        }
        if valid(new) {
            let count = self
                .get(o(Pdo::mapping_index(transmit, number), 0))
                .unwrap_or(0);
            let moved = valid(old) && old & 0x7FF != new & 0x7FF;
            if restricted_can_id(new & 0x7FF) || moved || count == 0 {
                return Err(abort::INVALID_VALUE);
            }
        }
        Ok(())
    }

    /// CiA 301's rules for changing a PDO: its mapping only while it is
    /// disabled, entries only while the count is 0, a count only over
    /// entries that map existing, mappable objects within 8 bytes.
    fn check_pdo_write(&self, object: Object, value: i64) -> Result<(), u32> {
        let (transmit, number) = match object.index {
            i @ 0x1600..=0x17FF => (false, i - 0x1600 + 1),
            i @ 0x1A00..=0x1BFF => (true, i - 0x1A00 + 1),
            _ => return Ok(()),
        };
        let comm = Pdo::communication_index(transmit, number);
        let cob = self.get(Object {
            index: comm,
            sub: 1,
        });
        if cob.is_some_and(|c| c as u32 & COB_ID_INVALID == 0) {
            return Err(abort::UNSUPPORTED_ACCESS);
        }
        let count_now = self
            .get(Object {
                index: object.index,
                sub: 0,
            })
            .unwrap_or(0);
        if object.sub != 0 {
            if count_now != 0 {
                return Err(abort::UNSUPPORTED_ACCESS);
            }
            // Each entry is checked as it is written (CO_PDO.c's PDOconfigMap).
            return self.entry_bits(value as u32).map(|_| ());
        }
        if value > 64 {
            return Err(abort::PDO_TOO_LONG);
        }
        let mut bits = 0;
        for sub in 1..=value.clamp(0, 64) as u8 {
            let raw = self
                .get(Object {
                    index: object.index,
                    sub,
                })
                .ok_or(abort::PDO_TOO_LONG)? as u32;
            bits += self.entry_bits(raw)?;
        }
        if bits > 64 {
            return Err(abort::PDO_TOO_LONG);
        }
        if value > 0 && bits == 0 {
            return Err(abort::INVALID_VALUE);
        }
        Ok(())
    }

    /// A mapping entry's length, if it can be mapped: 0 (nothing), a dummy
    /// (a data type's index), or an existing, mappable object at most its
    /// length, in whole bytes.
    fn entry_bits(&self, raw: u32) -> Result<u32, u32> {
        let bits = raw & 0xFF;
        let mapped = Object {
            index: (raw >> 16) as u16,
            sub: (raw >> 8) as u8,
        };
        if bits > 64 {
            return Err(abort::PDO_TOO_LONG);
        }
        if mapped.index < 0x20 && mapped.sub == 0 {
            return Ok(bits);
        }
        let target = self
            .objects
            .get(&mapped)
            .ok_or_else(|| self.missing(mapped))?;
        let size = target.data_type.bits().unwrap_or(0);
        if !target.mappable || bits > size || !bits.is_multiple_of(8) {
            return Err(abort::NOT_MAPPABLE);
        }
        Ok(bits)
    }

    /// The PDOs as the dictionary now sets them up (valid ones only).
    fn rebuild_pdos(&mut self) {
        let mut rpdos = Vec::new();
        let mut tpdos = Vec::new();
        let mut numbers: Vec<(bool, u16)> = self
            .objects
            .keys()
            .filter_map(|o| match (o.index, o.sub) {
                (i @ 0x1400..=0x15FF, 1) => Some((false, i - 0x1400 + 1)),
                (i @ 0x1800..=0x19FF, 1) => Some((true, i - 0x1800 + 1)),
                _ => None,
            })
            .collect();
        numbers.sort_unstable();
        for (transmit, number) in numbers {
            {
                if let Some(p) = self.live_pdo(transmit, number) {
                    if transmit {
                        tpdos.push(p);
                    } else {
                        rpdos.push(p);
                    }
                }
            }
        }
        self.rpdos = rpdos;
        self.tpdos = tpdos;
    }

    fn live_pdo(&self, transmit: bool, number: u16) -> Option<Pdo> {
        let comm = Pdo::communication_index(transmit, number);
        let map = Pdo::mapping_index(transmit, number);
        let get = |index, sub| self.get(Object { index, sub });
        let cob = get(comm, 1)? as u32;
        if cob & COB_ID_INVALID != 0 {
            return None;
        }
        let count = get(map, 0)?;
        let mut entries = Vec::new();
        for sub in 1..=count.clamp(0, 64) as u8 {
            let raw = get(map, sub)? as u32;
            let o = Object {
                index: (raw >> 16) as u16,
                sub: (raw >> 8) as u8,
            };
            entries.push((o, raw & 0xFF));
        }
        let fields = layout(&entries, |o| {
            self.objects.get(&o).is_some_and(|v| v.data_type.signed())
        });
        let mapping = crate::eds::Mapping { entries };
        Some(Pdo {
            transmit,
            number,
            cob_id: cob & 0x7FF,
            cob_word: cob,
            valid: true,
            transmission_type: get(comm, 2).map_or(1, |v| v as u8),
            event_timer_ms: get(comm, 5).map_or(0, |v| v as u16),
            mapping,
            fields,
        })
    }

    /// The receive PDOs as now set up (the application checks their deadlines).
    pub fn rpdos(&self) -> &[Pdo] {
        &self.rpdos
    }

    /// After a SYNC: the synchronous transmit PDOs due (transmission type n:
    /// every n-th SYNC), from the objects' present values. Operational only.
    pub fn sync_frames(&self, out: &mut dyn FnMut(CanFrame)) {
        if self.state != Some(State::Operational) {
            return;
        }
        for pdo in &self.tpdos {
            let n = u32::from(pdo.transmission_type);
            if !(1..=240).contains(&n) || !self.syncs.is_multiple_of(n) {
                continue;
            }
            let mut values = [0i64; 8];
            for (slot, f) in values.iter_mut().zip(&pdo.fields) {
                *slot = self.get(f.object).unwrap_or(0);
            }
            out(pdo.pack(&values[..pdo.fields.len()]));
        }
    }
}

const fn o(index: u16, sub: u8) -> Object {
    Object { index, sub }
}

#[cfg(test)]
mod tests;
