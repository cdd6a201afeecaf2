//! Process data objects (CiA 301, 7.2.2): a PDO's communication parameter
//! (COB-ID, transmission type, event timer at 0x1400../0x1800..) and its
//! mapping (0x1600../0x1A00..) as a device description gives them, and the
//! packing of the mapped objects' values into a frame's bytes and back
//! (little-endian, in mapping order, signed types sign-extended).
//!
//! [`Field`]s are resolved once (at boot); packing and unpacking in the
//! cycle allocate nothing.

use crate::eds::{Device, EdsError, Mapping};
use crate::sdo::Object;
use crate::{CanFrame, NodeId};

/// The COB-ID's bit 31: the PDO is not valid (disabled).
pub const COB_ID_INVALID: u32 = 0x8000_0000;
/// Bit 30: no RTR allowed on this PDO (kept as the file ships it).
pub const COB_ID_NO_RTR: u32 = 0x4000_0000;
/// Bit 29: a 29-bit CAN id (the chair's bus has 11-bit ids only).
pub const COB_ID_EXTENDED: u32 = 0x2000_0000;
/// The bits an 11-bit COB-ID must leave clear (CANopenNode refuses a
/// COB-ID with any of them, 0x3FFFF800).
const COB_ID_BEYOND_11_BITS: u32 = 0x1FFF_F800;

/// Whether `id` is one CiA 301 reserves for other services (NMT, SDO,
/// heartbeat, LSS...), so no PDO may use it (CANopenNode's
/// `CO_IS_RESTRICTED_CAN_ID`).
pub fn restricted_can_id(id: u32) -> bool {
    id <= 0x7F
        || (0x101..=0x180).contains(&id)
        || (0x581..=0x5FF).contains(&id)
        || (0x601..=0x67F).contains(&id)
        || (0x6E0..=0x6FF).contains(&id)
        || id >= 0x701
}

/// Where one mapped object sits in a PDO's bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    pub object: Object,
    /// From the first byte's least significant bit.
    pub offset_bits: u32,
    pub bits: u32,
    pub signed: bool,
}

impl Field {
    /// The value in `data` (a PDO's payload, long enough).
    pub fn read(&self, data: &[u8]) -> i64 {
        let mut raw: u64 = 0;
        if let Some((first, bytes)) = self.whole_bytes() {
            // Mapped on byte boundaries (every profile's objects are):
            // the bytes themselves, little-endian.
            for (k, b) in data[first..first + bytes].iter().enumerate() {
                raw |= u64::from(*b) << (8 * k);
            }
        } else {
            for i in 0..self.bits {
                let at = self.offset_bits + i;
                let bit = (data[(at / 8) as usize] >> (at % 8)) & 1;
                raw |= u64::from(bit) << i;
            }
        }
        if self.signed && self.bits < 64 && raw >> (self.bits - 1) & 1 == 1 {
            raw |= u64::MAX << self.bits;
        }
        raw as i64
    }

    /// Put `value`'s low `bits` into `data`.
    pub fn write(&self, data: &mut [u8], value: i64) {
        let raw = value as u64;
        if let Some((first, bytes)) = self.whole_bytes() {
            for (k, b) in data[first..first + bytes].iter_mut().enumerate() {
                *b = (raw >> (8 * k)) as u8;
            }
            return;
        }
        for i in 0..self.bits {
            let at = self.offset_bits + i;
            let byte = &mut data[(at / 8) as usize];
            let mask = 1u8 << (at % 8);
            if raw >> i & 1 == 1 {
                *byte |= mask;
            } else {
                *byte &= !mask;
            }
        }
    }

    /// The field's first byte and its length in bytes, where it starts
    /// and ends on byte boundaries (at most 8 bytes).
    fn whole_bytes(&self) -> Option<(usize, usize)> {
        let aligned = self.offset_bits.is_multiple_of(8) && self.bits.is_multiple_of(8);
        (aligned && self.bits > 0 && self.bits <= 64)
            .then_some(((self.offset_bits / 8) as usize, (self.bits / 8) as usize))
    }

