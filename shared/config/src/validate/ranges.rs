//! The ranges of a configuration's numbers, as data: `validate_chair`
//! checks them and `chair check --ranges` prints them for
//! docs/INPUTS.md (a test keeps the two equal). The upper bounds of the
//! chair's physical values are far past any chair (assumptions of this
//! design: they refuse nonsense and values whose products overflow, not
//! chairs). What a range cannot say (a transfer function's poles, a name
//! among others, a pair of sensors) is checked in `validate`.

use super::{R, non_negative, positive, within};
use crate::ChairConfig;
use onboard::params::{InclinometerParams, SetupParams};

/// What a number may be.
pub enum Bound<T> {
    /// `lo <= v <= hi`.
    Within(f64, f64),
    /// `v > 0`.
    Positive,
    /// `0 < v <= hi`.
    PositiveAtMost(f64),
    /// `v >= 0`.
    NonNegative,
    /// Within bounds that other keys set, told as `text`.
    WithinOf(fn(&T) -> (f64, f64), &'static str),
}

/// One key's range: where its value is in `T`, and what it may be.
pub struct Range<T> {
    pub key: &'static str,
    pub value: fn(&T) -> f64,
    pub bound: Bound<T>,
}

impl<T> Range<T> {
    /// The value of `key` (under `prefix`) in `t` within its bound.
    fn check(&self, prefix: &str, t: &T) -> R {
        let key = if prefix.is_empty() {
            self.key.to_string()
        } else {
            format!("{prefix}.{}", self.key)
        };
        let v = (self.value)(t);
        match self.bound {
            Bound::Within(lo, hi) => within(&key, v, lo, hi),
            Bound::Positive => positive(&key, v),
            Bound::PositiveAtMost(hi) => positive(&key, v).and_then(|()| within(&key, v, 0.0, hi)),
            Bound::NonNegative => non_negative(&key, v),
            Bound::WithinOf(bounds, _) => {
                let (lo, hi) = bounds(t);
                within(&key, v, lo, hi)
            }
        }
    }

