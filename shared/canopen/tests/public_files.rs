use canopen::NodeId;
use canopen::eds::Device;

#[test]
fn probe() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    for f in [
        "python-canopen/sample.eds",
        "python-canopen/datatypes.eds",
        "python-canopen/e35.eds",
        "canopennode/DS301_profile.eds",
        "canopendemo/demoDevice.eds",
        "ros2_canopen/cia402_slave.eds",
        "ros2_canopen/prbt_0_1.dcf",
    ] {
        let text = std::fs::read_to_string(dir.join(f)).unwrap();
        match Device::parse(f, &text, NodeId::new(1).unwrap()) {
            Ok(d) => {
                println!("{f}: ok {} objects", d.objects().count());
                for t in [false, true] {
                    for n in 1..=4 {
                        println!(
                            "  {t} {n}: {:?}",
                            d.mapping(t, n).map(|m| m.map(|m| m.entries.len()))
                        );
                    }
                }
            }
            Err(e) => println!("{f}: ERR {e}"),
        }
    }
}
