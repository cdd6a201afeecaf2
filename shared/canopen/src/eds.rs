//! Device descriptions: the EDS (or DCF) file a vendor ships with a CANopen
//! device (CiA 306: INI sections per object, `[1018sub1]` per sub-object),
//! read into the identity, the objects with their types and access, and
//! the PDO mappings (0x1600.. receive, 0x1A00.. transmit), so the chair's
//! frame layout follows from the devices' own descriptions. Every problem
//! is an error naming the file's device, the object and what is wrong.

use crate::NodeId;
use crate::sdo::Object;
use std::collections::BTreeMap;

/// The CiA 301 basic data types an object may have (Table 44).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataType {
    Boolean,
    Integer8,
    Integer16,
    Integer32,
    Unsigned8,
    Unsigned16,
    Unsigned32,
    Real32,
    VisibleString,
    OctetString,
    Domain,
    Integer64,
    Unsigned64,
    Real64,
}

impl DataType {
    fn from_code(code: u32) -> Option<Self> {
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
            0x000F => Self::Domain,
            0x0011 => Self::Real64,
            0x0015 => Self::Integer64,
            0x001B => Self::Unsigned64,
            _ => return None,
        })
    }

    /// Its size on the bus (a PDO maps it whole); `None` for strings and domains.
    pub fn bits(self) -> Option<u32> {
        match self {
            Self::Boolean | Self::Integer8 | Self::Unsigned8 => Some(8),
            Self::Integer16 | Self::Unsigned16 => Some(16),
            Self::Integer32 | Self::Unsigned32 | Self::Real32 => Some(32),
            Self::Integer64 | Self::Unsigned64 | Self::Real64 => Some(64),
            Self::VisibleString | Self::OctetString | Self::Domain => None,
        }
    }

    pub fn signed(self) -> bool {
        matches!(
            self,
            Self::Integer8 | Self::Integer16 | Self::Integer32 | Self::Integer64
        )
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

/// One object (or sub-object) of the dictionary.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    pub name: String,
    pub data_type: DataType,
    pub access: Access,
    /// The default value, `$NODEID` resolved (integers only).
    pub default: Option<i64>,
    pub pdo_mappable: bool,
}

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

/// A device as its EDS describes it.
#[derive(Debug, Clone)]
pub struct Device {
    /// The file's name for errors (`drive-left.eds`).
    pub file: String,
    pub vendor_name: String,
    pub product_name: String,
    /// 0x1018 sub 1 and 2, as `[DeviceInfo]` gives them.
    pub vendor_id: u32,
    pub product_code: u32,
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
fn integer(text: &str, node: NodeId) -> Option<i64> {
    let t = text.trim();
    if t.to_ascii_uppercase().contains("$NODEID") {
        let rest: String = t
            .to_ascii_uppercase()
            .replace("$NODEID", "")
            .replace('+', "")
            .trim()
            .to_string();
        let offset = if rest.is_empty() {
            0
        } else {
            integer(&rest, node)?
        };
        return Some(i64::from(node.get()) + offset);
    }
    let (neg, t) = match t.strip_prefix('-') {
        Some(r) => (true, r),
        None => (false, t),
    };
    let v = if let Some(h) = t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        i64::from_str_radix(h, 16).ok()?
    } else if t.len() > 1 && t.starts_with('0') {
        i64::from_str_radix(&t[1..], 8).ok()?
    } else {
        t.parse().ok()?
    };
    Some(if neg { -v } else { v })
}

