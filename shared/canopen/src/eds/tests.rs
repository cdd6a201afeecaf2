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
    let e = parse(&eds("").replace("VendorNumber=0x0000029A", "VendorNumber=acme")).unwrap_err();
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

/// Issue 35: an object described twice was the later one, silently.
#[test]
fn an_object_described_twice_is_refused() {
    let twice =
        eds("[6077]\nParameterName=Torque again\nDataType=0x0004\nAccessType=ro\nPDOMapping=1\n");
    let e = parse(&twice).unwrap_err();
    assert_eq!(e.to_string(), "drive.eds: [6077] is in the file twice");
    // Also when the two sections are spelled differently.
    let twice = eds(
        "[1a00sub1]\nParameterName=Mapping 1\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x60410010\n",
    );
    let e = parse(&twice).unwrap_err().to_string();
    assert_eq!(
        e.to_ascii_lowercase(),
        "drive.eds: [1a00sub1] is in the file twice"
    );
    // Also when the first of the two would not read by itself.
    let twice = format!("[6077]\n{}", eds(""));
    let e = parse(&twice).unwrap_err().to_string();
    assert!(e.ends_with("[6077] is in the file twice"), "{e}");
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

proptest::proptest! {
    #![proptest_config(proptest::test_runner::Config { cases: 2000, rng_seed: proptest::test_runner::RngSeed::Fixed(35), ..Default::default() })]

    /// Issue 35: any text is a device or an error, never a panic.
    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,400}") {
        let _ = parse(&text);
        let _ = parse(&format!("[DeviceInfo]\n{text}"));
    }

    /// The shipped drive's file with one line cut and mangled: a device or
    /// an error, never a panic.
    #[test]
    fn a_shipped_file_mangled_anywhere_never_panics(line in 0usize..2000, cut in 0usize..40, junk in "[ -~]{0,16}") {
        let shipped = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/canopen/hub-drive.eds")).unwrap();
        let mut lines: Vec<String> = shipped.lines().map(str::to_string).collect();
        let i = line % lines.len();
        let keep = lines[i].len().min(cut);
        lines[i] = format!("{}{}", &lines[i][..keep], junk);
        let _ = parse(&lines.join("\n"));
    }
}
