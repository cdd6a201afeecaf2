//! The master boots the chair's devices, played by [`Slave`]s from the
//! shipped descriptions, frame by frame on fake time; and fails each way a
//! boot fails, naming the node and the object.

use super::bench::*;
use super::*;
use crate::slave::{Event, Slave};

#[test]
fn every_device_of_the_chair_boots_mapped_enabled_and_operational() {
    let mut b = Bench::chair();
    b.run();
    for r in b.boot.reports() {
        let t = r.outcome.unwrap_or_else(|e| panic!("{e}"));
        // The bench answers within its step: the time says only that
        // nothing waited for a timeout.
        assert!((0.0..0.5).contains(&t), "{}: {t} s", r.name);
    }
    for d in &b.devices {
        assert_eq!(d.slave.state(), Some(State::Operational));
        assert_eq!(
            d.slave.get(Object {
                index: 0x1017,
                sub: 0
            }),
            Some(100),
            "heartbeat set"
        );
    }
    let drive = b.device(0x01);
    assert!(drive.drive.unwrap().enabled());
    assert_eq!(
        drive.slave.get(Object {
            index: 0x6061,
            sub: 0
        }),
        Some(10)
    );
    let rpdo = &drive.slave.rpdos()[0];
    assert_eq!(rpdo.cob_id, 0x201);
    assert_eq!(
        rpdo.mapping.entries,
        vec![
            (
                Object {
                    index: 0x6040,
                    sub: 0
                },
                16
            ),
            (
                Object {
                    index: 0x6071,
                    sub: 0
                },
                16
            )
        ],
        "mapped as the description has it"
    );
    // The boot's traffic: one reset for all; each device's boot-up at power
    // on and again on the reset (configured from the start on the second);
    // seven starts.
    let count = |pred: &dyn Fn(&CanFrame) -> bool| b.log.iter().filter(|(_, f)| pred(f)).count();
    assert_eq!(count(&|f| f.id == 0 && f.payload() == [0x82, 0]), 1);
    assert_eq!(count(&|f| f.id > 0x700 && f.payload() == [0x00]), 14);
    assert_eq!(count(&|f| f.id == 0 && f.payload()[0] == 0x01), 7);
}

#[test]
fn a_wrong_device_is_refused_naming_node_and_object() {
    let mut b = Bench::chair();
    // An inclinometer of another vendor where the left torque sensor belongs.
    let other = description("inclinometer.eds", id(0x21));
    b.device(0x21).slave = Slave::new(&other, id(0x21));
    b.run();
    assert_eq!(
        b.error(),
        "torque_left (node 33), object 0x1000sub0: device type (rim-torque.eds) is 0x19A, expected 0x40194"
    );
    // The right device, another vendor's.
    let mut b = Bench::chair();
    let theirs = text("inclinometer.eds").replace(
        "ParameterName=Vendor-ID\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x00000000",
        "ParameterName=Vendor-ID\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x0000029A",
    );
    let theirs = Device::parse("theirs.eds", &theirs, id(0x12)).unwrap();
    b.device(0x12).slave = Slave::new(&theirs, id(0x12));
    b.run();
    assert_eq!(
        b.error(),
        "incl2 (node 18), object 0x1018sub1: vendor id (inclinometer.eds) is 0x29A, expected 0x0"
    );
}

#[test]
fn a_missing_device_and_a_late_one() {
    let mut b = Bench::chair();
    b.devices.retain(|d| d.slave.node() != id(0x31));
    b.run();
    assert_eq!(
        b.error(),
        "brake (node 49): no boot-up message within 2.0 s: missing or not powered"
    );
    let ok: Vec<_> = b
        .boot
        .reports()
        .into_iter()
        .filter(|r| r.outcome.is_ok())
        .collect();
    assert_eq!(ok.len(), 6, "the others boot");
    // Powered 1.2 s late: within the wait, booted after it.
    let mut b = Bench::chair();
    b.device(0x02).power_on_s = Some(1.2);
    b.run();
    let right = b
        .boot
        .reports()
        .into_iter()
        .find(|r| r.name == "drive_right")
        .unwrap();
    let t = right.outcome.unwrap();
    assert!(t > 1.2 && t < 1.5, "{t}");
}

