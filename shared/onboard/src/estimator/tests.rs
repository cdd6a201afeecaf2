use super::*;
use crate::testutil::{ShippedChair, chair_config};
use msgs::SensorStatus;

/// A sensor sample with readings that, like live sensors, never repeat for long
/// (a dither of a few resolution steps), so stuck detection stays quiet.
fn sample(tick: u64, incl1: f64, incl2: f64) -> SensorSample {
    let dither = (tick % 3) as f64;
    SensorSample {
        header: Header::new(SensorSample::VERSION, tick, 0),
        incl1_rad: incl1 + dither * 1e-5,
        incl2_rad: incl2 - dither * 1e-5,
        tau_h_left_nm: 0.05 * dither,
        tau_h_right_nm: -0.05 * dither,
        status: SensorStatus::HEALTHY,
        ..Default::default()
    }
}

#[test]
fn disagreeing_inclinometers_raise_a_fault_after_the_debounce_time() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    let th = 2f64.to_radians();
    for tick in 0..100 {
        assert!(
            !est.step(&sample(tick, th, th))
                .flags
                .contains(EstimateFlags::INCL_DISAGREE)
        );
    }
    // Inclinometer 2 jumps by 5 degrees: flagged after 0.3 s (30 ticks), not before.
    let bad = th + 5f64.to_radians();
    let first_flag = (100..200)
        .find(|&tick| {
            est.step(&sample(tick, th, bad))
                .flags
                .contains(EstimateFlags::INCL_DISAGREE)
        })
        .unwrap();
    assert!(
        (130..=140).contains(&first_flag),
        "flagged at tick {first_flag}"
    );
}

#[test]
fn while_the_inclinometers_disagree_the_slope_holds_their_last_agreed_value() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    let th = 2f64.to_radians();
    for tick in 0..100 {
        est.step(&sample(tick, th, th));
    }
    // Inclinometer 2 jumps by 5 degrees: nobody knows which one is right.
    let bad = th + 5f64.to_radians();
    for tick in 100..125 {
        let e = est.step(&sample(tick, th, bad));
        if e.flags.contains(EstimateFlags::INCL_SUSPECT) {
            assert!(
                (e.slope_rad - th).abs() < 0.05f64.to_radians(),
                "tick {tick}: {} deg",
                e.slope_rad.to_degrees()
            );
            assert!(e.flags.intersects(EstimateFlags::DEGRADING));
            assert!(
                !e.flags.intersects(EstimateFlags::UNUSABLE),
                "{}",
                e.flags.names()
            );
        }
    }
    assert!(
        est.step(&sample(125, th, bad))
            .flags
            .contains(EstimateFlags::INCL_SUSPECT)
    );
    // They agree again: the suspicion ends with the disagreement.
    let back = (126..200)
        .find(|&tick| {
            !est.step(&sample(tick, th, th))
                .flags
                .contains(EstimateFlags::INCL_SUSPECT)
        })
        .unwrap();
    assert!(back < 160, "still suspect at tick {back}");
}

#[test]
fn an_inclinometer_step_no_sensor_can_make_is_implausible_and_not_used() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    let th = 2f64.to_radians();
    for tick in 0..100 {
        est.step(&sample(tick, th, th));
    }
    // A corrupted frame: inclinometer 1 reads -21 degrees for one tick, a
    // step of 23 degrees in 10 ms (the bound is 800 deg/s, 8 per tick).
    let e = est.step(&sample(100, (-21f64).to_radians(), th));
    assert!(
        e.flags.contains(EstimateFlags::INCL_LOST),
        "{}",
        e.flags.names()
    );
    assert!((e.slope_rad - th).abs() < 0.05f64.to_radians());
    let e = est.step(&sample(101, th, th));
    assert!(e.flags.is_empty(), "{}", e.flags.names());
    assert!((e.slope_rad - th).abs() < 0.05f64.to_radians());
    // A sensor back after a long silence may read anything in range.
    let mut s = sample(102, 0.0, th);
    s.status.set(SensorStatus::INCL1, false);
    for tick in 102..200 {
        s.header.tick = tick;
        est.step(&s);
    }
    let e = est.step(&sample(200, (-20f64).to_radians(), th));
    assert!(
        !e.flags.contains(EstimateFlags::IMPLAUSIBLE),
        "{}",
        e.flags.names()
    );
}

