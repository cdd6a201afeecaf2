use super::*;
use crate::testutil::chair_config;
use proptest::prelude::*;

/// The layer with every rule but the anti-tip one, whose cut would mask
/// the others' figures (its own tests below use the shipped setting), and
/// but the rim torque's motion check: these scenarios' inputs hold still
/// what eq. (2) would move (its own tests are `rim_motion`'s and below).
fn layer() -> SafetyLayer {
    let mut cfg = chair_config();
    cfg.safety.anti_tip.enabled = false;
    cfg.safety.rim_motion_check = false;
    SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01)
}

/// What the layer gets: every input present, the estimate this tick's.
fn input(request: f64, tau_h: f64, speed: f64, slope_deg: f64) -> SafetyInput {
    SafetyInput {
        tau_m_request_nm: [request; 2],
        tau_h_nm: [tau_h / 2.0; 2],
        speed_mps: speed,
        position_m: 0.0,
        slope_rad: slope_deg.to_radians(),
        yaw_rad: 0.0,
        flags: EstimateFlags::EMPTY,
        rim_torque_present: true,
        encoders_present: true,
        actuators_ready: true,
        estimate_age_ticks: 0,
        // Unknown: the grade the wheels roll on is the frame's.
        accel_mps2: f64::NAN,
        tau_m_applied_nm: 0.0,
    }
}

#[test]
fn clamps_motor_torque_to_the_limit() {
    let out = layer().step(&input(500.0, 20.0, 0.5, 0.0));
    assert_eq!(out.tau_m_nm, [40.0, 40.0]);
    assert!(out.reasons.contains(SafetyReason::TORQUE_LIMIT));
    assert!(!out.brake);
}

/// Acceleration eq. (2) predicts for the chair of `chair_config()`.
fn predicted_accel(out: &SafetyOutput, i: &SafetyInput) -> f64 {
    let c = chair_config().chair;
    let (m, k, mu, r, g) = (
        c.mass_kg,
        c.viscous_nspm,
        c.rolling_mu,
        c.wheel_radius_m,
        c.gravity_mps2,
    );
    let tau = out.tau_m_nm[0] + out.tau_m_nm[1] + i.tau_h_nm[0] + i.tau_h_nm[1];
    let th = i.slope_rad;
    (tau / r - k * i.speed_mps - m * g * (mu * th.cos() * i.speed_mps.signum() + th.sin())) / m
}

#[test]
fn above_the_soft_speed_limit_the_governor_makes_the_chair_slow_down() {
    let i = input(40.0, 80.0, 1.6, 0.0);
    let out = layer().step(&i);
    assert!(out.tau_m_nm[0] < 40.0, "{out:?}");
    assert_eq!(out.state, SafetyState::Limited);
    assert!(out.reasons.contains(SafetyReason::SPEED_LIMIT));
    // Deceleration of governor_gain (3/s) times the overspeed (0.1 m/s).
    assert!((predicted_accel(&out, &i) + 0.3).abs() < 1e-9);
    // A user pushing backwards fast is governed the same way.
    let i = input(-40.0, -80.0, -1.6, 0.0);
    let out = layer().step(&i);
    assert!((predicted_accel(&out, &i) - 0.3).abs() < 1e-9);
}

#[test]
fn downhill_the_soft_limit_is_lower() {
    // 1.4 m/s is below the level soft limit but above the downhill one.
    let level = layer().step(&input(40.0, 60.0, 1.4, 0.0));
    assert_eq!(level.state, SafetyState::Assist);
    assert_eq!(level.tau_m_nm, [40.0, 40.0]);
    let i = input(40.0, 60.0, 1.4, -6.0);
    let down = layer().step(&i);
    assert!(down.reasons.contains(SafetyReason::DOWNHILL_LIMIT));
    assert!(predicted_accel(&down, &i) < 0.0);
}

