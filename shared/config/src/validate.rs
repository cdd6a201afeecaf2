//! Semantic checks of a loaded configuration. Each refusal names the key, its
//! value and why.

use crate::ChairConfig;
use crate::ConfigError;
use msgs::ServiceId;
use nalgebra::SMatrix;
use onboard::estimator::assess_pair;
use onboard::lti::{ContinuousTf, TfSpec};
use onboard::params::{EstimatorMode, InclinometerParams};

type R = Result<(), ConfigError>;

/// The largest magnitude any number of a configuration may have: far past
/// every physical parameter, and far enough from `f64::MAX` that products
/// of a few of them stay finite (a mass of 1e308 ran, and gave NaN).
pub const LARGEST_NUMBER: f64 = 1e12;

/// TOML admits `nan` and `inf`; no physical parameter here may be either,
/// nor beyond [`LARGEST_NUMBER`].
pub fn finite_numbers(t: &toml::Table, prefix: &str) -> R {
    fn walk(v: &toml::Value, key: &str) -> R {
        match v {
            toml::Value::Float(f) if !f.is_finite() => {
                Err(ConfigError::invalid(key, f, "must be a finite number"))
            }
            toml::Value::Float(f) if f.abs() > LARGEST_NUMBER => Err(ConfigError::invalid(
                key,
                format!("{f:e}"),
                format!("is too large to compute with (at most {LARGEST_NUMBER:e} in magnitude)"),
            )),
            toml::Value::Integer(i) if (*i as f64).abs() > LARGEST_NUMBER => {
                Err(ConfigError::invalid(
                    key,
                    i,
                    format!(
                        "is too large to compute with (at most {LARGEST_NUMBER:e} in magnitude)"
                    ),
                ))
            }
            toml::Value::Table(t) => finite_numbers(t, key),
            toml::Value::Array(a) => a
                .iter()
                .enumerate()
                .try_for_each(|(i, v)| walk(v, &format!("{key}[{i}]"))),
            _ => Ok(()),
        }
    }
    t.iter().try_for_each(|(k, v)| {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        walk(v, &key)
    })
}

pub fn positive(key: &str, v: f64) -> R {
    if v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(key, v, "must be greater than zero"))
    }
}

pub fn non_negative(key: &str, v: f64) -> R {
    if v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(key, v, "must not be negative"))
    }
}

pub fn within(key: &str, v: f64, lo: f64, hi: f64) -> R {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            key,
            v,
            format!("must lie within [{lo}, {hi}]"),
        ))
    }
}

fn spec_text(s: &TfSpec) -> String {
    format!("{{ num = {:?}, den = {:?} }}", s.num, s.den)
}

/// A transfer function that builds, and whose poles all lie in the left half-plane.
fn stable_tf(key: &str, s: &TfSpec) -> Result<ContinuousTf, ConfigError> {
    let tf = s
        .build()
        .map_err(|e| ConfigError::invalid(key, spec_text(s), e.to_string()))?;
    let den: Vec<f64> = s.den.iter().map(|c| c / s.den[0]).collect();
    let n = den.len() - 1;
    if n > 0 {
        // Companion matrix of the monic denominator: its eigenvalues are the poles.
        let mut m = SMatrix::<f64, 4, 4>::zeros();
        for i in 1..n {
            m[(i, i - 1)] = 1.0;
        }
        for j in 0..n {
            m[(0, j)] = -den[j + 1];
        }
        let block = m.view((0, 0), (n, n)).clone_owned();
        let unstable = block
            .complex_eigenvalues()
            .iter()
            .any(|p| p.re >= 0.0 || !p.re.is_finite());
        if unstable {
            return Err(ConfigError::invalid(
                key,
                spec_text(s),
                "has a pole in the right half-plane or on the imaginary axis: a sensor model must be stable",
            ));
        }
    }
    Ok(tf)
}

