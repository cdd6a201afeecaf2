//! `chair bus-load`: the CANopen bus's cyclic traffic as the device
//! descriptions set it up, worst case per frame, against CiA 301's bit rates.

use anyhow::{Result, anyhow};
use canopen::bus::{Bus, worst_case_bits};
use std::fmt::Write;
use std::path::Path;

/// The markdown table of the bus at `path` at `sync_hz` SYNCs a second.
pub fn table(path: &Path, sync_hz: f64) -> Result<String> {
    let bus = Bus::load(path).map_err(|e| anyhow!(e))?;
    let load = bus.cyclic_load(sync_hz);
    let mut t = String::new();
    writeln!(
        t,
        "| frame | COB-ID | bytes | worst-case bits | per s | kbit/s |"
    )?;
    writeln!(t, "|---|---|---|---|---|---|")?;
    for l in &load.frames {
        let bits = worst_case_bits(l.dlc);
        writeln!(
            t,
            "| {} | 0x{:03X} | {} | {bits} | {:.0} | {:.2} |",
            l.what,
            l.cob_id,
            l.dlc,
            l.per_s,
            f64::from(bits) * l.per_s / 1000.0
        )?;
    }
    writeln!(
        t,
        "\nAt {sync_hz:.0} Hz: {:.1} kbit/s worst case, {:.1} % of 250 kbit/s, {:.1} % of 500 kbit/s (configured: {} kbit/s).",
        load.bits_per_s() / 1000.0,
        100.0 * load.share(250),
        100.0 * load.share(500),
        bus.bitrate_kbit_s
    )?;
    Ok(t)
}
