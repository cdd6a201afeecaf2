//! The chair's bus as `config/canopen/bus.toml` describes it: its devices
//! (name, node id, description, profile), the heartbeat they produce, the
//! boot's timeouts and the bit rate; and the load the cyclic traffic puts
//! on it.

use crate::eds::Device;
use crate::master::{BootTimes, NodeConfig, cst_drive_profile, read_profile};
use crate::pdo::Pdo;
use crate::sdo::Object;
use crate::{NodeId, cob};
use serde::Deserialize;
use std::path::Path;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BusFile {
    bitrate_kbit_s: u32,
    heartbeat_ms: u16,
    heartbeat_lost_ms: u16,
    boot_up_timeout_s: f64,
    sdo_timeout_s: f64,
    start_timeout_s: f64,
    /// 0: SYNCs without a counter; 2..=240: with one, written to every
    /// device's 0x1019.
    sync_counter_overflow: u8,
    device: Vec<DeviceEntry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DeviceEntry {
    name: String,
    node: u8,
    eds: String,
    #[serde(default)]
    profile: Option<Profile>,
    /// Objects configured for this device beyond its file (as a DCF's
    /// `ParameterValue`: written at boot), by section name: `"1A00sub1" =
    /// 0x60410010`, `"1800sub1" = "$NODEID+0x40000180"`.
    #[serde(default)]
    set: std::collections::BTreeMap<String, toml::Value>,
}

/// What the master sets up beyond CiA 301.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    /// CiA 402 in cyclic synchronous torque, enabled at boot.
    CstDrive,
    /// CiA 410: its resolution (0x6000) read at boot.
    Inclinometer,
    /// CiA 404: its decimal digits (0x6132 sub 1) read at boot.
    AnalogInput,
}

/// The bus: its devices as the master boots them.
#[derive(Debug, Clone)]
pub struct Bus {
    pub bitrate_kbit_s: u32,
    pub times: BootTimes,
    /// In operation, a device whose heartbeat has not come for this long
    /// is lost (the master's heartbeat consumer time, s).
    pub heartbeat_lost_s: f64,
    /// 0: SYNCs carry no counter; else the counter's overflow (0x1019).
    pub sync_counter_overflow: u8,
    pub nodes: Vec<NodeConfig>,
}

/// CiA 301's bit rates (kbit/s).
pub const BIT_RATES_KBIT_S: [u32; 8] = [10, 20, 50, 125, 250, 500, 800, 1000];