/// Scenario with fake time: the user lets go on a 4 degree slope; the chair
/// stands still; after `hold_after_s` the brake closes with zero torque; when the
/// user pushes again the brake opens.
#[test]
fn hill_hold_scenario() {
    let mut s = layer();
    for _ in 0..99 {
        let out = s.step(&input(9.0, 0.0, 0.0, 4.0));
        assert_eq!(out.state, SafetyState::Assist);
        assert!(!out.brake);
    }
    let out = s.step(&input(9.0, 0.0, 0.0, 4.0));
    assert_eq!(out.state, SafetyState::Hold);
    assert!(out.brake);
    assert_eq!(out.tau_m_nm, [0.0, 0.0]);
    // Still held while the hands stay off.
    assert!(s.step(&input(9.0, 1.0, 0.0, 4.0)).brake);
    // The user grips and pushes: released at once.
    let out = s.step(&input(9.0, 10.0, 0.0, 4.0));
    assert_eq!(out.state, SafetyState::Assist);
    assert!(!out.brake);
}

#[test]
fn a_hold_is_released_by_hands_on_or_a_trusted_level_but_never_a_degraded_one() {
    let mut s = layer();
    for _ in 0..100 {
        s.step(&input(9.0, 0.0, 0.0, 4.0));
    }
    assert_eq!(s.state(), SafetyState::Hold);
    // The estimator restarts (warming up) and its slope swings through
    // level: the brake stays on, tick after tick.
    for slope_deg in [0.5, -0.7, 0.0, 1.0] {
        let mut i = input(9.0, 0.0, 0.0, slope_deg);
        i.flags = EstimateFlags::WARMING_UP;
        let out = s.step(&i);
        assert_eq!(out.state, SafetyState::Hold, "{slope_deg} deg");
        assert!(out.brake);
    }
    // Hands on release it even while degraded.
    let mut i = input(9.0, 10.0, 0.0, 4.0);
    i.flags = EstimateFlags::WARMING_UP;
    let out = s.step(&i);
    assert_eq!(out.state, SafetyState::Degraded);
    assert!(!out.brake);
    // A trusted level reading releases a hold with the hands off.
    let mut s = layer();
    for _ in 0..100 {
        s.step(&input(9.0, 0.0, 0.0, 4.0));
    }
    assert!(!s.step(&input(9.0, 0.0, 0.0, 0.5)).brake);
}

#[test]
fn rolling_back_with_the_hands_off_closes_the_brake_at_once() {
    let mut s = layer();
    let out = s.step(&input(0.0, 0.0, -0.05, 4.0));
    assert!(out.brake);
    assert!(out.reasons.contains(SafetyReason::ROLLBACK));
    // Going backwards on purpose, hands on the rims, is not rollback.
    let mut s = layer();
    assert!(!s.step(&input(0.0, -10.0, -0.2, 4.0)).brake);
}

/// Scenario with fake time: hands off facing down 8 degrees, where the
/// motors could hold the chair but the control law asks for more braking
/// than they have; they give their limit and the chair still rolls on, so
/// after `runaway_after_s` the brake closes. Facing down 25 degrees, more
/// than the motors can hold at all, there is nothing to wait for: the brake
/// closes at once (braking forwards presses the casters down). Facing down
/// a gentle slope the same hands-off coast (the motors not saturated) never
/// closes it: a brake at speed is for when the motors cannot stop the chair.
#[test]
fn a_chair_the_motors_cannot_stop_downhill_is_braked_after_runaway_after_s() {
    let cfg = crate::testutil::chair_config();
    let full = 2.0 * cfg.safety.motor_torque_max_nm;
    assert!(crate::dynamics::hold_nm(&cfg.chair, 8f64.to_radians()) < full);
    assert!(crate::dynamics::hold_nm(&cfg.chair, 25f64.to_radians()) > full);
    let mut s = layer();
    // 0.3 s of saturation seen (30 ticks); the next tick brakes.
    for _ in 0..30 {
        let out = s.step(&input(-60.0, 0.0, 0.8, -8.0));
        assert_eq!(out.state, SafetyState::Assist);
        assert_eq!(out.tau_m_nm, [-40.0, -40.0]);
        assert!(!out.brake);
    }
    let out = s.step(&input(-60.0, 0.0, 0.8, -8.0));
    assert_eq!(out.state, SafetyState::Hold);
    assert!(out.brake && out.reasons.contains(SafetyReason::RUNAWAY));
    assert_eq!(out.tau_m_nm, [0.0, 0.0]);
    // Stopped by the brake, still held while the hands stay off.
    let out = s.step(&input(0.0, 0.0, 0.0, -8.0));
    assert_eq!(out.state, SafetyState::Hold);
    assert!(out.brake);

    let mut s = layer();
    let out = s.step(&input(-60.0, 0.0, 0.8, -25.0));
    assert!(
        out.brake && out.reasons.contains(SafetyReason::RUNAWAY),
        "{out:?}"
    );

    // The motors within their limit: the chair is slowing as asked.
    let mut s = layer();
    for _ in 0..500 {
        let out = s.step(&input(-30.0, 0.0, 0.8, -6.0));
        assert!(!out.brake, "{out:?}");
    }
    // Saturated, but the hands on the rims (the user brakes with them too),
    // or saturated only now and then: no brake either.
    let mut s = layer();
    for k in 0..500 {
        let tau_h = if k % 20 < 10 { -10.0 } else { 0.0 };
        let request = if k % 25 < 20 { -60.0 } else { -30.0 };
        let out = s.step(&input(request, tau_h, 0.8, -8.0));
        assert!(!out.brake, "tick {k}: {out:?}");
    }
}