    /// Whether `value` fits the field's type.
    pub fn holds(&self, value: i64) -> bool {
        if self.bits >= 64 {
            return true;
        }
        if self.signed {
            let half = 1i64 << (self.bits - 1);
            (-half..half).contains(&value)
        } else {
            (0..1i64 << self.bits).contains(&value)
        }
    }
}

/// One PDO of a device: what its description says of it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pdo {
    /// Transmit (device to master) or receive.
    pub transmit: bool,
    /// 1..=512.
    pub number: u16,
    /// The CAN id its frames carry (the COB-ID's 11 bits): frames are
    /// matched on it.
    pub cob_id: u32,
    /// The COB-ID as configured, flag bits and all ([`COB_ID_INVALID`],
    /// [`COB_ID_NO_RTR`]): what the master writes back.
    pub cob_word: u32,
    /// Valid as configured (bit 31 clear) and mapping something: the
    /// master enables it; otherwise it is left disabled.
    pub valid: bool,
    /// 1..=240: synchronous, every n-th SYNC; 254/255 event-driven.
    pub transmission_type: u8,
    /// The event timer (ms, 0: none); on a receive PDO its deadline.
    pub event_timer_ms: u16,
    pub mapping: Mapping,
    pub fields: Vec<Field>,
}

impl Pdo {
    /// The communication parameter's index (0x1400.. receive, 0x1800.. transmit).
    pub fn communication_index(transmit: bool, number: u16) -> u16 {
        (if transmit { 0x1800 } else { 0x1400 }) + number.saturating_sub(1)
    }

    /// The mapping parameter's index (0x1600.. receive, 0x1A00.. transmit).
    pub fn mapping_index(transmit: bool, number: u16) -> u16 {
        (if transmit { 0x1A00 } else { 0x1600 }) + number.saturating_sub(1)
    }

    /// The numbers of the PDOs `device` describes (a mapping parameter or
    /// a communication parameter), receive or transmit, in order.
    pub fn numbers(device: &Device, transmit: bool) -> Vec<u16> {
        let bases = [
            Self::communication_index(transmit, 1),
            Self::mapping_index(transmit, 1),
        ];
        let mut n: Vec<u16> = device
            .objects()
            .filter_map(|(o, _)| {
                bases
                    .into_iter()
                    .find(|base| (*base..*base + 0x200).contains(&o.index))
                    .map(|base| o.index - base + 1)
            })
            .collect();
        n.sort_unstable();
        n.dedup();
        n
    }

    /// PDO `number` of `device` as it is configured (a DCF's values, else
    /// its defaults); `None` where it has no such PDO. A COB-ID not given
    /// is the predefined connection set's for `node` (PDOs 1..=4; others
    /// have none, so are disabled). Errors: a COB-ID the bus cannot carry
    /// (a 29-bit id, bits beyond the 11-bit id, an id CiA 301 reserves),
    /// a mapping that cannot be, both naming the object.
    pub fn of(
        device: &Device,
        node: NodeId,
        transmit: bool,
        number: u16,
    ) -> Result<Option<Self>, EdsError> {
        let Some(mapping) = device.mapping(transmit, number)? else {
            return Ok(None);
        };
        let index = Self::communication_index(transmit, number);
        let value = |sub| device.value(Object { index, sub });
        let kind = if transmit { "TPDO" } else { "RPDO" };
        let err = |what: String| EdsError {
            file: device.file.clone(),
            what: format!("{kind} {number} ({index:04X}sub1): {what}"),
        };
        let predefined = match (transmit, u8::try_from(number)) {
            (true, Ok(n @ 1..=4)) => Some(crate::cob::tpdo(n, node)),
            (false, Ok(n @ 1..=4)) => Some(crate::cob::rpdo(n, node)),
            _ => None,
        };
        let cob_word = match (value(1), predefined) {
            (Some(v), _) => v as u32,
            (None, Some(id)) => id,
            (None, None) => COB_ID_INVALID,
        };
        let cob_id = cob_word & 0x7FF;
        let configured_valid = cob_word & COB_ID_INVALID == 0;
        if cob_word & COB_ID_EXTENDED != 0 {
            return Err(err(format!(
                "COB-ID 0x{cob_word:08X} is a 29-bit id; the bus has 11-bit ids"
            )));
        }
        if cob_word & COB_ID_BEYOND_11_BITS != 0 {
            return Err(err(format!(
                "COB-ID 0x{cob_word:08X} has bits set beyond the 11-bit id"
            )));
        }
        if configured_valid && restricted_can_id(cob_id) {
            return Err(err(format!(
                "COB-ID 0x{cob_word:08X}: CAN id 0x{cob_id:03X} is reserved by CiA 301"
            )));
        }
        let transmission_type = value(2).map_or(1, |v| v as u8);
        let event_timer_ms = value(5).map_or(0, |v| v as u16);
        let fields = fields(device, &mapping);
        Ok(Some(Self {
            transmit,
            number,
            cob_id,
            cob_word,
            valid: configured_valid && !mapping.entries.is_empty(),
            transmission_type,
            event_timer_ms,
            mapping,
            fields,
        }))
    }