fn inclinometer(key: &str, p: &InclinometerParams) -> R {
    let g_theta = stable_tf(&format!("{key}.g_theta"), &p.g_theta)?;
    if (g_theta.dc_gain() - 1.0).abs() > 0.2 {
        return Err(ConfigError::invalid(
            &format!("{key}.g_theta"),
            spec_text(&p.g_theta),
            format!(
                "DC gain {:.3}: an inclinometer reads the slope at rest (gain 1 expected)",
                g_theta.dc_gain()
            ),
        ));
    }
    if g_theta.relative_degree() > 2 {
        return Err(ConfigError::invalid(
            &format!("{key}.g_theta"),
            spec_text(&p.g_theta),
            "relative degree above 2 cannot be inverted with the second-order F_theta",
        ));
    }
    let g_accel = stable_tf(&format!("{key}.g_accel"), &p.g_accel)?;
    if g_accel.relative_degree() < 2 {
        return Err(ConfigError::invalid(
            &format!("{key}.g_accel"),
            spec_text(&p.g_accel),
            "must have relative degree 2 or more (the encoder path applies s^2 G_A to position)",
        ));
    }
    non_negative(&format!("{key}.noise_deg"), p.noise_deg)?;
    non_negative(&format!("{key}.resolution_deg"), p.resolution_deg)?;
    within(&format!("{key}.range_deg"), p.range_deg, 1.0, 90.0)?;
    within(&format!("{key}.bias_deg"), p.bias_deg, -10.0, 10.0)
}

/// Where a setup puts the centre of mass against the rear axle and how far
/// the casters are: the chair's configured setup and a scenario's true one.
pub fn tip_setup(prefix: &str, t: &onboard::params::SetupParams) -> R {
    within(
        &format!("{prefix}.com_ahead_of_axle_m"),
        t.com_ahead_of_axle_m,
        -0.3,
        0.6,
    )?;
    within(
        &format!("{prefix}.com_above_axle_m"),
        t.com_above_axle_m,
        0.0,
        1.0,
    )?;
    within(
        &format!("{prefix}.caster_base_m"),
        t.caster_base_m,
        0.1,
        1.0,
    )?;
    within(
        &format!("{prefix}.caster_radius_m"),
        t.caster_radius_m,
        0.02,
        0.15,
    )?;
    positive(
        &format!("{prefix}.pitch_inertia_kgm2"),
        t.pitch_inertia_kgm2,
    )?;
    within(
        &format!("{prefix}.max_pitch_deg"),
        t.max_pitch_deg,
        1.0,
        90.0,
    )
}