/// One inclinometer lost: assist is degraded. The halved limit is on what
/// drives the chair; braking keeps the full limit (with it halved, a user
/// pushing down 6 degrees on a lost inclinometer reached 1.87 m/s).
#[test]
fn degraded_limits_what_drives_the_chair_never_what_brakes_it() {
    let degraded = |request: f64, speed: f64| {
        let mut i = input(request, 0.0, speed, 0.0);
        i.flags = EstimateFlags::INCL_LOST;
        layer().step(&i)
    };
    let out = degraded(60.0, 1.0);
    assert_eq!(
        (out.state, out.tau_m_nm),
        (SafetyState::Degraded, [20.0, 20.0])
    );
    assert_eq!(degraded(-60.0, 1.0).tau_m_nm, [-40.0, -40.0]);
    assert_eq!(degraded(60.0, -1.0).tau_m_nm, [40.0, 40.0]);
    // At rest either way drives it.
    assert_eq!(degraded(-60.0, 0.0).tau_m_nm, [-20.0, -20.0]);
    // Warming up (after a restart or an encoder gap) the speed itself may be
    // wrong, so which way brakes is unknown: halved both ways.
    let mut i = input(-60.0, 0.0, 1.0, 0.0);
    i.flags = EstimateFlags::WARMING_UP;
    assert_eq!(layer().step(&i).tau_m_nm, [-20.0, -20.0]);
    let mut i = input(-60.0, 0.0, 1.0, 0.0);
    i.flags = EstimateFlags::INCL_LOST;
    i.estimate_age_ticks = 1;
    assert_eq!(layer().step(&i).tau_m_nm, [-20.0, -20.0]);
}

/// Scenario with fake time: degraded (one inclinometer lost), the user lets
/// go moving down 6 degrees. The fallback law gives nothing with the hands
/// off, so the chair would roll on (0.7 m/s for good, before); the governor
/// brings it to rest, only ever braking, and below `safe_brake_speed_mps`
/// the brake holds it.
#[test]
fn degraded_a_hands_off_chair_moving_down_a_slope_is_brought_to_rest_and_held() {
    let mut s = layer();
    let mut speed = 0.8;
    for tick in 0..300 {
        let mut i = input(0.0, 0.0, speed, -6.0);
        i.flags = EstimateFlags::INCL_LOST;
        let out = s.step(&i);
        if out.state == SafetyState::Hold {
            assert!(
                out.brake && speed < 0.3 && tick > 10,
                "tick {tick}, {speed} m/s"
            );
            return;
        }
        assert!(
            out.tau_m_nm.iter().all(|t| *t <= 0.0),
            "tick {tick}: {out:?}"
        );
        speed += predicted_accel(&out, &i) * 0.01;
    }
    panic!("still rolling at {speed} m/s after 3 s");
}

