//! The anti-tip rule and the hold near the tip (`safety::anti_tip`), as
//! scenarios of the whole layer with fake time.

use super::*;

/// The anti-tip rule: with the chair's setup, the motors' forward torque
/// is cut so the casters keep their margin; a person's own push beyond it is
/// left alone (the motors then add nothing), braking is never cut.
#[test]
fn the_anti_tip_rule_cuts_the_motors_not_the_person_and_never_the_brakes() {
    let cfg = crate::testutil::chair_config();
    assert!(cfg.safety.anti_tip.enabled, "shipped on");
    let p = cfg.safety;
    let mut s = SafetyLayer::new(&p, &cfg.chair, 0.01);
    let a = p.anti_tip;
    let c = &cfg.chair;
    let t = &c.setup;
    let th = 8f64.to_radians();
    let v = 0.5;
    let resist = c.viscous_nspm * v + c.rolling_mu * c.mass_kg * c.gravity_mps2 * th.cos();
    let max_total = (c.mass_kg * c.gravity_mps2 * th.cos() * t.com_ahead_of_axle_m
        + t.com_above_axle_m * resist
        - t.caster_base_m * a.caster_margin_n)
        / (1.0 + t.com_above_axle_m / c.wheel_radius_m);
    let input = |tau_m: f64, tau_h: f64| SafetyInput {
        tau_m_request_nm: [tau_m; 2],
        tau_h_nm: [tau_h; 2],
        speed_mps: v,
        slope_rad: th,
        rim_torque_present: true,
        encoders_present: true,
        actuators_ready: true,
        ..SafetyInput::default()
    };
    let out = s.step(&input(30.0, 20.0));
    assert!(out.reasons.contains(SafetyReason::TIP_LIMIT), "{out:?}");
    let total = out.tau_m_nm[0] + out.tau_m_nm[1] + 40.0;
    assert!((total - max_total).abs() < 1e-9, "{total} vs {max_total}");
    // What it reports: the margin used up, the torque given up.
    assert!(out.tip.margin_n.abs() < 1e-9, "{out:?}");
    assert!((out.tip.given_up_nm - (60.0 + 40.0 - max_total)).abs() < 1e-9);
    // The person alone beyond the limit: the motors give nothing forward.
    let out = s.step(&input(30.0, 50.0));
    assert_eq!(out.tau_m_nm, [0.0; 2]);
    assert!(out.tip.margin_n < 0.0, "the person is past it: {out:?}");
    // Braking is never cut.
    let out = s.step(&input(-30.0, 10.0));
    assert!(!out.reasons.contains(SafetyReason::TIP_LIMIT));
    assert_eq!(out.tau_m_nm, [-30.0; 2]);
    assert_eq!(out.tip.given_up_nm, 0.0);
}

/// The front seen up (a wheelie, or a setup that is not the one measured):
/// the motors give nothing forward at once, whatever the prediction says;
/// braking stays theirs.
#[test]
fn with_the_front_seen_up_the_motors_give_nothing_forward() {
    let cfg = crate::testutil::chair_config();
    let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
    let lifted = |tau_m: f64| SafetyInput {
        tau_m_request_nm: [tau_m; 2],
        tau_h_nm: [5.0; 2],
        speed_mps: 0.3,
        slope_rad: 0.0,
        flags: EstimateFlags::CASTER_LIFT,
        rim_torque_present: true,
        encoders_present: true,
        actuators_ready: true,
        ..SafetyInput::default()
    };
    let out = s.step(&lifted(10.0));
    assert_eq!(out.tau_m_nm, [0.0; 2], "{out:?}");
    assert!(out.reasons.contains(SafetyReason::TIP_LIMIT));
    assert_eq!(out.tip.given_up_nm, 20.0);
    // The slope is held from before the lift: a degraded input.
    assert_eq!(out.state, SafetyState::Degraded);
    let out = s.step(&lifted(-8.0));
    assert_eq!(out.tau_m_nm, [-8.0; 2]);
}

