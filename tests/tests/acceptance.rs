//! The physics core's acceptance criteria, each as a scenario run end to end
//! through the `chair` binary and judged from its `summary.json`.

use system_tests::{broken_invariants, chair, num, sim};

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

#[test]
fn paper_estimation_encoder_mode_meets_the_slope_bounds() {
    let d = tmp();
    let s = sim("paper-estimation", d.path(), &[]);
    assert_eq!(s["estimator_mode"], "encoder");
    let rmse = num(&s, "slope.rmse_deg");
    let raw = num(&s, "slope.rmse_raw_deg");
    let settle = num(&s, "slope.settle_s");
    assert!(rmse <= 0.2, "slope RMSE {rmse} deg");
    assert!(settle <= 0.7, "settles {settle} s after fully on the slope");
    assert!(raw >= 8.0 * rmse, "raw RMSE {raw} deg is not 8x {rmse}");
    // The slope begins near 5 s, as in the paper.
    let on = num(&s, "slope.fully_on_slope_s");
    assert!((4.5..7.0).contains(&on), "fully on the slope at {on} s");
}

#[test]
fn two_sensor_mode_meets_the_same_bounds_on_a_differing_pair() {
    let d = tmp();
    let s = sim("paper-estimation-two-sensor", d.path(), &[]);
    assert_eq!(s["estimator_mode"], "two-sensor");
    let rmse = num(&s, "slope.rmse_deg");
    let raw = num(&s, "slope.rmse_raw_deg");
    assert!(rmse <= 0.2, "slope RMSE {rmse} deg");
    assert!(num(&s, "slope.settle_s") <= 0.7);
    // Sensor 1 responds little to acceleration, so raw is already good; still worse.
    assert!(raw > rmse, "raw {raw} vs {rmse}");
}

#[test]
fn two_sensor_mode_is_refused_on_an_identical_pair() {
    let d = tmp();
    let o = chair(&[
        "sim",
        "paper-estimation",
        "--out",
        d.path().to_str().unwrap(),
        "--set",
        "estimator.mode=two-sensor",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("estimator.mode") && err.contains("singular"),
        "{err}"
    );
    assert!(!d.path().join("summary.json").exists());
}

#[test]
fn uphill_effort_identifies_the_chair_and_feels_like_level_ground() {
    let d = tmp();
    let s = sim("uphill-effort", d.path(), &[]);
    assert_eq!(s["mode"], "adaptive");
    assert!(
        num(&s, "params.M_err_pct") <= 10.0,
        "M {}",
        num(&s, "params.M_kg")
    );
    assert!(
        num(&s, "params.K_err_pct") <= 20.0,
        "K {}",
        num(&s, "params.K_nspm")
    );
    assert!(
        num(&s, "params.mu_M_err_pct") <= 50.0,
        "mu M {}",
        num(&s, "params.mu_M_kg")
    );
    let ratio = num(&s, "effort.ratio_uphill_level");
    assert!(
        (0.9..=1.1).contains(&ratio),
        "adaptive uphill/level effort {ratio}"
    );
    // The baselines are reported beside it, and the slope costs their users more.
    for mode in ["proportional", "none"] {
        let r = num(&s, &format!("by_mode.{mode}.effort.ratio_uphill_level"));
        assert!(r > 1.3, "{mode} ratio {r}");
    }
}

#[test]
fn hands_free_hold_keeps_the_chair_still_on_the_slope() {
    let d = tmp();
    let s = sim("hands-free-hold", d.path(), &[]);
    let drift = num(&s, "handsfree.drift_m");
    let speed = num(&s, "handsfree.final_speed_mps");
    let rollback = num(&s, "safety.rollback_m");
    assert!(drift <= 0.02, "drift {drift} m");
    assert!(speed < 0.005, "final speed {speed} m/s");
    assert!(rollback < 0.001, "rollback {rollback} m");
    // Hill hold and anti-rollback keep even the baselines from rolling away.
    for mode in ["proportional", "none"] {
        let r = num(&s, &format!("by_mode.{mode}.safety.rollback_m"));
        assert!(r < 0.03, "{mode} rollback {r} m");
    }
}

#[test]
fn downhill_never_exceeds_the_speed_limit_in_any_mode() {
    let d = tmp();
    let s = sim("downhill", d.path(), &[]);
    for mode in ["adaptive", "proportional", "none"] {
        let v = num(&s, &format!("by_mode.{mode}.safety.max_speed_mps"));
        assert!(v <= 6.0 / 3.6, "{mode}: {v} m/s");
        let tau = num(&s, &format!("by_mode.{mode}.safety.max_abs_tau_m_nm"));
        // The limit of the configuration that ran, not a copy of it.
        let limit = num(
            &s,
            &format!("by_mode.{mode}.invariants.motor_torque_within_limit.bound"),
        );
        assert!(tau <= limit, "{mode}: {tau} N m, limit {limit}");
    }
}

/// 25 degrees down is more than the motors can hold: hands off, they brake
/// at their limit and the chair still rolls on, so the brake closes (the
/// RUNAWAY reason) and holds it, in every mode; the adaptive law does not
/// wind up on the tracking error the saturation leaves.
#[test]
fn steep_descent_beyond_the_motors_is_held_by_the_brake() {
    let d = tmp();
    let s = sim("steep-descent", d.path(), &[]);
    let speed = num(&s, "handsfree.final_speed_mps");
    assert!(speed < 0.005, "final speed {speed} m/s");
    let runaway = num(&s, "invariants.no_runaway_downhill.worst");
    assert!(runaway <= 0.03, "{runaway} m beyond the level-ground coast");
    let m_err = num(&s, "params.M_err_pct");
    assert!(m_err < 20.0, "M_hat {} kg", num(&s, "params.M_kg"));
    for mode in ["adaptive", "proportional", "none"] {
        let broken = broken_invariants(&s, mode);
        assert!(broken.is_empty(), "{mode}: {broken:?}");
    }
    let mut r = csv::Reader::from_path(d.path().join("ticks.csv")).unwrap();
    let column = r
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == "safety_reasons");
    let column = column.expect("ticks.csv has safety_reasons");
    let runaway = r.records().any(|row| {
        let bits: u32 = row.unwrap()[column].parse().unwrap();
        msgs::SafetyReason { bits }.contains(msgs::SafetyReason::RUNAWAY)
    });
    assert!(runaway, "the brake never closed for a runaway");
}

