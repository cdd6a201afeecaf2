//! The profile steps of a node's boot: what a CiA 402 drive and a sensor
//! are given after their PDOs and before their start.

use super::{DRIVE_TRANSITION_S, Expect, Step, o};
use crate::cia402;
use crate::sdo::Object;

/// A CiA 402 drive's profile steps: its rated and max torque read (the
/// torque scale), cyclic synchronous torque (mode 10, 0x6060, awaited in
/// 0x6061), target torque 0 (reset communication keeps 0x6071: a drive
/// booted again would be enabled with its last command), then from
/// whatever state the last run left it in (Quick stop active after a safe
/// stop, Fault after the master's heartbeat was lost, still enabled)
/// Disable voltage and a Fault reset's rising edge, which is Disable
/// voltage too outside Fault, to Switch on disabled; then Shutdown, Switch
/// on and Enable operation, each state awaited in the statusword.
pub fn cst_drive_profile() -> Vec<Step> {
    use cia402::State::*;
    use cia402::controlword::*;
    let mut steps = vec![
        Step::Read {
            object: o(0x6076, 0),
            what: "motor rated torque".into(),
        },
        Step::Read {
            object: o(0x6072, 0),
            what: "max torque".into(),
        },
        Step::Write {
            object: o(0x6060, 0),
            value: 10,
            bytes: 1,
        },
        Step::Await {
            object: o(0x6061, 0),
            expect: Expect::Equals(10),
            what: "modes of operation display (cyclic synchronous torque)".into(),
            within_s: DRIVE_TRANSITION_S,
        },
        Step::Write {
            object: o(0x6071, 0),
            value: 0,
            bytes: 2,
        },
    ];
    steps.push(Step::Write {
        object: o(0x6040, 0),
        value: i64::from(DISABLE_VOLTAGE),
        bytes: 2,
    });
    for (word, state) in [
        (FAULT_RESET, SwitchOnDisabled),
        (SHUTDOWN, ReadyToSwitchOn),
        (SWITCH_ON, SwitchedOn),
        (ENABLE_OPERATION, OperationEnabled),
    ] {
        steps.push(Step::Write {
            object: o(0x6040, 0),
            value: i64::from(word),
            bytes: 2,
        });
        steps.push(Step::Await {
            object: o(0x6041, 0),
            expect: Expect::Drive(state),
            what: "statusword".into(),
            within_s: DRIVE_TRANSITION_S,
        });
    }
    steps
}

/// A sensor's profile: its scaling objects read (CiA 410's resolution
/// 0x6000, CiA 404's decimal digits 0x6132 sub 1).
pub fn read_profile(objects: &[(Object, &str)]) -> Vec<Step> {
    objects
        .iter()
        .map(|&(object, what)| Step::Read {
            object,
            what: what.into(),
        })
        .collect()
}
