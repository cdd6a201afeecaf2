//! The simulated devices' descriptions, compiled in: the plant's devices are
//! these products (as a real device's EDS is its vendor's, whatever a
//! configuration says). They are `config/canopen/` as built, so io, which
//! reads its configuration folder's, meets the same unless they were changed
//! after the build; a changed one meets the simulated devices at their boot.

use canopen::bus::Bus;
use std::path::Path;
use std::sync::OnceLock;

const BUS: &str = include_str!("../../../config/canopen/bus.toml");

fn eds(name: &str) -> Result<String, String> {
    Ok(match name {
        "hub-drive.eds" => include_str!("../../../config/canopen/hub-drive.eds"),
        "inclinometer.eds" => include_str!("../../../config/canopen/inclinometer.eds"),
        "rim-torque.eds" => include_str!("../../../config/canopen/rim-torque.eds"),
        "brake.eds" => include_str!("../../../config/canopen/brake.eds"),
        other => return Err(format!("{other} is not a simulated device's description")),
    }
    .to_string())
}

/// The shipped bus (`config/canopen/bus.toml` as built).
pub fn shipped_bus() -> &'static Bus {
    static BUS_ONCE: OnceLock<Bus> = OnceLock::new();
    BUS_ONCE.get_or_init(|| {
        Bus::parse(Path::new("config/canopen/bus.toml"), BUS, &eds)
            .expect("the shipped bus description is valid (tested)")
    })
}