/// Up a slope steeper than the chair can be held on with its casters
/// down, the assist gives nothing forward (and says why); on one it can be
/// held on it assists within the margin as before.
#[test]
fn up_a_slope_too_steep_to_hold_on_the_assist_gives_nothing_forward() {
    let (mut s, cfg) = active_134kg();
    let margin = cfg.safety.anti_tip.caster_margin_n;
    assert!(
        held_load(&cfg, 10.0) < 0.0,
        "10 degrees: beyond its tip when held"
    );
    assert!(held_load(&cfg, 6.0) > margin, "6 degrees: holdable");
    let out = s.step(&input(30.0, 10.0, 0.5, 10.0));
    assert!(out.reasons.contains(SafetyReason::STEEP_SLOPE), "{out:?}");
    assert!(out.tau_m_nm[0] + out.tau_m_nm[1] <= 1e-9, "{out:?}");
    let out = s.step(&input(10.0, 10.0, 0.5, 6.0));
    assert!(!out.reasons.contains(SafetyReason::STEEP_SLOPE), "{out:?}");
    assert!(out.tau_m_nm[0] > 0.0, "{out:?}");
    // Braking is never withheld.
    let out = s.step(&input(-10.0, 0.0, 0.5, 10.0));
    assert_eq!(out.tau_m_nm, [-10.0; 2]);
}

/// Hands off and stopped on such a slope, the chair is not held by the
/// brake (which would tip it over: the person went over in half a
/// second): the motors brake within the casters' margin, whatever it takes,
/// and the chair descends, the margin given up for speed down to
/// `descent_floor_n` (`stop_keep_n`); on a slope it can be held on, it is
/// stopped by the motors within the margin and the brake closes once it
/// has been at rest for `hold_after_s`.
#[test]
fn stopped_on_a_slope_too_steep_to_hold_on_the_chair_descends_and_is_held_where_it_can_be() {
    let (mut s, cfg) = active_134kg();
    let a = cfg.safety.anti_tip;
    let c = cfg.chair.clone();
    // Still for longer than hold_after_s, then rolling back, on 10 degrees.
    for _ in 0..200 {
        s.step(&input(0.0, 0.0, 0.0, 10.0));
    }
    for v in [0.0, -0.1, -0.3, -0.6, -1.0] {
        let out = s.step(&input(0.0, 0.0, v, 10.0));
        assert_eq!(out.state, SafetyState::Hold, "{out:?}");
        assert!(!out.brake, "no brake at {v} m/s on 10 degrees: {out:?}");
        assert!(out.reasons.contains(SafetyReason::STEEP_SLOPE));
        let tau = out.tau_m_nm[0] + out.tau_m_nm[1];
        assert!(tau > 0.0, "the motors brake the descent: {out:?}");
        let load = crate::dynamics::caster_load_n(
            &c,
            c.setup.com_ahead_of_axle_m,
            10f64.to_radians(),
            v,
            tau,
        );
        let keep = stop_keep_n(&a, v);
        assert!(
            (load - keep).abs() < 1e-6,
            "all the casters' load but {keep} N at {v} m/s: {load}"
        );
    }
    assert_eq!(stop_keep_n(&a, 0.0), a.caster_margin_n);
    assert_eq!(stop_keep_n(&a, -a.descent_speed_mps), a.descent_floor_n);
    // It reaches a slope it can be held on, still rolling back: the motors
    // stop it however long it takes (no brake on a moving chair near its
    // tip), then the brake once it has been still for hold_after_s.
    for _ in 0..300 {
        let out = s.step(&input(0.0, 0.0, -0.2, 6.0));
        assert!(!out.brake, "{out:?}");
    }
    let still_ticks = (cfg.safety.hold_after_s / 0.01).round() as usize;
    for k in 0..still_ticks + 2 {
        let out = s.step(&input(0.0, 0.0, 0.0, 6.0));
        if k + 1 < still_ticks {
            assert!(!out.brake && out.tau_m_nm[0] > 0.0, "{k}: {out:?}");
        }
        if k > still_ticks {
            assert!(
                out.brake && out.tau_m_nm == [0.0; 2],
                "held at rest: {out:?}"
            );
        }
    }
}