#[test]
fn faulty_inputs_give_the_safe_state_and_it_is_counted_once() {
    let mut s = layer();
    let mut faulty = input(10.0, 0.0, 0.0, 4.0);
    faulty.flags = EstimateFlags::INCL_DISAGREE;
    for _ in 0..5 {
        let out = s.step(&faulty);
        assert_eq!(out.state, SafetyState::SafeStop);
        assert_eq!(out.tau_m_nm, [0.0, 0.0]);
        assert!(out.brake, "at rest on a slope the safe state brakes");
    }
    assert_eq!(s.safe_state_entries(), 1);
    // Moving fast on level ground the safe state coasts instead of locking the wheels.
    let mut fast = input(10.0, 0.0, 1.2, 0.0);
    fast.encoders_present = false;
    let out = s.step(&fast);
    assert_eq!(out.state, SafetyState::SafeStop);
    assert!(!out.brake);
    // Fault gone, hands off, on the slope: held, not released into a roll.
    let out = s.step(&input(10.0, 0.0, 0.0, 4.0));
    assert_eq!(out.state, SafetyState::Hold);
    assert!(out.brake);
}

/// A drive or the brake that cannot act (io's bus monitor): the safe stop
/// without the motors, even where a rim torque's fault alone would have
/// had them stop a rollback; it ends when they can act again.
#[test]
fn actuators_down_give_the_safe_stop_without_the_motors() {
    let mut s = layer();
    let mut down = input(10.0, 5.0, 0.0, 4.0);
    down.actuators_ready = false;
    let out = s.step(&down);
    assert_eq!(out.state, SafetyState::SafeStop);
    assert!(out.reasons.contains(SafetyReason::ACTUATOR_DOWN));
    assert_eq!(out.tau_m_nm, [0.0; 2]);
    assert!(out.brake, "at rest on a slope");
    let mut rolling_back = input(0.0, 0.0, -0.05, 10.0);
    rolling_back.flags = EstimateFlags::TORQUE_STUCK;
    rolling_back.actuators_ready = false;
    let out = s.step(&rolling_back);
    assert_eq!(out.tau_m_nm, [0.0; 2], "{out:?}");
    assert!(out.brake);
    let out = s.step(&input(10.0, 5.0, 0.0, 0.0));
    assert_ne!(out.state, SafetyState::SafeStop, "{out:?}");
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -1e4..1e4f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(f64::MAX),
        1 => Just(-f64::MAX),
        1 => Just(0.0),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4096, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]

    /// Whatever it is given, the output is finite, within the limit, and
    /// never drives the motors with the brake closed.
    #[test]
    fn never_commands_torque_beyond_the_limit(
        steps in proptest::collection::vec(
            (any_f64(), any_f64(), any_f64(), any_f64(), any_f64(), any_f64(), any_f64(), any::<u32>(), any::<bool>(), 0u64..8),
            1..40,
        )
    ) {
        // With the motion check, which any input may trip.
        let mut cfg = chair_config();
        cfg.safety.anti_tip.enabled = false;
        let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
        for (rl, rr, hl, hr, v, x, th, flags, present, age) in steps {
            let out = s.step(&SafetyInput {
                tau_m_request_nm: [rl, rr],
                tau_h_nm: [hl, hr],
                speed_mps: v,
                position_m: x,
                slope_rad: th,
                // Any value, as the position (the tuple is full).
                yaw_rad: x,
                flags: EstimateFlags { bits: flags & 0x3f },
                rim_torque_present: present,
                encoders_present: present,
                actuators_ready: true,
                estimate_age_ticks: age,
                accel_mps2: f64::NAN,
                tau_m_applied_nm: rl + rr,
            });
            for t in out.tau_m_nm {
                prop_assert!(t.is_finite());
                prop_assert!(t.abs() <= 40.0);
            }
            if out.brake {
                prop_assert_eq!(out.tau_m_nm, [0.0, 0.0]);
            }
        }
    }
}

