//! The master's test bench: the chair's devices as [`Slave`]s from the
//! shipped descriptions (a drive with its CiA 402 state machine, taking
//! its time where asked), the bus between them and the master's boot, on
//! fake time in 1 ms steps. The master's tests and the bus's use it.

use super::{Boot, BootTimes, NodeConfig, cst_drive_profile};
use crate::eds::Device;
use crate::sdo::Object;
use crate::slave::{Event, Slave};
use crate::{CanFrame, NodeId, cia402};
use std::collections::VecDeque;

pub(crate) const TIMES: BootTimes = BootTimes {
    boot_up_s: 2.0,
    sdo_s: 0.1,
    start_s: 0.5,
};

pub(crate) fn text(file: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/canopen")
        .join(file);
    std::fs::read_to_string(path).unwrap()
}

pub(crate) fn description(file: &str, node: NodeId) -> Device {
    Device::parse(file, &text(file), node).unwrap()
}

pub(crate) fn id(n: u8) -> NodeId {
    NodeId::new(n).unwrap()
}

/// The chair's seven devices: (name, node, file, a drive).
pub(crate) const DEVICES: [(&str, u8, &str, bool); 7] = [
    ("drive_left", 0x01, "hub-drive.eds", true),
    ("drive_right", 0x02, "hub-drive.eds", true),
    ("incl1", 0x11, "inclinometer.eds", false),
    ("incl2", 0x12, "inclinometer.eds", false),
    ("torque_left", 0x21, "rim-torque.eds", false),
    ("torque_right", 0x22, "rim-torque.eds", false),
    ("brake", 0x31, "brake.eds", false),
];

pub(crate) fn configs() -> Vec<NodeConfig> {
    DEVICES
        .iter()
        .map(|&(name, n, file, drive)| NodeConfig {
            name: name.into(),
            node: id(n),
            device: description(file, id(n)),
            heartbeat_ms: 100,
            sync_counter_overflow: 240,
            profile: if drive { cst_drive_profile() } else { vec![] },
        })
        .collect()
}

/// A device on the bench: its node, when it powers up, and a drive's
/// state machine where it is one.
pub(crate) struct Device_ {
    pub(crate) slave: Slave,
    pub(crate) power_on_s: Option<f64>,
    pub(crate) drive: Option<cia402::Drive>,
    /// How long a drive takes to show a CiA 402 transition in its
    /// statusword (0: at once).
    pub(crate) transition_s: f64,
    /// A statusword it shows from then.
    pub(crate) shows: Option<(f64, u16)>,
}

pub(crate) struct Bench {
    pub(crate) boot: Boot,
    pub(crate) devices: Vec<Device_>,
    pub(crate) now_s: f64,
    /// Frames on the bus, (from the master, frame).
    pub(crate) bus: VecDeque<(bool, CanFrame)>,
    pub(crate) log: Vec<(f64, CanFrame)>,
    /// Frames on this COB-ID from the devices are lost.
    pub(crate) mute: Option<u32>,
}

impl Bench {
    pub(crate) fn new(configs: Vec<NodeConfig>, devices: Vec<Device_>) -> Self {
        let mut bus = VecDeque::new();
        let boot = Boot::new(configs, TIMES, 0.0, &mut |f| bus.push_back((true, f)));
        Self {
            boot,
            devices,
            now_s: 0.0,
            bus,
            log: Vec::new(),
            mute: None,
        }
    }

    /// Every device as the shipped descriptions have it, powered at 0.
    pub(crate) fn chair() -> Self {
        let devices = DEVICES
            .iter()
            .map(|&(_, n, file, drive)| Device_ {
                slave: Slave::new(&description(file, id(n)), id(n)),
                power_on_s: Some(0.0),
                drive: drive.then(cia402::Drive::new),
                transition_s: 0.0,
                shows: None,
            })
            .collect();
        Self::new(configs(), devices)
    }

    pub(crate) fn device(&mut self, node: u8) -> &mut Device_ {
        self.devices
            .iter_mut()
            .find(|d| d.slave.node() == id(node))
            .unwrap()
    }

    /// Run until the boot has ended (or 10 s), in 1 ms steps.
    pub(crate) fn run(&mut self) {
        while !self.boot.finished() && self.now_s < 10.0 {
            let now = self.now_s;
            let mut from_devices = Vec::new();
            for d in &mut self.devices {
                if let Some((t, sw)) = d.shows
                    && t <= now + 1e-9
                {
                    d.shows = None;
                    d.slave.set(
                        Object {
                            index: 0x6041,
                            sub: 0,
                        },
                        i64::from(sw),
                    );
                }
                if d.power_on_s.is_some_and(|t| t <= now) {
                    d.power_on_s = None;
                    d.slave.boot(true, now, &mut |f| from_devices.push(f));
                }
            }
            while let Some((from_master, f)) = self.bus.pop_front() {
                self.log.push((now, f));
                if from_master {
                    for d in &mut self.devices {
                        let event = d.slave.on_frame(&f, now, &mut |r| from_devices.push(r));
                        if let (Some(Event::Written(o)), Some(drive)) = (event, d.drive.as_mut()) {
                            if o.index == 0x6060 {
                                let mode = d.slave.get(o).unwrap();
                                d.slave.set(
                                    Object {
                                        index: 0x6061,
                                        sub: 0,
                                    },
                                    mode,
                                );
                            }
                            if o.index == 0x6040 {
                                let cw = d.slave.get(o).unwrap() as u16;
                                let s = drive.controlword(cw);
                                d.shows = Some((now + d.transition_s, s.statusword()));
                                if d.transition_s == 0.0 {
                                    d.slave.set(
                                        Object {
                                            index: 0x6041,
                                            sub: 0,
                                        },
                                        i64::from(s.statusword()),
                                    );
                                    d.shows = None;
                                }
                            }
                        }
                    }
                } else {
                    let bus = &mut self.bus;
                    self.boot
                        .on_frame(&f, now, &mut |r| bus.push_back((true, r)));
                }
                self.carry(&mut from_devices);
            }
            for d in &mut self.devices {
                d.slave.poll(now, &mut |f| from_devices.push(f));
            }
            self.carry(&mut from_devices);
            let bus = &mut self.bus;
            self.boot.poll(now, &mut |r| bus.push_back((true, r)));
            self.now_s += 0.001;
        }
    }

    pub(crate) fn carry(&mut self, from_devices: &mut Vec<CanFrame>) {
        for r in from_devices.drain(..) {
            if Some(r.id) != self.mute {
                self.bus.push_back((false, r));
            }
        }
    }

    pub(crate) fn error(&self) -> String {
        self.boot.first_error().expect("a failed boot").to_string()
    }
}