    /// The COB-ID to write with the valid bit set as `valid` says, the
    /// other flag bits as configured.
    pub fn cob_word_valid(&self, valid: bool) -> u32 {
        if valid {
            self.cob_word & !COB_ID_INVALID
        } else {
            self.cob_word | COB_ID_INVALID
        }
    }

    /// Its frame's data length: the mapping's bits in whole bytes.
    pub fn dlc(&self) -> u8 {
        self.mapping.bits().div_ceil(8) as u8
    }

    /// The field that carries `object`, if mapped.
    pub fn field(&self, object: Object) -> Option<&Field> {
        self.fields.iter().find(|f| f.object == object)
    }

    /// A frame of this PDO with `values` (in mapping order, as many as fields).
    pub fn pack(&self, values: &[i64]) -> CanFrame {
        let mut data = [0u8; 8];
        for (f, v) in self.fields.iter().zip(values) {
            f.write(&mut data, *v);
        }
        CanFrame::new(self.cob_id, &data[..usize::from(self.dlc())])
    }

    /// Whether `frame` is this PDO: its COB-ID and its length (a PDO of
    /// another length is an error the caller counts, CiA 301 EMCY 0x8210).
    pub fn matches(&self, frame: &CanFrame) -> Result<bool, PdoLengthError> {
        if frame.id != self.cob_id {
            return Ok(false);
        }
        if frame.dlc != self.dlc() {
            return Err(PdoLengthError {
                cob_id: self.cob_id,
                expected: self.dlc(),
                got: frame.dlc,
            });
        }
        Ok(true)
    }
}

/// A frame on a PDO's COB-ID of the wrong length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PdoLengthError {
    pub cob_id: u32,
    pub expected: u8,
    pub got: u8,
}

impl std::fmt::Display for PdoLengthError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "PDO 0x{:03X}: {} bytes, its mapping has {}",
            self.cob_id, self.got, self.expected
        )
    }
}

/// The fields of `mapping` in `device` (entries checked by [`Device::mapping`]).
pub fn fields(device: &Device, mapping: &Mapping) -> Vec<Field> {
    layout(&mapping.entries, |o| {
        device.entry(o).is_some_and(|e| e.data_type.signed())
    })
}

/// The fields of mapping `entries` (object, bits) laid end to end;
/// `signed` tells an object's type.
pub fn layout(entries: &[(Object, u32)], signed: impl Fn(Object) -> bool) -> Vec<Field> {
    let mut offset_bits = 0;
    entries
        .iter()
        .map(|&(object, bits)| {
            let f = Field {
                object,
                offset_bits,
                bits,
                signed: signed(object),
            };
            offset_bits += bits;
            f
        })
        .collect()
}

/// The mapping entry value for `object` of `bits` (index << 16 | sub << 8 | bits).
pub fn mapping_entry(object: Object, bits: u32) -> u32 {
    u32::from(object.index) << 16 | u32::from(object.sub) << 8 | bits
}

#[cfg(test)]
mod tests {
    use super::*;

    fn o(index: u16, sub: u8) -> Object {
        Object { index, sub }
    }

    fn drive(node: u8) -> Device {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../config/canopen/hub-drive.eds");
        let text = std::fs::read_to_string(path).unwrap();
        Device::parse("hub-drive.eds", &text, NodeId::new(node).unwrap()).unwrap()
    }