/// Scenario with fake time: one inclinometer's cable is cut while the user
/// pushes; the chair assists on, degraded (half the torque limit), and
/// returns to full assist when the sensor is back.
#[test]
fn a_lost_inclinometer_degrades_the_assist_and_its_return_restores_it() {
    let mut s = layer();
    let pushing = input(35.0, 20.0, 0.8, 4.0);
    assert_eq!(s.step(&pushing).tau_m_nm, [35.0, 35.0]);
    let mut lost = pushing;
    lost.flags = EstimateFlags::INCL_LOST;
    for _ in 0..50 {
        let out = s.step(&lost);
        assert_eq!(out.state, SafetyState::Degraded);
        assert_eq!(out.tau_m_nm, [20.0, 20.0], "half of the 40 N m limit");
        assert!(out.reasons.contains(SafetyReason::DEGRADED_INPUT));
        assert!(!out.brake);
    }
    let out = s.step(&pushing);
    assert_eq!(out.state, SafetyState::Assist);
    assert_eq!(out.tau_m_nm, [35.0, 35.0]);
}

/// Scenario with fake time: the estimator dies while the user pushes uphill.
/// The controller reuses the last estimate for up to `estimate_max_age_ticks`
/// (degraded, the held command at the full limit: the slope is trusted),
/// then stops safely (zero torque; brake, being on a slope); the restarted
/// estimator warms up (degraded, half the limit) and assist resumes.
#[test]
fn the_estimator_dies_and_comes_back_while_the_user_pushes_uphill() {
    let mut s = layer();
    let pushing = input(30.0, 20.0, 0.5, 4.0);
    assert_eq!(s.step(&pushing).state, SafetyState::Assist);
    for age in 1..=3 {
        let mut held = pushing;
        held.estimate_age_ticks = age;
        let out = s.step(&held);
        assert_eq!(out.state, SafetyState::Degraded, "age {age}");
        assert_eq!(out.tau_m_nm, [30.0, 30.0]);
    }
    for age in 4..30 {
        let mut stale = pushing;
        stale.estimate_age_ticks = age;
        let out = s.step(&stale);
        assert_eq!(out.state, SafetyState::SafeStop);
        assert!(out.reasons.contains(SafetyReason::ESTIMATE_STALE));
        assert_eq!(out.tau_m_nm, [0.0, 0.0]);
        assert!(out.brake, "on a 4 degree slope the safe state brakes");
    }
    assert_eq!(s.safe_state_entries(), 1);
    // The new estimator's first estimates are flagged as warming up.
    let mut warming = input(30.0, 20.0, 0.0, 4.0);
    warming.flags = EstimateFlags::WARMING_UP;
    let out = s.step(&warming);
    assert_eq!(
        out.state,
        SafetyState::Degraded,
        "hands on: assist, degraded"
    );
    assert!(!out.brake);
    let out = s.step(&input(30.0, 20.0, 0.0, 4.0));
    assert_eq!(out.state, SafetyState::Assist);
}

#[test]
fn a_missing_estimate_with_the_hands_off_on_a_slope_ends_in_hold_not_assist() {
    let mut s = layer();
    let mut stale = input(5.0, 0.0, 0.0, 4.0);
    stale.estimate_age_ticks = 10;
    assert_eq!(s.step(&stale).state, SafetyState::SafeStop);
    let out = s.step(&input(5.0, 0.0, 0.0, 4.0));
    assert_eq!(out.state, SafetyState::Hold);
    assert!(out.brake);
}

#[test]
fn io_fallback_brakes_when_slow_or_on_a_slope_or_when_unsure() {
    let p = chair_config().safety;
    assert!(fallback_brake(&p, 0.0, Some(0.0)), "at rest");
    assert!(
        fallback_brake(&p, 1.0, Some(4f64.to_radians())),
        "on a slope"
    );
    assert!(fallback_brake(&p, 1.0, None), "slope unknown");
    assert!(fallback_brake(&p, f64::NAN, Some(0.0)), "speed unknown");
    assert!(
        !fallback_brake(&p, 1.0, Some(0.0)),
        "moving on level ground: coast"
    );
}

