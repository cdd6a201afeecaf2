//! One scenario per rule of `safety::rules`, each named as its rule (the
//! first test below holds the list and these names together). The
//! incidents that made the rules are the other tests of this folder.

use super::super::rules;
use super::*;

#[test]
fn every_rule_has_a_scenario_named_for_it() {
    let here = include_str!("rules.rs");
    let missing: Vec<&str> = rules::names()
        .filter(|name| !here.contains(&format!("fn {name}()")))
        .collect();
    assert!(missing.is_empty(), "rules without a scenario: {missing:?}");
    let mut names: Vec<&str> = rules::names().collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), rules::names().count(), "a name given twice");
}

/// Stepped `n` times with the same input; the last output.
fn steps(s: &mut SafetyLayer, i: &SafetyInput, n: usize) -> SafetyOutput {
    (0..n).map(|_| s.step(i)).last().expect("n > 0")
}

/// Held on 4 degrees with the hands off (`hold_after_s` still).
fn held() -> SafetyLayer {
    let mut s = layer();
    steps(&mut s, &input(9.0, 0.0, 0.0, 4.0), 100);
    assert_eq!(s.state(), SafetyState::Hold);
    s
}

fn assert_safe_stop(out: &SafetyOutput, reason: SafetyReason) {
    assert_eq!(out.state, SafetyState::SafeStop, "{out:?}");
    assert!(out.reasons.contains(reason), "{out:?}");
    assert_eq!(out.tau_m_nm, [0.0; 2], "{out:?}");
}

#[test]
fn non_finite_input() {
    let mut i = input(10.0, 5.0, f64::NAN, 0.0);
    let out = layer().step(&i);
    assert_safe_stop(&out, SafetyReason::NON_FINITE_INPUT);
    assert!(out.brake, "a speed unknown is braked");
    i.speed_mps = 0.5;
    i.tau_m_request_nm[1] = f64::INFINITY;
    assert_safe_stop(&layer().step(&i), SafetyReason::NON_FINITE_INPUT);
}

#[test]
fn estimate_unusable() {
    let mut i = input(10.0, 5.0, 0.0, 4.0);
    i.flags = EstimateFlags::INCL_DISAGREE;
    let out = layer().step(&i);
    assert_safe_stop(&out, SafetyReason::ESTIMATE_FAULT);
    assert!(out.brake, "at rest on a slope");
}

#[test]
fn sensor_missing() {
    // Moving fast on the level, the safe stop coasts (no locked wheels).
    let mut i = input(10.0, 5.0, 1.2, 0.0);
    i.encoders_present = false;
    let out = layer().step(&i);
    assert_safe_stop(&out, SafetyReason::SENSOR_MISSING);
    assert!(!out.brake);
    i.encoders_present = true;
    i.rim_torque_present = false;
    assert_safe_stop(&layer().step(&i), SafetyReason::SENSOR_MISSING);
}

#[test]
fn estimate_stale() {
    let max = u64::from(chair_config().safety.estimate_max_age_ticks);
    let mut i = input(10.0, 5.0, 0.0, 0.0);
    i.estimate_age_ticks = max;
    assert_eq!(layer().step(&i).state, SafetyState::Degraded);
    i.estimate_age_ticks = max + 1;
    assert_safe_stop(&layer().step(&i), SafetyReason::ESTIMATE_STALE);
}

#[test]
fn actuator_down() {
    // Even rolling back with only a rim torque's fault besides, where the
    // motors would otherwise stop the chair: they cannot act.
    let mut i = input(0.0, 0.0, -0.05, 10.0);
    i.flags = EstimateFlags::TORQUE_STUCK;
    i.actuators_ready = false;
    let out = layer().step(&i);
    assert_safe_stop(&out, SafetyReason::ACTUATOR_DOWN);
    assert!(out.brake);
}

#[test]
fn rim_torque_implausible() {
    // What `rim_motion` tells (its own tests, and the phantom grip's
    // scenario in this folder) is a fault of its own.
    let mut s = layer();
    s.rim_distrusted = true;
    let out = s.decide(&input(10.0, 5.0, 0.0, 4.0));
    assert_safe_stop(&out, SafetyReason::RIM_TORQUE_IMPLAUSIBLE);
    s.rim_distrusted = false;
    assert!(s.faults(&input(10.0, 5.0, 0.0, 4.0)).is_empty());
}

