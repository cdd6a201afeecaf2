//! Device descriptions: the EDS (or DCF) file a vendor ships with a CANopen
//! device (CiA 306: INI sections per object, `[1018sub1]` per sub-object),
//! read into the identity, the objects with their types and access, and
//! the PDO mappings (0x1600.. receive, 0x1A00.. transmit), so the chair's
//! frame layout follows from the devices' own descriptions. Every problem
//! is an error naming the file's device, the object and what is wrong.

use crate::NodeId;
use crate::sdo::Object;
use std::collections::BTreeMap;

/// The CiA 301 data types an object may have (Table 44), each by its
/// index in the dictionary's data type area (0x0001..=0x001B). A type the
/// reader does not know (a vendor's complex type) is kept as a DOMAIN, as
/// python-canopen does: its bytes are the application's to read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataType {
    Boolean,
    Integer8,
    Integer16,
    Integer24,
    Integer32,
    Integer40,
    Integer48,
    Integer56,
    Integer64,
    Unsigned8,
    Unsigned16,
    Unsigned24,
    Unsigned32,
    Unsigned40,
    Unsigned48,
    Unsigned56,
    Unsigned64,
    Real32,
    Real64,
    VisibleString,
    OctetString,
    UnicodeString,
    TimeOfDay,
    TimeDifference,
    Domain,
}

impl DataType {
    /// The type of CiA 301 data type index `code`; `None` for any other.
    pub fn from_code(code: u32) -> Option<Self> {
        Some(match code {
            0x0001 => Self::Boolean,
            0x0002 => Self::Integer8,
            0x0003 => Self::Integer16,
            0x0004 => Self::Integer32,
            0x0005 => Self::Unsigned8,
            0x0006 => Self::Unsigned16,
            0x0007 => Self::Unsigned32,
            0x0008 => Self::Real32,
            0x0009 => Self::VisibleString,
            0x000A => Self::OctetString,
            0x000B => Self::UnicodeString,
            0x000C => Self::TimeOfDay,
            0x000D => Self::TimeDifference,
            0x000F => Self::Domain,
            0x0010 => Self::Integer24,
            0x0011 => Self::Real64,
            0x0012 => Self::Integer40,
            0x0013 => Self::Integer48,
            0x0014 => Self::Integer56,
            0x0015 => Self::Integer64,
            0x0016 => Self::Unsigned24,
            0x0018 => Self::Unsigned40,
            0x0019 => Self::Unsigned48,
            0x001A => Self::Unsigned56,
            0x001B => Self::Unsigned64,
            _ => return None,
        })
    }

    /// Its size (bits); `None` for strings and domains, whose length is
    /// the object's own.
    pub fn bits(self) -> Option<u32> {
        Some(match self {
            Self::Boolean | Self::Integer8 | Self::Unsigned8 => 8,
            Self::Integer16 | Self::Unsigned16 => 16,
            Self::Integer24 | Self::Unsigned24 => 24,
            Self::Integer32 | Self::Unsigned32 | Self::Real32 => 32,
            Self::Integer40 | Self::Unsigned40 => 40,
            Self::Integer48 | Self::Unsigned48 | Self::TimeOfDay | Self::TimeDifference => 48,
            Self::Integer56 | Self::Unsigned56 => 56,
            Self::Integer64 | Self::Unsigned64 | Self::Real64 => 64,
            Self::VisibleString | Self::OctetString | Self::UnicodeString | Self::Domain => {
                return None;
            }
        })
    }

    pub fn signed(self) -> bool {
        matches!(
            self,
            Self::Integer8
                | Self::Integer16
                | Self::Integer24
                | Self::Integer32
                | Self::Integer40
                | Self::Integer48
                | Self::Integer56
                | Self::Integer64
        )
    }

    /// An integer type (BOOLEAN included): its values are [`Entry::default`]s.
    pub fn integer(self) -> bool {
        self.signed()
            || matches!(
                self,
                Self::Boolean
                    | Self::Unsigned8
                    | Self::Unsigned16
                    | Self::Unsigned24
                    | Self::Unsigned32
                    | Self::Unsigned40
                    | Self::Unsigned48
                    | Self::Unsigned56
                    | Self::Unsigned64
            )
    }