/// The brake's jolt near the tip: a chair its motors cannot hold is caught
/// by the brake while still going up slowly (a nose-down jolt), never while
/// rolling back faster than the casters absorb, even when one tick's
/// estimate says it is slow.
#[test]
fn a_chair_the_motors_cannot_hold_is_braked_going_up_not_rolling_back() {
    let (_, mut cfg) = active_134kg();
    cfg.chair.mass_kg = 170.0;
    cfg.chair.setup.com_ahead_of_axle_m = 0.14;
    let full = 2.0 * cfg.safety.motor_torque_max_nm;
    assert!(crate::dynamics::hold_nm(&cfg.chair, 10f64.to_radians()) > full);
    // Slowing down going up with the hands off: braked at 4 cm/s.
    let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
    let mut braked_at = None;
    for k in 0..40 {
        let v = 0.2 - 0.005 * k as f64;
        if s.step(&input(40.0, 0.0, v, 10.0)).brake {
            braked_at = Some(v);
            break;
        }
    }
    let v = braked_at.expect("braked before it rolled back");
    assert!(v > 0.0 && v <= 0.05, "{v}");
    // Rolling back at 4 cm/s: no brake, though one tick in five reads 1 cm/s.
    let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
    for k in 0..200 {
        let v = if k % 5 == 0 { -0.01 } else { -0.04 };
        let out = s.step(&input(40.0, 0.0, v, 10.0));
        assert!(!out.brake, "{k}: {out:?}");
        assert!(out.reasons.contains(SafetyReason::STEEP_SLOPE), "{out:?}");
        assert!(out.tau_m_nm[0] > 0.0, "the motors brake it: {out:?}");
    }
    // Stopped: after the jolt window the brake closes.
    let mut braked = false;
    for _ in 0..30 {
        braked |= s.step(&input(40.0, 0.0, 0.0, 10.0)).brake;
    }
    assert!(braked);
}

/// Scenario with fake time: a rim torque sticks (TORQUE_STUCK, the safe
/// stop) while the chair rolls back at 9 cm/s on 10 degrees with an active
/// setup. The brake at once jolted its front past the tip (the fault
/// matrix's steep base): the motors stop the rollback within the casters'
/// margin instead, and the brake closes once the chair has been slow for
/// the jolt window. Going up, the motors give nothing (the hands are
/// unknown) and the brake closes at once: its jolt is nose-down.
#[test]
fn a_stuck_rim_torque_stops_a_rollback_near_the_tip_with_the_motors_then_the_brake() {
    let (_, mut cfg) = active_134kg();
    cfg.chair.setup.com_ahead_of_axle_m = 0.14;
    cfg.chair.setup.com_above_axle_m = 0.35;
    let c = cfg.chair.clone();
    let a = cfg.safety.anti_tip;
    let stuck = |speed: f64| SafetyInput {
        flags: EstimateFlags::TORQUE_STUCK,
        ..input(0.0, 15.0, speed, 10.0)
    };
    let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
    let mut v: f64 = -0.09;
    let mut braked_at = None;
    for k in 0..300 {
        let out = s.step(&stuck(v));
        assert_eq!(out.state, SafetyState::SafeStop, "{k}: {out:?}");
        assert!(out.reasons.contains(SafetyReason::ESTIMATE_FAULT));
        if out.brake {
            braked_at = Some(v);
            break;
        }
        let tau = out.tau_m_nm[0] + out.tau_m_nm[1];
        assert!(tau > 0.0, "{k}: the motors stop the rollback: {out:?}");
        let load = crate::dynamics::caster_load_n(
            &c,
            c.setup.com_ahead_of_axle_m,
            10f64.to_radians(),
            v,
            tau,
        );
        assert!(
            load >= stop_keep_n(&a, v) - 1e-6,
            "{k}: the casters keep their margin at {v} m/s: {load} N"
        );
        v = (v + 0.002).min(0.0);
    }
    let v = braked_at.expect("braked once slow");
    assert!(
        v > -0.01,
        "the brake closed on a chair at rest, not at {v} m/s"
    );
    // Going up with the reading stuck: no motor torque, the brake at once.
    let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
    let out = s.step(&stuck(0.19));
    assert!(out.brake && out.tau_m_nm == [0.0; 2], "{out:?}");
}