pub fn validate_chair(c: &ChairConfig) -> R {
    within("rate_hz", c.rate_hz, 1.0, 10_000.0)?;
    for id in [
        ServiceId::Io,
        ServiceId::Estimator,
        ServiceId::Controller,
        ServiceId::Plant,
    ] {
        let name = id.name();
        let rt = c.realtime.of(id).expect("a service with settings");
        within(
            &format!("realtime.{name}.fifo_priority"),
            f64::from(rt.fifo_priority),
            0.0,
            99.0,
        )?;
        within(
            &format!("realtime.{name}.cpu"),
            f64::from(rt.cpu),
            -1.0,
            1023.0,
        )?;
    }
    let ch = &c.chair;
    // The upper bounds are far past any chair (assumptions of this design:
    // they refuse nonsense and values whose products overflow, not chairs).
    positive("chair.mass_kg", ch.mass_kg)?;
    within("chair.mass_kg", ch.mass_kg, 0.0, 1000.0)?;
    within("chair.viscous_nspm", ch.viscous_nspm, 0.0, 1000.0)?;
    within("chair.rolling_mu", ch.rolling_mu, 0.0, 0.5)?;
    positive("chair.wheel_radius_m", ch.wheel_radius_m)?;
    within("chair.wheel_radius_m", ch.wheel_radius_m, 0.0, 1.0)?;
    positive("chair.track_width_m", ch.track_width_m)?;
    within("chair.track_width_m", ch.track_width_m, 0.0, 3.0)?;
    positive("chair.yaw_inertia_kgm2", ch.yaw_inertia_kgm2)?;
    within("chair.yaw_inertia_kgm2", ch.yaw_inertia_kgm2, 0.0, 1000.0)?;
    within("chair.yaw_damping_nms", ch.yaw_damping_nms, 0.0, 1e4)?;
    within("chair.gravity_mps2", ch.gravity_mps2, 1.0, 20.0)?;
    within("chair.brake_torque_nm", ch.brake_torque_nm, 0.0, 1e4)?;
    within("chair.substeps", f64::from(ch.substeps), 1.0, 1000.0)?;

    let s = &c.sensors;
    within("sensors.torque.noise_nm", s.torque.noise_nm, 0.0, 100.0)?;
    within(
        "sensors.torque.resolution_nm",
        s.torque.resolution_nm,
        0.0,
        100.0,
    )?;
    positive("sensors.torque.range_nm", s.torque.range_nm)?;
    within("sensors.torque.range_nm", s.torque.range_nm, 0.0, 1e4)?;
    within("sensors.torque.bias_nm", s.torque.bias_nm, -50.0, 50.0)?;
    within(
        "sensors.encoder.counts_per_rev",
        f64::from(s.encoder.counts_per_rev),
        1.0,
        1e7,
    )?;
    inclinometer("sensors.incl1", &s.incl1)?;
    inclinometer("sensors.incl2", &s.incl2)?;

    let e = &c.estimator;
    for (key, f) in [
        ("estimator.filter_theta", e.filter_theta),
        ("estimator.filter_accel", e.filter_accel),
    ] {
        within(
            &format!("{key}.omega_radps"),
            f.omega_radps,
            0.01,
            0.45 * std::f64::consts::TAU * c.rate_hz,
        )?;
        within(&format!("{key}.zeta"), f.zeta, 0.1, 5.0)?;
    }
    positive("estimator.disagree_deg", e.disagree_deg)?;
    non_negative("estimator.disagree_s", e.disagree_s)?;
    within(
        "estimator.two_sensor_max_condition",
        e.two_sensor_max_condition,
        1.0,
        1e6,
    )?;
    non_negative("estimator.warmup_s", e.warmup_s)?;
    within("estimator.stuck_s", e.stuck_s, 0.05, 60.0)?;
    within(
        "estimator.max_wheel_speed_mps",
        e.max_wheel_speed_mps,
        0.5,
        20.0,
    )?;
    within(
        "estimator.incl_max_rate_dps",
        e.incl_max_rate_dps,
        50.0,
        1e5,
    )?;
    let w = &e.wheel_scale;
    within(
        "estimator.wheel_scale.highpass_hz",
        w.highpass_hz,
        0.01,
        10.0,
    )?;
    within("estimator.wheel_scale.memory_s", w.memory_s, 1.0, 1e6)?;
    within(
        "estimator.wheel_scale.max_error_pct",
        w.max_error_pct,
        0.0,
        20.0,
    )?;
    positive(
        "estimator.wheel_scale.min_excitation_deg",
        w.min_excitation_deg,
    )?;
    for (i, off) in e.incl_offset_deg.iter().enumerate() {
        // Beyond a few degrees it is not an offset but a sensor mounted wrong.
        within(&format!("estimator.incl_offset_deg[{i}]"), *off, -5.0, 5.0)?;
    }
    for (key, t) in [
        (
            "sensors.torque",
            (c.sensors.torque.noise_nm, c.sensors.torque.resolution_nm),
        ),
        (
            "sensors.incl1",
            (c.sensors.incl1.noise_deg, c.sensors.incl1.resolution_deg),
        ),
        (
            "sensors.incl2",
            (c.sensors.incl2.noise_deg, c.sensors.incl2.resolution_deg),
        ),
    ] {
        // A quiet sensor repeats itself legitimately; stuck detection would trip on it.
        if t.0 < t.1 && e.stuck_s < 1.0 {
            return Err(ConfigError::invalid(
                "estimator.stuck_s",
                e.stuck_s,
                format!(
                    "{key}: noise {} is below its resolution {}, so a live sensor may repeat a \
                     reading; use stuck_s >= 1 s",
                    t.0, t.1
                ),
            ));
        }
    }
    positive("estimator.motion.jerk_psd", e.motion.jerk_psd)?;
    positive("estimator.kalman.jerk_psd", e.kalman.jerk_psd)?;
    positive("estimator.kalman.slope_psd", e.kalman.slope_psd)?;
    positive("estimator.kalman.incl_noise_deg", e.kalman.incl_noise_deg)?;
    if e.mode == EstimatorMode::TwoSensor {
        two_sensor_pair(c)?;
    }

    let k = &c.control;
    non_negative("control.k_p", k.k_p)?;
    non_negative("control.k_d", k.k_d)?;
    positive("control.lambda", k.lambda)?;
    for i in 0..3 {
        let (lo, v, hi) = (k.phi_min[i], k.phi_hat_0[i], k.phi_max[i]);
        non_negative(&format!("control.gamma[{i}]"), k.gamma[i])?;
        non_negative(&format!("control.phi_min[{i}]"), lo)?;
        if !(lo <= v && v <= hi) {
            return Err(ConfigError::invalid(
                &format!("control.phi_hat_0[{i}]"),
                v,
                format!(
                    "must lie within control.phi_min[{i}] = {lo} and control.phi_max[{i}] = {hi}"
                ),
            ));
        }
    }
    positive("control.friction_sign_speed_mps", k.friction_sign_speed_mps)?;
    within("control.proportional_gain", k.proportional_gain, 0.0, 5.0)?;
    if !k.reference.levels.contains_key(&k.reference.level) {
        let known: Vec<&str> = k.reference.levels.keys().map(String::as_str).collect();
        return Err(ConfigError::invalid(
            "control.reference.level",
            format!("{:?}", k.reference.level),
            format!(
                "is not one of control.reference.levels: {}",
                known.join(", ")
            ),
        ));
    }
    for (name, chair) in &k.reference.levels {
        non_negative(
            &format!("control.reference.levels.{name}.viscous_nspm"),
            chair.viscous_nspm,
        )?;
        within(
            &format!("control.reference.levels.{name}.rolling_mu"),
            chair.rolling_mu,
            0.0,
            0.5,
        )?;
        // A reference with no resistance at all would roll on for ever.
        if chair.viscous_nspm + chair.rolling_mu <= 0.0 {
            return Err(ConfigError::invalid(
                &format!("control.reference.levels.{name}"),
                "viscous_nspm = 0, rolling_mu = 0",
                "a reference chair needs some resistance (it would never stop rolling)",
            ));
        }
    }
    positive(
        "control.reference.yaw_inertia_kgm2",
        k.reference.yaw_inertia_kgm2,
    )?;
    non_negative(
        "control.reference.yaw_damping_nms",
        k.reference.yaw_damping_nms,
    )?;
    non_negative("control.yaw.k_p", k.yaw.k_p)?;
    non_negative("control.yaw.k_d", k.yaw.k_d)?;
    let id = &k.identifier;
    let period = 1.0 / c.rate_hz;
    within("control.identifier.window_s", id.window_s, period, 10.0)?;
    within(
        "control.identifier.average_s",
        id.average_s,
        period,
        id.window_s,
    )?;
    within(
        "control.identifier.memory_s",
        id.memory_s,
        10.0 * period,
        1e6,
    )?;
    non_negative("control.identifier.min_speed_mps", id.min_speed_mps)?;
    positive(
        "control.identifier.max_slope_change_deg",
        id.max_slope_change_deg,
    )?;
    positive("control.identifier.force_noise_n", id.force_noise_n)?;
    for (i, sd) in id.prior_sd.iter().enumerate() {
        positive(&format!("control.identifier.prior_sd[{i}]"), *sd)?;
    }
    within(
        "control.identifier.identified_rel_sd",
        id.identified_rel_sd,
        0.0,
        1.0,
    )?;
    positive("control.identifier.max_condition", id.max_condition)?;
    tip_setup("chair.setup", &c.chair.setup)?;
    non_negative(
        "safety.anti_tip.caster_margin_n",
        c.safety.anti_tip.caster_margin_n,
    )?;
    non_negative("safety.anti_tip.land_s", c.safety.anti_tip.land_s)?;
    positive(
        "safety.anti_tip.descent_speed_mps",
        c.safety.anti_tip.descent_speed_mps,
    )?;
    within(
        "safety.anti_tip.descent_floor_n",
        c.safety.anti_tip.descent_floor_n,
        0.0,
        c.safety.anti_tip.caster_margin_n,
    )?;
    within(
        "safety.anti_tip.setup_error_m",
        c.safety.anti_tip.setup_error_m,
        0.0,
        0.3,
    )?;
    let p = &c.estimator.pitch;
    positive(
        "estimator.pitch.road_curvature_deg_per_m",
        p.road_curvature_deg_per_m,
    )?;
    within(
        "estimator.pitch.turn_slope_deg",
        p.turn_slope_deg,
        0.0,
        45.0,
    )?;
    non_negative("estimator.pitch.drift_dps", p.drift_dps)?;
    positive("estimator.pitch.lift_deg", p.lift_deg)?;
    positive("estimator.pitch.lift_max_s", p.lift_max_s)?;
    within("estimator.pitch.max_break_deg", p.max_break_deg, 0.0, 30.0)?;

    positive("driver.watchdog_s", c.driver.watchdog_s)?;
    positive("driver.torque_max_nm", c.driver.torque_max_nm)?;
    positive("can.torque_range_nm", c.can.torque_range_nm)?;
    positive("can.incl_range_deg", c.can.incl_range_deg)?;
    if c.can.bus.trim().is_empty() {
        return Err(ConfigError::invalid(
            "can.bus",
            "\"\"",
            "must name the bus description (canopen/bus.toml)",
        ));
    }
    within(
        "can.sensor_window_fraction",
        c.can.sensor_window_fraction,
        0.05,
        0.9,
    )?;
    if c.can.interface.trim().is_empty() {
        return Err(ConfigError::invalid(
            "can.interface",
            "\"\"",
            "must name a socketcan interface",
        ));
    }
    // What the drives accept (their max torque 0x6072 of their rated
    // torque 0x6076) is what they say at boot: checked there
    // (`can::Codec::fits` after `Gateway::rescale`); `chair check` notes a
    // description that says less.

    if !["error", "warn", "info", "debug", "trace"].contains(&c.logging.level.as_str()) {
        return Err(ConfigError::invalid(
            "logging.level",
            format!("{:?}", c.logging.level),
            "must be one of error, warn, info, debug, trace",
        ));
    }

    let v = &c.viewer;
    if v.address.parse::<std::net::IpAddr>().is_err() {
        return Err(ConfigError::invalid(
            "viewer.address",
            format!("{:?}", v.address),
            "must be an IP address",
        ));
    }
    within("viewer.rate_hz", v.rate_hz, 0.1, c.rate_hz)?;
    let limit = v.memory_limit.trim();
    let digits = limit.trim_end_matches(|ch: char| ch.is_ascii_alphabetic());
    if digits.is_empty() || digits.parse::<f64>().is_err() {
        return Err(ConfigError::invalid(
            "viewer.memory_limit",
            format!("{limit:?}"),
            "must be a size such as \"64MiB\"",
        ));
    }

    within("recording.max_file_mib", c.recording.max_file_mib, 0.1, 1e6)?;
    within(
        "recording.keep_files",
        f64::from(c.recording.keep_files),
        1.0,
        1e6,
    )?;
    if c.recording.directory.trim().is_empty() {
        return Err(ConfigError::invalid(
            "recording.directory",
            "\"\"",
            "must name a folder",
        ));
    }

    // Used up to half a period each (service::wait_strategy).
    within("ipc.poll_lead_us", c.ipc.poll_lead_us, 0.0, 100_000.0)?;
    within("ipc.poll_window_us", c.ipc.poll_window_us, 0.0, 100_000.0)?;
    within(
        "ipc.lockstep_poll_us",
        c.ipc.lockstep_poll_us,
        0.0,
        100_000.0,
    )?;

    let sv = &c.supervision;
    within(
        "supervision.lockstep_budget_ms",
        sv.lockstep_budget_ms,
        1.0,
        60_000.0,
    )?;
    within(
        "supervision.heartbeat_timeout_s",
        sv.heartbeat_timeout_s,
        1.5,
        600.0,
    )?;
    for id in [
        ServiceId::Io,
        ServiceId::Estimator,
        ServiceId::Controller,
        ServiceId::Logger,
        ServiceId::Viewer,
    ] {
        let name = id.name();
        let p = sv.policy(id).expect("every service has a policy");
        within(
            &format!("supervision.{name}.window_s"),
            p.window_s,
            0.0,
            86_400.0,
        )?;
        within(
            &format!("supervision.{name}.backoff_ms"),
            p.backoff_ms,
            0.0,
            60_000.0,
        )?;
        if p.max_restarts > 1000 {
            return Err(ConfigError::invalid(
                &format!("supervision.{name}.max_restarts"),
                p.max_restarts,
                "more than 1000 restarts is a crash loop, not a policy",
            ));
        }
    }

    let f = &c.safety;
    positive("safety.motor_torque_max_nm", f.motor_torque_max_nm)?;
    within(
        "safety.speed_max_mps",
        f.speed_max_mps,
        0.1,
        10.0 / 3.6 * 1.5,
    )?;
    within(
        "safety.speed_soft_mps",
        f.speed_soft_mps,
        0.05,
        f.speed_max_mps,
    )?;
    within(
        "safety.downhill_speed_soft_mps",
        f.downhill_speed_soft_mps,
        0.05,
        f.speed_soft_mps,
    )?;
    within("safety.downhill_slope_deg", f.downhill_slope_deg, 0.0, 30.0)?;
    positive("safety.governor_gain_per_s", f.governor_gain_per_s)?;
    positive("safety.hands_on_nm", f.hands_on_nm)?;
    within("safety.hands_off_nm", f.hands_off_nm, 0.0, f.hands_on_nm)?;
    within("safety.hold_slope_deg", f.hold_slope_deg, 0.0, 30.0)?;
    positive("safety.still_speed_mps", f.still_speed_mps)?;
    non_negative("safety.hold_after_s", f.hold_after_s)?;
    positive("safety.rollback_speed_mps", f.rollback_speed_mps)?;
    within("safety.runaway_after_s", f.runaway_after_s, 0.0, 2.0)?;
    non_negative("safety.safe_brake_speed_mps", f.safe_brake_speed_mps)?;
    within(
        "safety.degraded_torque_fraction",
        f.degraded_torque_fraction,
        0.0,
        1.0,
    )?;
    if f.estimate_max_age_ticks > 100 {
        return Err(ConfigError::invalid(
            "safety.estimate_max_age_ticks",
            f.estimate_max_age_ticks,
            "reusing an estimate for more than 100 ticks is not a safety bound",
        ));
    }
    Ok(())
}

