//! The device files other projects ship (tests/fixtures, each with its
//! licence; SOURCES.md says where from) read as a new user would read
//! them (issue 34): every one parses, and its PDOs are what the file says,
//! or a PDO that cannot be used is an error naming file, object and reason
//! (it stops only a device that needs it).

use canopen::NodeId;
use canopen::eds::{DataType, Device};
use canopen::pdo::Pdo;
use canopen::sdo::Object;

fn read(file: &str, node: u8) -> Device {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    Device::parse(file, &text, NodeId::new(node).unwrap()).unwrap_or_else(|e| panic!("{e}"))
}

/// Every PDO of a direction: (number, COB-ID as configured, valid,
/// transmission type, mapped objects as "index:sub:bits").
fn pdos(d: &Device, node: u8, transmit: bool) -> Vec<(u16, u32, bool, u8, Vec<String>)> {
    let node = NodeId::new(node).unwrap();
    Pdo::numbers(d, transmit)
        .into_iter()
        .filter_map(|n| Pdo::of(d, node, transmit, n).unwrap())
        .map(|p| {
            let map = p
                .mapping
                .entries
                .iter()
                .map(|(o, b)| format!("{:04X}:{}:{b}", o.index, o.sub))
                .collect();
            (p.number, p.cob_word, p.valid, p.transmission_type, map)
        })
        .collect()
}