#[test]
fn a_non_finite_reading_is_flagged_and_never_reaches_the_filters() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    for tick in 0..50 {
        est.step(&sample(tick, 0.01, 0.01));
    }
    let e = est.step(&sample(50, f64::NAN, 0.01));
    assert_eq!(
        e.flags.names(),
        "INCL_LOST",
        "one bad inclinometer: the other is used"
    );
    assert!(e.slope_rad.is_finite());
    let e = est.step(&sample(51, f64::NAN, f64::NAN));
    assert!(e.flags.contains(EstimateFlags::IMPLAUSIBLE));
    assert!(e.slope_rad.is_finite());
    // A rim torque not finite: the hands are unknown (TORQUE_FAULT), the
    // slope is not (no IMPLAUSIBLE), for half a second of good readings.
    let mut s = sample(52, 0.01, 0.01);
    s.tau_h_right_nm = f64::INFINITY;
    let e = est.step(&s);
    assert_eq!(e.flags.names(), "TORQUE_FAULT");
    let held: Vec<bool> = (53..120)
        .map(|tick| {
            let e = est.step(&sample(tick, 0.01, 0.01));
            assert!(!e.flags.contains(EstimateFlags::IMPLAUSIBLE));
            assert!((e.slope_rad - 0.01).abs() < 1e-3);
            e.flags.contains(EstimateFlags::TORQUE_FAULT)
        })
        .collect();
    let cleared = held.iter().position(|h| !h).expect("the fault clears");
    assert_eq!(cleared, 49, "after 50 good ticks (0.5 s)");
    assert!(held[cleared..].iter().all(|h| !h));
    // One missing inclinometer: the other carries on (degraded), nothing is implausible.
    let mut s = sample(120, 0.01, 0.01);
    s.status.set(SensorStatus::INCL1, false);
    let e = est.step(&s);
    assert_eq!(e.flags.names(), "INCL_LOST");
    assert!((e.slope_rad - 0.01).abs() < 1e-3);
    // Both missing: the estimate is unusable; a torque reading missing: the
    // hands are unknown.
    s.status.set(SensorStatus::INCL2, false);
    assert!(est.step(&s).flags.contains(EstimateFlags::INPUT_MISSING));
    let mut s = sample(121, 0.01, 0.01);
    s.status.set(SensorStatus::TORQUE_LEFT, false);
    let flags = est.step(&s).flags;
    assert!(flags.contains(EstimateFlags::TORQUE_FAULT));
    assert!(flags.intersects(EstimateFlags::UNUSABLE));
}

#[test]
fn a_stuck_torque_sensor_is_flagged_after_stuck_s_and_a_stuck_inclinometer_is_lost() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    for tick in 0..60 {
        assert!(est.step(&sample(tick, 0.01, 0.01)).flags.is_empty() || tick < 50);
    }
    // A hand takes the left rim to 15 N m (no faster than hands do), and
    // the sensor freezes there: flagged after stuck_s.
    let held = |tick: u64| 15f64.min(1.5 * (tick - 59) as f64);
    let first = (60..200)
        .find(|&tick| {
            let mut s = sample(tick, 0.01, 0.01);
            s.tau_h_left_nm = held(tick);
            est.step(&s).flags.contains(EstimateFlags::TORQUE_STUCK)
        })
        .unwrap();
    let frozen_at = 69 + (cfg.estimator.stuck_s / cfg.period_s()).round() as u64;
    assert!(
        (frozen_at..=frozen_at + 2).contains(&first),
        "flagged at tick {first}"
    );
    // Live again (the hand still on): the flag clears at once.
    let live = |tick: u64| {
        let mut s = sample(tick, 0.01, 0.01);
        s.tau_h_left_nm = 15.0 + 0.05 * (tick % 3) as f64;
        s
    };
    assert!(
        !est.step(&live(200))
            .flags
            .contains(EstimateFlags::TORQUE_STUCK)
    );
    // Inclinometer 2 freezes: after stuck_s it is dropped, inclinometer 1 carries on.
    let flags = (201..260)
        .map(|tick| {
            let mut s = live(tick);
            s.incl2_rad = 0.02;
            est.step(&s).flags
        })
        .last()
        .unwrap();
    assert_eq!(flags.names(), "INCL_LOST");
}