#[test]
fn an_sdo_abort_in_configuration_ends_that_nodes_boot() {
    let mut b = Bench::chair();
    b.device(0x11).slave.refuse(
        Object {
            index: 0x1017,
            sub: 0,
        },
        0x0800_0020,
    );
    b.run();
    assert_eq!(
        b.error(),
        "incl1 (node 17), object 0x1017sub0: SDO abort 0x08000020 (data cannot be transferred or stored to the application)"
    );
    // A drive that has no cyclic synchronous torque mode.
    let mut b = Bench::chair();
    b.device(0x01).slave.allow_only(
        Object {
            index: 0x6060,
            sub: 0,
        },
        &[1, 3],
    );
    b.run();
    assert_eq!(
        b.error(),
        "drive_left (node 1), object 0x6060sub0: SDO abort 0x06090030 (invalid value for parameter)"
    );
}

#[test]
fn a_node_whose_answers_are_lost_times_out_and_is_told_so() {
    let mut b = Bench::chair();
    // Its boot-up is heard, its SDO answers never.
    b.mute = Some(0x5A2);
    b.run();
    assert_eq!(
        b.error(),
        "torque_right (node 34), object 0x1000sub0: no SDO answer in time"
    );
    // The client told the server it gave up.
    let bus = &b.bus;
    assert!(
        bus.iter()
            .map(|(_, f)| (0.0, *f))
            .chain(b.log.iter().copied())
            .any(|(_, f)| f.id == 0x622 && f.payload()[0] == 0x80),
        "an abort to node 34"
    );
}

/// A device that restarts while the chair runs (a power glitch: its
/// dictionary back to the description's values, pre-operational) is booted
/// again alone: its communication reset by an NMT command addressed to it,
/// the others left operational and untouched.
#[test]
fn a_device_restarted_in_operation_is_booted_again_alone() {
    let mut b = Bench::chair();
    b.run();
    assert!(b.boot.first_error().is_none());
    let now = b.now_s;
    let mut boot_up = Vec::new();
    b.device(0x12)
        .slave
        .boot(true, now, &mut |f| boot_up.push(f));
    assert_eq!(b.device(0x12).slave.state(), Some(State::PreOperational));
    let heartbeat = Object {
        index: 0x1017,
        sub: 0,
    };
    assert_ne!(b.device(0x12).slave.get(heartbeat), Some(100));
    let incl2 = configs().into_iter().find(|c| c.name == "incl2").unwrap();
    let mut sent = Vec::new();
    b.boot = Boot::node(incl2, TIMES, now, &mut |f| sent.push(f));
    assert_eq!(
        sent,
        [nmt::command(
            nmt::Command::ResetCommunication,
            Some(id(0x12))
        )]
    );
    b.bus.extend(sent.into_iter().map(|f| (true, f)));
    b.log.clear();
    b.run();
    let reports = b.boot.reports();
    assert_eq!(reports.len(), 1);
    assert!(reports[0].outcome.is_ok(), "{:?}", reports[0]);
    assert_eq!(b.device(0x12).slave.get(heartbeat), Some(100));
    for d in &b.devices {
        assert_eq!(
            d.slave.state(),
            Some(State::Operational),
            "{}",
            d.slave.node()
        );
    }
    // Only incl2 was spoken to: its NMT, its SDO requests.
    for (_, f) in b
        .log
        .iter()
        .filter(|(_, f)| f.id == 0 || (0x601..=0x67F).contains(&f.id))
    {
        assert!(f.id == 0x612 || f.payload()[1] == 0x12, "{f:?}");
    }
}

mod operation;
mod strict;