#[test]
fn released_by_the_hands() {
    let mut s = held();
    assert!(
        s.step(&input(9.0, 1.0, 0.0, 4.0)).brake,
        "a light touch holds"
    );
    // Even degraded: hands on are the person's choice.
    let mut i = input(9.0, 10.0, 0.0, 4.0);
    i.flags = EstimateFlags::WARMING_UP;
    let out = s.step(&i);
    assert_eq!(out.state, SafetyState::Degraded);
    assert!(!out.brake);
}

#[test]
fn released_on_level_ground() {
    let mut s = held();
    // Degraded, a level reading does not release it.
    let mut i = input(9.0, 0.0, 0.0, 0.5);
    i.flags = EstimateFlags::WARMING_UP;
    assert!(s.step(&i).brake);
    // Between half the hold's slope and the hold's slope: still held.
    assert!(s.step(&input(9.0, 0.0, 0.0, 1.0)).brake);
    let out = s.step(&input(9.0, 0.0, 0.0, 0.5));
    assert_eq!(out.state, SafetyState::Assist);
    assert!(!out.brake);
}

#[test]
fn safe_stop_ends_in_hold() {
    let mut s = layer();
    let mut faulty = input(10.0, 0.0, 0.0, 4.0);
    faulty.flags = EstimateFlags::INCL_DISAGREE;
    assert_eq!(steps(&mut s, &faulty, 5).state, SafetyState::SafeStop);
    assert_eq!(s.safe_state_entries(), 1, "counted once");
    let out = s.step(&input(10.0, 0.0, 0.0, 4.0));
    assert_eq!(out.state, SafetyState::Hold);
    assert!(out.brake && out.reasons.contains(SafetyReason::HILL_HOLD));
}

#[test]
fn hold_rolling_back() {
    let out = layer().step(&input(0.0, 0.0, -0.05, 4.0));
    assert_eq!(out.state, SafetyState::Hold);
    assert!(out.brake && out.reasons.contains(SafetyReason::ROLLBACK));
    // Backwards on purpose, the hands on the rims: not a rollback.
    assert!(!layer().step(&input(0.0, -10.0, -0.2, 4.0)).brake);
    // Slower than `rollback_speed_mps`: not yet.
    assert!(!layer().step(&input(0.0, 0.0, -0.02, 4.0)).brake);
}

#[test]
fn hold_running_away() {
    // Down 25 degrees forwards the motors cannot hold the chair: at once.
    let out = layer().step(&input(-60.0, 0.0, 0.8, -25.0));
    assert_eq!(out.state, SafetyState::Hold);
    assert!(out.brake && out.reasons.contains(SafetyReason::RUNAWAY));
    // Down 8 degrees they could, but brake at their limit and the chair
    // runs on: after `runaway_after_s`.
    let mut s = layer();
    let ticks = (chair_config().safety.runaway_after_s / 0.01).round() as usize;
    let i = input(-60.0, 0.0, 0.8, -8.0);
    assert!(!steps(&mut s, &i, ticks).brake);
    let out = s.step(&i);
    assert!(out.brake && out.reasons.contains(SafetyReason::RUNAWAY));
}

#[test]
fn hold_still_on_a_slope() {
    let mut s = layer();
    let i = input(9.0, 0.0, 0.0, 4.0);
    assert_eq!(steps(&mut s, &i, 99).state, SafetyState::Assist);
    let out = s.step(&i);
    assert_eq!(out.state, SafetyState::Hold);
    assert!(out.brake && out.reasons.contains(SafetyReason::HILL_HOLD));
    assert_eq!(out.tau_m_nm, [0.0; 2]);
    // On the level there is nothing to hold.
    assert!(!steps(&mut layer(), &input(9.0, 0.0, 0.0, 1.0), 200).brake);
}