#[test]
fn encoder_counters_wrap_without_a_jump_in_position() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    let mut s = sample(0, 0.0, 0.0);
    s.encoder_left_counts = i32::MAX - 5;
    s.encoder_right_counts = i32::MAX - 5;
    let x0 = est.step(&s).position_m;
    for tick in 1..20 {
        s.header.tick = tick;
        s.encoder_left_counts = s.encoder_left_counts.wrapping_add(2);
        s.encoder_right_counts = s.encoder_right_counts.wrapping_add(2);
        let x = est.step(&s).position_m;
        assert!(x - x0 < 0.1 && x >= x0 - 1e-3, "tick {tick}: {x} vs {x0}");
    }
}

#[test]
fn the_estimate_carries_the_tick_and_stamp_of_its_sensor_sample() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    let mut s = sample(42, 0.0, 0.0);
    s.header.stamp_ns = 4242;
    let e = est.step(&s);
    assert_eq!((e.header.tick, e.header.stamp_ns), (42, 4242));
    assert!(e.has_current_version());
    assert!(e.flags.contains(EstimateFlags::WARMING_UP));
}

/// Regression (fault matrix under load): io restarted after ~0.1 s; the chair
/// had rolled on meanwhile, and the encoder step over the skipped ticks was
/// judged against one period's bound: IMPLAUSIBLE from then on, the safe
/// stop latched for the rest of the run. The bound covers every period the
/// wheels had.
#[test]
fn after_skipped_ticks_the_wheels_may_have_turned_through_every_period() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    let per_count = std::f64::consts::TAU * cfg.chair.wheel_radius_m
        / f64::from(cfg.sensors.encoder.counts_per_rev);
    let at = |tick: u64| {
        // 1.5 m/s, steady.
        let counts = (1.5 * tick as f64 * cfg.period_s() / per_count) as i32;
        let mut s = sample(tick, 0.0, 0.0);
        s.encoder_left_counts = counts;
        s.encoder_right_counts = counts;
        s
    };
    for tick in 0..50 {
        est.step(&at(tick));
    }
    // 30 ticks lost: 0.45 m rolled, far beyond one period's bound.
    for tick in 80..90 {
        let e = est.step(&at(tick));
        assert!(
            !e.flags.contains(EstimateFlags::IMPLAUSIBLE),
            "tick {tick}: {}",
            e.flags.names()
        );
    }
}

/// Encoder counts of a chair rolling steadily at 1.5 m/s.
fn rolling(cfg: &ShippedChair, tick: u64) -> SensorSample {
    let per_count = std::f64::consts::TAU * cfg.chair.wheel_radius_m
        / f64::from(cfg.sensors.encoder.counts_per_rev);
    let counts = (1.5 * tick as f64 * cfg.period_s() / per_count) as i32;
    let mut s = sample(tick, 0.0, 0.0);
    s.encoder_left_counts = counts;
    s.encoder_right_counts = counts;
    s
}

fn without_encoders(mut s: SensorSample) -> SensorSample {
    s.status.set(
        SensorStatus::ENCODER_LEFT | SensorStatus::ENCODER_RIGHT,
        false,
    );
    s
}