/// An active setup: centre of mass 10 cm ahead of the axle, 40 cm above,
/// on a chair of 134 kg (issue 24's person): its wheels can hold it at rest
/// with the casters keeping their margin up to about 7 degrees.
fn active_134kg() -> (SafetyLayer, crate::testutil::ShippedChair) {
    let mut cfg = crate::testutil::chair_config();
    cfg.chair.mass_kg = 134.0;
    cfg.chair.setup.com_ahead_of_axle_m = 0.10;
    cfg.chair.setup.com_above_axle_m = 0.40;
    // These scenarios step the speed as no chair moves (see `layer`).
    cfg.safety.rim_motion_check = false;
    (SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01), cfg)
}

/// The casters' load of the chair held at rest by its wheels on `slope_deg`.
fn held_load(cfg: &crate::testutil::ShippedChair, slope_deg: f64) -> f64 {
    let c = &cfg.chair;
    let th = slope_deg.to_radians();
    let hold = c.mass_kg * c.gravity_mps2 * c.wheel_radius_m * th.sin();
    crate::dynamics::caster_load_n(c, c.setup.com_ahead_of_axle_m, th, 0.0, hold)
}

/// Scenario with fake time: the fault matrix's active setup (14 cm ahead,
/// 35 cm up) held on 10 degrees by its motors near its tip, the hands off,
/// and the right rim reading 10 N m that no hand gives (a bias). Taken for
/// a grip, the hold let go and the anti-tip rule gave the phantom's share
/// of the margin away: the chair rolled back 0.16 m. Against the motion
/// (eq. (2)) the reading is told within a tenth of a second of rolling,
/// the hands taken as off and the rollback stopped by the motors; trusted
/// again once the rim reads at rest. (Without the check: 0.35 m back and
/// rolling at 0.19 m/s.)
#[test]
fn a_phantom_grip_on_a_held_chair_is_told_from_the_motion_and_the_rollback_stopped() {
    let mut cfg = chair_config();
    cfg.chair.setup.com_ahead_of_axle_m = 0.14;
    cfg.chair.setup.com_above_axle_m = 0.35;
    let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
    let th = 10f64.to_radians();
    let hold = crate::dynamics::hold_nm(&cfg.chair, th);
    let mut v = 0.0;
    let (mut x, mut lowest) = (0.0f64, 0.0f64);
    let mut told = None;
    for tick in 0..300 {
        let phantom = if (100..250).contains(&tick) {
            10.0
        } else {
            0.0
        };
        // The law asks for what holds the chair, less what the rims say.
        let i = SafetyInput {
            tau_h_nm: [0.0, phantom],
            position_m: x,
            ..input(hold - phantom, 0.0, v, 10.0)
        };
        let out = s.step(&i);
        if out.reasons.contains(SafetyReason::RIM_TORQUE_IMPLAUSIBLE) && told.is_none() {
            told = Some(tick);
            assert_eq!(out.state, SafetyState::SafeStop, "{out:?}");
        }
        // The truth: no hands on the rims.
        let truth = SafetyInput {
            tau_h_nm: [0.0; 2],
            ..i
        };
        let a = if out.brake {
            -v / 0.01
        } else {
            predicted_accel(&out, &truth)
        };
        let still = v == 0.0 && a.abs() * cfg.chair.mass_kg < cfg.chair.rolling_mu * 880.0;
        v = if still { 0.0 } else { v + a * 0.01 };
        x += v * 0.01;
        lowest = lowest.min(x);
    }
    let told = told.expect("the phantom is told");
    assert!((100..140).contains(&told), "told at tick {told}");
    assert!(lowest > -0.03, "rolled back {lowest} m");
    assert!(v.abs() < 0.01, "held at the end: {v} m/s");
    assert!(
        !s.step(&input(hold, 0.0, 0.0, 10.0))
            .reasons
            .contains(SafetyReason::RIM_TORQUE_IMPLAUSIBLE),
        "trusted again after the rim read at rest"
    );
}

mod anti_tip;
mod road_under;
mod rules;
