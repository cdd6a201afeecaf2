//! The simulated devices' CANopen side: one `canopen::slave::Slave` per
//! device of the shipped bus (its dictionary from its description, NMT,
//! heartbeat, SDO server) and each drive's CiA 402 state machine, so io's
//! boot meets them as it would the chair's real devices. Their process data
//! is the plant's (the simulated chair's); here is whether they may send and
//! apply it: only operational devices do, only an enabled drive applies
//! torque.

use canopen::bus::Bus;
use canopen::cia402;
use canopen::nmt::State;
use canopen::sdo::Object;
use canopen::slave::{Event, Slave};
use msgs::CanFrame;

struct Node {
    slave: Slave,
    drive: Option<cia402::Drive>,
}

/// The chair's devices by role, as indices into the bus's nodes.
#[derive(Debug, Clone, Copy)]
struct Roles {
    drive: [usize; 2],
    torque: [usize; 2],
    incl: [usize; 2],
    brake: usize,
}

pub struct SimNodes {
    nodes: Vec<Node>,
    roles: Roles,
}

const fn o(index: u16, sub: u8) -> Object {
    Object { index, sub }
}

impl SimNodes {
    /// The devices of `bus`, powered up (booted, pre-operational: the
    /// master's reset has them boot again, and it hears that).
    pub fn new(bus: &Bus) -> Result<Self, String> {
        let at = |name: &str| {
            bus.nodes
                .iter()
                .position(|n| n.name == name)
                .ok_or_else(|| format!("the bus has no device {name}"))
        };
        let roles = Roles {
            drive: [at("drive_left")?, at("drive_right")?],
            torque: [at("torque_left")?, at("torque_right")?],
            incl: [at("incl1")?, at("incl2")?],
            brake: at("brake")?,
        };
        let nodes = bus
            .nodes
            .iter()
            .enumerate()
            .map(|(i, n)| {
                let mut slave = Slave::new(&n.device, n.node);
                let drive = roles.drive.contains(&i).then(cia402::Drive::new);
                if let Some(d) = drive {
                    slave.set(o(0x6041, 0), i64::from(d.state().statusword()));
                    // Cyclic synchronous torque is the only mode these drives have.
                    slave.allow_only(o(0x6060, 0), &[10]);
                }
                slave.boot(true, 0.0, &mut |_| {});
                Node { slave, drive }
            })
            .collect();
        Ok(Self { nodes, roles })
    }

    /// A service frame (NMT, SDO) from the master, at `now_s`.
    pub fn on_service(&mut self, f: &CanFrame, now_s: f64, out: &mut dyn FnMut(CanFrame)) {
        for n in &mut self.nodes {
            let event = n.slave.on_frame(f, now_s, out);
            let Some(drive) = n.drive.as_mut() else {
                continue;
            };
            match event {
                Some(Event::Nmt(canopen::nmt::Command::ResetNode)) => {
                    // The application restarts: the drive with it.
                    *drive = cia402::Drive::new();
                    n.slave
                        .set(o(0x6041, 0), i64::from(drive.state().statusword()));
                }
                Some(Event::Written(object)) if object.index == 0x6060 => {
                    let mode = n.slave.get(object).unwrap_or(0);
                    n.slave.set(o(0x6061, 0), mode);
                }
                Some(Event::Written(object)) if object.index == 0x6040 => {
                    let cw = n.slave.get(object).unwrap_or(0) as u16;
                    let s = drive.controlword(cw);
                    n.slave.set(o(0x6041, 0), i64::from(s.statusword()));
                }
                _ => {}
            }
        }
    }

    /// The passing of time: heartbeats.
    pub fn poll(&mut self, now_s: f64, out: &mut dyn FnMut(CanFrame)) {
        for n in &mut self.nodes {
            n.slave.poll(now_s, out);
        }
    }

    fn operational(&self, i: usize) -> bool {
        self.nodes[i].slave.state() == Some(State::Operational)
    }

    /// Whether each rim torque sensor, drive, inclinometer and the brake may
    /// send or take process data (operational).
    pub fn torque_operational(&self) -> [bool; 2] {
        self.roles.torque.map(|i| self.operational(i))
    }
    pub fn drive_operational(&self) -> [bool; 2] {
        self.roles.drive.map(|i| self.operational(i))
    }
    pub fn incl_operational(&self) -> [bool; 2] {
        self.roles.incl.map(|i| self.operational(i))
    }
    pub fn brake_operational(&self) -> bool {
        self.operational(self.roles.brake)
    }

    /// A drive's controlword from its command PDO.
    pub fn controlword(&mut self, side: usize, cw: u16) {
        let n = &mut self.nodes[self.roles.drive[side]];
        if let Some(d) = n.drive.as_mut() {
            let s = d.controlword(cw);
            n.slave.set(o(0x6041, 0), i64::from(s.statusword()));
        }
    }

    pub fn statusword(&self, side: usize) -> u16 {
        self.nodes[self.roles.drive[side]]
            .drive
            .map_or(0, |d| d.state().statusword())
    }

    /// Whether a drive applies torque: operational and Operation enabled.
    pub fn drive_enabled(&self) -> [bool; 2] {
        self.roles
            .drive
            .map(|i| self.operational(i) && self.nodes[i].drive.is_some_and(|d| d.enabled()))
    }
}
