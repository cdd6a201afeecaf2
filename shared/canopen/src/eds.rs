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
        let mut objects = BTreeMap::new();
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
mod tests {
    use super::*;

    const NODE: u8 = 0x11;

    fn eds(extra: &str) -> String {
        format!(
            "[FileInfo]\nFileName=test.eds\n\n[DeviceInfo]\nVendorName=Test\nVendorNumber=0x0000029A\nProductName=Hub drive\nProductNumber=0x00000402\n\n\
[1000]\nParameterName=Device type\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x00020192\nPDOMapping=0\n\n\
[1018]\nParameterName=Identity\nObjectType=0x9\nSubNumber=3\n\n\
[1018sub0]\nParameterName=Highest sub-index\nDataType=0x0005\nAccessType=ro\nDefaultValue=2\n\n\
[1018sub1]\nParameterName=Vendor-ID\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x0000029A\n\n\
[1018sub2]\nParameterName=Product code\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x00000402\n\n\
[1800sub1]\nParameterName=COB-ID\nDataType=0x0007\nAccessType=rw\nDefaultValue=$NODEID+0x180\n\n\
[6041]\nParameterName=Statusword\nDataType=0x0006\nAccessType=ro\nPDOMapping=1\n\n\
[6077]\nParameterName=Torque actual value\nDataType=0x0003\nAccessType=ro\nPDOMapping=1\n\n\
[6064]\nParameterName=Position actual value\nDataType=0x0004\nAccessType=ro\nPDOMapping=1\n\n\
[1A00sub0]\nParameterName=Number of mapped objects\nDataType=0x0005\nAccessType=rw\nDefaultValue=3\n\n\
[1A00sub1]\nParameterName=Mapping 1\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x60410010\n\n\
[1A00sub2]\nParameterName=Mapping 2\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x60770010\n\n\
[1A00sub3]\nParameterName=Mapping 3\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x60640020\n\n{extra}"
        )
    }

    fn parse(text: &str) -> Result<Device, EdsError> {
        Device::parse("drive.eds", text, NodeId::new(NODE).unwrap())
    }

    #[test]
    fn a_drives_identity_objects_and_transmit_pdo_are_read() {
        let d = parse(&eds("")).unwrap();
        assert_eq!((d.vendor_id, d.product_code), (Some(0x29A), Some(0x402)));
        assert_eq!(d.product_name, "Hub drive");
        let vendor = d
            .entry(Object {
                index: 0x1018,
                sub: 1,
            })
            .unwrap();
        assert_eq!(vendor.default, Some(0x29A));
        assert_eq!(vendor.access, Access::ReadOnly);
        assert!(
            d.entry(Object {
                index: 0x1018,
                sub: 0
            })
            .is_some()
        );
        let cob = d
            .entry(Object {
                index: 0x1800,
                sub: 1,
            })
            .unwrap();
        assert_eq!(
            cob.default,
            Some(0x180 + i64::from(NODE)),
            "$NODEID resolved"
        );
        let m = d.mapping(true, 1).unwrap().unwrap();
        assert_eq!(m.bits(), 64);
        assert_eq!(
            m.entries[1],
            (
                Object {
                    index: 0x6077,
                    sub: 0
                },
                16
            )
        );
        assert_eq!(d.mapping(true, 2).unwrap(), None, "no TPDO 2");
        assert!(
            d.require(&[(
                Object {
                    index: 0x6041,
                    sub: 0
                },
                "statusword"
            )])
            .is_ok()
        );
    }