#[test]
fn hold_slowed_while_degraded() {
    let degraded = |speed: f64| {
        let mut i = input(0.0, 0.0, speed, -6.0);
        i.flags = EstimateFlags::INCL_LOST;
        layer().step(&i)
    };
    let out = degraded(0.2);
    assert_eq!(out.state, SafetyState::Hold);
    assert!(out.brake && out.reasons.contains(SafetyReason::HILL_HOLD));
    // Faster, the governor slows it first.
    let out = degraded(0.8);
    assert_eq!(out.state, SafetyState::Degraded);
    assert!(!out.brake && out.tau_m_nm[0] < 0.0, "{out:?}");
}

#[test]
fn hold_beyond_the_motors() {
    let (_, mut cfg) = active_134kg();
    cfg.chair.mass_kg = 170.0;
    cfg.chair.setup.com_ahead_of_axle_m = 0.14;
    assert!(
        crate::dynamics::hold_nm(&cfg.chair, 10f64.to_radians())
            > 2.0 * cfg.safety.motor_torque_max_nm
    );
    // Slowing down going up with the hands off: braked once slow enough
    // for the brake's jolt, before it rolls back.
    let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
    let braked = (0..40).find_map(|k| {
        let v = 0.2 - 0.005 * k as f64;
        let out = s.step(&input(40.0, 0.0, v, 10.0));
        out.brake.then_some((v, out))
    });
    let (v, out) = braked.expect("braked before it rolled back");
    assert!(v > 0.0 && v <= 0.05, "{v} m/s");
    assert_eq!(out.state, SafetyState::Hold);
    assert!(out.reasons.contains(SafetyReason::HILL_HOLD), "{out:?}");
    assert!(!out.reasons.contains(SafetyReason::ROLLBACK), "{out:?}");
}

#[test]
fn help_the_hands_stop_a_rollback() {
    let (mut s, _) = active_134kg();
    let out = s.step(&input(0.0, 10.0, -0.1, 6.0));
    assert!(!out.brake && out.reasons.contains(SafetyReason::ROLLBACK));
    assert!(out.tau_m_nm[0] + out.tau_m_nm[1] > 10.0, "{out:?}");
    // Degraded, the speed is not trusted enough to help.
    let (mut s, _) = active_134kg();
    let mut i = input(0.0, 10.0, -0.1, 6.0);
    i.flags = EstimateFlags::INCL_LOST;
    assert_eq!(s.step(&i).tau_m_nm, [0.0; 2]);
}

#[test]
fn govern_speed() {
    let out = layer().step(&input(40.0, 80.0, 1.6, 0.0));
    assert_eq!(out.state, SafetyState::Limited);
    assert!(out.reasons.contains(SafetyReason::SPEED_LIMIT));
    assert!(out.tau_m_nm[0] < 40.0);
    // Below the soft limit: left alone.
    let out = layer().step(&input(20.0, 40.0, 1.0, 0.0));
    assert_eq!((out.state, out.tau_m_nm), (SafetyState::Assist, [20.0; 2]));
}

#[test]
fn keep_the_casters_down() {
    let cfg = chair_config();
    let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
    let out = s.step(&input(30.0, 40.0, 0.5, 8.0));
    assert_eq!(out.state, SafetyState::Limited);
    assert!(out.reasons.contains(SafetyReason::TIP_LIMIT), "{out:?}");
    assert!(out.tip.given_up_nm > 0.0 && out.tau_m_nm[0] < 30.0);
    // Braking is never cut.
    let out = s.step(&input(-30.0, 20.0, 0.5, 8.0));
    assert_eq!(out.tau_m_nm, [-30.0; 2]);
}

#[test]
fn limit_torque() {
    let out = layer().step(&input(500.0, 20.0, 0.5, 0.0));
    assert_eq!(out.tau_m_nm, [40.0; 2]);
    assert!(out.reasons.contains(SafetyReason::TORQUE_LIMIT));
    // Degraded, what drives is halved and what brakes is not.
    let mut i = input(60.0, 0.0, 1.0, 0.0);
    i.flags = EstimateFlags::INCL_LOST;
    assert_eq!(layer().step(&i).tau_m_nm, [20.0; 2]);
    i.tau_m_request_nm = [-60.0; 2];
    assert_eq!(layer().step(&i).tau_m_nm, [-40.0; 2]);
}