    pub fn real(self) -> bool {
        matches!(self, Self::Real32 | Self::Real64)
    }
}

/// Who may read and write an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    ReadOnly,
    WriteOnly,
    ReadWrite,
    Const,
}

impl Access {
    pub fn writable(self) -> bool {
        matches!(self, Self::WriteOnly | Self::ReadWrite)
    }
}

/// One object (or sub-object) of the dictionary.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    pub name: String,
    pub data_type: DataType,
    pub access: Access,
    /// The default value of an integer type, `$NODEID` resolved; an
    /// UNSIGNED64 as its bit pattern.
    pub default: Option<i64>,
    /// The default value of a REAL32 or REAL64.
    pub default_real: Option<f64>,
    /// A DCF's `ParameterValue` (or a CompactSubObj's `[....Value]`): the
    /// value this device is configured with, integers as [`Self::default`].
    pub parameter_value: Option<i64>,
    /// What the master read from the device at its boot (its scaling).
    pub read: Option<i64>,
    pub pdo_mappable: bool,
}

impl Entry {
    /// What the device holds: as read at boot, else the DCF's value, else
    /// the default.
    pub fn value(&self) -> Option<i64> {
        self.read.or(self.parameter_value).or(self.default)
    }
}

/// The first of a PDO mapping's dummy entries' indexes: mapping a data
/// type's index (0x0001..=0x001B, sub 0) fills its bits with nothing
/// (CiA 301 7.4.8, `[DummyUsage]` in CiA 306).
pub const DUMMY_INDEXES: std::ops::RangeInclusive<u16> = 0x0001..=0x001B;

/// A PDO's mapping: the objects in the order they sit in its bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mapping {
    pub entries: Vec<(Object, u32)>,
}

impl Mapping {
    pub fn bits(&self) -> u32 {
        self.entries.iter().map(|(_, b)| b).sum()
    }
}

/// Whether a mapping entry of `object` is a dummy (fills bits, maps nothing).
pub fn is_dummy(object: Object) -> bool {
    object.sub == 0 && DUMMY_INDEXES.contains(&object.index)
}

/// A device as its EDS describes it.
#[derive(Debug, Clone)]
pub struct Device {
    /// The file's name for errors (`drive-left.eds`).
    pub file: String,
    pub vendor_name: String,
    pub product_name: String,
    /// 0x1018 sub 1 and 2: the identity object's values, else
    /// `[DeviceInfo]`'s numbers; `None` where the file says neither
    /// (nothing to check at boot).
    pub vendor_id: Option<u32>,
    pub product_code: Option<u32>,
    /// Where the file contradicts itself (its identity), for `chair eds`.
    pub notes: Vec<String>,
    objects: BTreeMap<Object, Entry>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EdsError {
    pub file: String,
    pub what: String,
}

impl std::fmt::Display for EdsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.file, self.what)
    }
}

impl std::error::Error for EdsError {}

/// An integer as CiA 306 writes it: decimal, `0x` hex, or octal with a
/// leading 0; `$NODEID+0x180` (or `0x180+$NODEID`) with the node's id.
/// Up to 64 bits: an UNSIGNED64 as its bit pattern.
fn integer(text: &str, node: NodeId) -> Option<i64> {
    wide(text, node).and_then(|v| {
        i64::try_from(v)
            .ok()
            .or_else(|| u64::try_from(v).ok().map(|u| u as i64))
    })
}

