//! The monitor in scenarios on fake time: seven devices beating every
//! 100 ms, two CiA 402 drives (the simulated ones) answering the
//! controlwords, and one thing going wrong.

use super::*;
use canopen::cia402::{Drive, controlword as cw};

const PERIOD_S: f64 = 0.01;

struct Bench {
    m: BusMonitor,
    drives: [Drive; 2],
    /// Devices whose heartbeat is not sent.
    silent: Vec<usize>,
    /// The NMT state byte each device's heartbeat says.
    beat_byte: [u8; 7],
    tick: u64,
    events: Vec<BusEvent>,
}

/// The shipped bus's devices, in its order: the drives first, the brake last.
fn shipped() -> Vec<(String, NodeId)> {
    let nodes: Vec<_> = crate::shipped_bus()
        .nodes
        .iter()
        .map(|n| (n.name.clone(), n.node))
        .collect();
    assert_eq!(nodes[0].0, "drive_left");
    assert_eq!(nodes[1].0, "drive_right");
    assert_eq!(nodes[2].0, "incl1");
    assert_eq!(nodes[4].0, "torque_left");
    assert_eq!(nodes[6].0, "brake");
    nodes
}

impl Bench {
    fn new() -> Self {
        let nodes = shipped();
        let mut drives = [Drive::new(), Drive::new()];
        for d in &mut drives {
            for w in [cw::SHUTDOWN, cw::SWITCH_ON, cw::ENABLE_OPERATION] {
                d.controlword(w);
            }
        }
        Self {
            m: BusMonitor::new(&nodes, [0, 1], 6, 0.25),
            drives,
            silent: Vec::new(),
            beat_byte: [0x05; 7],
            tick: 0,
            events: Vec::new(),
        }
    }

    fn now_s(&self) -> f64 {
        self.tick as f64 * PERIOD_S
    }

    /// One cycle: SYNC, heartbeats due, the drives' statuswords, the
    /// controlwords back to the drives. Returns them.
    fn cycle(&mut self, at_rest: bool) -> [u16; 2] {
        self.m.begin(self.now_s());
        if self.tick.is_multiple_of(10) {
            for (i, (_, id)) in shipped().iter().enumerate() {
                if !self.silent.contains(&i) {
                    let f = CanFrame::new(0x700 + u32::from(id.get()), &[self.beat_byte[i]]);
                    assert!(self.m.on_frame(&f));
                }
            }
        }
        for (side, d) in self.drives.iter().enumerate() {
            if !self.silent.contains(&side) {
                self.m.on_statusword(side, d.state().statusword());
            }
        }
        self.m.end_of_intake();
        let words = self.m.controlwords(at_rest);
        for (side, d) in self.drives.iter_mut().enumerate() {
            if !self.silent.contains(&side) {
                d.controlword(words[side]);
            }
        }
        self.events.extend(self.m.take_events());
        self.tick += 1;
        words
    }

    fn run(&mut self, seconds: f64, at_rest: bool) -> [u16; 2] {
        let mut last = [0; 2];
        for _ in 0..(seconds / PERIOD_S).round() as usize {
            last = self.cycle(at_rest);
        }
        last
    }

    fn assert_both_enabled(&self) {
        assert!(self.m.may_drive(), "{:?}", self.m.ready());
        assert_eq!(
            self.drives.map(|d| d.state()),
            [DriveState::OperationEnabled; 2]
        );
    }

    fn events(&mut self) -> Vec<String> {
        std::mem::take(&mut self.events)
            .iter()
            .map(|e| e.to_string())
            .collect()
    }
}

#[test]
fn a_healthy_bus_keeps_both_drives_enabled() {
    let mut b = Bench::new();
    let words = b.run(2.0, false);
    assert_eq!(words, [cw::ENABLE_OPERATION; 2]);
    assert!(b.m.may_drive());
    assert_eq!(b.events(), Vec::<String>::new());
    // A foreign frame is not the monitor's.
    assert!(!b.m.on_frame(&CanFrame::new(0x181, &[0; 2])));
}