impl Device {
    /// Read an EDS's text; `file` names it in errors, `node` resolves `$NODEID`.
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
        let number = |key: &str| -> Result<u32, EdsError> {
            let t = info
                .get(key)
                .ok_or_else(|| err(format!("[DeviceInfo] has no {key}")))?;
            integer(t, node)
                .and_then(|v| u32::try_from(v).ok())
                .ok_or_else(|| err(format!("[DeviceInfo] {key} = {t:?} is not a number")))
        };
        let vendor_id = number("VendorNumber")?;
        let product_code = number("ProductNumber")?;
        let mut objects = BTreeMap::new();
        for (name, props) in ini.iter() {
            let Some(name) = name else { continue };
            let Some(object) = object_of_section(name) else {
                continue;
            };
            // An ARRAY or RECORD's own section only counts its subs.
            let object_type = props
                .get("ObjectType")
                .and_then(|t| integer(t, node))
                .unwrap_or(0x7);
            if object_type == 0x8 || object_type == 0x9 {
                continue;
            }
            let param = props.get("ParameterName").unwrap_or("").to_string();
            let at = |what: String| err(format!("object {object} ({param}): {what}"));
            let code_text = props
                .get("DataType")
                .ok_or_else(|| at("no DataType".into()))?;
            let code = integer(code_text, node)
                .ok_or_else(|| at(format!("DataType {code_text:?} is not a number")))?;
            let data_type = u32::try_from(code)
                .ok()
                .and_then(DataType::from_code)
                .ok_or_else(|| at(format!("unknown data type 0x{code:04X}")))?;
            let access_text = props.get("AccessType").unwrap_or("rw");
            let access = match access_text.trim().to_ascii_lowercase().as_str() {
                "ro" => Access::ReadOnly,
                "wo" => Access::WriteOnly,
                "rw" | "rwr" | "rww" => Access::ReadWrite,
                "const" => Access::Const,
                other => return Err(at(format!("unknown AccessType {other:?}"))),
            };
            let default = match props.get("DefaultValue").map(str::trim) {
                None | Some("") => None,
                Some(t) if data_type.bits().is_none() => {
                    let _ = t;
                    None
                }
                Some(t) => Some(
                    integer(t, node)
                        .ok_or_else(|| at(format!("DefaultValue {t:?} is not a number")))?,
                ),
            };
            let pdo_mappable = props
                .get("PDOMapping")
                .and_then(|t| integer(t, node))
                .is_some_and(|v| v != 0);
            objects.insert(
                object,
                Entry {
                    name: param,
                    data_type,
                    access,
                    default,
                    pdo_mappable,
                },
            );
        }
        Ok(Self {
            file: file.to_string(),
            vendor_name: info.get("VendorName").unwrap_or("").to_string(),
            product_name: info.get("ProductName").unwrap_or("").to_string(),
            vendor_id,
            product_code,
            objects,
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

    /// The default mapping of receive (`0x1600`) or transmit (`0x1A00`) PDO
    /// `n` (1..=4): `None` where the device has no such PDO. Every mapped
    /// object must exist, be mappable and of the size the entry says, and
    /// the whole fit in a frame's 8 bytes.
    pub fn mapping(&self, transmit: bool, n: u8) -> Result<Option<Mapping>, EdsError> {
        let base: u16 = if transmit { 0x1A00 } else { 0x1600 };
        let index = base + u16::from(n.saturating_sub(1));
        let kind = if transmit { "TPDO" } else { "RPDO" };
        let Some(count) = self.objects.get(&Object { index, sub: 0 }) else {
            return Ok(None);
        };
        let count = count.default.unwrap_or(0);
        let mut entries = Vec::new();
        for sub in 1..=count.clamp(0, 64) as u8 {
            let at = Object { index, sub };
            let raw = self
                .objects
                .get(&at)
                .and_then(|e| e.default)
                .ok_or_else(|| self.err(format!("{kind} {n}: mapping entry {at} is missing")))?;
            let raw = raw as u32;
            let mapped = Object {
                index: (raw >> 16) as u16,
                sub: (raw >> 8) as u8,
            };
            let bits = raw & 0xFF;
            let entry = self.objects.get(&mapped).ok_or_else(|| {
                self.err(format!("{kind} {n} maps object {mapped}, which is missing"))
            })?;
            if entry.data_type.bits() != Some(bits) {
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
        assert_eq!((d.vendor_id, d.product_code), (0x29A, 0x402));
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
        // An unknown data type.
        let e = parse(&eds(
            "[2000]\nParameterName=Vendor thing\nDataType=0x0099\nAccessType=rw\n",
        ))
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "drive.eds: object 0x2000sub0 (Vendor thing): unknown data type 0x0099"
        );
        // A mapping of an object that is not there, or not at its size.
        let bad = eds("").replace("DefaultValue=0x60640020", "DefaultValue=0x60650020");
        let e = parse(&bad).unwrap().mapping(true, 1).unwrap_err();
        assert_eq!(
            e.to_string(),
            "drive.eds: TPDO 1 maps object 0x6065sub0, which is missing"
        );
        let bad = eds("").replace("DefaultValue=0x60640020", "DefaultValue=0x60640010");
        let e = parse(&bad).unwrap().mapping(true, 1).unwrap_err();
        assert!(
            e.to_string().contains("as 16 bits, but it is Integer32"),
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