/// The too-steep flag has hysteresis: a slope near where the chair stops
/// being holdable does not flip it back and forth with the estimate's noise.
#[test]
fn too_steep_to_hold_is_left_only_well_below_the_limit() {
    let (mut s, cfg) = active_134kg();
    let margin = cfg.safety.anti_tip.caster_margin_n;
    // The steepest slope it holds with the margin (0.01 deg steps).
    let limit = (0..1500)
        .map(|k| k as f64 * 0.01)
        .take_while(|&deg| held_load(&cfg, deg) >= margin)
        .last()
        .unwrap();
    assert!(limit > 4.0 && limit < 9.0, "{limit}");
    s.step(&input(0.0, 10.0, 0.0, limit + 0.1));
    assert!(s.too_steep_to_hold());
    s.step(&input(0.0, 10.0, 0.0, limit - 0.1));
    assert!(s.too_steep_to_hold(), "within the hysteresis");
    s.step(&input(0.0, 10.0, 0.0, limit - 1.0));
    assert!(!s.too_steep_to_hold(), "well below");
}

/// The torque given up is what the motors did not give: never more than
/// their limit allows, however much the law asked for.
#[test]
fn the_torque_given_up_is_at_most_what_the_motors_could_have_given() {
    let cfg = crate::testutil::chair_config();
    let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
    let full = 2.0 * cfg.safety.motor_torque_max_nm;
    for request in [30.0, 300.0, 3.0e5] {
        let out = s.step(&input(request, 60.0, 0.5, 8.0));
        let allowed = out.tau_m_nm[0] + out.tau_m_nm[1];
        assert!(out.tip.given_up_nm <= full, "{request}: {out:?}");
        let expect = (2.0 * request).min(full) - allowed;
        assert!(
            (out.tip.given_up_nm - expect).abs() < 1e-9,
            "{request}: {out:?}"
        );
    }
}

/// The setup the anti-tip rule uses is learnt from a lift the motors
/// pushed into only once the estimator tells it was one (the front landed
/// soon: `CASTER_LANDED`), and never below the measured setup less its
/// error. A crease or a lip under the casters, seen as a lift that never
/// lands, taught a standard setup it was an active one (issue 33).
#[test]
fn a_lift_teaches_the_setup_only_once_it_landed_and_no_lower_than_the_error_allows() {
    let mut cfg = chair_config();
    cfg.safety.rim_motion_check = false;
    let measured = cfg.chair.setup.com_ahead_of_axle_m;
    let least = measured - cfg.safety.anti_tip.setup_error_m;
    let believed = |s: &mut SafetyLayer, flags: EstimateFlags| {
        let out = s.step(&SafetyInput {
            flags,
            ..input(10.0, 20.0, 0.8, 4.0)
        });
        out.tip.com_ahead_m
    };
    let lift_then = |end: EstimateFlags| {
        let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
        // The motors push forward a while, the front is seen up, then not.
        for _ in 0..50 {
            believed(&mut s, EstimateFlags::EMPTY);
        }
        for _ in 0..20 {
            s.step(&SafetyInput {
                flags: EstimateFlags::CASTER_LIFT,
                ..input(10.0, 20.0, 0.8, 4.0)
            });
        }
        s.step(&SafetyInput {
            flags: end,
            ..input(0.0, 0.0, 0.8, 4.0)
        });
        believed(&mut s, EstimateFlags::EMPTY)
    };
    // Ended as road (a crease): nothing learnt.
    assert_eq!(lift_then(EstimateFlags::EMPTY), measured);
    // Landed: learnt, to the least the error allows (the push that lifted
    // it balances a setup far more active than that).
    let learnt = lift_then(EstimateFlags::CASTER_LANDED);
    assert!((learnt - least).abs() < 1e-12, "{learnt} m");
}

