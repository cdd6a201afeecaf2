//! A virtual trial: runs sampled from distributions of users, chairs and
//! roads (`config/trials/*.toml`), each seeded by the trial's seed and its
//! index alone, so a trial gives the same runs whatever the order or the
//! number of threads they run on. Pure: sampling, the scenario of a run, the
//! evaluation windows found from its records, one row of figures per run, and
//! the percentiles of the population. `chair trial` runs them.

mod figures;
mod spec;
mod spread;

pub use figures::*;
pub use spec::*;
pub use spread::*;

use chair_config::ChairConfig;
use onboard::params::ControlModeParam;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use sim::devices::SimError;
use sim::plant::RoadParams;
use sim::scenario::{EvaluationParams, PropulsionUserParams, Scenario, UserParams};
/// A person of the trial, each of the user's parameters drawn by `draw`
/// (given its key) in the order of [`UserDist`]'s fields.
fn person(
    spec: &TrialSpec,
    draw: &mut dyn FnMut(&'static str, Dist) -> f64,
) -> PropulsionUserParams {
    let u = &spec.user;
    let cadence_hz = draw("user.cadence_hz", u.cadence_hz);
    let contact_fraction = draw("user.contact_fraction", u.contact_fraction);
    let target_speed_mps = draw("user.target_speed_mps", u.target_speed_mps);
    let strength_nm = draw("user.strength_nm", u.strength_nm);
    let comfort_effort = draw("user.comfort_effort", u.comfort_effort);
    let reaction_s = draw("user.reaction_s", u.reaction_s);
    let hands_free_s = draw("user.hands_free_s", u.hands_free_s);
    PropulsionUserParams {
        cadence_hz,
        contact_fraction,
        target_speed_mps,
        strength_nm,
        comfort_effort,
        initial_effort: 0.3f64.min(comfort_effort),
        regulation_gain: 0.3,
        reaction_s,
        max_hand_speed_mps: 3.5,
        // Drawn last of all (`sample`): set there.
        asymmetry: 0.0,
        heading_gain_per_rad: 2.0,
        heading_lead_s: 0.5,
        brake_margin_mps: 0.3,
        brake_gain_nm_per_mps: 30.0,
        start_s: 0.2,
        hands_free: if hands_free_s > 0.0 {
            let end = spec.duration_s - 1.0;
            vec![[end - hands_free_s, end]]
        } else {
            Vec::new()
        },
    }
}

/// One run's sampled inputs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sampled {
    pub index: usize,
    #[serde(skip)]
    pub user: PropulsionUserParams,
    pub mass_kg: f64,
    pub viscous_nspm: f64,
    pub rolling_mu: f64,
    pub incl_bias_deg: f64,
    pub torque_noise_nm: f64,
    pub level_m: f64,
    pub transition_m: f64,
    pub slope_deg: f64,
    pub gutter_deg: f64,
    pub gutter_m: f64,
    pub lip_m: f64,
    /// The floor the inclinometers were zeroed on (NaN: not zeroed).
    pub calibration_floor_deg: f64,
    pub wheel_radius_err_pct: f64,
    /// The user's setup (NaN: the trial has none; the frame never pitches).
    pub com_ahead_of_axle_m: f64,
    pub com_above_axle_m: f64,
    #[serde(skip)]
    pub calibration_still_s: f64,
    #[serde(skip)]
    pub calibration_seed: u64,
}

/// Run `index` of the trial: its own generator, from the trial's seed and
/// the index alone.
pub fn sample(spec: &TrialSpec, index: usize) -> Sampled {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    rng.set_stream(index as u64);
    drawn(spec, index, &mut |_, d: Dist| d.sample(&mut rng))
}