    /// The range as the docs tell it.
    fn text(&self) -> String {
        match self.bound {
            Bound::Within(lo, hi) => format!("[{lo}, {hi}]"),
            Bound::Positive => "> 0".into(),
            Bound::PositiveAtMost(hi) => format!("(0, {hi}]"),
            Bound::NonNegative => ">= 0".into(),
            Bound::WithinOf(_, text) => text.into(),
        }
    }
}

/// Every range of `ranges` in `t`, the first one broken refused.
pub fn check<T>(prefix: &str, ranges: &[Range<T>], t: &T) -> R {
    ranges.iter().try_for_each(|r| r.check(prefix, t))
}

const fn within_of<T>(key: &'static str, value: fn(&T) -> f64, lo: f64, hi: f64) -> Range<T> {
    Range {
        key,
        value,
        bound: Bound::Within(lo, hi),
    }
}

const fn positive_of<T>(key: &'static str, value: fn(&T) -> f64) -> Range<T> {
    Range {
        key,
        value,
        bound: Bound::Positive,
    }
}

const fn non_negative_of<T>(key: &'static str, value: fn(&T) -> f64) -> Range<T> {
    Range {
        key,
        value,
        bound: Bound::NonNegative,
    }
}

const fn up_to<T>(key: &'static str, value: fn(&T) -> f64, hi: f64) -> Range<T> {
    Range {
        key,
        value,
        bound: Bound::PositiveAtMost(hi),
    }
}

const fn between<T>(
    key: &'static str,
    value: fn(&T) -> f64,
    bounds: fn(&T) -> (f64, f64),
    text: &'static str,
) -> Range<T> {
    Range {
        key,
        value,
        bound: Bound::WithinOf(bounds, text),
    }
}

/// A setup's (`chair.setup`, and a scenario's true one under `tip`).
pub const SETUP: [Range<SetupParams>; 6] = [
    within_of("com_ahead_of_axle_m", |t| t.com_ahead_of_axle_m, -0.3, 0.6),
    within_of("com_above_axle_m", |t| t.com_above_axle_m, 0.0, 1.0),
    within_of("caster_base_m", |t| t.caster_base_m, 0.1, 1.0),
    within_of("caster_radius_m", |t| t.caster_radius_m, 0.02, 0.15),
    positive_of("pitch_inertia_kgm2", |t| t.pitch_inertia_kgm2),
    within_of("max_pitch_deg", |t| t.max_pitch_deg, 1.0, 90.0),
];

/// Each inclinometer's (`sensors.incl1`, `sensors.incl2`), past its models.
pub const INCLINOMETER: [Range<InclinometerParams>; 4] = [
    non_negative_of("noise_deg", |p| p.noise_deg),
    non_negative_of("resolution_deg", |p| p.resolution_deg),
    within_of("range_deg", |p| p.range_deg, 1.0, 90.0),
    within_of("bias_deg", |p| p.bias_deg, -10.0, 10.0),
];

/// The whole configuration's, in the order they are checked.
pub const CHAIR: &[Range<ChairConfig>] = &[
    within_of("rate_hz", |c| c.rate_hz, 1.0, 10_000.0),
    up_to("chair.mass_kg", |c| c.chair.mass_kg, 1000.0),
    within_of("chair.viscous_nspm", |c| c.chair.viscous_nspm, 0.0, 1000.0),
    within_of("chair.rolling_mu", |c| c.chair.rolling_mu, 0.0, 0.5),
    up_to("chair.wheel_radius_m", |c| c.chair.wheel_radius_m, 1.0),
    up_to("chair.track_width_m", |c| c.chair.track_width_m, 3.0),
    up_to(
        "chair.yaw_inertia_kgm2",
        |c| c.chair.yaw_inertia_kgm2,
        1000.0,
    ),
    within_of(
        "chair.yaw_damping_nms",
        |c| c.chair.yaw_damping_nms,
        0.0,
        1e4,
    ),
    within_of("chair.gravity_mps2", |c| c.chair.gravity_mps2, 1.0, 20.0),
    within_of(
        "chair.brake_torque_nm",
        |c| c.chair.brake_torque_nm,
        0.0,
        1e4,
    ),
    within_of(
        "chair.substeps",
        |c| f64::from(c.chair.substeps),
        1.0,
        1000.0,
    ),
    within_of(
        "sensors.torque.noise_nm",
        |c| c.sensors.torque.noise_nm,
        0.0,
        100.0,
    ),
    within_of(
        "sensors.torque.resolution_nm",
        |c| c.sensors.torque.resolution_nm,
        0.0,
        100.0,
    ),
    up_to(
        "sensors.torque.range_nm",
        |c| c.sensors.torque.range_nm,
        1e4,
    ),
    within_of(
        "sensors.torque.bias_nm",
        |c| c.sensors.torque.bias_nm,
        -50.0,
        50.0,
    ),
    within_of(
        "sensors.encoder.counts_per_rev",
        |c| f64::from(c.sensors.encoder.counts_per_rev),
        1.0,
        1e7,
    ),
    between(
        "estimator.filter_theta.omega_radps",
        |c| c.estimator.filter_theta.omega_radps,
        |c| (0.01, 0.45 * std::f64::consts::TAU * c.rate_hz),
        "[0.01, 0.45 x 2 pi x rate_hz]",
    ),
    within_of(
        "estimator.filter_theta.zeta",
        |c| c.estimator.filter_theta.zeta,
        0.1,
        5.0,
    ),
    between(
        "estimator.filter_accel.omega_radps",
        |c| c.estimator.filter_accel.omega_radps,
        |c| (0.01, 0.45 * std::f64::consts::TAU * c.rate_hz),
        "[0.01, 0.45 x 2 pi x rate_hz]",
    ),
    within_of(
        "estimator.filter_accel.zeta",
        |c| c.estimator.filter_accel.zeta,
        0.1,
        5.0,
    ),
    positive_of("estimator.disagree_deg", |c| c.estimator.disagree_deg),
    non_negative_of("estimator.disagree_s", |c| c.estimator.disagree_s),
    within_of(
        "estimator.two_sensor_max_condition",
        |c| c.estimator.two_sensor_max_condition,
        1.0,
        1e6,
    ),
    non_negative_of("estimator.warmup_s", |c| c.estimator.warmup_s),
    within_of("estimator.stuck_s", |c| c.estimator.stuck_s, 0.05, 60.0),
    within_of(
        "estimator.max_wheel_speed_mps",
        |c| c.estimator.max_wheel_speed_mps,
        0.5,
        20.0,
    ),
    within_of(
        "estimator.incl_max_rate_dps",
        |c| c.estimator.incl_max_rate_dps,
        50.0,
        1e5,
    ),
    within_of(
        "estimator.wheel_scale.highpass_hz",
        |c| c.estimator.wheel_scale.highpass_hz,
        0.01,
        10.0,
    ),
    within_of(
        "estimator.wheel_scale.memory_s",
        |c| c.estimator.wheel_scale.memory_s,
        1.0,
        1e6,
    ),
    within_of(
        "estimator.wheel_scale.max_error_pct",
        |c| c.estimator.wheel_scale.max_error_pct,
        0.0,
        20.0,
    ),
    positive_of("estimator.wheel_scale.min_excitation_deg", |c| {
        c.estimator.wheel_scale.min_excitation_deg
    }),
    positive_of("estimator.motion.jerk_psd", |c| c.estimator.motion.jerk_psd),
    positive_of("estimator.kalman.jerk_psd", |c| c.estimator.kalman.jerk_psd),
    positive_of("estimator.kalman.slope_psd", |c| {
        c.estimator.kalman.slope_psd
    }),
    positive_of("estimator.kalman.incl_noise_deg", |c| {
        c.estimator.kalman.incl_noise_deg
    }),
    non_negative_of("control.k_p", |c| c.control.k_p),
    non_negative_of("control.k_d", |c| c.control.k_d),
    positive_of("control.lambda", |c| c.control.lambda),
    positive_of("control.friction_sign_speed_mps", |c| {
        c.control.friction_sign_speed_mps
    }),
    within_of(
        "control.proportional_gain",
        |c| c.control.proportional_gain,
        0.0,
        5.0,
    ),
    positive_of("control.reference.yaw_inertia_kgm2", |c| {
        c.control.reference.yaw_inertia_kgm2
    }),
    non_negative_of("control.reference.yaw_damping_nms", |c| {
        c.control.reference.yaw_damping_nms
    }),
    non_negative_of("control.yaw.k_p", |c| c.control.yaw.k_p),
    non_negative_of("control.yaw.k_d", |c| c.control.yaw.k_d),
    between(
        "control.identifier.window_s",
        |c| c.control.identifier.window_s,
        |c| (1.0 / c.rate_hz, 10.0),
        "[1 / rate_hz, 10]",
    ),
    between(
        "control.identifier.average_s",
        |c| c.control.identifier.average_s,
        |c| (1.0 / c.rate_hz, c.control.identifier.window_s),
        "[1 / rate_hz, control.identifier.window_s]",
    ),
    between(
        "control.identifier.memory_s",
        |c| c.control.identifier.memory_s,
        |c| (10.0 / c.rate_hz, 1e6),
        "[10 / rate_hz, 1000000]",
    ),
    non_negative_of("control.identifier.min_speed_mps", |c| {
        c.control.identifier.min_speed_mps
    }),
    positive_of("control.identifier.max_slope_change_deg", |c| {
        c.control.identifier.max_slope_change_deg
    }),
    positive_of("control.identifier.force_noise_n", |c| {
        c.control.identifier.force_noise_n
    }),
    within_of(
        "control.identifier.identified_rel_sd",
        |c| c.control.identifier.identified_rel_sd,
        0.0,
        1.0,
    ),
    positive_of("control.identifier.max_condition", |c| {
        c.control.identifier.max_condition
    }),
    non_negative_of("safety.anti_tip.caster_margin_n", |c| {
        c.safety.anti_tip.caster_margin_n
    }),
    non_negative_of("safety.anti_tip.land_s", |c| c.safety.anti_tip.land_s),
    positive_of("safety.anti_tip.descent_speed_mps", |c| {
        c.safety.anti_tip.descent_speed_mps
    }),
    between(
        "safety.anti_tip.descent_floor_n",
        |c| c.safety.anti_tip.descent_floor_n,
        |c| (0.0, c.safety.anti_tip.caster_margin_n),
        "[0, safety.anti_tip.caster_margin_n]",
    ),
    within_of(
        "safety.anti_tip.setup_error_m",
        |c| c.safety.anti_tip.setup_error_m,
        0.0,
        0.3,
    ),
    positive_of("estimator.pitch.road_curvature_deg_per_m", |c| {
        c.estimator.pitch.road_curvature_deg_per_m
    }),
    within_of(
        "estimator.pitch.turn_slope_deg",
        |c| c.estimator.pitch.turn_slope_deg,
        0.0,
        45.0,
    ),
    non_negative_of("estimator.pitch.drift_dps", |c| c.estimator.pitch.drift_dps),
    positive_of("estimator.pitch.lift_deg", |c| c.estimator.pitch.lift_deg),
    positive_of("estimator.pitch.lift_max_s", |c| {
        c.estimator.pitch.lift_max_s
    }),
    within_of(
        "estimator.pitch.max_break_deg",
        |c| c.estimator.pitch.max_break_deg,
        0.0,
        30.0,
    ),
    positive_of("driver.watchdog_s", |c| c.driver.watchdog_s),
    positive_of("driver.torque_max_nm", |c| c.driver.torque_max_nm),
    positive_of("can.torque_range_nm", |c| c.can.torque_range_nm),
    positive_of("can.incl_range_deg", |c| c.can.incl_range_deg),
    within_of(
        "can.sensor_window_fraction",
        |c| c.can.sensor_window_fraction,
        0.05,
        0.9,
    ),
    between(
        "viewer.rate_hz",
        |c| c.viewer.rate_hz,
        |c| (0.1, c.rate_hz),
        "[0.1, rate_hz]",
    ),
    within_of(
        "recording.max_file_mib",
        |c| c.recording.max_file_mib,
        0.1,
        1e6,
    ),
    within_of(
        "recording.keep_files",
        |c| f64::from(c.recording.keep_files),
        1.0,
        1e6,
    ),
    // Used up to half a period each (service::wait_strategy).
    within_of("ipc.poll_lead_us", |c| c.ipc.poll_lead_us, 0.0, 100_000.0),
    within_of(
        "ipc.poll_window_us",
        |c| c.ipc.poll_window_us,
        0.0,
        100_000.0,
    ),
    within_of(
        "ipc.lockstep_poll_us",
        |c| c.ipc.lockstep_poll_us,
        0.0,
        100_000.0,
    ),
    within_of(
        "supervision.lockstep_budget_ms",
        |c| c.supervision.lockstep_budget_ms,
        1.0,
        60_000.0,
    ),
    within_of(
        "supervision.heartbeat_timeout_s",
        |c| c.supervision.heartbeat_timeout_s,
        1.5,
        600.0,
    ),
    positive_of("safety.motor_torque_max_nm", |c| {
        c.safety.motor_torque_max_nm
    }),
    within_of(
        "safety.speed_max_mps",
        |c| c.safety.speed_max_mps,
        0.1,
        10.0 / 3.6 * 1.5,
    ),
    between(
        "safety.speed_soft_mps",
        |c| c.safety.speed_soft_mps,
        |c| (0.05, c.safety.speed_max_mps),
        "[0.05, safety.speed_max_mps]",
    ),
    between(
        "safety.downhill_speed_soft_mps",
        |c| c.safety.downhill_speed_soft_mps,
        |c| (0.05, c.safety.speed_soft_mps),
        "[0.05, safety.speed_soft_mps]",
    ),
    within_of(
        "safety.downhill_slope_deg",
        |c| c.safety.downhill_slope_deg,
        0.0,
        30.0,
    ),
    positive_of("safety.governor_gain_per_s", |c| {
        c.safety.governor_gain_per_s
    }),
    positive_of("safety.hands_on_nm", |c| c.safety.hands_on_nm),
    between(
        "safety.hands_off_nm",
        |c| c.safety.hands_off_nm,
        |c| (0.0, c.safety.hands_on_nm),
        "[0, safety.hands_on_nm]",
    ),
    within_of(
        "safety.hold_slope_deg",
        |c| c.safety.hold_slope_deg,
        0.0,
        30.0,
    ),
    positive_of("safety.still_speed_mps", |c| c.safety.still_speed_mps),
    non_negative_of("safety.hold_after_s", |c| c.safety.hold_after_s),
    positive_of("safety.rollback_speed_mps", |c| c.safety.rollback_speed_mps),
    within_of(
        "safety.runaway_after_s",
        |c| c.safety.runaway_after_s,
        0.0,
        2.0,
    ),
    non_negative_of("safety.safe_brake_speed_mps", |c| {
        c.safety.safe_brake_speed_mps
    }),
    within_of(
        "safety.degraded_torque_fraction",
        |c| c.safety.degraded_torque_fraction,
        0.0,
        1.0,
    ),
];

/// The ranges as a markdown table, for docs/INPUTS.md.
pub fn markdown() -> String {
    let mut out = String::from("| key | range |\n|---|---|\n");
    let mut row = |key: String, text: String| out.push_str(&format!("| `{key}` | {text} |\n"));
    for r in CHAIR {
        row(r.key.into(), r.text());
    }
    for r in &SETUP {
        row(format!("chair.setup.{}", r.key), r.text());
    }
    for r in &INCLINOMETER {
        row(format!("sensors.incl1/incl2.{}", r.key), r.text());
    }
    out
}