#[test]
fn a_drive_whose_heartbeat_stops_quick_stops_both_and_they_come_back_with_it() {
    let mut b = Bench::new();
    b.run(1.0, false);
    b.silent = vec![0];
    // Its last beat at 0.9 s: lost after 0.25 s of silence, not before.
    b.run(0.15, false);
    assert!(b.events().is_empty(), "not lost within the consumer time");
    let words = b.run(0.5, false);
    assert_eq!(
        b.m.ready(),
        [false, false, true],
        "the other drive quick stopped too"
    );
    assert!(!b.m.may_drive());
    assert_eq!(words[1], cw::QUICK_STOP);
    assert_eq!(b.drives[1].state(), DriveState::QuickStopActive);
    assert_eq!(b.events(), ["drive_left: heartbeat lost"]);
    b.silent.clear();
    b.run(0.5, false);
    b.assert_both_enabled();
    assert_eq!(
        b.events(),
        [
            "drive_left: operational again",
            "drive_left: operation enabled",
            "drive_right: operation enabled"
        ]
    );
}

#[test]
fn a_drive_fault_with_its_emergency_is_reset_at_rest_only_and_only_so_often() {
    let mut b = Bench::new();
    b.run(0.5, false);
    b.drives[0].fault();
    let emcy = Emergency {
        node: NodeId::new(1).unwrap(),
        code: 0x2310,
        register: 0x03,
        vendor: [0; 5],
    };
    assert!(b.m.on_frame(&emcy.frame()));
    let words = b.run(1.0, false);
    assert_eq!(
        words,
        [cw::DISABLE_VOLTAGE, cw::QUICK_STOP],
        "moving: no reset"
    );
    assert!(!b.m.may_drive());
    assert_eq!(
        b.events(),
        [
            "drive_left: emergency 0x2310 (continuous over-current (output))",
            "drive_left: drive in Fault",
        ]
    );
    // At rest, the cause persisting: a reset a second, three in all.
    let mut resets = 0;
    for _ in 0..500 {
        if b.cycle(true)[0] & cw::FAULT_RESET != 0 {
            resets += 1;
            b.drives[0].fault();
        }
    }
    assert_eq!(resets, FAULT_RESETS_MAX);
    assert!(!b.m.may_drive());
    let events = b.events();
    assert_eq!(
        events.iter().filter(|e| e.contains("fault reset")).count(),
        3,
        "{events:?}"
    );
}

#[test]
fn a_reset_that_clears_the_fault_brings_both_drives_back() {
    let mut b = Bench::new();
    b.run(0.5, false);
    b.drives[1].fault();
    b.m.on_frame(
        &Emergency {
            node: NodeId::new(2).unwrap(),
            code: 0x4310,
            register: 0x09,
            vendor: [0; 5],
        }
        .frame(),
    );
    b.run(0.1, false);
    assert_eq!(b.drives[0].state(), DriveState::QuickStopActive);
    b.run(0.2, true);
    b.assert_both_enabled();
    assert_eq!(
        b.events(),
        [
            "drive_right: emergency 0x4310 (excess temperature of the drive)",
            "drive_right: drive in Fault",
            "drive_right: fault reset 1 of 3, the chair at rest",
            "drive_right: emergency cleared",
            "drive_right: operation enabled",
            "drive_left: operation enabled",
        ]
    );
}

