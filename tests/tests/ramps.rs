//! Ramps as they are built (issue 33): grade breaks as creases, lips and
//! thresholds, cross slope and rough ground, under a chair whose frame
//! pitches by where its rear wheels and casters stand. A crease or a lip
//! under the casters pitches the frame faster than a rounded ramp: it is
//! the road's, the assist carries on, the setup the anti-tip rule uses is
//! never lowered by it, and the chair is held hands off.

use serde_json::Value;
use system_tests::{broken_invariants, num, sim};

const MODES: [&str; 3] = ["adaptive", "proportional", "none"];

fn safety(s: &Value, mode: &str, key: &str) -> f64 {
    num(s, &format!("by_mode.{mode}.safety.{key}"))
}

/// Every mode holds every invariant, no health check fires, the setup is
/// believed as measured, and the hands-off hold keeps the chair still.
fn road_as_built_is_driven_safely(s: &Value, scenario: &str) {
    for mode in MODES {
        let b = broken_invariants(s, mode);
        assert!(b.is_empty(), "{scenario} {mode}: {b:?}");
        assert_eq!(
            safety(s, mode, "safe_state_entries"),
            0.0,
            "{scenario} {mode}: a false alarm"
        );
        let measured = safety(s, mode, "setup_com_ahead_m.measured");
        let lowest = safety(s, mode, "setup_com_ahead_m.lowest");
        assert!(
            (measured - lowest).abs() < 1e-12,
            "{scenario} {mode}: the setup was lowered from {measured} to {lowest} m"
        );
        let drift = num(s, &format!("by_mode.{mode}.handsfree.drift_m"));
        assert!(drift < 0.03, "{scenario} {mode}: held within {drift} m");
    }
}

/// The case: a 102 kg standard setup (d 0.159 m, h 0.43 m) reaches
/// a 7.8 degree ramp at 1.4 m/s over a crease. Before, the frame's turn
/// over the crease read as a caster lift: the slope froze, the setup was
/// lowered to an active one's, the assist was cut and the chair rolled
/// back to the level.
#[test]
fn a_standard_setup_climbs_a_creased_ramp_with_the_assist_and_is_held() {
    let d = tempfile::tempdir().unwrap();
    let s = sim("ramp-crease", d.path(), &[]);
    road_as_built_is_driven_safely(&s, "ramp-crease");
    // The assist never lost (too steep, or a lift seen) going up.
    assert_eq!(safety(&s, "adaptive", "assist_lost_s"), 0.0);
    // It reached the ramp as fast as the case, and climbed it as
    // on the level: up at cruising speed.
    let v = safety(&s, "adaptive", "max_speed_mps");
    assert!(v > 1.4, "{v} m/s");
    // The frame never left its seat (the casters' stiffness aside).
    assert!(safety(&s, "adaptive", "max_pitch_deg") < 0.5);
    let rest = num(&s, "by_mode.adaptive.handsfree.rest_at_s");
    assert!(rest < 45.0, "came to rest at {rest} s");
}

/// A square door threshold (13 mm up and down) at walking speed and a
/// 2 cm lip at a creased ramp's foot: the casters bump over them, no lift
/// is learnt, and the chair is held on the ramp.
#[test]
fn a_threshold_and_a_lip_bump_the_front_and_teach_nothing() {
    let d = tempfile::tempdir().unwrap();
    let s = sim("ramp-lip", d.path(), &[]);
    road_as_built_is_driven_safely(&s, "ramp-lip");
    for mode in MODES {
        // A bump, not a wheelie: the front comes down at once.
        let up = safety(&s, mode, "caster_lift_s");
        assert!(up < 0.5, "{mode}: front up {up} s");
        assert!(safety(&s, mode, "max_pitch_deg") < 3.0, "{mode}");
    }
}

/// A cross slope and rough ground: the road's tilt and its roughness shake
/// and pitch the frame, and are taken for road.
#[test]
fn a_cross_slope_and_rough_ground_are_the_roads() {
    let d = tempfile::tempdir().unwrap();
    for scenario in ["ramp-cross-slope", "rough-path"] {
        let s = sim(scenario, &d.path().join(scenario), &[]);
        road_as_built_is_driven_safely(&s, scenario);
        for mode in MODES {
            assert_eq!(safety(&s, mode, "caster_lift_s"), 0.0, "{scenario} {mode}");
            let rmse = num(&s, &format!("by_mode.{mode}.slope.rmse_deg"));
            assert!(rmse < 0.3, "{scenario} {mode}: slope RMSE {rmse} deg");
        }
    }
}
