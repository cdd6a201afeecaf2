//! The CANopen devices' own faults as scenarios on simulated time, the
//! whole chain in process (`sim::run`, io's cycle and its bus monitor):
//! pushing up 4 degrees (`matrix-slope-push`), one device's fault at 3 s.

use crate::faults::{FaultKind, FaultSpec, FaultTarget};
use crate::load::load_run;
use crate::record::TickRecord;
use chair_config::ConfigDir;
use msgs::SafetyReason;
use onboard::params::ControlModeParam;
use std::path::PathBuf;

fn run_with(target: FaultTarget, kind: FaultKind, duration_s: f64) -> Vec<TickRecord> {
    run_with_faults(&[fault(3.0, target, kind, duration_s)], None)
}

fn fault(at_s: f64, target: FaultTarget, kind: FaultKind, duration_s: f64) -> FaultSpec {
    FaultSpec {
        at_s,
        target,
        kind,
        duration_s,
        magnitude: 0.0,
    }
}

/// The scenario with `faults`, for its own 6 s or `duration_s`.
fn run_with_faults(faults: &[FaultSpec], duration_s: Option<f64>) -> Vec<TickRecord> {
    let dir = ConfigDir(PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config"
    )));
    let mut rc = load_run(&dir, "matrix-slope-push", &[]).expect("the shipped scenario");
    rc.scenario.faults = faults.to_vec();
    if let Some(d) = duration_s {
        rc.scenario.duration_s = d;
    }
    crate::run::run(&rc.chair, &rc.scenario, ControlModeParam::Adaptive)
        .expect("the run")
        .records
}

fn down(r: &TickRecord) -> bool {
    r.safety_reasons & SafetyReason::ACTUATOR_DOWN.bits != 0
}

/// When the motors stop giving torque after the fault, when they may
/// again, and when they do.
fn outage(records: &[TickRecord]) -> (f64, f64, f64) {
    let first = records.iter().find(|r| down(r)).expect("the fault is seen");
    let last = records.iter().rev().find(|r| down(r)).unwrap();
    let resumed = records
        .iter()
        .find(|r| {
            r.t_s > last.t_s && (r.cmd_tau_m_left_nm.abs() + r.cmd_tau_m_right_nm.abs()) > 1.0
        })
        .expect("assist resumes");
    (first.t_s, last.t_s, resumed.t_s)
}

#[test]
fn a_drive_in_fault_stops_both_motors_and_its_reset_at_rest_brings_them_back() {
    let records = run_with(FaultTarget::DriveLeft, FaultKind::DriveOvercurrent, 1.0);
    let (first, last, resumed) = outage(&records);
    assert!((3.0..3.03).contains(&first), "seen at {first} s");
    for r in records.iter().filter(|r| down(r)) {
        // The cycle it is seen in already sends zero (the record's torque
        // is the controller's command; the applied one lags a period).
        assert_eq!(
            [r.cmd_tau_m_left_nm, r.cmd_tau_m_right_nm],
            [0.0; 2],
            "{}",
            r.t_s
        );
    }
    let applied_after = records
        .iter()
        .filter(|r| r.t_s > first + 0.02 && r.t_s <= last);
    for r in applied_after {
        assert_eq!(
            [r.applied_tau_m_left_nm, r.applied_tau_m_right_nm],
            [0.0; 2],
            "{}",
            r.t_s
        );
    }
    // The cause lasts 1 s: the reset at rest after it (once a second) takes.
    assert!((4.0..5.2).contains(&last), "down until {last} s");
    assert!(resumed < 6.0, "assist resumed at {resumed} s");
}

#[test]
fn a_silent_brake_stops_the_motors_until_it_is_heard_again() {
    let records = run_with(FaultTarget::Brake, FaultKind::NodeSilent, 1.0);
    let (first, last, _) = outage(&records);
    // Lost after its consumer time (250 ms, its last beat up to 100 ms before).
    assert!((3.15..3.3).contains(&first), "lost at {first} s");
    assert!((4.0..4.15).contains(&last), "back at {last} s");
    for r in records.iter().filter(|r| r.t_s > 3.02 && r.t_s < 4.0) {
        assert!(
            r.applied_brake != 0,
            "a brake that takes no command holds: {}",
            r.t_s
        );
    }
}