#[test]
fn after_missing_encoder_frames_the_wheels_may_have_turned_through_every_period() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    for tick in 0..100 {
        est.step(&rolling(&cfg, tick));
    }
    // 30 ticks without encoder frames (0.45 m rolled), then they are back.
    for tick in 100..130 {
        let e = est.step(&without_encoders(rolling(&cfg, tick)));
        assert!(e.flags.contains(EstimateFlags::INPUT_MISSING));
    }
    let e = est.step(&rolling(&cfg, 130));
    assert!(
        !e.flags.contains(EstimateFlags::IMPLAUSIBLE),
        "{}",
        e.flags.names()
    );
    // Where the chair went meanwhile is no acceleration: the filters start
    // over (degraded while they warm up) and find the speed again.
    assert!(e.flags.contains(EstimateFlags::WARMING_UP));
    let mut worst_slope = 0f64;
    let mut e = e;
    for tick in 131..180 {
        e = est.step(&rolling(&cfg, tick));
        worst_slope = worst_slope.max(e.slope_rad.abs());
    }
    assert!((e.speed_mps - 1.5).abs() < 0.05, "speed {}", e.speed_mps);
    assert!(
        worst_slope < 0.3f64.to_radians(),
        "slope transient {} deg",
        worst_slope.to_degrees()
    );
}

#[test]
fn one_missing_encoder_frame_is_bridged_by_the_motion_filter() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    let mut before = est.step(&rolling(&cfg, 0));
    for tick in 1..100 {
        before = est.step(&rolling(&cfg, tick));
    }
    let gap = est.step(&without_encoders(rolling(&cfg, 100)));
    // Predicted: the chair rolled on one period.
    assert!((gap.position_m - before.position_m - 0.015).abs() < 1e-3);
    let e = est.step(&rolling(&cfg, 101));
    assert!(e.flags.is_empty(), "{}", e.flags.names());
    assert!((e.speed_mps - 1.5).abs() < 0.02, "speed {}", e.speed_mps);
    assert!(e.slope_rad.abs() < 0.2f64.to_radians());
}

#[test]
fn an_encoder_jump_no_wheel_can_make_is_flagged_and_not_used() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    let mut x = 0.0;
    for tick in 0..20 {
        x = est.step(&sample(tick, 0.0, 0.0)).position_m;
    }
    // A flipped high bit of the left counter (a corrupted frame).
    let mut s = sample(20, 0.0, 0.0);
    s.encoder_left_counts ^= 1 << 20;
    let e = est.step(&s);
    assert!(e.flags.contains(EstimateFlags::IMPLAUSIBLE));
    assert!((e.position_m - x).abs() < 1e-3, "{} vs {x}", e.position_m);
    // The next good frame carries on without a jump.
    let e = est.step(&sample(21, 0.0, 0.0));
    assert!(!e.flags.contains(EstimateFlags::IMPLAUSIBLE));
    assert!((e.position_m - x).abs() < 1e-3);
}

#[test]
fn skipped_ticks_restart_the_filters_with_a_warm_up() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    for tick in 0..100 {
        est.step(&sample(tick, 0.02, 0.02));
    }
    assert!(
        !est.step(&sample(100, 0.02, 0.02))
            .flags
            .contains(EstimateFlags::WARMING_UP)
    );
    // io was stalled: ticks 101..150 never came.
    let e = est.step(&sample(150, 0.02, 0.02));
    assert!(e.flags.contains(EstimateFlags::WARMING_UP));
    assert!((e.slope_rad - 0.02).abs() < 1e-3);
}

#[test]
fn a_rim_torque_that_jumps_further_than_a_hand_is_a_torque_fault_until_it_reads_at_rest() {
    let cfg = chair_config();
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    for tick in 0..60 {
        est.step(&sample(tick, 0.01, 0.01));
    }
    // 20 N m more on the right rim from one tick to the next (a bias
    // switched in), for a second: a fault at once, for all of it.
    let biased = |tick: u64| {
        let mut s = sample(tick, 0.01, 0.01);
        if (60..160).contains(&tick) {
            s.tau_h_right_nm += 20.0;
        }
        s
    };
    let fault: Vec<bool> = (60..300)
        .map(|tick| {
            est.step(&biased(tick))
                .flags
                .contains(EstimateFlags::TORQUE_FAULT)
        })
        .collect();
    assert!(fault[..100].iter().all(|f| *f), "from the jump on");
    // Back at rest: trusted after 0.5 s at rest and the fault's 0.5 s hold.
    let cleared = fault.iter().position(|f| !f).expect("the fault clears");
    assert!(
        (100 + 50..=100 + 101).contains(&cleared),
        "cleared {cleared} ticks on"
    );
    assert!(fault[cleared..].iter().all(|f| !f));
}