fn o(index: u16, sub: u8) -> Object {
    Object { index, sub }
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// python-canopen's CiA 402 example (MIT): TPDO COB-IDs with bit 30
/// ($NODEID+0x40000180), RPDOs 2-4 shipped disabled, DCF values
/// (`ParameterValue`) for node 0x20, no 0x1019.
#[test]
fn python_canopens_e35_a_cia_402_drive() {
    let d = read("python-canopen/e35.eds", 0x20);
    // [DeviceInfo] says vendor 0x65, product 0x19; its 0x1018, which the
    // device answers, 0xFF and 1.
    assert_eq!((d.vendor_id, d.product_code), (Some(0xFF), Some(1)));
    assert_eq!(d.notes.len(), 2, "{:?}", d.notes);
    assert_eq!(
        d.notes[0],
        "[DeviceInfo] VendorNumber = 0x65, but 0x1018 sub 1 holds 0xFF: the device answers 0xFF"
    );
    assert_eq!(d.objects().count(), 995);
    assert!(d.entry(o(0x1019, 0)).is_none(), "SYNCs without counter");
    let t = pdos(&d, 0x20, true);
    assert_eq!(t.len(), 4);
    assert_eq!(
        t[0],
        (
            1,
            0x4000_01A0,
            true,
            1,
            strings(&["606C:0:32", "6041:0:16"])
        )
    );
    assert_eq!(
        t[1],
        (
            2,
            0x4000_02A0,
            true,
            1,
            strings(&["6077:0:16", "6078:0:16", "6079:0:32"])
        )
    );
    assert!(!t[3].2, "TPDO 4 maps nothing: disabled");
    let r = pdos(&d, 0x20, false);
    assert_eq!(
        r[0],
        (1, 0x220, true, 1, strings(&["60FF:0:32", "6040:0:16"]))
    );
    assert_eq!(r[1].1, 0x8000_0320, "shipped disabled");
    assert!(!r[1].2);
    // Its scaling as the file gives it (the master reads the drive's).
    assert_eq!(d.value(o(0x6076, 0)), Some(0x136));
    assert_eq!(d.value(o(0x6072, 0)), Some(0x3E8));
}

/// python-canopen's own test description (MIT): CompactSubObj arrays, a
/// complex type (0x40) kept as DOMAIN, no ProductNumber, and PDOs mapping
/// objects it does not describe: those PDOs are errors naming the object,
/// the file still reads.
#[test]
fn python_canopens_sample() {
    let d = read("python-canopen/sample.eds", 0x10);
    assert_eq!((d.vendor_id, d.product_code), (Some(1), None));
    // [3004] CompactSubObj=3, its names in [3004Name].
    assert_eq!(d.value(o(0x3004, 0)), Some(3));
    let s2 = d.entry(o(0x3004, 2)).unwrap();
    assert_eq!(s2.name, "Sensor Status 2");
    assert_eq!((s2.data_type, s2.default), (DataType::Unsigned16, Some(3)));
    assert_eq!(d.entry(o(0x3006, 24)).unwrap().data_type, DataType::Real32);
    assert!(d.entry(o(0x3006, 25)).is_none());
    assert_eq!(d.entry(o(0x2020, 0)).unwrap().data_type, DataType::Domain);
    let e = Pdo::of(&d, NodeId::new(0x10).unwrap(), true, 1).unwrap_err();
    assert_eq!(
        e.to_string(),
        "python-canopen/sample.eds: TPDO 1 maps object 0x6041sub0, which is missing"
    );
}

/// python-canopen's every-type description (MIT): REAL defaults, 24- to
/// 56-bit integers, UNICODE_STRING, a DOMAIN.
#[test]
fn python_canopens_datatypes() {
    let d = read("python-canopen/datatypes.eds", 1);
    let e = |index| d.entry(o(index, 0)).unwrap();
    assert_eq!(e(0x2008).default_real, Some(1.2));
    assert_eq!(e(0x2011).default_real, Some(1.6));
    assert_eq!(
        (e(0x2010).data_type, e(0x2010).default),
        (DataType::Integer24, Some(-1))
    );
    assert_eq!(
        (e(0x2014).data_type, e(0x2014).default),
        (DataType::Integer56, Some(-56))
    );
    assert_eq!(
        (e(0x201A).data_type, e(0x201A).default),
        (DataType::Unsigned56, Some(56))
    );
    assert_eq!(e(0x200B).data_type, DataType::UnicodeString);
    assert_eq!(e(0x200F).data_type, DataType::Domain);
    assert!(pdos(&d, 1, true).is_empty());
}

/// CANopenNode's profile (Apache-2.0): every PDO shipped disabled (TPDOs
/// with bits 31 and 30), an empty VendorNumber (0x1018 says it).
#[test]
fn canopennodes_ds301_profile() {
    let d = read("canopennode/DS301_profile.eds", 1);
    assert_eq!((d.vendor_id, d.product_code), (Some(0), Some(0)));
    let t = pdos(&d, 1, true);
    assert_eq!(t.len(), 4);
    assert!(t.iter().all(|p| !p.2 && p.4.is_empty() && p.3 == 254));
    assert_eq!(t[0].1, 0xC000_0181);
    assert!(d.entry(o(0x1019, 0)).is_some());
}

/// CANopenDemo's device (Apache-2.0): REAL32 defaults, event-driven PDOs
/// of CiA 401 digital and analogue I/O.
#[test]
fn canopendemos_demo_device() {
    let d = read("canopendemo/demoDevice.eds", 1);
    assert_eq!((d.vendor_id, d.product_code), (Some(0), Some(1)));
    assert_eq!(d.entry(o(0x2120, 3)).unwrap().default_real, Some(12.345));
    let t = pdos(&d, 1, true);
    assert_eq!(
        t[0],
        (
            1,
            0x4000_0181,
            true,
            255,
            strings(&["6000:1:8", "6000:2:8"])
        )
    );
    assert_eq!(
        t[1].4,
        strings(&["6401:1:16", "6401:2:16", "6401:3:16", "6401:4:16"])
    );
    let r = pdos(&d, 1, false);
    assert_eq!(
        r[0],
        (1, 0x201, true, 255, strings(&["6200:1:8", "6200:2:8"]))
    );
}

/// ros2_canopen's CiA 402 test slave (Apache-2.0): mappings in the file,
/// every PDO shipped disabled (a master configures them).
#[test]
fn ros2_canopens_cia402_slave() {
    let d = read("ros2_canopen/cia402_slave.eds", 2);
    assert_eq!((d.vendor_id, d.product_code), (Some(1365), Some(0)));
    let t = pdos(&d, 2, true);
    assert_eq!(
        t[2],
        (
            3,
            0x8000_0382,
            false,
            1,
            strings(&["6041:0:16", "6064:0:32"])
        )
    );
    assert!(pdos(&d, 2, false).iter().all(|p| !p.2));
}

/// A Pilz PRBT drive's DCF from ros2_canopen's history (Apache-2.0): no
/// identity numbers anywhere (nothing to check at boot), enabled PDOs.
#[test]
fn a_pilz_prbt_drives_dcf() {
    let d = read("ros2_canopen/prbt_0_1.dcf", 3);
    assert_eq!((d.vendor_id, d.product_code), (None, None));
    assert_eq!(d.vendor_name, "Pilz GmbH & Co. KG");
    let r = pdos(&d, 3, false);
    assert_eq!(
        r[0],
        (
            1,
            0x203,
            true,
            1,
            strings(&["6040:0:16", "6042:0:16", "60C1:1:32"])
        )
    );
    let t = pdos(&d, 3, true);
    assert_eq!(
        t[2],
        (3, 0x383, true, 1, strings(&["6064:0:32", "606C:0:32"]))
    );
}
