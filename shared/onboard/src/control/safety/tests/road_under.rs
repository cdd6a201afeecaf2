//! The grades under the chair (`road_under`): the rear wheels' grade by
//! eq. (2) and the frame's slopes along the path, as the anti-tip rule's
//! stop of a rollback takes them (issue 33).

use super::*;

/// The 134 kg active setup's layer (the rim torque's motion check off),
/// settled 2 s at rest on 6 degrees.
fn settled_on_six_degrees() -> SafetyLayer {
    let (_, mut cfg) = active_134kg();
    cfg.safety.rim_motion_check = false;
    let mut s = SafetyLayer::new(&cfg.safety, &cfg.chair, 0.01);
    for _ in 0..200 {
        s.step(&input(0.0, 0.0, 0.0, 6.0));
    }
    s
}

/// Step `inputs` in turn, each told the torque the motors applied of the
/// output before; the motors' torque of the last (N m, both wheels).
fn motors_through(s: &mut SafetyLayer, inputs: impl IntoIterator<Item = SafetyInput>) -> f64 {
    let mut applied = 0.0;
    for i in inputs {
        let o = s.step(&SafetyInput {
            tau_m_applied_nm: applied,
            ..i
        });
        applied = o.tau_m_nm[0] + o.tau_m_nm[1];
    }
    applied
}

/// Rolling back where the rear wheels meet a flatter grade than the frame
/// shows (a ramp's foot), the chair decelerates more than eq. (2) on the
/// frame's slope says, and the front would lift: the motors brake by the
/// grade the wheels roll on (`RoadUnder::shortfall_n`).
#[test]
fn braking_a_rollback_onto_a_flatter_grade_is_by_the_wheels_grade() {
    let brake = |accel: f64| {
        let rolling = SafetyInput {
            accel_mps2: accel,
            ..input(0.0, 0.0, -0.2, 6.0)
        };
        motors_through(&mut settled_on_six_degrees(), [rolling; 20])
    };
    // Decelerating as the motors' torque on 6 degrees would: braked as
    // hard as the casters allow. Decelerating at 1 m/s^2 more (the rear
    // wheels on the level): less.
    let on_the_ramp = brake(f64::NAN);
    let at_the_foot = brake(1.0);
    assert!(on_the_ramp > 0.0);
    assert!(
        at_the_foot < on_the_ramp - 5.0,
        "{at_the_foot} N m at the foot, {on_the_ramp} N m on the ramp"
    );
}

/// Slowing to rest at a ramp's foot, below the speed eq. (2) reads the
/// wheels' grade at, the grade read while rolling is kept for as long as
/// the chair is within `KEEP_GRADE_M` of where it was read: the stop goes
/// on by the level under the wheels, not by the frame's slope (a 152 kg
/// chair's motors went from 60 to 80 N m there and lifted its front:
/// ramps trial run 469). Rolled on past it, the grade is not known.
#[test]
fn a_rollback_slowing_to_rest_at_a_ramps_foot_keeps_the_wheels_grade() {
    let brake = |slow_from_m: f64| {
        // Rolling back onto the level under the rear wheels: decelerating
        // 1 m/s^2 beyond what the frame's 6 degrees would give; then slower
        // than eq. (2) reads, `slow_from_m` further back.
        let rolling = (0..20).map(|k| SafetyInput {
            position_m: -0.002 * f64::from(k),
            accel_mps2: 1.0,
            ..input(0.0, 0.0, -0.2, 6.0)
        });
        let slowing = (0..5).map(|k| SafetyInput {
            position_m: -0.04 - slow_from_m - 0.001 * f64::from(k),
            accel_mps2: 0.5,
            ..input(0.0, 0.0, -0.04, 6.0)
        });
        motors_through(&mut settled_on_six_degrees(), rolling.chain(slowing))
    };
    let kept = brake(0.0);
    let forgotten = brake(0.05);
    assert!(
        kept < forgotten - 5.0,
        "{kept} N m where the grade is kept, {forgotten} N m 5 cm on"
    );
}

/// An estimator that starts over (killed and restarted) converges through
/// slopes the road never had; the path's grades are forgotten while it
/// warms up, so the hold that follows brakes as on the plain slope it is
/// (a warming estimate read as a crease refused the hold: 37 mm of
/// rollback in the fault matrix).
#[test]
fn an_estimator_starting_over_leaves_no_grade_change_behind() {
    let brake = |warming: bool| {
        let rolling = (0..80).map(|k| {
            let converging = warming && k < 50;
            SafetyInput {
                position_m: 0.5 - 0.002 * f64::from(k + 1),
                flags: if converging {
                    EstimateFlags::WARMING_UP
                } else {
                    EstimateFlags::EMPTY
                },
                ..input(
                    0.0,
                    0.0,
                    -0.2,
                    if converging {
                        20.0 - 0.28 * f64::from(k)
                    } else {
                        6.0
                    },
                )
            }
        });
        motors_through(&mut settled_on_six_degrees(), rolling)
    };
    let plain = brake(false);
    assert!(plain > 5.0, "{plain} N m");
    assert_eq!(brake(true), plain);
}

/// A chair stuck on a ramp that turns across it and back on the spot shows
/// the slope along its heading fall and rise without travelling: those
/// slopes are not of its path, and the hold that follows brakes as on the
/// plain ramp (read as a crease under it, they cut the stop by 40 N of
/// the casters' load that was there: ramps trial).
#[test]
fn slopes_seen_facing_elsewhere_leave_no_grade_change_behind() {
    let brake = |turned: bool| {
        let mut s = settled_on_six_degrees();
        // Turning back from 60 degrees across the ramp while rolling 0.2 m
        // up it: the slope along the heading rises from 3 to 6 degrees.
        for k in 0..100 {
            let yaw = if turned {
                60f64.to_radians() * (1.0 - f64::from(k) / 100.0)
            } else {
                0.0
            };
            s.step(&SafetyInput {
                position_m: 0.002 * f64::from(k + 1),
                yaw_rad: yaw,
                ..input(
                    0.0,
                    10.0,
                    0.2,
                    (6f64.to_radians().tan() * yaw.cos()).atan().to_degrees(),
                )
            });
        }
        let rolling = (0..30).map(|k| SafetyInput {
            position_m: 0.2 - 0.002 * f64::from(k + 1),
            ..input(0.0, 0.0, -0.2, 6.0)
        });
        motors_through(&mut s, rolling)
    };
    let plain = brake(false);
    assert!(plain > 5.0, "{plain} N m");
    let turned = brake(true);
    assert!(
        (turned - plain).abs() < 1.0,
        "{turned} N m after the turn, {plain} N m"
    );
}
