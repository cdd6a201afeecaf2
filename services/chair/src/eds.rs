//! `chair eds FILE...`: what the device-file reader makes of a vendor's
//! EDS or DCF (CiA 306), as the master would boot it: the identity, the
//! number of objects, and each PDO (number, COB-ID with its flag bits,
//! valid, RTR, transmission type, the mapped objects and their bits), or
//! why it cannot be used.

use canopen::NodeId;
use canopen::eds::{Device, is_dummy};
use canopen::pdo::{COB_ID_INVALID, COB_ID_NO_RTR, Pdo};
use std::fmt::Write;
use std::path::Path;

/// `chair eds FILES --node N`: each file's report on stdout, each one that
/// cannot be read on stderr; an error if any could not be.
pub fn run(files: &[std::path::PathBuf], node: u8) -> anyhow::Result<()> {
    let node =
        NodeId::new(node).ok_or_else(|| anyhow::anyhow!("--node {node}: a node id is 1..=127"))?;
    let mut failed = 0;
    for f in files {
        match describe(f, node) {
            Ok(report) => print!("{report}"),
            Err(e) => {
                eprintln!("error: {e}");
                failed += 1;
            }
        }
    }
    if failed > 0 {
        anyhow::bail!(
            "{failed} of {} device file(s) could not be read",
            files.len()
        );
    }
    Ok(())
}

/// The report of `path` read as node `node`, or why it cannot be read.
pub fn describe(path: &Path, node: NodeId) -> Result<String, String> {
    let text = bounded::read_text(path, bounded::TEXT_MAX_BYTES)
        .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let name = path.display().to_string();
    let d = Device::parse(&name, &text, node).map_err(|e| e.to_string())?;
    let id = |v: Option<u32>| v.map_or("not given".to_string(), |v| format!("0x{v:08X}"));
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{name}: {:?} by {:?}, vendor {}, product {}; {} objects (as node {})",
        d.product_name,
        d.vendor_name,
        id(d.vendor_id),
        id(d.product_code),
        d.objects().count(),
        node.get()
    );
    for note in &d.notes {
        let _ = writeln!(out, "  note: {note}");
    }
    let mut any = false;
    for transmit in [false, true] {
        let kind = if transmit { "TPDO" } else { "RPDO" };
        for n in Pdo::numbers(&d, transmit) {
            any = true;
            match Pdo::of(&d, node, transmit, n) {
                Ok(Some(p)) => {
                    let state = if p.valid {
                        "valid"
                    } else if p.cob_word & COB_ID_INVALID != 0 {
                        "disabled"
                    } else {
                        "maps nothing: left disabled"
                    };
                    let rtr = if p.cob_word & COB_ID_NO_RTR != 0 {
                        "no RTR"
                    } else {
                        "RTR allowed"
                    };
                    let map: Vec<String> = p
                        .mapping
                        .entries
                        .iter()
                        .map(|(o, bits)| {
                            if is_dummy(*o) {
                                format!("dummy 0x{:04X} {bits} bits", o.index)
                            } else {
                                format!("{o} {bits} bits")
                            }
                        })
                        .collect();
                    let _ = writeln!(
                        out,
                        "  {kind} {n}: COB-ID 0x{:08X} (CAN id 0x{:03X}), {state}, {rtr}, transmission type {}{}: {}",
                        p.cob_word,
                        p.cob_id,
                        p.transmission_type,
                        if p.event_timer_ms > 0 {
                            format!(", event timer {} ms", p.event_timer_ms)
                        } else {
                            String::new()
                        },
                        if map.is_empty() {
                            "nothing mapped".to_string()
                        } else {
                            map.join(", ")
                        }
                    );
                }
                Ok(None) => {
                    let _ = writeln!(out, "  {kind} {n}: no mapping parameter: left disabled");
                }
                Err(e) => {
                    let _ = writeln!(out, "  {kind} {n}: cannot be used: {}", e.what);
                }
            }
        }
    }
    if !any {
        let _ = writeln!(out, "  no PDOs");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_drive_is_described_pdo_by_pdo_and_a_bad_file_named() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/canopen");
        let r = describe(&dir.join("hub-drive.eds"), NodeId::new(1).unwrap()).unwrap();
        assert!(r.contains("vendor 0x00000000, product 0x00000402"), "{r}");
        assert!(
            r.contains("  RPDO 1: COB-ID 0x00000201 (CAN id 0x201), valid, RTR allowed, transmission type 1, event timer 50 ms: 0x6040sub0 16 bits, 0x6071sub0 16 bits"),
            "{r}"
        );
        assert!(r.contains("  TPDO 2: COB-ID 0x00000281 (CAN id 0x281), valid, RTR allowed, transmission type 10: 0x606Csub0 32 bits"), "{r}");
        let tmp = std::env::temp_dir().join(format!("chair-eds-{}.eds", std::process::id()));
        std::fs::write(&tmp, "[DeviceInfo]\nVendorNumber=1\n\n[2000]\nParameterName=X\nDataType=0x0005\nAccessType=rw\nDefaultValue=999\n").unwrap();
        let e = describe(&tmp, NodeId::new(1).unwrap()).unwrap_err();
        assert!(
            e.ends_with("object 0x2000sub0 (X): DefaultValue 999 does not fit a Unsigned8"),
            "{e}"
        );
        std::fs::remove_file(&tmp).ok();
        let e = describe(Path::new("/nowhere.eds"), NodeId::new(1).unwrap()).unwrap_err();
        assert!(e.starts_with("/nowhere.eds: cannot read"), "{e}");
    }
}
