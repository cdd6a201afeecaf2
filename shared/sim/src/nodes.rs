//! The simulated devices' CANopen side: one `canopen::slave::Slave` per
//! device of the shipped bus (its dictionary from its description, NMT,
//! heartbeat, SDO server) and each drive's CiA 402 state machine, so io's
//! boot meets them as it would the chair's real devices. Their process data
//! is the plant's (the simulated chair's); here is whether they may send and
//! apply it: only operational devices do, only an enabled drive applies
//! torque.

use crate::faults::{DeviceFaults, FaultTarget};
use canopen::bus::Bus;
use canopen::cia402;
use canopen::emcy::Emergency;
use canopen::nmt::State;
use canopen::sdo::Object;
use canopen::slave::{Event, Slave};
use msgs::CanFrame;

struct Node {
    slave: Slave,
    drive: Option<cia402::Drive>,
    /// Its cable cut (`node-silent`): it sends nothing and takes nothing.
    silent: bool,
    /// A drive's fault whose cause lasts (its emergency code): a reset
    /// does not take.
    cause: Option<u16>,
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
                Node {
                    slave,
                    drive,
                    silent: false,
                    cause: None,
                }
            })
            .collect();
        Ok(Self { nodes, roles })
    }

    /// A service frame (NMT, SDO) from the master, at `now_s`.
    pub fn on_service(&mut self, f: &CanFrame, now_s: f64, out: &mut dyn FnMut(CanFrame)) {
        for n in self.nodes.iter_mut().filter(|n| !n.silent) {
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
        for n in self.nodes.iter_mut().filter(|n| !n.silent) {
            n.slave.poll(now_s, out);
        }
    }

    fn operational(&self, i: usize) -> bool {
        let n = &self.nodes[i];
        !n.silent && n.slave.state() == Some(State::Operational)
    }

    /// The node a fault's target names, if it names a device.
    fn node_of(&self, target: FaultTarget) -> Option<usize> {
        use FaultTarget as T;
        let r = &self.roles;
        Some(match target {
            T::TorqueLeft => r.torque[0],
            T::TorqueRight => r.torque[1],
            T::EncoderLeft | T::DriveLeft => r.drive[0],
            T::EncoderRight | T::DriveRight => r.drive[1],
            T::Incl1 => r.incl[0],
            T::Incl2 => r.incl[1],
            T::Brake => r.brake,
            _ => return None,
        })
    }

    /// This period's device faults (`node-silent`, a drive's fault with
    /// its emergency), as `faults` has them at `t_s`. A drive whose fault
    /// begins sends its emergency through `out`.
    pub fn apply_faults(
        &mut self,
        faults: &mut DeviceFaults,
        t_s: f64,
        out: &mut dyn FnMut(CanFrame),
    ) {
        for target in faults.resets_due(t_s) {
            if let Some(i) = self.node_of(target) {
                self.restart(i, t_s, out);
            }
        }
        for target in FaultTarget::ALL {
            if let Some(i) = self.node_of(target)
                && !matches!(target, FaultTarget::EncoderLeft | FaultTarget::EncoderRight)
            {
                self.nodes[i].silent = faults.node_silent(t_s, target);
            }
        }
        for (side, target) in [FaultTarget::DriveLeft, FaultTarget::DriveRight]
            .into_iter()
            .enumerate()
        {
            let n = &mut self.nodes[self.roles.drive[side]];
            n.cause = faults.drive_fault(t_s, target);
            let (Some(code), Some(d)) = (n.cause, n.drive.as_mut()) else {
                continue;
            };
            if d.state() != cia402::State::Fault {
                d.fault();
                n.slave.set(o(0x6041, 0), i64::from(d.state().statusword()));
                // 0x1001: bit 0 generic, bit 1 current, bit 3 temperature.
                let register = if code == 0x4310 { 0x09 } else { 0x03 };
                if !n.silent {
                    out(Emergency {
                        node: n.slave.node(),
                        code,
                        register,
                        vendor: [0; 5],
                    }
                    .frame());
                }
            }
        }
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

    /// The `i`-th device restarts (power glitch): its application and
    /// dictionary reset, its boot-up message, pre-operational.
    fn restart(&mut self, i: usize, now_s: f64, out: &mut dyn FnMut(CanFrame)) {
        let n = &mut self.nodes[i];
        if let Some(d) = n.drive.as_mut() {
            *d = cia402::Drive::new();
        }
        let silent = n.silent;
        n.slave.boot(true, now_s, &mut |f| {
            if !silent {
                out(f)
            }
        });
        if let Some(d) = n.drive {
            n.slave.set(o(0x6041, 0), i64::from(d.state().statusword()));
        }
    }

    /// A drive's controlword from its command PDO. A fault reset that
    /// takes sends the emergency's end (code 0); one while the cause lasts
    /// does not take.
    pub fn controlword(&mut self, side: usize, cw: u16, out: &mut dyn FnMut(CanFrame)) {
        let n = &mut self.nodes[self.roles.drive[side]];
        if let Some(d) = n.drive.as_mut() {
            let was = d.state();
            let mut s = d.controlword(cw);
            if was == cia402::State::Fault && s != cia402::State::Fault {
                if n.cause.is_some() {
                    d.fault();
                    s = d.state();
                } else {
                    out(Emergency {
                        node: n.slave.node(),
                        code: 0,
                        register: 0,
                        vendor: [0; 5],
                    }
                    .frame());
                }
            }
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