fn wide(text: &str, node: NodeId) -> Option<i128> {
    let t: String = text.trim().chars().filter(|c| !c.is_whitespace()).collect();
    if t.to_ascii_uppercase().contains("$NODEID") {
        let rest = t
            .to_ascii_uppercase()
            .replace("$NODEID", "")
            .replace('+', "");
        let offset = if rest.is_empty() {
            0
        } else {
            wide(&rest, node)?
        };
        return Some(i128::from(node.get()) + offset);
    }
    let (neg, t) = match t.strip_prefix('-') {
        Some(r) => (true, r),
        None => (false, t.as_str()),
    };
    let v = if let Some(h) = t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        i128::from_str_radix(h, 16).ok()?
    } else if t.len() > 1 && t.starts_with('0') {
        i128::from_str_radix(&t[1..], 8).ok()?
    } else {
        t.parse().ok()?
    };
    Some(if neg { -v } else { v })
}

/// `value` as a `data_type` holds it, or `None` where it does not fit
/// (a signed type's value may be written as its bit pattern: 0xFF is -1
/// in an INTEGER8).
fn fitted(value: i128, data_type: DataType) -> Option<i64> {
    let bits = data_type.bits()?;
    let unsigned_max = (1i128 << bits) - 1;
    if data_type == DataType::Boolean {
        return (0..=1).contains(&value).then_some(value as i64);
    }
    if data_type.signed() {
        let half = 1i128 << (bits - 1);
        if (-half..half).contains(&value) {
            Some(value as i64)
        } else if (half..=unsigned_max).contains(&value) {
            Some((value - (1i128 << bits)) as i64)
        } else {
            None
        }
    } else if (0..=unsigned_max).contains(&value) {
        Some(value as u64 as i64)
    } else {
        None
    }
}

/// One sub-object's keys, from its own section or (CompactSubObj) its
/// array's.
struct Keys<'a> {
    name: String,
    data_type: Option<&'a str>,
    access: Option<&'a str>,
    default: Option<&'a str>,
    parameter_value: Option<&'a str>,
    pdo_mapping: Option<&'a str>,
}