    use proptest::strategy::Strategy as _;

    proptest::proptest! {
        /// Byte-aligned fields are read and written a byte at a time: the
        /// same bits as bit by bit, the bytes around them untouched.
        #[test]
        fn fields_read_and_write_the_same_bits_as_bit_by_bit(
            offset_bits in proptest::prop_oneof![0u32..64, (0u32..8).prop_map(|b| 8 * b)],
            bits in proptest::prop_oneof![1u32..=64, (1u32..=8).prop_map(|b| 8 * b)],
            signed: bool,
            value: i64, data: [u8; 8],
        ) {
            proptest::prop_assume!(offset_bits + bits <= 64);
            let f = Field { object: o(0x6000, 1), offset_bits, bits, signed };
            let mut fast = data;
            f.write(&mut fast, value);
            let mut slow = data;
            let raw = value as u64;
            for i in 0..bits {
                let at = offset_bits + i;
                let mask = 1u8 << (at % 8);
                if raw >> i & 1 == 1 { slow[(at / 8) as usize] |= mask } else { slow[(at / 8) as usize] &= !mask }
            }
            proptest::prop_assert_eq!(fast, slow);
            let mut want: u64 = 0;
            for i in 0..bits {
                let at = offset_bits + i;
                want |= u64::from((data[(at / 8) as usize] >> (at % 8)) & 1) << i;
            }
            if signed && bits < 64 && want >> (bits - 1) & 1 == 1 {
                want |= u64::MAX << bits;
            }
            proptest::prop_assert_eq!(f.read(&data), want as i64);
        }
    }

    #[test]
    fn a_drives_status_pdo_packs_and_unpacks_statusword_torque_and_position() {
        let d = drive(1);
        let node = NodeId::new(1).unwrap();
        let p = Pdo::of(&d, node, true, 1).unwrap().unwrap();
        assert_eq!((p.cob_id, p.dlc(), p.transmission_type), (0x181, 8, 1));
        let values = [0x0027, -1234, -70_000];
        let f = p.pack(&values);
        assert_eq!(
            f.payload(),
            &[0x27, 0x00, 0x2E, 0xFB, 0x90, 0xEE, 0xFE, 0xFF],
            "little-endian in mapping order"
        );
        assert_eq!(p.matches(&f), Ok(true));
        let got: Vec<i64> = p.fields.iter().map(|x| x.read(f.payload())).collect();
        assert_eq!(got, values);
        let sw = p.field(o(0x6041, 0)).unwrap();
        assert!(!sw.signed, "the statusword is UNSIGNED16");
        assert_eq!(sw.read(&[0xFF, 0xFF]), 0xFFFF);
        // The same COB-ID with another length is this PDO, wrong.
        let short = CanFrame::new(0x181, &[0x27, 0]);
        assert_eq!(
            p.matches(&short),
            Err(PdoLengthError {
                cob_id: 0x181,
                expected: 8,
                got: 2
            })
        );
        assert_eq!(p.matches(&CanFrame::new(0x182, &[0; 8])), Ok(false));
    }

    #[test]
    fn a_drives_command_pdo_has_its_deadline_and_fields_know_their_range() {
        let d = drive(2);
        let p = Pdo::of(&d, NodeId::new(2).unwrap(), false, 1)
            .unwrap()
            .unwrap();
        assert_eq!((p.cob_id, p.dlc(), p.event_timer_ms), (0x202, 4, 50));
        let torque = p.field(o(0x6071, 0)).unwrap();
        assert!(torque.holds(-32768) && torque.holds(32767));
        assert!(!torque.holds(32768) && !torque.holds(-32769));
        let cw = p.field(o(0x6040, 0)).unwrap();
        assert!(cw.holds(0xFFFF) && !cw.holds(-1));
        assert_eq!(
            mapping_entry(o(0x6071, 0), 16),
            0x6071_0010,
            "as 0x1600 sub 2 holds it"
        );
        assert!(
            Pdo::of(&d, NodeId::new(2).unwrap(), false, 2)
                .unwrap()
                .is_none()
        );
    }
}
