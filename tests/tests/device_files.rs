//! Vendors' device files as a user meets them (issue 34): `chair eds`
//! reads every public file shipped as a fixture and says what each PDO
//! is; a file it cannot read is named with object and reason and the exit
//! status says so; `chair check` loads the bus io boots and refuses a
//! broken device file in it, naming it.

use std::process::Command;
use system_tests::{bin, chair, repo_root, succeeded};

const FIXTURES: [&str; 7] = [
    "python-canopen/sample.eds",
    "python-canopen/datatypes.eds",
    "python-canopen/e35.eds",
    "canopennode/DS301_profile.eds",
    "canopendemo/demoDevice.eds",
    "ros2_canopen/cia402_slave.eds",
    "ros2_canopen/prbt_0_1.dcf",
];

#[test]
fn chair_eds_reads_the_public_device_files_and_names_what_it_cannot_read() {
    let dir = repo_root().join("shared/canopen/tests/fixtures");
    let files: Vec<String> = FIXTURES
        .iter()
        .map(|f| dir.join(f).display().to_string())
        .collect();
    let mut args = vec!["eds", "--node", "32"];
    args.extend(files.iter().map(String::as_str));
    let o = chair(&args);
    succeeded(&o, "chair eds on the public files");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("e35.eds: \"example\" by \"Manufacturer\", vendor 0x000000FF, product 0x00000001; 995 objects (as node 32)\n  note: [DeviceInfo] VendorNumber = 0x65, but 0x1018 sub 1 holds 0xFF"),
        "{out}"
    );
    assert!(
        out.contains("  TPDO 1: COB-ID 0x400001A0 (CAN id 0x1A0), valid, no RTR, transmission type 1: 0x606Csub0 32 bits, 0x6041sub0 16 bits"),
        "{out}"
    );
    assert!(
        out.contains("  RPDO 2: COB-ID 0x80000320 (CAN id 0x320), disabled"),
        "{out}"
    );
    assert!(
        out.contains("  TPDO 1: cannot be used: TPDO 1 maps object 0x6041sub0, which is missing"),
        "sample.eds's PDOs map objects it lacks: {out}"
    );
    assert_eq!(out.lines().filter(|l| !l.starts_with(' ')).count(), 7);

    // A broken file among good ones: named, and the exit status says so.
    let tmp = tempfile::tempdir().unwrap();
    let broken = tmp.path().join("broken.eds");
    std::fs::write(
        &broken,
        "[DeviceInfo]\nVendorNumber=7\n\n[6000]\nParameterName=Resolution\nDataType=0x0006\nAccessType=rw\nDefaultValue=0x1FFFF\n",
    )
    .unwrap();
    let o = chair(&["eds", &files[2], broken.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("broken.eds: object 0x6000sub0 (Resolution): DefaultValue 0x1FFFF does not fit a Unsigned16"),
        "{err}"
    );
    assert!(
        err.contains("1 of 2 device file(s) could not be read"),
        "{err}"
    );
}

#[test]
fn chair_check_loads_the_bus_and_refuses_a_broken_device_file() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("config");
    let copy = Command::new("cp")
        .args(["-r", repo_root().join("config").to_str().unwrap()])
        .arg(&config)
        .output()
        .unwrap();
    succeeded(&copy, "cp -r config");
    let check = || {
        Command::new(bin("chair"))
            .args(["check", "--config"])
            .arg(&config)
            .env("RUST_LOG", "warn")
            .output()
            .unwrap()
    };
    succeeded(&check(), "chair check of the shipped config");
    // The inclinometers' TPDO maps an object the file no longer has.
    let incl = config.join("canopen/inclinometer.eds");
    let text = std::fs::read_to_string(&incl).unwrap();
    std::fs::write(&incl, text.replace("[6010]", "[2FFF]")).unwrap();
    let o = check();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("canopen/bus.toml: incl1: object 0x6010sub0 (slope long16) is mapped on no enabled TPDO (unusable: inclinometer.eds: TPDO 1 maps object 0x6010sub0, which is missing)"),
        "{err}"
    );
}