/// The coupled estimator needs two sensors that see slope and acceleration
/// differently: identical, identically mounted inclinometers both read about
/// `th + a/g` and the pair is singular.
fn two_sensor_pair(c: &ChairConfig) -> R {
    let e = &c.estimator;
    let s = &c.sensors;
    let a = assess_pair(
        &s.incl1,
        &s.incl2,
        &e.filter_theta,
        &e.filter_accel,
        c.chair.gravity_mps2,
    )
    .map_err(|err| ConfigError::invalid("estimator.mode", "\"two-sensor\"", err.to_string()))?;
    if a.max_condition.is_nan() || a.max_condition > e.two_sensor_max_condition {
        return Err(ConfigError::invalid(
            "estimator.mode",
            "\"two-sensor\"",
            format!(
                "the inclinometer pair sensors.incl1 ({}) / sensors.incl2 ({}) cannot separate slope from \
                 acceleration: condition number {:.3e} exceeds estimator.two_sensor_max_condition = {} \
                 (two identical, identically mounted inclinometers both read about th + a/g, so the pair is singular); \
                 use estimator.mode = \"encoder\" or a second sensor with a different acceleration response",
                s.incl1.model, s.incl2.model, a.max_condition, e.two_sensor_max_condition
            ),
        ));
    }
    if a.max_loop_gain.is_nan() || a.max_loop_gain >= 1.0 {
        return Err(ConfigError::invalid(
            "estimator.mode",
            "\"two-sensor\"",
            format!(
                "the coupled eqs. (5)+(6) loop gain reaches {:.3} (must stay below 1 to be stable); \
                 sensors.incl1 must be the sensor less sensitive to acceleration, so swap incl1 and incl2",
                a.max_loop_gain
            ),
        ));
    }
    Ok(())
}
