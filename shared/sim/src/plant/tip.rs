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
            caster_radius_m: configured.caster_radius_m,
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

/// The sines and cosines of the frame's moment: the ground's, the pitch
/// off it, and the pitch against the axle's path.
struct Angles {
    ground_cos: f64,
    ground_sin: f64,
    phi_cos: f64,
    phi_sin: f64,
    off_path_cos: f64,
    off_path_sin: f64,
}

impl Angles {
    fn of(ground: f64, path: f64, phi: f64) -> Self {
        // Against the path the axle accelerates along.
        let off_path = phi + (ground - path);
        Self {
            ground_cos: ground.cos(),
            ground_sin: ground.sin(),
            phi_cos: phi.cos(),
            phi_sin: phi.sin(),
            off_path_cos: off_path.cos(),
            off_path_sin: off_path.sin(),
        }
    }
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

    /// The moment about the axle at pitch `phi` off the frame's pitch with
    /// its casters down, `ground` (casters' force apart), the axle
    /// accelerating at `a` along its path at `path` and at `a_normal` across
    /// it (its path turning up: onto a ramp the rear wheels' path kinks,
    /// and the centre of mass ahead of them lags, nose down).
    #[allow(clippy::too_many_arguments)]
    fn moment(
        &self,
        m: f64,
        g: f64,
        ground: f64,
        path: f64,
        accel: [f64; 2],
        tau: f64,
        phi: f64,
    ) -> f64 {
        self.moment_at(m, g, &Angles::of(ground, path, phi), accel, tau)
    }

    /// [`Self::moment`] with its angles' sines and cosines taken once.
    fn moment_at(&self, m: f64, g: f64, t: &Angles, [a, a_normal]: [f64; 2], tau: f64) -> f64 {
        let (d, h) = (self.p.com_ahead_of_axle_m, self.p.com_above_axle_m);
        -m * g * t.ground_cos * (d * t.phi_cos - h * t.phi_sin)
            + m * g * t.ground_sin * (d * t.phi_sin + h * t.phi_cos)
            + m * a * (d * t.off_path_sin + h * t.off_path_cos)
            - m * a_normal * (d * t.off_path_cos - h * t.off_path_sin)
            + tau
    }

    /// The casters' load with the frame down at `ground`, for mass `m`, the
    /// axle accelerating at `a` along `path`, the frame putting `tau` on
    /// the wheels.
    #[allow(clippy::too_many_arguments)]
    pub fn caster_load(&self, m: f64, g: f64, ground: f64, path: f64, a: f64, tau: f64) -> f64 {
        -self.moment(m, g, ground, path, [a, 0.0], tau, 0.0) / self.p.caster_base_m
    }

    /// One integration step of `dt`, the frame's pitch with its casters
    /// seated going from `ground[0]` to `ground[1]` over it (the road under
    /// the casters and the rear wheels), the motors' share of `tau` being
    /// `tau_motors` (with `r` the wheels' radius: without them the chair
    /// would also accelerate `tau_motors / (m r)` less). The casters are a
    /// stiff, critically damped contact that only pushes
    /// ([`CASTER_STIFFNESS_N_PER_M`]), preloaded by the casters' load at
    /// rest on level ground: a lip or a crease under them lifts the frame
    /// through it (a rigid contact would throw the frame up with the rate
    /// of the caster's first touch on an edge), and where the road falls
    /// away faster than the frame falls they leave it.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        m: f64,
        g: f64,
        ground: [f64; 2],
        path: f64,
        [a, a_normal]: [f64; 2],
        tau: f64,
        tau_motors: f64,
        r: f64,
        dt: f64,
    ) {
        let [was, now] = ground;
        let l = self.p.caster_base_m;
        // Both moments of the step at the same angles.
        let angles = Angles::of(now, path, self.pitch_rad);
        self.load_without_motors_n = -self.moment_at(
            m,
            g,
            &angles,
            [a - tau_motors / (m * r), a_normal],
            tau - tau_motors,
        ) / l;
        // The frame's rate is its own; the ground turns under it at this.
        let ground_rate = (now - was) / dt;
        let seated_n = m * g * self.p.com_ahead_of_axle_m / l;
        let k = CASTER_STIFFNESS_N_PER_M;
        let c = 2.0 * (k * self.p.pitch_inertia_kgm2).sqrt() / l;
        let off_rate = self.rate_radps - ground_rate;
        let load = (seated_n - l * (k * self.pitch_rad + c * off_rate)).max(0.0);
        self.caster_load_n = load;
        let accel = (self.moment_at(m, g, &angles, [a, a_normal], tau) + load * l)
            / self.p.pitch_inertia_kgm2;
        self.rate_radps += accel * dt;
        self.pitch_rad += (self.rate_radps - ground_rate) * dt;
        let max = self.p.max_pitch_deg.to_radians();
        if self.pitch_rad >= max {
            self.pitch_rad = max;
            self.rate_radps = self.rate_radps.min(ground_rate);
        }
    }
}

/// The front casters' stiffness against the ground, both together (N/m):
/// solid polyurethane tyres and their forks (assumption). The frame sits
/// 0.01 degrees lower for each 100 N more on them.
pub const CASTER_STIFFNESS_N_PER_M: f64 = 1.5e6;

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
            caster_radius_m: 0.076,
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
        assert!(p.caster_load(m, g, below, below, 0.0, hold(below)) > 0.0);
        assert!(p.caster_load(m, g, above, above, 0.0, hold(above)) < 0.0);
    }

    #[test]
    fn a_torque_beyond_the_load_lifts_the_front_and_it_lands_when_it_stops() {
        let (m, g) = (90.0, 9.81);
        // Stable up to 10.5 degrees held; on 8 degrees the casters carry 60 N.
        let mut p = setup(0.12);
        let th = 8f64.to_radians();
        let hold = m * g * 0.3 * th.sin();
        assert!((p.caster_load(m, g, th, th, 0.0, hold) - 59.7).abs() < 0.5);
        // 25 N m more lift them: 40 N m for 0.2 s.
        for _ in 0..200 {
            p.step(m, g, [th; 2], th, [0.0; 2], hold + 40.0, 40.0, 0.3, 0.001);
        }
        assert!(p.pitch_rad > 0.005, "{p:?}");
        assert_eq!(p.caster_load_n, 0.0);
        // The 40 N m were the motors': without them the casters carry load.
        assert!(p.load_without_motors_n > 0.0, "{p:?}");
        // Let go: the chair rolls back freely (no torque, a = -g sin th).
        for _ in 0..2000 {
            p.step(
                m,
                g,
                [th; 2],
                th,
                [-g * th.sin(), 0.0],
                0.0,
                0.0,
                0.3,
                0.001,
            );
        }
        // Seated again on the casters' stiffness (the load on them now
        // less than on level ground: hundredths of a degree).
        assert!(p.pitch_rad.abs() < 0.05f64.to_radians(), "{p:?}");
        assert!(p.caster_load_n > 0.0);
    }
}