impl Device {
    /// Read an EDS's or DCF's text; `file` names it in errors, `node`
    /// resolves `$NODEID`.
    pub fn parse(file: &str, text: &str, node: NodeId) -> Result<Self, EdsError> {
        let err = |what: String| EdsError {
            file: file.to_string(),
            what,
        };
        let ini =
            ini::Ini::load_from_str(text).map_err(|e| err(format!("not an EDS (INI): {e}")))?;
        let info = ini
            .section(Some("DeviceInfo"))
            .ok_or_else(|| err("no [DeviceInfo] section".into()))?;
        let mut objects: BTreeMap<Object, Entry> = BTreeMap::new();
        // A section twice is two descriptions of one object: which the
        // vendor meant is not for the reader to guess (told before either
        // is read, so the message is about the repetition).
        let mut sections = std::collections::BTreeSet::new();
        for name in ini.iter().filter_map(|(name, _)| name) {
            if let Some(object) = object_of_section(name) {
                let is_sub = name.to_ascii_lowercase().contains("sub");
                if !sections.insert((object, is_sub)) {
                    return Err(err(format!("[{name}] is in the file twice")));
                }
            }
        }
        for (name, props) in ini.iter() {
            let Some(name) = name else { continue };
            let Some(object) = object_of_section(name) else {
                continue;
            };
            let param = props.get("ParameterName").unwrap_or("").to_string();
            let at = |what: String| err(format!("object {object} ({param}): {what}"));
            let object_type_text = props.get("ObjectType").unwrap_or("0x7");
            let object_type = integer(object_type_text, node)
                .ok_or_else(|| at(format!("ObjectType {object_type_text:?} is not a number")))?;
            let keys = |name: String| Keys {
                name,
                data_type: props.get("DataType"),
                access: props.get("AccessType"),
                default: props.get("DefaultValue"),
                parameter_value: props.get("ParameterValue"),
                pdo_mapping: props.get("PDOMapping"),
            };
            match object_type {
                // DEFTYPE, DEFSTRUCT: the dictionary's own type area.
                0x5 | 0x6 => continue,
                // ARRAY or RECORD: their sub-objects are their own sections,
                // but a CompactSubObj array's are all alike and in this one.
                0x8 | 0x9 => {
                    let Some(n) = props.get("CompactSubObj") else {
                        continue;
                    };
                    let n = integer(n, node)
                        .and_then(|n| u8::try_from(n).ok())
                        .filter(|n| *n >= 1)
                        .ok_or_else(|| at(format!("CompactSubObj = {n:?} is not 1..=254")))?;
                    let index = object.index;
                    let names = ini.section(Some(format!("{index:04X}Name")));
                    let values = ini.section(Some(format!("{index:04X}Value")));
                    objects.insert(
                        Object { index, sub: 0 },
                        Entry {
                            name: "Number of entries".into(),
                            data_type: DataType::Unsigned8,
                            access: Access::ReadOnly,
                            default: Some(i64::from(n)),
                            default_real: None,
                            parameter_value: None,
                            read: None,
                            pdo_mappable: false,
                        },
                    );
                    for sub in 1..=n {
                        let k = sub.to_string();
                        let sub_name = names
                            .and_then(|s| s.get(k.as_str()))
                            .map_or_else(|| format!("{param} {sub}"), str::to_string);
                        let mut keys = keys(sub_name);
                        keys.parameter_value = values.and_then(|s| s.get(k.as_str()));
                        let sub_object = Object { index, sub };
                        let entry = Self::entry_of(file, sub_object, &keys, node)?;
                        objects.insert(sub_object, entry);
                    }
                }
                // VAR, DOMAIN (0x2).
                0x2 | 0x7 => {
                    let mut keys = keys(param.clone());
                    if object_type == 0x2 && keys.data_type.is_none() {
                        keys.data_type = Some("0x000F");
                    }
                    objects.insert(object, Self::entry_of(file, object, &keys, node)?);
                }
                other => return Err(at(format!("unknown ObjectType 0x{other:X}"))),
            }
        }
        // The identity: what the device's own 0x1018 holds (it answers
        // that), else [DeviceInfo]'s numbers; where both are given and
        // differ, the file contradicts itself, and says so.
        let mut notes = Vec::new();
        let mut number = |key: &str, sub: u8| -> Result<Option<u32>, EdsError> {
            let of_1018 = objects
                .get(&Object { index: 0x1018, sub })
                .and_then(Entry::value)
                .and_then(|v| u32::try_from(v).ok());
            let of_info = match info.get(key).map(str::trim) {
                None | Some("") => None,
                Some(t) => Some(
                    integer(t, node)
                        .and_then(|v| u32::try_from(v).ok())
                        .ok_or_else(|| {
                            err(format!("[DeviceInfo] {key} = {t:?} is not a number"))
                        })?,
                ),
            };
            if let (Some(a), Some(b)) = (of_1018, of_info)
                && a != b
            {
                notes.push(format!(
                    "[DeviceInfo] {key} = 0x{b:X}, but 0x1018 sub {sub} holds 0x{a:X}: the device answers 0x{a:X}"
                ));
            }
            Ok(of_1018.or(of_info))
        };
        let vendor_id = number("VendorNumber", 1)?;
        let product_code = number("ProductNumber", 2)?;
        Ok(Self {
            file: file.to_string(),
            vendor_name: info.get("VendorName").unwrap_or("").to_string(),
            product_name: info.get("ProductName").unwrap_or("").to_string(),
            vendor_id,
            product_code,
            notes,
            objects,
        })
    }