    #[test]
    fn every_bad_description_is_a_clear_error() {
        let d = parse(&eds("")).unwrap();
        let e = d
            .require(&[(
                Object {
                    index: 0x6071,
                    sub: 0,
                },
                "target torque",
            )])
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "drive.eds: object 0x6071sub0 (target torque) is missing"
        );
        // A PDO over 8 bytes.
        let over = eds("[6078]\nParameterName=Current actual\nDataType=0x0003\nAccessType=ro\nPDOMapping=1\n\n")
            .replace("[1A00sub0]\nParameterName=Number of mapped objects\nDataType=0x0005\nAccessType=rw\nDefaultValue=3",
                     "[1A00sub0]\nParameterName=Number of mapped objects\nDataType=0x0005\nAccessType=rw\nDefaultValue=4")
            + "[1A00sub4]\nParameterName=Mapping 4\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x60780010\n";
        let e = parse(&over).unwrap().mapping(true, 1).unwrap_err();
        assert_eq!(
            e.to_string(),
            "drive.eds: TPDO 1 (1A00) maps 80 bits: over a frame's 8 bytes"
        );
        // An unknown data type is a DOMAIN (python-canopen's choice), its
        // default the application's; a type's value that does not fit it,
        // no DataType, an unknown ObjectType are errors.
        let d = parse(&eds(
            "[2000]\nParameterName=Vendor thing\nDataType=0x0099\nAccessType=rw\nDefaultValue=0x3\n",
        ))
        .unwrap();
        let thing = d
            .entry(Object {
                index: 0x2000,
                sub: 0,
            })
            .unwrap();
        assert_eq!((thing.data_type, thing.default), (DataType::Domain, None));
        let e = parse(&eds(
            "[2000]\nParameterName=Small\nDataType=0x0005\nAccessType=rw\nDefaultValue=300\n",
        ))
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "drive.eds: object 0x2000sub0 (Small): DefaultValue 300 does not fit a Unsigned8"
        );
        let e = parse(&eds("[2000]\nParameterName=Untyped\nAccessType=rw\n")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "drive.eds: object 0x2000sub0 (Untyped): no DataType"
        );
        let e = parse(&eds("[2000]\nParameterName=Odd\nObjectType=0x3\n")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "drive.eds: object 0x2000sub0 (Odd): unknown ObjectType 0x3"
        );
        // A mapping of an object that is not there, or not at its size.
        let bad = eds("").replace("DefaultValue=0x60640020", "DefaultValue=0x60650020");
        let e = parse(&bad).unwrap().mapping(true, 1).unwrap_err();
        assert_eq!(
            e.to_string(),
            "drive.eds: TPDO 1 maps object 0x6065sub0, which is missing"
        );
        let bad = eds("").replace("DefaultValue=0x60640020", "DefaultValue=0x60640028");
        let e = parse(&bad).unwrap().mapping(true, 1).unwrap_err();
        assert!(
            e.to_string().contains("as 40 bits, but it is Integer32"),
            "{e}"
        );
        // No identity.
        let e = parse("[FileInfo]\nFileName=x\n").unwrap_err();
        assert_eq!(e.to_string(), "drive.eds: no [DeviceInfo] section");
        let e =
            parse(&eds("").replace("VendorNumber=0x0000029A", "VendorNumber=acme")).unwrap_err();
        assert!(
            e.to_string()
                .contains("VendorNumber = \"acme\" is not a number"),
            "{e}"
        );
    }

    /// The EDS files the chair ships (config/canopen/) describe what it uses.
    #[test]
    fn the_shipped_device_descriptions_describe_what_the_chair_uses() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/canopen");
        let read = |name: &str| {
            let text = std::fs::read_to_string(dir.join(name)).unwrap();
            Device::parse(name, &text, NodeId::new(0x11).unwrap()).unwrap()
        };
        let o = |index| Object { index, sub: 0 };
        let drive = read("hub-drive.eds");
        drive
            .require(&[
                (o(0x6040), "controlword"),
                (o(0x6041), "statusword"),
                (o(0x6060), "modes of operation"),
                (o(0x6061), "modes of operation display"),
                (o(0x6064), "position actual, the wheel encoder"),
                (o(0x606C), "velocity actual"),
                (o(0x6071), "target torque"),
                (o(0x6076), "motor rated torque"),
                (o(0x6077), "torque actual"),
                (o(0x1017), "producer heartbeat time"),
                (
                    Object {
                        index: 0x1018,
                        sub: 1,
                    },
                    "vendor id",
                ),
            ])
            .unwrap();
        let bits = |d: &Device, transmit, n| d.mapping(transmit, n).unwrap().unwrap().bits();
        assert_eq!(bits(&drive, true, 1), 64, "statusword, torque, position");
        assert_eq!(bits(&drive, true, 2), 32, "velocity");
        assert_eq!(bits(&drive, false, 1), 32, "controlword, target torque");
        assert_eq!(
            drive.entry(o(0x6076)).unwrap().default,
            Some(10_000),
            "10 N m in mN m: 0.01 N m per mille"
        );
        let torque = read("rim-torque.eds");
        let sub1 = |index| Object { index, sub: 1 };
        torque
            .require(&[
                (sub1(0x6132), "decimal digits"),
                (sub1(0x7130), "AI input PV"),
            ])
            .unwrap();
        assert_eq!(
            torque.mapping(true, 1).unwrap().unwrap().entries,
            vec![(sub1(0x7130), 16)]
        );
        assert_eq!(torque.entry(sub1(0x6132)).unwrap().default, Some(2));
        let brake = read("brake.eds");
        brake
            .require(&[
                (sub1(0x6200), "write output"),
                (sub1(0x6207), "error value"),
            ])
            .unwrap();
        assert_eq!(
            brake.mapping(false, 1).unwrap().unwrap().entries,
            vec![(sub1(0x6200), 8)]
        );
        let incl = read("inclinometer.eds");
        incl.require(&[(o(0x6000), "resolution"), (o(0x6010), "slope long16")])
            .unwrap();
        assert_eq!(
            incl.mapping(true, 1).unwrap().unwrap().entries,
            vec![(o(0x6010), 16)]
        );
        assert_eq!(incl.mapping(false, 1).unwrap(), None);
        let cob = incl
            .entry(Object {
                index: 0x1800,
                sub: 1,
            })
            .unwrap()
            .default;
        assert_eq!(cob, Some(0x191), "TPDO 1 on $NODEID+0x180");
    }

    /// CiA 306 as vendors write it: a dummy entry and a 1-bit BOOLEAN in a
    /// mapping, an UNSIGNED64 of all ones, a CompactSubObj array with its
    /// DCF values, a DOMAIN without DataType, no identity in [DeviceInfo].
    #[test]
    fn what_vendor_files_hold_is_read() {
        let text = eds(
            "[2001]\nParameterName=Ready\nDataType=0x0001\nAccessType=ro\nPDOMapping=1\n\n\
[2002]\nParameterName=Big\nDataType=0x001B\nAccessType=rw\nDefaultValue=0xFFFFFFFFFFFFFFFF\n\n\
[2003]\nParameterName=Gains\nObjectType=0x8\nCompactSubObj=2\nDataType=0x0003\nAccessType=rw\nDefaultValue=-5\nPDOMapping=0\n\n\
[2003Value]\nNrOfEntries=1\n2=0x7FFF\n\n\
[2004]\nParameterName=Blob\nObjectType=0x2\nAccessType=rw\n\n\
[1A01sub0]\nParameterName=Count\nDataType=0x0005\nAccessType=rw\nDefaultValue=3\n\n\
[1A01sub1]\nParameterName=Map 1\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x20010001\n\n\
[1A01sub2]\nParameterName=Map 2\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x00050007\n\n\
[1A01sub3]\nParameterName=Map 3\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x60770010\n\n",
        )
        .replace("VendorNumber=0x0000029A\n", "")
        .replace("ProductNumber=0x00000402\n", "");
        let d = parse(&text).unwrap();
        assert_eq!(
            (d.vendor_id, d.product_code),
            (Some(0x29A), Some(0x402)),
            "from 0x1018"
        );
        let o = |index, sub| Object { index, sub };
        assert_eq!(d.value(o(0x2002, 0)), Some(-1), "all ones: u64::MAX's bits");
        assert_eq!(d.value(o(0x2003, 0)), Some(2));
        assert_eq!(d.value(o(0x2003, 1)), Some(-5));
        assert_eq!(d.value(o(0x2003, 2)), Some(0x7FFF), "its DCF value");
        assert_eq!(d.entry(o(0x2003, 2)).unwrap().default, Some(-5));
        assert_eq!(d.entry(o(0x2004, 0)).unwrap().data_type, DataType::Domain);
        let m = d.mapping(true, 2).unwrap().unwrap();
        assert_eq!(
            m.entries,
            vec![(o(0x2001, 0), 1), (o(0x0005, 0), 7), (o(0x6077, 0), 16)]
        );
        assert!(is_dummy(m.entries[1].0));
        let f = crate::pdo::fields(&d, &m);
        assert_eq!((f[2].offset_bits, f[2].bits, f[2].signed), (8, 16, true));
        // A dummy longer than its type.
        let bad = text.replace("0x00050007", "0x00050009");
        assert!(
            parse(&bad)
                .unwrap()
                .mapping(true, 2)
                .unwrap_err()
                .to_string()
                .contains("maps dummy entry 0x0005sub0 as 9 bits")
        );
    }

    #[test]
    fn integers_are_read_as_cia_306_writes_them() {
        let n = NodeId::new(5).unwrap();
        assert_eq!(integer("0x1A", n), Some(26));
        assert_eq!(integer("26", n), Some(26));
        assert_eq!(integer("032", n), Some(26), "octal");
        assert_eq!(integer("-3", n), Some(-3));
        assert_eq!(integer("$NODEID+0x580", n), Some(0x585));
        assert_eq!(integer("0x600+$NODEID", n), Some(0x605));
        assert_eq!(integer("junk", n), None);
    }
}