#[test]
fn a_brake_gone_pre_operational_or_a_device_booting_again_stops_the_motors() {
    let mut b = Bench::new();
    b.run(0.5, false);
    b.beat_byte[6] = 0x7F;
    b.run(0.2, false);
    assert_eq!(b.m.ready(), [false, false, false]);
    assert_eq!(b.events(), ["brake: heartbeat says pre-operational"]);
    b.beat_byte[6] = 0x05;
    b.run(0.5, false);
    assert!(b.m.may_drive());
    b.events();
    // An inclinometer's boot-up in operation: it lost its configuration.
    assert!(b.m.on_frame(&CanFrame::new(0x711, &[0x00])));
    b.beat_byte[2] = 0x7F;
    b.run(0.5, false);
    assert_eq!(
        b.events(),
        ["incl1: restarted (boot-up message): booting it again"]
    );
    assert_eq!(b.m.restarted().collect::<Vec<_>>(), [2]);
    // Not an actuator: the motors may drive on (its readings are missing,
    // which is the estimator's to flag).
    assert!(b.m.may_drive());
    // Its boot's own reset and boot-up: no second restart.
    assert!(b.m.on_frame(&CanFrame::new(0x711, &[0x00])));
    b.beat_byte[2] = 0x05;
    b.run(0.2, false);
    assert!(b.events().is_empty(), "up only once booted again");
    b.m.booted_again(2, Ok(0.31));
    b.run(0.01, false);
    assert_eq!(b.m.restarted().count(), 0);
    assert_eq!(
        b.events(),
        ["incl1: booted again in 0.310 s", "incl1: operational again"]
    );
    // A boot that fails leaves it down until it restarts again.
    b.m.on_frame(&CanFrame::new(0x711, &[0x00]));
    b.m.booted_again(2, Err("no SDO answer in time".into()));
    b.run(0.2, false);
    assert_eq!(
        b.events(),
        [
            "incl1: restarted (boot-up message): booting it again",
            "incl1: not booted again: no SDO answer in time",
        ]
    );
    assert_eq!(b.m.restarted().count(), 0);
}

/// io stalled for half a second (SIGSTOP): the heartbeats queued meanwhile
/// are read stamped before the stall; io's own absence loses no device.
#[test]
fn io_not_running_for_a_while_is_no_devices_loss() {
    let mut b = Bench::new();
    b.run(1.0, false);
    b.tick += 55;
    b.run(0.3, false);
    assert_eq!(b.events(), Vec::<String>::new());
    assert!(b.m.may_drive());
    // A device silent across the stall and after it is lost all the same.
    b.silent = vec![4];
    b.tick += 55;
    b.run(0.3, false);
    assert_eq!(b.events(), ["torque_left: heartbeat lost"]);
}

/// io's CAN controller goes bus-off: no actuator can act (nothing io sends
/// arrives) until it restarts or a device is heard again; error passive is
/// told and the chair drives on.
#[test]
fn bus_off_stops_the_motors_until_the_bus_carries_frames_again() {
    use crate::error_frame::ControllerEvent;
    let mut b = Bench::new();
    b.run(0.5, false);
    b.m.on_controller(ControllerEvent::ErrorPassive);
    b.run(0.1, false);
    assert!(b.m.may_drive(), "error passive: driving on");
    b.m.on_controller(ControllerEvent::BusOff);
    b.silent = (0..7).collect();
    let words = b.run(0.1, false);
    assert_eq!(b.m.ready(), [false; 3]);
    assert_eq!(words, [cw::QUICK_STOP; 2]);
    b.silent.clear();
    b.run(0.2, false);
    assert!(b.m.may_drive(), "{:?}", b.m.ready());
    // The controller's restart after the bus was heard again: old news.
    b.m.on_controller(ControllerEvent::Restarted);
    b.run(0.01, false);
    let events = b.events();
    assert_eq!(events.len(), 3, "{events:?}");
    assert_eq!(
        events[0],
        "CAN controller error passive (a failing cable or termination?): driving on, watched"
    );
    assert_eq!(
        events[1],
        "bus-off: io's CAN controller left the bus (no command reaches a device)"
    );
    assert_eq!(events[2], "CAN controller restarted after bus-off");
    assert!(
        BusEvent::Controller {
            event: ControllerEvent::BusOff
        }
        .is_fault()
    );
    assert!(
        !BusEvent::Controller {
            event: ControllerEvent::Restarted
        }
        .is_fault()
    );
}