    fn entry_of(file: &str, object: Object, k: &Keys, node: NodeId) -> Result<Entry, EdsError> {
        let at = |what: String| EdsError {
            file: file.to_string(),
            what: format!("object {object} ({}): {what}", k.name),
        };
        let code_text = k.data_type.ok_or_else(|| at("no DataType".into()))?;
        let code = integer(code_text, node)
            .ok_or_else(|| at(format!("DataType {code_text:?} is not a number")))?;
        let data_type = u32::try_from(code)
            .ok()
            .and_then(DataType::from_code)
            .unwrap_or(DataType::Domain);
        let access_text = k.access.ok_or_else(|| at("no AccessType".into()))?;
        let access = match access_text.trim().to_ascii_lowercase().as_str() {
            "ro" => Access::ReadOnly,
            "wo" => Access::WriteOnly,
            "rw" | "rwr" | "rww" => Access::ReadWrite,
            "const" => Access::Const,
            other => return Err(at(format!("unknown AccessType {other:?}"))),
        };
        // A value of an integer or REAL type; other types' values (strings,
        // domains) are the application's.
        let read =
            |key: &str, text: Option<&str>| -> Result<(Option<i64>, Option<f64>), EdsError> {
                let Some(t) = text.map(str::trim).filter(|t| !t.is_empty()) else {
                    return Ok((None, None));
                };
                if data_type.real() {
                    let v: f64 = t
                        .parse()
                        .ok()
                        .or_else(|| {
                            // A REAL written as its bit pattern.
                            let bits = wide(t, node)?;
                            Some(if data_type == DataType::Real32 {
                                f64::from(f32::from_bits(u32::try_from(bits).ok()?))
                            } else {
                                f64::from_bits(u64::try_from(bits).ok()?)
                            })
                        })
                        .ok_or_else(|| at(format!("{key} {t:?} is not a number")))?;
                    return Ok((None, Some(v)));
                }
                if !data_type.integer() {
                    return Ok((None, None));
                }
                let wide_value =
                    wide(t, node).ok_or_else(|| at(format!("{key} {t:?} is not a number")))?;
                let v = fitted(wide_value, data_type)
                    .ok_or_else(|| at(format!("{key} {t} does not fit a {data_type:?}")))?;
                Ok((Some(v), None))
            };
        let (default, default_real) = read("DefaultValue", k.default)?;
        let (parameter_value, _) = read("ParameterValue", k.parameter_value)?;
        let pdo_mappable = k
            .pdo_mapping
            .and_then(|t| integer(t, node))
            .is_some_and(|v| v != 0);
        Ok(Entry {
            name: k.name.clone(),
            data_type,
            access,
            default,
            default_real,
            parameter_value,
            read: None,
            pdo_mappable,
        })
    }

    fn err(&self, what: String) -> EdsError {
        EdsError {
            file: self.file.clone(),
            what,
        }
    }

    /// Every object it describes (ARRAY and RECORD sections by their subs).
    pub fn objects(&self) -> impl Iterator<Item = (&Object, &Entry)> {
        self.objects.iter()
    }

    pub fn entry(&self, object: Object) -> Option<&Entry> {
        self.objects.get(&object)
    }

    /// The value `object` holds once configured (see [`Entry::value`]).
    pub fn value(&self, object: Object) -> Option<i64> {
        self.entry(object).and_then(Entry::value)
    }

    /// Configure `object` (its section's name: `1A00sub1`, `6072`) to hold
    /// `value` (as CiA 306 writes integers, `$NODEID` for `node`), as a
    /// DCF's `ParameterValue` would: the bus file's settings for a device.
    pub fn configure(&mut self, object: &str, value: &str, node: NodeId) -> Result<(), EdsError> {
        let err = |what: String| EdsError {
            file: self.file.clone(),
            what,
        };
        let o = object_of_section(object.trim_start_matches("0x").trim_start_matches("0X"))
            .ok_or_else(|| {
                err(format!(
                    "{object:?} names no object (write it as 1A00sub1 or 6072)"
                ))
            })?;
        let e = self
            .objects
            .get_mut(&o)
            .ok_or_else(|| err(format!("object {o} is not in the description")))?;
        if !e.data_type.integer() {
            return Err(err(format!("object {o} ({}) is not an integer", e.name)));
        }
        let v = wide(value, node)
            .ok_or_else(|| err(format!("object {o}: {value:?} is not a number")))?;
        let v = fitted(v, e.data_type).ok_or_else(|| {
            err(format!(
                "object {o}: {value} does not fit a {:?}",
                e.data_type
            ))
        })?;
        e.parameter_value = Some(v);
        Ok(())
    }

    /// Keep what the master read of `object` from the device at its boot.
    pub fn set_read(&mut self, object: Object, value: i64) -> Result<(), EdsError> {
        let e = self.objects.get_mut(&object).ok_or_else(|| EdsError {
            file: self.file.clone(),
            what: format!("object {object} is not in the description"),
        })?;
        e.read = Some(value);
        Ok(())
    }