#[test]
fn turn_on_slope_follows_the_users_steering() {
    let d = tmp();
    let s = sim("turn-on-slope", d.path(), &[]);
    let err = num(&s, "turn.heading_err_pct");
    assert!(err <= 10.0, "heading error {err} %");
    assert_eq!(s["turn"]["same_direction"], true);
    // Left rim pushed harder: the chair turns right (negative yaw).
    assert!(num(&s, "turn.heading_change_deg") < -5.0);
}

#[test]
fn two_runs_of_the_same_scenario_and_seed_give_the_same_command_stream() {
    let (a, b, c) = (tmp(), tmp(), tmp());
    let sa = sim("paper-estimation", a.path(), &[]);
    let sb = sim("paper-estimation", b.path(), &[]);
    assert_eq!(sa["command_stream_sha256"], sb["command_stream_sha256"]);
    let ta = std::fs::read(a.path().join("ticks.csv")).unwrap();
    let tb = std::fs::read(b.path().join("ticks.csv")).unwrap();
    assert!(ta == tb, "ticks.csv differ between identical runs");
    let sc = sim("paper-estimation", c.path(), &["--set", "scenario.seed=2"]);
    assert_ne!(sa["command_stream_sha256"], sc["command_stream_sha256"]);
}

#[test]
fn summary_has_every_documented_field_and_ticks_csv_every_tick() {
    let d = tmp();
    let s = sim("hands-free-hold", d.path(), &[]);
    for key in [
        "slope.rmse_deg",
        "slope.rmse_raw_deg",
        "slope.settle_s",
        "accel.rmse_mps2",
        "params.M_kg",
        "params.K_nspm",
        "params.mu_M_kg",
        "params.M_err_pct",
        "params.K_err_pct",
        "params.mu_M_err_pct",
        "tracking.rms_m",
        "effort.rms_nm",
        "handsfree.drift_m",
        "handsfree.final_speed_mps",
        "safety.max_abs_tau_m_nm",
        "safety.max_speed_mps",
        "safety.rollback_m",
        "safety.safe_state_entries",
        "ticks",
    ] {
        num(&s, key);
    }
    let hash = s["command_stream_sha256"].as_str().unwrap();
    assert_eq!(hash.len(), 64);
    let ticks = num(&s, "ticks") as usize;
    assert_eq!(ticks, 3000);
    let mut r = csv::Reader::from_path(d.path().join("ticks.csv")).unwrap();
    let header = r.headers().unwrap().clone();
    for col in [
        "tick",
        "t_s",
        "slope_deg",
        "slope_est_deg",
        "cmd_tau_m_left_nm",
        "m_hat_kg",
    ] {
        assert!(header.iter().any(|h| h == col), "no column {col}");
    }
    assert_eq!(r.records().count(), ticks);
    // The baselines' ticks are written beside the primary mode's.
    assert!(d.path().join("ticks-proportional.csv").exists());
    assert!(d.path().join("ticks-none.csv").exists());
}

#[test]
fn bad_command_lines_print_usage() {
    let o = chair(&["sim", "--bogus"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("Usage"));
    let o = chair(&["sim", "paper-estimation", "--set", "nonsense"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("key=value"));
    let o = chair(&["--help"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("sim"));
}