/// Run `index` with every parameter drawn by `draw` (a generator, or the
/// corners of the ranges when validating), in a fixed order: adding a
/// parameter at the end keeps the others.
pub(super) fn drawn(
    spec: &TrialSpec,
    index: usize,
    draw: &mut dyn FnMut(&'static str, Dist) -> f64,
) -> Sampled {
    let c = &spec.chair;
    let r = &spec.road;
    let mass_kg = draw("chair.mass_kg", c.mass_kg);
    let viscous_nspm = draw("chair.viscous_nspm", c.viscous_nspm);
    let rolling_mu = draw("chair.rolling_mu", c.rolling_mu);
    let incl_bias_deg = draw("chair.incl_bias_deg", c.incl_bias_deg);
    let torque_noise_nm = draw("chair.torque_noise_nm", c.torque_noise_nm);
    let level_m = draw("road.level_m", r.level_m);
    let transition_m = draw("road.transition_m", r.transition_m).max(0.0);
    let slope_deg = draw("road.slope_deg", r.slope_deg);
    let mut user = person(spec, draw);
    let calibration_floor_deg = spec.calibration.as_ref().map_or(f64::NAN, |c| {
        draw("calibration.floor_slope_deg", c.floor_slope_deg)
    });
    let wheel_radius_err_pct = draw("chair.wheel_radius_err_pct", c.wheel_radius_err_pct);
    user.asymmetry = draw("user.asymmetry", spec.user.asymmetry);
    let (com_ahead_of_axle_m, com_above_axle_m) =
        c.setup.as_ref().map_or((f64::NAN, f64::NAN), |t| {
            (
                draw("chair.setup.com_ahead_of_axle_m", t.com_ahead_of_axle_m),
                draw("chair.setup.com_above_axle_m", t.com_above_axle_m),
            )
        });
    let gutter_deg = draw("road.gutter_deg", r.gutter_deg);
    let gutter_m = draw("road.gutter_m", r.gutter_m).max(0.0);
    let lip_m = draw("road.lip_m", r.lip_m);
    Sampled {
        index,
        user,
        mass_kg,
        viscous_nspm,
        rolling_mu,
        incl_bias_deg,
        torque_noise_nm,
        level_m,
        transition_m,
        slope_deg,
        gutter_deg,
        gutter_m,
        lip_m,
        calibration_floor_deg,
        wheel_radius_err_pct,
        com_ahead_of_axle_m,
        com_above_axle_m,
        calibration_still_s: spec.calibration.as_ref().map_or(0.0, |c| c.still_s),
        // Its own noise, apart from the run's.
        calibration_seed: spec.seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
    }
}

impl Sampled {
    /// The chair of this run: `base` with the sampled chair and sensors (the
    /// controller keeps its nominal parameters and initial estimates), its
    /// inclinometers zeroed if the trial says so.
    pub fn chair(
        &self,
        base: &ChairConfig,
        mode: ControlModeParam,
    ) -> Result<ChairConfig, SimError> {
        let mut c = base.clone();
        c.chair.mass_kg = self.mass_kg;
        c.chair.viscous_nspm = self.viscous_nspm;
        c.chair.rolling_mu = self.rolling_mu;
        c.sensors.incl1.bias_deg = self.incl_bias_deg;
        c.sensors.incl2.bias_deg = self.incl_bias_deg;
        c.sensors.torque.noise_nm = self.torque_noise_nm;
        c.control.mode = mode;
        if self.com_ahead_of_axle_m.is_finite() {
            // Fitted and measured: the anti-tip rule knows the setup.
            c.chair.setup.com_ahead_of_axle_m = self.com_ahead_of_axle_m;
            c.chair.setup.com_above_axle_m = self.com_above_axle_m;
        }
        if self.calibration_floor_deg.is_finite() {
            let z = sim::calibration::zero_inclinometers(
                &c,
                self.calibration_floor_deg,
                self.calibration_still_s,
                self.calibration_seed,
            )?;
            c.estimator.incl_offset_deg = z.offset_deg;
        }
        Ok(c)
    }

    /// The ramp is uphill (beyond the hold's slope) and this chair as set
    /// up (`chair`: the run's own) can be held on it at rest with the
    /// casters keeping the anti-tip margin (`dynamics::caster_load_n` with
    /// the hold's torque).
    pub fn holdable_uphill(&self, chair: &ChairConfig) -> bool {
        let th = self.slope_deg.to_radians();
        let c = &chair.chair;
        let held = onboard::dynamics::caster_load_n(
            c,
            c.setup.com_ahead_of_axle_m,
            th,
            0.0,
            onboard::dynamics::hold_nm(c, th),
        );
        self.slope_deg > chair.safety.hold_slope_deg
            && held >= chair.safety.anti_tip.caster_margin_n
    }

    /// The road of this run: level, the gutter (if any) between creases,
    /// the transition up to the slope, a lip at the ramp's foot.
    pub fn road(&self) -> RoadParams {
        let mut points = vec![[0.0, 0.0], [self.level_m, 0.0]];
        let mut foot = self.level_m;
        if self.gutter_m > 0.0 && self.gutter_deg != 0.0 {
            foot += self.gutter_m;
            points.extend([[self.level_m, self.gutter_deg], [foot, self.gutter_deg]]);
        }
        points.push([foot + self.transition_m, self.slope_deg]);
        let mut road = RoadParams::grades(points);
        if self.lip_m != 0.0 {
            road.lips.push([foot, self.lip_m]);
        }
        road
    }

    /// The scenario of this run (its evaluation windows are found from the
    /// records afterwards: [`windows`]).
    pub fn scenario(&self, spec: &TrialSpec) -> Scenario {
        Scenario {
            name: format!("{}-{}", spec.name, self.index),
            description: format!("run {} of trial {}", self.index, spec.name),
            duration_s: spec.duration_s,
            seed: spec.seed.wrapping_add(self.index as u64),
            modes: spec.modes.clone(),
            road: self.road(),
            user: UserParams::Propulsion(self.user.clone()),
            evaluation: EvaluationParams::default(),
            rig: None,
            faults: Vec::new(),
            wheel_radius_error_pct: self.wheel_radius_err_pct,
            // The frame pitches by the setup (the chair's, as measured).
            tip: self
                .com_ahead_of_axle_m
                .is_finite()
                .then(sim::plant::TipSpec::default),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> TrialSpec {
        toml::from_str(include_str!("../../../../config/trials/population.toml"))
            .expect("config/trials/population.toml")
    }

    #[test]
    fn the_shipped_trial_validates_and_a_run_is_the_same_whatever_else_ran() {
        let s = spec();
        s.validate().unwrap();
        let a = sample(&s, 17);
        let _ = sample(&s, 3);
        assert_eq!(sample(&s, 17), a);
        assert_ne!(sample(&s, 18), a);
        for i in 0..200 {
            let r = sample(&s, i);
            let [lo, hi] = s.chair.mass_kg.range();
            assert!((lo..=hi).contains(&r.mass_kg), "{r:?}");
            let [lo, hi] = s.user.strength_nm.range();
            assert!((lo..=hi).contains(&r.user.strength_nm), "{r:?}");
        }
    }

    #[test]
    fn a_distribution_out_of_order_is_refused_by_key() {
        let mut s = spec();
        s.chair.mass_kg = Dist::Uniform {
            uniform: [160.0, 50.0],
        };
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("chair.mass_kg"), "{e}");
        let mut s = spec();
        s.user.strength_nm = Dist::Fixed(500.0);
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("user.strength_nm"), "{e}");
    }

    #[test]
    fn percentiles_are_nearest_rank_over_finite_values() {
        let v: Vec<f64> = (1..=100).map(f64::from).chain([f64::NAN]).collect();
        let s = spread(&v).unwrap();
        assert_eq!(
            (s.n, s.p5, s.p50, s.p95, s.max),
            (100, 5.0, 50.0, 95.0, 100.0)
        );
        assert!(spread(&[f64::NAN]).is_none());
    }
}