impl Bus {
    /// Read the bus description at `path`; the EDS files it names are beside it.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = bounded::read_text(path, bounded::TEXT_MAX_BYTES)
            .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        Self::parse(path, &text, &|name| {
            bounded::read_text(&dir.join(name), bounded::TEXT_MAX_BYTES)
        })
    }

    /// A bus description's `text` (`origin` names it in errors); `eds`
    /// gives the text of a description it names.
    pub fn parse(
        origin: &Path,
        text: &str,
        eds: &dyn Fn(&str) -> Result<String, String>,
    ) -> Result<Self, String> {
        let path = origin;
        let at = |what: String| format!("{}: {what}", path.display());
        let file: BusFile = toml::from_str(text).map_err(|e| at(e.to_string()))?;
        if !BIT_RATES_KBIT_S.contains(&file.bitrate_kbit_s) {
            return Err(at(format!(
                "bitrate_kbit_s = {} is none of CiA 301's {BIT_RATES_KBIT_S:?}",
                file.bitrate_kbit_s
            )));
        }
        if file.heartbeat_ms == 0 {
            return Err(at(
                "heartbeat_ms = 0: the master watches every device's heartbeat".into(),
            ));
        }
        if file.heartbeat_lost_ms <= file.heartbeat_ms {
            return Err(at(format!(
                "heartbeat_lost_ms = {} must exceed heartbeat_ms = {} (a beat's jitter is no loss)",
                file.heartbeat_lost_ms, file.heartbeat_ms
            )));
        }
        for (key, v) in [
            ("boot_up_timeout_s", file.boot_up_timeout_s),
            ("sdo_timeout_s", file.sdo_timeout_s),
            ("start_timeout_s", file.start_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(at(format!("{key} = {v} must be positive")));
            }
        }
        let overflow = file.sync_counter_overflow;
        if overflow == 1 || overflow > 240 {
            return Err(at(format!(
                "sync_counter_overflow = {overflow}: CiA 301 allows 0 (no counter) or 2..=240"
            )));
        }
        let mut nodes: Vec<NodeConfig> = Vec::new();
        for d in &file.device {
            let node = NodeId::new(d.node)
                .ok_or_else(|| at(format!("device {}: node {} is not 1..=127", d.name, d.node)))?;
            if let Some(other) = nodes.iter().find(|n| n.node == node || n.name == d.name) {
                return Err(at(format!(
                    "device {} (node {}) clashes with device {} (node {})",
                    d.name,
                    d.node,
                    other.name,
                    other.node.get()
                )));
            }
            let eds = eds(&d.eds)
                .map_err(|e| at(format!("device {}: cannot read {}: {e}", d.name, d.eds)))?;
            let mut device = Device::parse(&d.eds, &eds, node)
                .map_err(|e| at(format!("device {}: {e}", d.name)))?;
            for (object, value) in &d.set {
                let text = match value {
                    toml::Value::Integer(i) => i.to_string(),
                    toml::Value::String(s) => s.clone(),
                    other => {
                        return Err(at(format!(
                            "device {}: set.{object} = {other}: an integer or a string such as \"$NODEID+0x180\"",
                            d.name
                        )));
                    }
                };
                device
                    .configure(object, &text, node)
                    .map_err(|e| at(format!("device {}: set.{object}: {e}", d.name)))?;
            }
            // A PDO that cannot be used is left disabled at boot; it stops
            // only what needs it (`can::Codec` names it then).
            if overflow != 0
                && device
                    .entry(Object {
                        index: 0x1019,
                        sub: 0,
                    })
                    .is_none()
            {
                return Err(at(format!(
                    "device {}: {} has no 0x1019 (synchronous counter overflow), so it takes only SYNCs without a counter: set sync_counter_overflow = 0",
                    d.name, d.eds
                )));
            }
            let o = |index, sub| Object { index, sub };
            nodes.push(NodeConfig {
                name: d.name.clone(),
                node,
                device,
                heartbeat_ms: file.heartbeat_ms,
                sync_counter_overflow: overflow,
                profile: match d.profile {
                    Some(Profile::CstDrive) => cst_drive_profile(),
                    Some(Profile::Inclinometer) => read_profile(&[(o(0x6000, 0), "resolution")]),
                    Some(Profile::AnalogInput) => {
                        read_profile(&[(o(0x6132, 1), "AI decimal digits PV")])
                    }
                    None => Vec::new(),
                },
            });
        }
        // Two producers of one CAN id would garble each other's frames.
        let mut producers: Vec<(u32, String)> = Vec::new();
        for n in &nodes {
            for k in Pdo::numbers(&n.device, true) {
                if let Ok(Some(p)) = Pdo::of(&n.device, n.node, true, k)
                    && p.valid
                {
                    let who = format!("{} TPDO {k}", n.name);
                    if let Some((_, other)) = producers.iter().find(|(id, _)| *id == p.cob_id) {
                        return Err(at(format!(
                            "{who} and {other} both send on CAN id 0x{:03X}",
                            p.cob_id
                        )));
                    }
                    producers.push((p.cob_id, who));
                }
            }
        }
        Ok(Self {
            bitrate_kbit_s: file.bitrate_kbit_s,
            times: BootTimes {
                boot_up_s: file.boot_up_timeout_s,
                sdo_s: file.sdo_timeout_s,
                start_s: file.start_timeout_s,
            },
            heartbeat_lost_s: f64::from(file.heartbeat_lost_ms) / 1000.0,
            sync_counter_overflow: overflow,
            nodes,
        })
    }

    /// The node called `name`.
    pub fn node(&self, name: &str) -> Option<&NodeConfig> {
        self.nodes.iter().find(|n| n.name == name)
    }

    /// The cyclic traffic at `sync_hz` (a SYNC with its counter, the
    /// synchronous PDOs each way, every device's heartbeat).
    pub fn cyclic_load(&self, sync_hz: f64) -> Load {
        let counter = self.sync_counter_overflow != 0;
        let mut frames = vec![LoadLine {
            what: if counter { "SYNC (counter)" } else { "SYNC" }.into(),
            cob_id: cob::SYNC,
            dlc: u8::from(counter),
            per_s: sync_hz,
        }];
        for n in &self.nodes {
            for transmit in [false, true] {
                for k in Pdo::numbers(&n.device, transmit) {
                    let Ok(Some(p)) = Pdo::of(&n.device, n.node, transmit, k) else {
                        continue;
                    };
                    if !p.valid {
                        continue;
                    }
                    let every = f64::from(p.transmission_type.clamp(1, 240));
                    frames.push(LoadLine {
                        what: format!(
                            "{} {}PDO {k}{}",
                            n.name,
                            if transmit { "T" } else { "R" },
                            if every > 1.0 {
                                format!(" (every {every} SYNC)")
                            } else {
                                String::new()
                            }
                        ),
                        cob_id: p.cob_id,
                        dlc: p.dlc(),
                        per_s: sync_hz / every,
                    });
                }
            }
            frames.push(LoadLine {
                what: format!("{} heartbeat", n.name),
                cob_id: cob::heartbeat(n.node),
                dlc: 1,
                per_s: 1000.0 / f64::from(n.heartbeat_ms.max(1)),
            });
        }
        Load { frames }
    }
}

