//! A scenario's values checked like chair.toml's: every error names the key,
//! the value and the reason.

use crate::plant::Road;
use crate::scenario::{RigKind, Scenario, UserParams};
use chair_config::ConfigError;
use chair_config::validate::{non_negative, positive, within};

type R = Result<(), ConfigError>;

pub fn validate_scenario(s: &Scenario) -> R {
    if s.name.trim().is_empty() {
        return Err(ConfigError::invalid("name", "\"\"", "must not be empty"));
    }
    within("duration_s", s.duration_s, 0.01, 24.0 * 3600.0)?;
    within(
        "wheel_radius_error_pct",
        s.wheel_radius_error_pct,
        -10.0,
        10.0,
    )?;
    if s.modes.is_empty() {
        return Err(ConfigError::invalid(
            "modes",
            "[]",
            "needs at least one control mode",
        ));
    }
    for (i, m) in s.modes.iter().enumerate() {
        if s.modes[..i].contains(m) {
            return Err(ConfigError::invalid("modes", m.name(), "is listed twice"));
        }
    }
    Road::new(&s.road).map_err(|e| {
        ConfigError::invalid("road.points", format!("{:?}", s.road.points), e.to_string())
    })?;
    if let UserParams::Strokes(u) = &s.user {
        within("user.stroke_hz", u.stroke_hz, 0.05, 5.0)?;
        within("user.contact_fraction", u.contact_fraction, 0.05, 0.95)?;
        within("user.target_speed_mps", u.target_speed_mps, 0.0, 5.0)?;
        within(
            "user.initial_peak_nm",
            u.initial_peak_nm,
            0.0,
            u.max_peak_nm,
        )?;
        within("user.max_peak_nm", u.max_peak_nm, 0.0, 400.0)?;
        non_negative("user.regulation_nm_per_mps", u.regulation_nm_per_mps)?;
        within("user.steer_bias", u.steer_bias, -1.0, 1.0)?;
        non_negative("user.start_s", u.start_s)?;
    }
    if let UserParams::Propulsion(u) = &s.user {
        within("user.cadence_hz", u.cadence_hz, 0.3, 2.0)?;
        within("user.contact_fraction", u.contact_fraction, 0.15, 0.7)?;
        within("user.target_speed_mps", u.target_speed_mps, 0.0, 2.5)?;
        // A person's maximal push, well under 100 N m per hand.
        within("user.strength_nm", u.strength_nm, 5.0, 100.0)?;
        within("user.comfort_effort", u.comfort_effort, 0.05, 1.0)?;
        within(
            "user.initial_effort",
            u.initial_effort,
            0.0,
            u.comfort_effort,
        )?;
        within("user.regulation_gain", u.regulation_gain, 0.0, 2.0)?;
        within("user.reaction_s", u.reaction_s, 0.0, 2.0)?;
        within("user.max_hand_speed_mps", u.max_hand_speed_mps, 0.5, 8.0)?;
        within("user.asymmetry", u.asymmetry, -0.5, 0.5)?;
        within(
            "user.heading_gain_per_rad",
            u.heading_gain_per_rad,
            0.0,
            20.0,
        )?;
        within("user.heading_lead_s", u.heading_lead_s, 0.0, 5.0)?;
        non_negative("user.brake_margin_mps", u.brake_margin_mps)?;
        non_negative("user.brake_gain_nm_per_mps", u.brake_gain_nm_per_mps)?;
        non_negative("user.start_s", u.start_s)?;
    }
    for (i, [a, b]) in s.user.hands_free().iter().enumerate() {
        if a >= b || *a < 0.0 {
            return Err(ConfigError::invalid(
                &format!("user.hands_free[{i}]"),
                format!("[{a}, {b}]"),
                "must be [from_s, to_s] with 0 <= from_s < to_s",
            ));
        }
    }
    if let Some(rig) = &s.rig {
        let most = match rig.kind {
            RigKind::Rotary => 30.0,
            RigKind::Translational => 10.0,
        };
        within("rig.amplitude", rig.amplitude, 1e-6, most)?;
        within("rig.order", f64::from(rig.order), 2.0, 16.0)?;
        within("rig.hold", rig.hold as f64, 1.0, 1000.0)?;
        within("rig.start_s", rig.start_s, 0.0, s.duration_s)?;
    }
    for (i, f) in s.faults.iter().enumerate() {
        if let Some(problem) = f.problem() {
            return Err(ConfigError::invalid(
                &format!("faults[{i}]"),
                format!("{} {}", f.target.name(), f.kind.name()),
                problem,
            ));
        }
        if f.at_s >= s.duration_s {
            return Err(ConfigError::invalid(
                &format!("faults[{i}].at_s"),
                f.at_s,
                format!("is not within the run (duration_s = {})", s.duration_s),
            ));
        }
    }
    let ev = &s.evaluation;
    non_negative("evaluation.from_s", ev.from_s)?;
    positive("evaluation.settle_band_deg", ev.settle_band_deg)?;
    for (key, w) in [
        ("evaluation.level_window_s", ev.level_window_s),
        ("evaluation.uphill_window_s", ev.uphill_window_s),
    ] {
        if let Some([a, b]) = w
            && a >= b
        {
            return Err(ConfigError::invalid(
                key,
                format!("[{a}, {b}]"),
                "must be [from_s, to_s] with from_s < to_s",
            ));
        }
    }
    Ok(())
}