/// A lift seen on a chair held at rest teaches nothing, however hard the
/// motors pushed before the hold: what lifted it is what the wheels got in
/// the last `LIFT_LOOKBACK_S`, the hold's included. A frame at rest across
/// a crease, read as a lift 0.7 s into a hold, was taught by the pushes
/// before it and the setup lowered 3.5 cm, the front never up (ramps trial
/// run 441, issue 33).
#[test]
fn a_lift_seen_in_a_hold_is_not_taught_by_the_push_before_it() {
    let mut cfg = chair_config();
    cfg.safety.rim_motion_check = false;
    let measured = cfg.chair.setup.com_ahead_of_axle_m;
    let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
    // Up 8 degrees, as hard as the rule lets the motors push.
    for _ in 0..50 {
        s.step(&input(40.0, 20.0, 0.8, 8.0));
    }
    // Let go, it rolls back: the hold at once, and the chair stopped.
    s.step(&input(0.0, 0.0, -0.1, 8.0));
    assert_eq!(s.state(), SafetyState::Hold);
    for _ in 0..70 {
        s.step(&input(0.0, 0.0, 0.0, 8.0));
    }
    for _ in 0..20 {
        s.step(&SafetyInput {
            flags: EstimateFlags::CASTER_LIFT,
            ..input(0.0, 0.0, 0.0, 8.0)
        });
    }
    s.step(&SafetyInput {
        flags: EstimateFlags::CASTER_LANDED,
        ..input(0.0, 0.0, 0.0, 8.0)
    });
    let out = s.step(&input(10.0, 20.0, 0.8, 8.0));
    assert_eq!(out.tip.com_ahead_m, measured);
}

/// Rolling onto a ramp, the casters turn the frame nose up until the rear
/// wheels reach it, where the turn stops at once and the frame's momentum
/// carries the front on up: while it turns, the motors leave the casters
/// what stops it (`turning_margin_n`), on top of the margin.
#[test]
fn a_frame_turning_onto_a_ramp_keeps_more_on_the_casters() {
    let mut cfg = chair_config();
    cfg.safety.rim_motion_check = false;
    let push = |turning: bool| {
        let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
        let mut out = None;
        for k in 0..30 {
            // 8 degrees over the wheelbase at 1 m/s: 19 deg/s.
            let slope = if turning {
                4.0 + 0.19 * f64::from(k)
            } else {
                4.0
            };
            out = Some(s.step(&SafetyInput {
                position_m: 0.01 * f64::from(k),
                ..input(40.0, 30.0, 1.0, slope)
            }));
        }
        out.unwrap()
    };
    let (steady, turning) = (push(false), push(true));
    let given = |o: &SafetyOutput| o.tau_m_nm[0] + o.tau_m_nm[1];
    assert!(
        turning.reasons.contains(SafetyReason::TIP_LIMIT),
        "{turning:?}"
    );
    assert!(
        given(&turning) < given(&steady) - 5.0,
        "turning {} N m, steady {} N m",
        given(&turning),
        given(&steady)
    );
}

/// Scenario with fake time: hands off on 8 degrees, the rear wheels on a
/// lip's edge (which asks more of the wheels than the slope does), the
/// motors at their cap and the chair still gaining speed backwards: after
/// `CREEP_TIME_S` of it the brake closes, while the chair is still slow
/// enough for its jolt. A chair the motors are stopping is left to them
/// until it has been still for `hold_after_s`.
#[test]
fn motors_at_their_cap_that_do_not_stop_a_rollback_give_way_to_the_brake() {
    let (_, mut cfg) = active_134kg();
    cfg.chair.mass_kg = 90.0;
    cfg.chair.setup.com_ahead_of_axle_m = 0.16;
    cfg.chair.setup.com_above_axle_m = 0.35;
    let creep_ticks = (CREEP_TIME_S / 0.01).ceil() as usize;
    let run = |speed_at: &dyn Fn(usize) -> f64| {
        let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
        // Let go rolling back just past the rollback's threshold: the hold.
        let mut out = s.step(&input(0.0, 0.0, -0.032, 8.0));
        assert_eq!(out.state, SafetyState::Hold, "{out:?}");
        for k in 0..60 {
            let i = SafetyInput {
                tau_m_applied_nm: out.tau_m_nm[0] + out.tau_m_nm[1],
                ..input(0.0, 0.0, speed_at(k), 8.0)
            };
            out = s.step(&i);
            if out.brake {
                return Some((k, out));
            }
            assert_eq!(out.state, SafetyState::Hold, "{k}: {out:?}");
            assert!(out.tau_m_nm[0] > 0.0, "{k}: the motors brake it: {out:?}");
        }
        None
    };
    // From 1.1 cm/s back, 0.5 mm/s faster each tick at the motors' cap.
    let (k, out) = run(&|k| -0.011 - 0.0005 * k as f64).expect("the brake closes");
    assert!(
        k + 1 >= creep_ticks,
        "tick {k}: not before the creep window"
    );
    assert_eq!(out.tau_m_nm, [0.0; 2]);
    // Slowing down under them: the motors go on.
    assert_eq!(run(&|k| -0.03 + 0.0003 * k as f64).map(|(k, _)| k), None);
}