/// One kind of frame of the cyclic traffic.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadLine {
    pub what: String,
    pub cob_id: u32,
    pub dlc: u8,
    pub per_s: f64,
}

/// The worst-case length of a standard (11-bit) data frame of `dlc` bytes
/// on the wire, with the most stuff bits and the 3-bit interframe space
/// (Davis, Burns, Bril, Lukkien 2007, "Controller Area Network (CAN)
/// schedulability analysis: refuted, revisited and revised", eq. 3).
pub fn worst_case_bits(dlc: u8) -> u32 {
    let n = u32::from(dlc);
    47 + 8 * n + (34 + 8 * n - 1) / 4
}

#[derive(Debug, Clone, PartialEq)]
pub struct Load {
    pub frames: Vec<LoadLine>,
}

impl Load {
    /// Bits on the bus per second, worst case.
    pub fn bits_per_s(&self) -> f64 {
        self.frames
            .iter()
            .map(|l| f64::from(worst_case_bits(l.dlc)) * l.per_s)
            .sum()
    }

    /// The share of a bus of `kbit_s` it takes.
    pub fn share(&self, kbit_s: u32) -> f64 {
        self.bits_per_s() / (f64::from(kbit_s) * 1000.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cia402;
    use crate::master::bench::{Bench, Device_};
    use crate::slave::Slave;

    fn o(index: u16, sub: u8) -> Object {
        Object { index, sub }
    }

    fn shipped() -> Bus {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/canopen/bus.toml");
        Bus::load(&path).unwrap()
    }

    #[test]
    fn the_shipped_bus_has_the_chairs_seven_devices_and_fits_at_250_kbit_s() {
        let bus = shipped();
        assert_eq!(bus.nodes.len(), 7);
        assert_eq!(bus.node("drive_right").unwrap().node.get(), 2);
        assert!(!bus.node("drive_left").unwrap().profile.is_empty());
        assert!(bus.node("brake").unwrap().profile.is_empty());
        let load = bus.cyclic_load(100.0);
        // SYNC, 2 x (RPDO 1, TPDO 1, TPDO 2), 2 + 2 TPDO 1, brake RPDO 1, 7 heartbeats.
        assert_eq!(load.frames.len(), 1 + 6 + 4 + 1 + 7);
        assert!(load.share(250) <= 0.5, "{:.3}", load.share(250));
        assert!((load.share(500) - load.share(250) / 2.0).abs() < 1e-12);
    }

    #[test]
    fn frame_lengths_are_the_worst_case_with_stuff_bits() {
        // 0 bytes: 47 bits + 8 stuff bits; 8 bytes: 111 + 24.
        assert_eq!(worst_case_bits(0), 55);
        assert_eq!(worst_case_bits(8), 135);
        assert_eq!(worst_case_bits(2), 75);
    }

    #[test]
    fn a_bad_bus_description_is_told_by_file_device_and_key() {
        let dir = std::env::temp_dir().join(format!("canopen-bus-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let shipped_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/canopen");
        let text = std::fs::read_to_string(shipped_dir.join("bus.toml")).unwrap();
        for f in [
            "hub-drive.eds",
            "inclinometer.eds",
            "rim-torque.eds",
            "brake.eds",
        ] {
            std::fs::copy(shipped_dir.join(f), dir.join(f)).unwrap();
        }
        let attempt = |text: &str| {
            let p = dir.join("bus.toml");
            std::fs::write(&p, text).unwrap();
            Bus::load(&p).unwrap_err()
        };
        let e = attempt(&text.replace("node = 0x12", "node = 0x11"));
        assert!(
            e.ends_with("device incl2 (node 17) clashes with device incl1 (node 17)"),
            "{e}"
        );
        let e = attempt(&text.replace("node = 0x31", "node = 200"));
        assert!(e.ends_with("device brake: node 200 is not 1..=127"), "{e}");
        let e = attempt(&text.replace("bitrate_kbit_s = 250", "bitrate_kbit_s = 300"));
        assert!(
            e.contains("bitrate_kbit_s = 300 is none of CiA 301's"),
            "{e}"
        );
        let e = attempt(&text.replace("heartbeat_lost_ms = 250", "heartbeat_lost_ms = 100"));
        assert!(
            e.contains("heartbeat_lost_ms = 100 must exceed heartbeat_ms = 100"),
            "{e}"
        );
        let e = attempt(&text.replace("\"brake.eds\"", "\"nowhere.eds\""));
        assert!(e.contains("device brake: cannot read nowhere.eds"), "{e}");
        let e = attempt(&text.replace("profile = \"cst-drive\"", "profile = \"servo\""));
        assert!(e.contains("unknown variant `servo`"), "{e}");
        // A description with a PDO over 8 bytes.
        let drive = std::fs::read_to_string(dir.join("hub-drive.eds")).unwrap();
        std::fs::write(
            dir.join("long.eds"),
            drive.replace("DefaultValue=0x60640020", "DefaultValue=0x60640020\n\n[1A00sub4]\nParameterName=Mapping entry 4\nObjectType=0x7\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x606C0020")
                .replacen("DefaultValue=3\nPDOMapping=0\n\n[1A00sub1]", "DefaultValue=4\nPDOMapping=0\n\n[1A00sub1]", 1),
        )
        .unwrap();
        // It stops only what needs that PDO (the codec says so), not the bus.
        let p = dir.join("bus.toml");
        std::fs::write(&p, text.replacen("\"hub-drive.eds\"", "\"long.eds\"", 1)).unwrap();
        let bus = Bus::load(&p).unwrap();
        let left = bus.node("drive_left").unwrap();
        let e = Pdo::of(&left.device, left.node, true, 1).unwrap_err();
        assert_eq!(
            e.to_string(),
            "long.eds: TPDO 1 (1A00) maps 96 bits: over a frame's 8 bytes"
        );
        // The SYNC counter: CiA 301's values, and every device able to take it.
        let e = attempt(&text.replace("sync_counter_overflow = 240", "sync_counter_overflow = 1"));
        assert!(
            e.contains("sync_counter_overflow = 1: CiA 301 allows 0 (no counter) or 2..=240"),
            "{e}"
        );
        let brake = std::fs::read_to_string(dir.join("brake.eds")).unwrap();
        let at = brake.find("[1019]").unwrap();
        let end = at + brake[at..].find("\n\n").unwrap();
        std::fs::write(
            dir.join("old-brake.eds"),
            format!("{}{}", &brake[..at], &brake[end..]),
        )
        .unwrap();
        let e = attempt(&text.replace("\"brake.eds\"", "\"old-brake.eds\""));
        assert!(
            e.contains("device brake: old-brake.eds has no 0x1019 (synchronous counter overflow)"),
            "{e}"
        );
        let no_counter = text
            .replace("sync_counter_overflow = 240", "sync_counter_overflow = 0")
            .replace("\"brake.eds\"", "\"old-brake.eds\"");
        std::fs::write(&p, no_counter).unwrap();
        let bus = Bus::load(&p).unwrap();
        assert_eq!(
            bus.cyclic_load(100.0).frames[0].dlc,
            0,
            "a SYNC without counter"
        );
        // Two devices sending on one CAN id.
        let incl = std::fs::read_to_string(dir.join("inclinometer.eds")).unwrap();
        std::fs::write(
            dir.join("clash.eds"),
            incl.replace("DefaultValue=$NODEID+0x180", "DefaultValue=0x191"),
        )
        .unwrap();
        let e = attempt(&text.replace(
            "name = \"incl2\"\nnode = 0x12\neds = \"inclinometer.eds\"",
            "name = \"incl2\"\nnode = 0x12\neds = \"clash.eds\"",
        ));
        assert!(
            e.contains("incl2 TPDO 1 and incl1 TPDO 1 both send on CAN id 0x191"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Both drives built from python-canopen's e35.eds (its TPDO COB-IDs with
    /// bit 30, its disabled PDOs, its node-0x20 DCF values, no 0x1019), changed
    /// only by the bus file (tools/vcan/e35/bus.toml), rated 10 N m where the
    /// file says 0.31: the strict devices boot, mapped as the chair needs, and
    /// the rating read is the drives'.
    #[test]
    fn drives_from_python_canopens_e35_boot_as_the_bus_file_sets_them() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let e35 = root.join("shared/canopen/tests/fixtures/python-canopen/e35.eds");
        let bus_path = root.join("tools/vcan/e35/bus.toml");
        let bus = Bus::parse(
            &bus_path,
            &std::fs::read_to_string(&bus_path).unwrap(),
            &|name| {
                let path = if name == "e35.eds" {
                    e35.clone()
                } else {
                    root.join("config/canopen").join(name)
                };
                std::fs::read_to_string(path).map_err(|e| e.to_string())
            },
        )
        .unwrap();
        assert_eq!(bus.sync_counter_overflow, 0);
        let rated = std::fs::read_to_string(&e35)
            .unwrap()
            .replace("DefaultValue=0x136", "DefaultValue=10000");
        let devices = bus
            .nodes
            .iter()
            .map(|n| {
                let is_drive = n.name.starts_with("drive");
                let d = if is_drive {
                    Device::parse("e35.eds", &rated, n.node).unwrap()
                } else {
                    n.device.clone()
                };
                Device_ {
                    slave: Slave::new(&d, n.node),
                    power_on_s: Some(0.0),
                    drive: is_drive.then(cia402::Drive::new),
                    transition_s: if is_drive { 0.05 } else { 0.0 },
                    shows: None,
                }
            })
            .collect();
        let mut b = Bench::new(bus.nodes.clone(), devices);
        b.run();
        assert!(
            b.boot.finished() && b.boot.first_error().is_none(),
            "{:?}",
            b.boot.first_error()
        );
        let drive = b.device(0x02);
        assert!(drive.drive.unwrap().enabled());
        assert_eq!(
            drive.slave.get(o(0x1800, 1)),
            Some(0x4000_0182),
            "bit 30 kept"
        );
        assert_eq!(
            drive.slave.get(o(0x1802, 1)),
            Some(0xC000_0382),
            "TPDO 3 off"
        );
        assert_eq!(
            drive.slave.get(o(0x1803, 1)),
            Some(0xC000_0482),
            "TPDO 4 maps nothing: off"
        );
        assert_eq!(
            drive.slave.get(o(0x1401, 1)),
            Some(0x8000_0302),
            "RPDO 2 as shipped: off"
        );
        assert_eq!(
            drive.slave.get(o(0x1014, 0)),
            Some(0x82),
            "its own EMCY id, not node 0x20's"
        );
        assert_eq!(drive.slave.get(o(0x6072, 0)), Some(5000));
        let cob: Vec<u32> = drive.slave.rpdos().iter().map(|p| p.cob_id).collect();
        assert_eq!(cob, [0x202]);
        let read = b
            .boot
            .reports()
            .into_iter()
            .find(|r| r.name == "drive_right")
            .unwrap()
            .read;
        assert_eq!(
            read.get(&o(0x6076, 0)),
            Some(&10_000),
            "the drive's rating, not its file's 0x136"
        );
        assert_eq!(read.get(&o(0x6072, 0)), Some(&5_000));
    }
}
