//! Backward tip: the chair and its user pitching about the rear axle once the
//! front casters unload (issue 17). Nose-up positive, in the road's frame
//! with the axle accelerating at `a` along it:
//!
//! ```text
//! I phi'' = -M g cos th (d cos phi - h sin phi) + M (g sin th + a)(d sin phi + h cos phi) + tau
//! ```
//!
//! `d` and `h` place the centre of mass ahead of and above the axle, `tau` is
//! the torque the frame puts on the wheels (hands, motors, brake), whose
//! reaction pitches the frame nose-up. With the casters down (`phi = 0`) the
//! ground carries the rest at the casters, `L N = -(moment at phi = 0)`; a
//! negative `N` is a lift. The casters are a unilateral contact: they land
//! without bounce. Simplifications: the frame's mass is the whole `M` (the
//! wheels' own is small), and the pitch does not feed back into the
//! longitudinal motion.

pub use onboard::params::SetupParams as TipParams;
use serde::{Deserialize, Serialize};

/// A scenario's `[tip]`: the frame pitches about the rear axle when the
/// casters unload, with the chair's configured setup (`chair.setup`) or,
/// key by key, a real one that differs from it (a setup measured wrong).
/// Without `[tip]` the frame never pitches: the paper's scenarios, whose
/// stroke users push 150-300 N m peaks that would lift any front by hand.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TipSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub com_ahead_of_axle_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub com_above_axle_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub caster_base_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pitch_inertia_kgm2: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_pitch_deg: Option<f64>,
}

impl TipSpec {
    /// The real setup: what the scenario says, the configured one elsewhere.
    pub fn real(&self, configured: &TipParams) -> TipParams {
        TipParams {
            com_ahead_of_axle_m: self
                .com_ahead_of_axle_m
                .unwrap_or(configured.com_ahead_of_axle_m),
            com_above_axle_m: self.com_above_axle_m.unwrap_or(configured.com_above_axle_m),
            caster_base_m: self.caster_base_m.unwrap_or(configured.caster_base_m),
            pitch_inertia_kgm2: self
                .pitch_inertia_kgm2
                .unwrap_or(configured.pitch_inertia_kgm2),
            max_pitch_deg: self.max_pitch_deg.unwrap_or(configured.max_pitch_deg),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pitch {
    p: TipParams,
    pub pitch_rad: f64,
    pub rate_radps: f64,
    /// Caster load of the last step (0 while lifted).
    pub caster_load_n: f64,
    /// What the casters would carry of the last step without the motors'
    /// torque (negative: the hands alone lift, or keep up, the front), at
    /// the pitch of that step: the motors lifted the front if this is
    /// positive while it is up.
    pub load_without_motors_n: f64,
}

impl Pitch {
    pub fn new(p: &TipParams) -> Self {
        Self {
            p: *p,
            pitch_rad: 0.0,
            rate_radps: 0.0,
            caster_load_n: 0.0,
            load_without_motors_n: 0.0,
        }
    }

    /// The moment about the axle at pitch `phi` (casters' force apart).
    fn moment(&self, m: f64, g: f64, slope: f64, a: f64, tau: f64, phi: f64) -> f64 {
        let (d, h) = (self.p.com_ahead_of_axle_m, self.p.com_above_axle_m);
        -m * g * slope.cos() * (d * phi.cos() - h * phi.sin())
            + m * (g * slope.sin() + a) * (d * phi.sin() + h * phi.cos())
            + tau
    }

    /// The casters' load with the frame down, for mass `m`, on `slope`, the
    /// axle accelerating at `a`, the frame putting `tau` on the wheels.
    pub fn caster_load(&self, m: f64, g: f64, slope: f64, a: f64, tau: f64) -> f64 {
        -self.moment(m, g, slope, a, tau, 0.0) / self.p.caster_base_m
    }

    /// One integration step of `dt`, the motors' share of `tau` being
    /// `tau_motors` (with `r` the wheels' radius: without them the chair
    /// would also accelerate `tau_motors / (m r)` less).
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        m: f64,
        g: f64,
        slope: f64,
        a: f64,
        tau: f64,
        tau_motors: f64,
        r: f64,
        dt: f64,
    ) {
        self.load_without_motors_n = -self.moment(
            m,
            g,
            slope,
            a - tau_motors / (m * r),
            tau - tau_motors,
            self.pitch_rad,
        ) / self.p.caster_base_m;
        let down = self.pitch_rad <= 0.0 && self.rate_radps <= 0.0;
        let load = self.caster_load(m, g, slope, a, tau);
        if down && load >= 0.0 {
            self.caster_load_n = load;
            self.pitch_rad = 0.0;
            self.rate_radps = 0.0;
            return;
        }
        self.caster_load_n = 0.0;
        let accel = self.moment(m, g, slope, a, tau, self.pitch_rad) / self.p.pitch_inertia_kgm2;
        self.rate_radps += accel * dt;
        self.pitch_rad += self.rate_radps * dt;
        let max = self.p.max_pitch_deg.to_radians();
        if self.pitch_rad <= 0.0 {
            // The casters land, without bounce.
            self.pitch_rad = 0.0;
            self.rate_radps = 0.0;
        } else if self.pitch_rad >= max {
            self.pitch_rad = max;
            self.rate_radps = self.rate_radps.min(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup(d: f64) -> Pitch {
        Pitch::new(&TipParams {
            com_ahead_of_axle_m: d,
            com_above_axle_m: 0.35,
            caster_base_m: 0.42,
            pitch_inertia_kgm2: 12.0,
            max_pitch_deg: 30.0,
        })
    }

    #[test]
    fn the_static_tip_angle_is_where_the_centre_of_mass_passes_over_the_contact() {
        // Held on a slope (the wheels hold M g R sin th): the casters unload
        // where tan th = d / (h + R).
        let (m, g, r) = (90.0, 9.81, 0.3);
        let p = setup(0.10);
        let tip = (0.10f64 / (0.35 + r)).atan();
        let hold = |th: f64| m * g * r * th.sin();
        let below = tip - 0.01;
        let above = tip + 0.01;
        assert!(p.caster_load(m, g, below, 0.0, hold(below)) > 0.0);
        assert!(p.caster_load(m, g, above, 0.0, hold(above)) < 0.0);
    }

    #[test]
    fn a_torque_beyond_the_load_lifts_the_front_and_it_lands_when_it_stops() {
        let (m, g) = (90.0, 9.81);
        // Stable up to 10.5 degrees held; on 8 degrees the casters carry 60 N.
        let mut p = setup(0.12);
        let th = 8f64.to_radians();
        let hold = m * g * 0.3 * th.sin();
        assert!((p.caster_load(m, g, th, 0.0, hold) - 59.7).abs() < 0.5);
        // 25 N m more lift them: 40 N m for 0.2 s.
        for _ in 0..200 {
            p.step(m, g, th, 0.0, hold + 40.0, 40.0, 0.3, 0.001);
        }
        assert!(p.pitch_rad > 0.005, "{p:?}");
        assert_eq!(p.caster_load_n, 0.0);
        // The 40 N m were the motors': without them the casters carry load.
        assert!(p.load_without_motors_n > 0.0, "{p:?}");
        // Let go: the chair rolls back freely (no torque, a = -g sin th).
        for _ in 0..2000 {
            p.step(m, g, th, -g * th.sin(), 0.0, 0.0, 0.3, 0.001);
        }
        assert_eq!(p.pitch_rad, 0.0, "{p:?}");
        assert!(p.caster_load_n > 0.0);
    }
}