/// Scenario with fake time: hands off, slowing down going up onto a
/// ramp whose grade rises under the chair (the casters on it first: the
/// frame's slope rising along the path, 4 to 7 degrees over 0.35 m, where
/// this chair can be held at rest), so that rolling, the casters' margin
/// lets the motors give less than holds it: the brake catches it as it
/// comes to rest, still going up, as where the motors cannot hold the
/// slope at all. On a plain slope it stops and the brake waits
/// `hold_after_s`.
#[test]
fn a_chair_the_margin_leaves_short_of_its_hold_is_braked_as_it_stops_going_up() {
    let (_, cfg) = active_134kg();
    let margin = cfg.safety.anti_tip.caster_margin_n;
    assert!(held_load(&cfg, 6.9) > margin, "holdable at rest");
    let first_brake = |rising: bool| {
        let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
        let mut x = 0.0;
        for k in 0..400 {
            // 0.2 m/s to 0.25 m, then slowing at 0.2 m/s^2.
            let v = if k < 125 {
                0.2
            } else {
                (0.2 - 0.002 * f64::from(k - 125)).max(0.0)
            };
            x += v * 0.01;
            let slope_deg = if rising { 4.0 + 3.0 * x / 0.35 } else { 6.9 };
            let i = SafetyInput {
                position_m: x,
                ..input(0.0, 0.0, v, slope_deg)
            };
            if s.step(&i).brake {
                return Some(v);
            }
        }
        None
    };
    let v = first_brake(true).expect("braked");
    assert!(v > 0.0 && v <= 0.05, "{v} m/s");
    assert_eq!(first_brake(false), Some(0.0), "once still for hold_after_s");
}

/// The hands braking a rollback up a slope (a forward torque while it
/// rolls back: a push losing the climb) get the motors' help to stop it,
/// whatever the law asked (here nothing, as unassisted), within the
/// casters' margin and never with the brake; hands driving it back (a
/// backward torque) or going up get nothing of it.
#[test]
fn hands_braking_a_rollback_get_the_motors_help_to_stop_it() {
    let (mut s, cfg) = active_134kg();
    let c = cfg.chair.clone();
    let out = s.step(&input(0.0, 10.0, -0.1, 6.0));
    assert!(out.reasons.contains(SafetyReason::ROLLBACK), "{out:?}");
    assert!(!out.brake);
    let common = out.tau_m_nm[0] + out.tau_m_nm[1];
    assert!(common > 10.0, "{out:?}");
    let load = crate::dynamics::caster_load_n(
        &c,
        c.setup.com_ahead_of_axle_m,
        6f64.to_radians(),
        -0.1,
        10.0 + common,
    );
    assert!(
        load >= cfg.safety.anti_tip.caster_margin_n - 1e-6,
        "the casters keep the margin: {load} N"
    );
    let (mut s, _) = active_134kg();
    let back = s.step(&input(0.0, -10.0, -0.1, 6.0));
    assert_eq!(back.tau_m_nm, [0.0; 2], "{back:?}");
    let (mut s, _) = active_134kg();
    let up = s.step(&input(0.0, 10.0, 0.1, 6.0));
    assert_eq!(up.tau_m_nm, [0.0; 2], "{up:?}");
}
