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

/// A brake heard pre-operational (its restart unheard, or its own error
/// behaviour) stops the motors and is booted again: its word that it is
/// operational is not enough, its configuration may be gone.
#[test]
fn a_brake_gone_pre_operational_or_a_device_booting_again_stops_the_motors() {
    let mut b = Bench::new();
    b.run(0.5, false);
    b.beat_byte[6] = 0x7F;
    b.run(0.2, false);
    assert_eq!(b.m.ready(), [false, false, false]);
    assert_eq!(
        b.events(),
        ["brake: heartbeat says pre-operational: booting it again"]
    );
    assert_eq!(b.m.to_boot().collect::<Vec<_>>(), [6]);
    b.beat_byte[6] = 0x05;
    b.run(0.5, false);
    assert!(!b.m.may_drive(), "up only once booted again");
    b.m.booted_again(6, Ok(0.28));
    b.run(0.5, false);
    assert!(b.m.may_drive());
    // The drives quick stopped meanwhile are enabled again.
    assert_eq!(
        b.events(),
        [
            "brake: booted again in 0.280 s",
            "brake: operational again",
            "drive_left: operation enabled",
            "drive_right: operation enabled",
        ]
    );
    // An inclinometer's boot-up in operation: it lost its configuration.
    assert!(b.m.on_frame(&CanFrame::new(0x711, &[0x00])));
    b.beat_byte[2] = 0x7F;
    b.run(0.5, false);
    assert_eq!(
        b.events(),
        ["incl1: restarted (boot-up message): booting it again"]
    );
    assert_eq!(b.m.to_boot().collect::<Vec<_>>(), [2]);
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
    assert_eq!(b.m.to_boot().count(), 0);
    assert_eq!(
        b.events(),
        ["incl1: booted again in 0.310 s", "incl1: operational again"]
    );
}

/// A boot that fails leaves the device down and is tried again a second
/// later, the wait doubling with each failure up to a minute; a boot that
/// takes, or the device's own restart, starts the count again.
#[test]
fn a_boot_that_fails_is_tried_again_each_time_a_little_later() {
    let mut b = Bench::new();
    b.run(0.5, false);
    b.m.on_frame(&CanFrame::new(0x731, &[0x00]));
    b.beat_byte[6] = 0x7F;
    b.run(0.1, false);
    let fail = |b: &mut Bench| {
        assert_eq!(b.m.to_boot().collect::<Vec<_>>(), [6]);
        b.m.booted_again(6, Err("no SDO answer in time".into()));
        b.run(0.01, false);
    };
    fail(&mut b);
    assert_eq!(
        b.events(),
        [
            "brake: restarted (boot-up message): booting it again",
            "brake: not booted again: no SDO answer in time; next try in 1 s",
        ]
    );
    // Heard meanwhile (pre-operational, then even operational): still down,
    // and no boot before its time.
    b.beat_byte[6] = 0x05;
    b.run(0.97, false);
    assert_eq!(b.m.to_boot().count(), 0);
    assert!(!b.m.may_drive());
    assert!(b.events().is_empty());
    b.run(0.02, false);
    assert_eq!(b.events(), ["brake: booting it again (try 2)"]);
    // Each failure in a row waits twice as long, a minute at most.
    let mut waits = Vec::new();
    for _ in 0..8 {
        fail(&mut b);
        let mut waited = 0.01f64;
        while b.m.to_boot().count() == 0 {
            b.run(0.01, false);
            waited += 0.01;
        }
        waits.push(waited.round() as u32);
    }
    assert_eq!(waits, [2, 4, 8, 16, 32, 60, 60, 60]);
    assert!(
        b.events()
            .contains(&"brake: booting it again (try 10)".into())
    );
    // A boot that takes ends the count: the next failure waits a second.
    b.m.booted_again(6, Ok(0.3));
    b.run(0.2, false);
    assert!(b.m.may_drive());
    b.beat_byte[6] = 0x7F;
    b.run(0.1, false);
    fail(&mut b);
    let told = b.events();
    assert_eq!(
        told[told.len() - 2..],
        [
            "brake: heartbeat says pre-operational: booting it again",
            "brake: not booted again: no SDO answer in time; next try in 1 s",
        ]
    );
    // Its own restart while a try waits: booted at once, a new count.
    b.run(0.5, false);
    b.m.on_frame(&CanFrame::new(0x731, &[0x00]));
    b.run(0.01, false);
    assert_eq!(b.m.to_boot().collect::<Vec<_>>(), [6]);
    assert_eq!(
        b.events(),
        ["brake: restarted (boot-up message): booting it again"]
    );
    fail(&mut b);
    assert!(b.events()[0].ends_with("next try in 1 s"));
}

/// A device lost is asked whether it is there a second later, then after
/// 2, 4, ... s; heard again it is simply back, and one that answers the ask
/// (it restarted while it could not be heard: no heartbeat) is booted again.
#[test]
fn a_lost_device_is_asked_whether_it_is_there_and_booted_again_if_it_answers() {
    let mut b = Bench::new();
    b.run(1.0, false);
    b.silent = vec![3];
    b.run(0.3, false);
    assert_eq!(b.events(), ["incl2: heartbeat lost"]);
    let mut asked_at = Vec::new();
    for _ in 0..800 {
        b.run(0.01, false);
        if b.m.take_asks() == [3] {
            asked_at.push((b.now_s() * 10.0).round() / 10.0);
        }
    }
    // Lost at 1.16 s (its last beat at 0.9 s, 250 ms): asked 1, 3 and
    // 7 s later.
    assert_eq!(asked_at, [2.2, 4.2, 8.2]);
    // Heard again: back, and asked no more.
    b.silent.clear();
    b.run(0.2, false);
    assert_eq!(b.events(), ["incl2: operational again"]);
    b.run(20.0, false);
    assert!(b.m.take_asks().is_empty());
    b.m.answered(3);
    assert!(
        b.events().is_empty(),
        "an answer late for a device heard again"
    );
    // Lost again; this time it answers: restarted unheard, booted again.
    b.silent = vec![3];
    b.run(1.5, false);
    assert_eq!(b.m.take_asks(), [3]);
    b.m.answered(3);
    b.run(0.01, false);
    assert_eq!(b.m.to_boot().collect::<Vec<_>>(), [3]);
    assert_eq!(
        b.events(),
        [
            "incl2: heartbeat lost",
            "incl2: lost, yet it answers SDO (restarted unheard, no heartbeat): booting it again",
        ]
    );
    b.m.answered(3);
    assert!(b.events().is_empty(), "told once");
    b.silent.clear();
    b.m.booted_again(3, Ok(0.4));
    b.run(0.2, false);
    assert_eq!(
        b.events(),
        ["incl2: booted again in 0.400 s", "incl2: operational again"]
    );
    assert!(b.m.take_asks().is_empty());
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