#[test]
fn a_drive_that_restarts_is_booted_again_and_assist_resumes() {
    let records = run_with(FaultTarget::DriveRight, FaultKind::NodeReset, 0.0);
    let (first, last, resumed) = outage(&records);
    assert!((3.0..3.03).contains(&first), "seen at {first} s");
    // Moving up 4 degrees: the safe stop brakes, and the brake takes its
    // command the next period though a drive takes none (not the driver's
    // watchdog five periods later: a held chair rolled back meanwhile and
    // the brake's jolt lifted an active setup's front).
    let braked = records
        .iter()
        .find(|r| r.t_s >= first && r.applied_brake != 0)
        .expect("braked");
    assert!(braked.t_s - first < 0.015, "braked at {} s", braked.t_s);
    // The boot, one SDO transfer a cycle, then the drive enabled again.
    assert!(last < 3.8, "down until {last} s");
    assert!(resumed < 6.0, "assist resumed at {resumed} s");
}

/// A drive restarts, and its cable fails while io configures it again:
/// that boot fails (an SDO answer missing), and the next try a second
/// later, the cable back, brings the drive and the assist back.
#[test]
fn a_drive_whose_boot_fails_is_booted_again_a_second_later() {
    let records = run_with_faults(
        &[
            fault(3.0, FaultTarget::DriveRight, FaultKind::NodeReset, 0.0),
            fault(3.1, FaultTarget::DriveRight, FaultKind::NodeSilent, 1.0),
        ],
        Some(8.0),
    );
    let (first, last, resumed) = outage(&records);
    assert!((3.0..3.03).contains(&first), "seen at {first} s");
    // The first boot fails at about 3.6 s (0.5 s without an SDO answer);
    // the next one begins a second later and takes about 0.6 s.
    assert!((4.5..5.5).contains(&last), "down until {last} s");
    assert!(resumed < 7.0, "assist resumed at {resumed} s");
}

/// A drive restarts while its cable is cut: its boot-up unheard, it comes
/// back pre-operational without a heartbeat (its description's 0x1017 is
/// 0). io, asking the lost drive by SDO, finds it and boots it again.
#[test]
fn a_drive_that_restarts_unheard_is_found_by_asking_and_booted_again() {
    let records = run_with_faults(
        &[
            fault(3.0, FaultTarget::DriveRight, FaultKind::NodeSilent, 1.0),
            fault(3.5, FaultTarget::DriveRight, FaultKind::NodeReset, 0.0),
        ],
        Some(8.0),
    );
    let (first, last, resumed) = outage(&records);
    assert!((3.0..3.03).contains(&first), "seen at {first} s");
    // Lost at about 3.2 s, asked at 4.2 s (not heard since 4.0 s), then
    // its boot.
    assert!((4.2..5.2).contains(&last), "down until {last} s");
    assert!(resumed < 7.0, "assist resumed at {resumed} s");
}

#[test]
fn bus_off_stops_the_motors_and_the_restart_brings_them_back() {
    let records = run_with(FaultTarget::Bus, FaultKind::BusOff, 1.0);
    let (first, last, resumed) = outage(&records);
    assert!((3.0..3.03).contains(&first), "seen at {first} s");
    assert!((3.95..4.1).contains(&last), "down until {last} s");
    assert!(resumed < 6.0, "assist resumed at {resumed} s");
    // Nothing reached the drives meanwhile: the motor driver's watchdog
    // gave zero torque and closed the brake.
    for r in records.iter().filter(|r| r.t_s > 3.1 && r.t_s < 4.0) {
        assert_eq!(
            [r.applied_tau_m_left_nm, r.applied_tau_m_right_nm],
            [0.0; 2],
            "{}",
            r.t_s
        );
        assert!(r.applied_brake != 0, "{}", r.t_s);
    }
}
