//! Semantic checks of a loaded configuration. Each refusal names the key, its
//! value and why.

use crate::ChairConfig;
use crate::ConfigError;
use msgs::ServiceId;
use nalgebra::SMatrix;
use onboard::estimator::assess_pair;
use onboard::lti::{ContinuousTf, TfSpec};
use onboard::params::{EstimatorMode, InclinometerParams};

mod ranges;

pub use ranges::markdown as ranges_markdown;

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
    ranges::check(key, &ranges::ranges().inclinometer, p)
}

/// Where a setup puts the centre of mass against the rear axle and how far
/// the casters are: the chair's configured setup and a scenario's true one.
pub fn tip_setup(prefix: &str, t: &onboard::params::SetupParams) -> R {
    ranges::check(prefix, &ranges::ranges().setup, t)
}

/// The whole configuration: its ranges (`ranges::CHAIR`), then what a
/// range cannot say.
pub fn validate_chair(c: &ChairConfig) -> R {
    ranges::check("", &ranges::ranges().chair, c)?;
    per_service(c)?;
    inclinometer("sensors.incl1", &c.sensors.incl1)?;
    inclinometer("sensors.incl2", &c.sensors.incl2)?;
    for (i, off) in c.estimator.incl_offset_deg.iter().enumerate() {
        // Beyond a few degrees it is not an offset but a sensor mounted wrong.
        within(&format!("estimator.incl_offset_deg[{i}]"), *off, -5.0, 5.0)?;
    }
    quiet_sensors_may_repeat(c)?;
    if c.estimator.mode == EstimatorMode::TwoSensor {
        two_sensor_pair(c)?;
    }
    control(c)?;
    tip_setup("chair.setup", &c.chair.setup)?;
    names(c)?;
    if c.safety.estimate_max_age_ticks > 100 {
        return Err(ConfigError::invalid(
            "safety.estimate_max_age_ticks",
            c.safety.estimate_max_age_ticks,
            "reusing an estimate for more than 100 ticks is not a safety bound",
        ));
    }
    Ok(())
}

/// Each service's real-time settings and supervision policy.
fn per_service(c: &ChairConfig) -> R {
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
    for id in [
        ServiceId::Io,
        ServiceId::Estimator,
        ServiceId::Controller,
        ServiceId::Logger,
        ServiceId::Viewer,
    ] {
        let name = id.name();
        let p = c
            .supervision
            .policy(id)
            .expect("every service has a policy");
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
    Ok(())
}

/// A quiet sensor repeats itself legitimately; stuck detection would trip on it.
fn quiet_sensors_may_repeat(c: &ChairConfig) -> R {
    let e = &c.estimator;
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
    Ok(())
}

/// The control law's vectors and its reference chairs.
fn control(c: &ChairConfig) -> R {
    let k = &c.control;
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
    for (i, sd) in k.identifier.prior_sd.iter().enumerate() {
        positive(&format!("control.identifier.prior_sd[{i}]"), *sd)?;
    }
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
    Ok(())
}

/// The keys that name something: a bus, an interface, a level, an
/// address, a size, a folder.
fn names(c: &ChairConfig) -> R {
    let nothing = |key: &str, what: &str| Err(ConfigError::invalid(key, "\"\"", what));
    if c.can.bus.trim().is_empty() {
        return nothing(
            "can.bus",
            "must name the bus description (canopen/bus.toml)",
        );
    }
    if c.can.interface.trim().is_empty() {
        return nothing("can.interface", "must name a socketcan interface");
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
    let limit = v.memory_limit.trim();
    let digits = limit.trim_end_matches(|ch: char| ch.is_ascii_alphabetic());
    if digits.is_empty() || digits.parse::<f64>().is_err() {
        return Err(ConfigError::invalid(
            "viewer.memory_limit",
            format!("{limit:?}"),
            "must be a size such as \"64MiB\"",
        ));
    }
    if c.recording.directory.trim().is_empty() {
        return nothing("recording.directory", "must name a folder");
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