    /// Every one of `objects` there, or an error naming the first missing
    /// (`what` says what the chair needs it for).
    pub fn require(&self, objects: &[(Object, &str)]) -> Result<(), EdsError> {
        for (object, what) in objects {
            if !self.objects.contains_key(object) {
                return Err(self.err(format!("object {object} ({what}) is missing")));
            }
        }
        Ok(())
    }

    /// The mapping of receive (`0x1600`) or transmit (`0x1A00`) PDO `n`
    /// (1..=512) as configured: `None` where the device has no such PDO.
    /// Every mapped object must exist, be mappable and at least as long as
    /// its entry says (a dummy entry maps a data type's index), and the
    /// whole fit in a frame's 8 bytes.
    pub fn mapping(&self, transmit: bool, n: u16) -> Result<Option<Mapping>, EdsError> {
        let base: u16 = if transmit { 0x1A00 } else { 0x1600 };
        let index = base + n.saturating_sub(1);
        let kind = if transmit { "TPDO" } else { "RPDO" };
        let Some(count) = self.objects.get(&Object { index, sub: 0 }) else {
            return Ok(None);
        };
        let count = count.value().unwrap_or(0);
        if !(0..=64).contains(&count) {
            return Err(self.err(format!(
                "{kind} {n} ({index:04X}sub0) maps {count} objects: at most 64 fit 8 bytes"
            )));
        }
        let mut entries = Vec::new();
        for sub in 1..=count as u8 {
            let at = Object { index, sub };
            let raw = self
                .value(at)
                .ok_or_else(|| self.err(format!("{kind} {n}: mapping entry {at} is missing")))?;
            let raw = raw as u32;
            let mapped = Object {
                index: (raw >> 16) as u16,
                sub: (raw >> 8) as u8,
            };
            let bits = raw & 0xFF;
            if bits == 0 {
                return Err(self.err(format!(
                    "{kind} {n} maps object {mapped} with a length of 0 bits ({at})"
                )));
            }
            if is_dummy(mapped) {
                let size = DataType::from_code(u32::from(mapped.index)).and_then(DataType::bits);
                if size.is_none_or(|s| bits > s) {
                    return Err(self.err(format!(
                        "{kind} {n} maps dummy entry {mapped} as {bits} bits: no such data type of that length"
                    )));
                }
                entries.push((mapped, bits));
                continue;
            }
            let entry = self.objects.get(&mapped).ok_or_else(|| {
                self.err(format!("{kind} {n} maps object {mapped}, which is missing"))
            })?;
            if entry.data_type.bits().is_some_and(|size| bits > size) {
                return Err(self.err(format!(
                    "{kind} {n} maps object {mapped} ({}) as {bits} bits, but it is {:?}",
                    entry.name, entry.data_type
                )));
            }
            if !entry.pdo_mappable {
                return Err(self.err(format!(
                    "{kind} {n} maps object {mapped} ({}), which is not PDO-mappable",
                    entry.name
                )));
            }
            entries.push((mapped, bits));
        }
        let m = Mapping { entries };
        if m.bits() > 64 {
            return Err(self.err(format!(
                "{kind} {n} ({index:04X}) maps {} bits: over a frame's 8 bytes",
                m.bits()
            )));
        }
        Ok(Some(m))
    }
}

/// `1018` -> 0x1018 sub 0, `1018sub2` -> 0x1018 sub 2; other sections none.
fn object_of_section(name: &str) -> Option<Object> {
    let lower = name.to_ascii_lowercase();
    let (index, sub) = match lower.split_once("sub") {
        Some((i, s)) => (i, u8::from_str_radix(s, 16).ok()?),
        None => (lower.as_str(), 0),
    };
    if index.len() != 4 {
        return None;
    }
    Some(Object {
        index: u16::from_str_radix(index, 16).ok()?,
        sub,
    })
}

#[cfg(test)]
mod tests;
