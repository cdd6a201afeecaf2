//! A virtual trial: runs sampled from distributions of users, chairs and
//! roads (`config/trials/*.toml`), each seeded by the trial's seed and its
//! index alone, so a trial gives the same runs whatever the order or the
//! number of threads they run on. Pure: sampling, the scenario of a run, the
//! evaluation windows found from its records, one row of figures per run, and
//! the percentiles of the population. `chair trial` runs them.

use crate::devices::SimError;
use crate::load::validate_scenario;
use crate::metrics::{ModeSummary, evaluate};
use crate::plant::RoadParams;
use crate::record::TickRecord;
use crate::run::SimRun;
use crate::scenario::{EvaluationParams, PropulsionUserParams, Scenario, UserParams};
use chair_config::{ChairConfig, ConfigError};
use onboard::params::ControlModeParam;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Draws of a normal tried for one within its bounds.
const SAMPLE_TRIES: i32 = 64;

/// The largest share of a normal's draws that may end clamped at a bound: a
/// distribution mostly outside its bounds is not what its author meant.
const CLAMPED_SHARE_MAX: f64 = 1e-3;

/// A parameter of the population: a fixed value, uniform on `[lo, hi]`, or
/// normal with `[mean, sd]`, resampled until `within = [lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(
    untagged,
    deny_unknown_fields,
    expecting = "expected a number, { uniform = [lo, hi] } or { normal = [mean, sd], within = [lo, hi] }"
)]
pub enum Dist {
    Fixed(f64),
    Uniform { uniform: [f64; 2] },
    Normal { normal: [f64; 2], within: [f64; 2] },
}

impl Dist {
    pub fn sample(&self, rng: &mut ChaCha8Rng) -> f64 {
        match *self {
            Self::Fixed(v) => v,
            Self::Uniform { uniform: [lo, hi] } => lo + (hi - lo) * rng.random::<f64>(),
            Self::Normal {
                normal: [mean, sd],
                within: [lo, hi],
            } => {
                let n = Normal::new(mean, sd.max(0.0)).expect("sd checked");
                // Bounded retries, then the nearest bound: never a hang.
                (0..SAMPLE_TRIES)
                    .map(|_| n.sample(rng))
                    .find(|v| (lo..=hi).contains(v))
                    .unwrap_or_else(|| mean.clamp(lo, hi))
            }
        }
    }

    /// Its typical value: the fixed one, a uniform's middle, a normal's
    /// mean (within its bounds).
    fn middle(&self) -> f64 {
        match *self {
            Self::Fixed(v) => v,
            Self::Uniform { uniform: [lo, hi] } => 0.5 * (lo + hi),
            Self::Normal {
                normal: [mean, _],
                within: [lo, hi],
            } => mean.clamp(lo, hi),
        }
    }

    /// The share of a normal's draws [`Dist::sample`] ends at a bound (all
    /// of its retries outside `within`): 0 for the others.
    fn clamped_share(&self) -> f64 {
        let Self::Normal {
            normal: [mean, sd],
            within: [lo, hi],
        } = *self
        else {
            return 0.0;
        };
        if sd == 0.0 {
            return if (lo..=hi).contains(&mean) { 0.0 } else { 1.0 };
        }
        let cdf = |x: f64| 0.5 * libm::erfc(-(x - mean) / (sd * std::f64::consts::SQRT_2));
        let inside = (cdf(hi) - cdf(lo)).clamp(0.0, 1.0);
        (1.0 - inside).powi(SAMPLE_TRIES)
    }

    /// The values it can take.
    pub fn range(&self) -> [f64; 2] {
        match *self {
            Self::Fixed(v) => [v, v],
            Self::Uniform { uniform } => uniform,
            Self::Normal { within, .. } => within,
        }
    }

    fn check(&self, key: &str) -> Result<(), ConfigError> {
        let [lo, hi] = self.range();
        let finite = [lo, hi].iter().all(|v| v.is_finite());
        let sd_ok = match self {
            Self::Normal { normal, .. } => normal.iter().all(|v| v.is_finite()) && normal[1] >= 0.0,
            _ => true,
        };
        if !finite || !sd_ok || lo > hi {
            return Err(ConfigError::invalid(
                key,
                self.text(),
                "needs finite bounds with lo <= hi (and sd >= 0)",
            ));
        }
        if let Self::Normal {
            normal: [mean, _], ..
        } = self
            && !(lo..=hi).contains(mean)
        {
            return Err(ConfigError::invalid(
                key,
                self.text(),
                format!("its mean {mean} lies outside its bounds [{lo}, {hi}]"),
            ));
        }
        let clamped = self.clamped_share();
        if clamped > CLAMPED_SHARE_MAX {
            return Err(ConfigError::invalid(
                key,
                self.text(),
                format!(
                    "{:.1} % of its draws would end clamped at a bound: its bounds hold too little of it",
                    100.0 * clamped
                ),
            ));
        }
        Ok(())
    }

    /// As a trial file writes it.
    pub fn text(&self) -> String {
        match self {
            Self::Fixed(v) => format!("{v:?}"),
            Self::Uniform { uniform: [lo, hi] } => format!("{{ uniform = [{lo:?}, {hi:?}] }}"),
            Self::Normal {
                normal: [m, sd],
                within: [lo, hi],
            } => format!("{{ normal = [{m:?}, {sd:?}], within = [{lo:?}, {hi:?}] }}"),
        }
    }
}

/// Who pushes: a person at the push rims (`propulsion`), parameters sampled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UserDist {
    pub cadence_hz: Dist,
    pub contact_fraction: Dist,
    pub target_speed_mps: Dist,
    pub strength_nm: Dist,
    pub comfort_effort: Dist,
    pub reaction_s: Dist,
    /// The hands are off for this long near the end, on the slope.
    pub hands_free_s: Dist,
    /// Left arm stronger (positive) or weaker than the right; the person
    /// steers against it to keep their heading.
    #[serde(default = "no_error")]
    pub asymmetry: Dist,
}

/// The chair and its user's mass; the sensors' bias within their spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChairDist {
    pub mass_kg: Dist,
    pub viscous_nspm: Dist,
    pub rolling_mu: Dist,
    pub incl_bias_deg: Dist,
    pub torque_noise_nm: Dist,
    /// The wheels' real rolling radius against the nominal one (tyre
    /// pressure, wear), in percent; the software keeps the nominal radius.
    #[serde(default = "no_error")]
    pub wheel_radius_err_pct: Dist,
    /// Where each user's setup puts the centre of mass (`[chair.setup]`),
    /// fitted and measured: the chair knows it, and the frame pitches by it.
    /// None: the frame never pitches.
    #[serde(default)]
    pub setup: Option<SetupDist>,
}

/// The setup of each chair as fitted to its user (issue 17).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetupDist {
    pub com_ahead_of_axle_m: Dist,
    pub com_above_axle_m: Dist,
}

fn no_error() -> Dist {
    Dist::Fixed(0.0)
}

/// Level ground, a gutter's counter slope (none by default), a
/// transition (0: a crease), then a constant slope, a lip at its foot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadDist {
    pub level_m: Dist,
    pub transition_m: Dist,
    pub slope_deg: Dist,
    /// The gutter before the ramp: its grade (a counter slope falls towards
    /// the ramp: negative before an uphill one) and its length, met and
    /// left over creases.
    #[serde(default = "no_error")]
    pub gutter_deg: Dist,
    #[serde(default = "no_error")]
    pub gutter_m: Dist,
    /// A lip where the ramp begins: a step up (positive) or down (m).
    #[serde(default = "no_error")]
    pub lip_m: Dist,
}

/// The inclinometers zeroed at installation (`crate::calibration`): still
/// for `still_s` facing each way on a floor of `floor_slope_deg`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationDist {
    pub floor_slope_deg: Dist,
    pub still_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialSpec {
    pub name: String,
    pub description: String,
    pub runs: usize,
    pub seed: u64,
    pub duration_s: f64,
    pub modes: Vec<ControlModeParam>,
    pub user: UserDist,
    pub chair: ChairDist,
    pub road: RoadDist,
    /// None: the chairs ride with their inclinometers' raw offsets.
    #[serde(default)]
    pub calibration: Option<CalibrationDist>,
}

impl TrialSpec {
    /// Every distribution and the run's shape checked, by key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.runs == 0 || self.runs > 1_000_000 {
            return Err(ConfigError::invalid(
                "runs",
                self.runs,
                "must be 1 to 1000000",
            ));
        }
        if self.modes.is_empty() {
            return Err(ConfigError::invalid("modes", "[]", "needs a control mode"));
        }
        for (key, d) in self.dists() {
            d.check(key)?;
        }
        // Lengths and times a run has no use for below zero (a negative
        // `hands_free_s` ran as none, a negative transition as a crease).
        for (key, d) in self.dists() {
            let lo = d.range()[0];
            let never_negative = [
                "user.hands_free_s",
                "road.level_m",
                "road.transition_m",
                "road.gutter_m",
            ];
            if never_negative.contains(&key) && lo < 0.0 {
                return Err(ConfigError::invalid(
                    key,
                    d.text(),
                    format!("can draw {lo}, and it must not be negative"),
                ));
            }
        }
        if let Some(c) = &self.calibration {
            c.floor_slope_deg.check("calibration.floor_slope_deg")?;
            if !(1.0..=60.0).contains(&c.still_s) {
                return Err(ConfigError::invalid(
                    "calibration.still_s",
                    c.still_s,
                    "must be 1 to 60 s (a reversal needs at least 1 s still per position)",
                ));
            }
        }
        // Every run's scenario must load.
        self.each_bound(&mut |s| validate_scenario(&s.scenario(self)))
    }

    /// Every distribution of the trial by its key, in the order of the file.
    pub fn dists(&self) -> Vec<(&'static str, Dist)> {
        let u = &self.user;
        let c = &self.chair;
        let r = &self.road;
        let mut v = vec![
            ("user.cadence_hz", u.cadence_hz),
            ("user.contact_fraction", u.contact_fraction),
            ("user.target_speed_mps", u.target_speed_mps),
            ("user.strength_nm", u.strength_nm),
            ("user.comfort_effort", u.comfort_effort),
            ("user.reaction_s", u.reaction_s),
            ("user.hands_free_s", u.hands_free_s),
            ("user.asymmetry", u.asymmetry),
            ("chair.mass_kg", c.mass_kg),
            ("chair.viscous_nspm", c.viscous_nspm),
            ("chair.rolling_mu", c.rolling_mu),
            ("chair.incl_bias_deg", c.incl_bias_deg),
            ("chair.torque_noise_nm", c.torque_noise_nm),
            ("chair.wheel_radius_err_pct", c.wheel_radius_err_pct),
        ];
        if let Some(t) = &c.setup {
            v.push(("chair.setup.com_ahead_of_axle_m", t.com_ahead_of_axle_m));
            v.push(("chair.setup.com_above_axle_m", t.com_above_axle_m));
        }
        v.extend([
            ("road.level_m", r.level_m),
            ("road.transition_m", r.transition_m),
            ("road.slope_deg", r.slope_deg),
            ("road.gutter_deg", r.gutter_deg),
            ("road.gutter_m", r.gutter_m),
            ("road.lip_m", r.lip_m),
        ]);
        if let Some(c) = &self.calibration {
            v.push(("calibration.floor_slope_deg", c.floor_slope_deg));
        }
        v
    }

    /// `check` on the runs at the ends of the ranges: each distribution at
    /// its lowest and highest value with the others at their middles, then
    /// all at their lowest and all at their highest. An error names the
    /// trial's key and the value drawn.
    fn each_bound(
        &self,
        check: &mut dyn FnMut(&Sampled) -> Result<(), ConfigError>,
    ) -> Result<(), ConfigError> {
        // The typical run first: a fixed value at fault is told as itself.
        check(&drawn(self, 0, &mut |_, d| d.middle())).map_err(|e| {
            ConfigError::invalid(
                "the trial",
                "its typical run (every distribution at its middle)",
                e.to_string(),
            )
        })?;
        for (key, d) in self.dists() {
            if matches!(d, Dist::Fixed(_)) {
                continue;
            }
            for bound in d.range() {
                let s = drawn(self, 0, &mut |k, e| {
                    if k == key { bound } else { e.middle() }
                });
                check(&s).map_err(|e| {
                    ConfigError::invalid(key, d.text(), format!("can draw {bound}, and then {e}"))
                })?;
            }
        }
        for (end, at) in [("lowest", 0), ("highest", 1)] {
            let s = drawn(self, 0, &mut |_, d| d.range()[at]);
            check(&s).map_err(|e| {
                ConfigError::invalid(
                    "the trial",
                    format!("every distribution at its {end}"),
                    e.to_string(),
                )
            })?;
        }
        Ok(())
    }

    /// Every chair the trial can draw, on `base` (chair.toml with its
    /// overrides), checked with the ranges chair.toml is checked with: a
    /// bad trial fails at once, not after an hour.
    pub fn validate_on(&self, base: &ChairConfig) -> Result<(), ConfigError> {
        self.each_bound(&mut |s| {
            let mut s = s.clone();
            // Zeroing is a drive of its own; its floor is checked above.
            s.calibration_floor_deg = f64::NAN;
            for mode in &self.modes {
                let c = s
                    .chair(base, *mode)
                    .map_err(|e| ConfigError::invalid("the trial's chair", "", e.to_string()))?;
                chair_config::validate_chair(&c)?;
                crate::load::held_in_memory(&c, &s.scenario(self))?;
            }
            Ok(())
        })
    }
}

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
fn drawn(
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
            let z = crate::calibration::zero_inclinometers(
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
                .then(crate::plant::TipSpec::default),
        }
    }
}

/// The effort windows of a run, from what happened: level ground from
/// [`CRUISE_FROM_S`] (the start from rest behind) until the slope begins, the
/// slope from 3 s after the chair is fully on it until the hands come off.
/// `None` where a window is under 4 s.
pub fn windows(records: &[TickRecord], s: &Sampled) -> (Option<[f64; 2]>, Option<[f64; 2]>) {
    let off_level = records
        .iter()
        .find(|r| r.slope_deg.abs() > 0.05)
        .map(|r| r.t_s);
    let on_slope = records
        .iter()
        .find(|r| (r.slope_deg - s.slope_deg).abs() < 0.05 && s.slope_deg.abs() > 0.05)
        .map(|r| r.t_s);
    let end = records.last().map_or(0.0, |r| r.t_s);
    let hands_off = s.user.hands_free.first().map_or(end, |w| w[0]);
    let window = |a: f64, b: f64| (b - a >= 4.0).then_some([a, b]);
    let level = window(CRUISE_FROM_S, off_level.unwrap_or(hands_off) - 1.0);
    let uphill = on_slope.and_then(|t| window(t + 3.0, hands_off - 0.5));
    (level, uphill)
}

/// Where a person has got over their start from rest and cruises (the
/// recorded person's model reaches its cruise in 8-12 s; the trial's people
/// start harder).
pub const CRUISE_FROM_S: f64 = 20.0;

/// Every stroke of a window but its first: a person regulating towards
/// their speed varies push by push (the paper's four strokes measure that
/// variation more than the slope's).
pub const TRIAL_STROKES: crate::effort::Selection = crate::effort::Selection {
    skip: 1,
    keep: usize::MAX,
};

/// Evaluate a run with the windows found from its records.
pub fn evaluate_run(
    cfg: &ChairConfig,
    scenario: &Scenario,
    s: &Sampled,
    run: &SimRun,
) -> ModeSummary {
    let (level, uphill) = windows(&run.records, s);
    let mut scenario = scenario.clone();
    scenario.evaluation.level_window_s = level;
    scenario.evaluation.uphill_window_s = uphill;
    scenario.evaluation.strokes = TRIAL_STROKES;
    evaluate(cfg, &scenario, run)
}

/// The figures of one mode's run that the trial compares.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunFigures {
    pub slope_rmse_deg: f64,
    pub m_err_pct: f64,
    pub k_err_pct: f64,
    /// K's error in N s/m (a light chair's K is small: its per cent is not the measure).
    pub k_err_nspm: f64,
    pub mu_m_err_pct: f64,
    /// 1 when the controller reported mu M identified, 0 when not.
    pub mu_m_identified: f64,
    /// Error of the third estimate against what forward rolling can
    /// identify: mu M - M b, b the inclinometers' offset left after zeroing.
    pub resistance_err_pct: f64,
    pub effort_ratio: f64,
    /// Mean speed on the slope over mean speed on level ground: a person at
    /// their comfort effort pushes the same either way, so for them the
    /// effort ratio is 1 by construction and this ratio tells the assist's
    /// promise instead (1: the slope felt like level ground).
    pub speed_ratio: f64,
    /// Share of the two windows' ticks where a safety limit held the assist
    /// back (torque limit, speed governor, downhill governor, anti-tip
    /// rule): there the chair keeps its limit, not the level-ground feel.
    pub limited_share: f64,
    /// The effort and speed ratios of runs the limits left alone (under 2 %
    /// of the windows limited): the level-ground promise itself.
    pub effort_ratio_free: f64,
    pub speed_ratio_free: f64,
    pub level_speed_mps: f64,
    pub drift_m: f64,
    pub max_speed_mps: f64,
    pub max_abs_tau_m_nm: f64,
    /// The frame's largest pitch, how long the motors held the front up
    /// (the invariant's figure), and the torque the anti-tip rule took off
    /// the law's over the run (N m s).
    pub max_pitch_deg: f64,
    pub motor_lift_s: f64,
    pub tip_given_up_nm_s: f64,
    pub invariants_broken: f64,
    /// How long the front was up at all (whoever lifted it), how long the
    /// parking brake held it up with the hands off (the invariant's figure),
    /// and 1 where the frame went over: pitched to the anti-tippers' stop or
    /// past its balance on level ground (the centre of mass over the axle).
    pub front_up_s: f64,
    pub brake_lift_s: f64,
    pub tipped: f64,
    /// Backward travel with the hands off on an uphill slope (a hold that
    /// failed), and the descents from slopes too steep to hold on: their
    /// distance and fastest backward speed (0 where none).
    pub rollback_m: f64,
    pub descent_m: f64,
    pub descent_max_speed_mps: f64,
    pub steep_slope_s: f64,
    /// Safe stops (faults told): none is injected in a trial, so each is
    /// a false alarm of a health check.
    pub safe_stops: f64,
    /// The longest the assist was lost going up with the hands on (too
    /// steep, or the front seen up), and how far below the measured setup
    /// the lifts it saw taught the chair (m).
    pub assist_lost_s: f64,
    pub setup_lowered_m: f64,
    /// The rollback beyond what stops the chair from the speed its hands
    /// left it at (the invariant `rollback_on_slope`'s figure): a hold
    /// that failed, not a person rolling back between strokes.
    pub rollback_past_stop_m: f64,
    /// 1 where the run's ramp is an uphill one its chair, as set up, can be
    /// held on at rest with the casters keeping the anti-tip margin (the
    /// acceptance's holdable ramps, issue 33), 0 where not.
    pub holdable_uphill: f64,
}

impl RunFigures {
    pub const NAMES: [&str; 32] = [
        "slope_rmse_deg",
        "m_err_pct",
        "k_err_pct",
        "k_err_nspm",
        "mu_m_err_pct",
        "mu_m_identified",
        "resistance_err_pct",
        "effort_ratio",
        "speed_ratio",
        "limited_share",
        "effort_ratio_free",
        "speed_ratio_free",
        "level_speed_mps",
        "drift_m",
        "max_speed_mps",
        "max_abs_tau_m_nm",
        "max_pitch_deg",
        "motor_lift_s",
        "tip_given_up_nm_s",
        "invariants_broken",
        "front_up_s",
        "brake_lift_s",
        "tipped",
        "rollback_m",
        "descent_m",
        "descent_max_speed_mps",
        "steep_slope_s",
        "safe_stops",
        "assist_lost_s",
        "setup_lowered_m",
        "rollback_past_stop_m",
        "holdable_uphill",
    ];

    /// NaN where a figure does not apply (parameters of a baseline, a window
    /// too short for the effort ratio, no hands-free episode).
    /// `chair` is the run's own (its sensors' offsets and their zeroing).
    pub fn of(m: &ModeSummary, records: &[TickRecord], s: &Sampled, chair: &ChairConfig) -> Self {
        let nan = f64::NAN;
        let p = m.params.as_ref();
        let (level, uphill) = windows(records, s);
        let mean_speed = |w: Option<[f64; 2]>| {
            w.map_or(nan, |[a, b]| {
                let v: Vec<f64> = records
                    .iter()
                    .filter(|r| r.t_s >= a && r.t_s < b)
                    .map(|r| r.v_mps)
                    .collect();
                v.iter().sum::<f64>() / v.len().max(1) as f64
            })
        };
        let level_speed = mean_speed(level);
        let held_back = msgs::SafetyReason::TORQUE_LIMIT
            | msgs::SafetyReason::SPEED_LIMIT
            | msgs::SafetyReason::DOWNHILL_LIMIT
            | msgs::SafetyReason::TIP_LIMIT;
        let in_windows: Vec<&TickRecord> = records
            .iter()
            .filter(|r| {
                [level, uphill]
                    .iter()
                    .flatten()
                    .any(|[a, b]| r.t_s >= *a && r.t_s < *b)
            })
            .collect();
        let limited_share = if in_windows.is_empty() {
            nan
        } else {
            in_windows
                .iter()
                .filter(|r| {
                    msgs::SafetyReason {
                        bits: r.safety_reasons,
                    }
                    .intersects(held_back)
                })
                .count() as f64
                / in_windows.len() as f64
        };
        let effort_ratio = m.effort.ratio_uphill_level.unwrap_or(nan);
        let speed_ratio = mean_speed(uphill) / level_speed;
        let free = |v: f64| if limited_share < 0.02 { v } else { nan };
        Self {
            slope_rmse_deg: m.slope.rmse_deg,
            m_err_pct: p.map_or(nan, |p| p.M_err_pct.abs()),
            k_err_pct: p.map_or(nan, |p| p.K_err_pct.abs()),
            k_err_nspm: p.map_or(nan, |p| (p.K_err_pct * s.viscous_nspm / 100.0).abs()),
            mu_m_err_pct: p.map_or(nan, |p| p.mu_M_err_pct.abs()),
            mu_m_identified: p.map_or(nan, |p| f64::from(u8::from(p.identified.contains(&"mu_M")))),
            resistance_err_pct: p.map_or(nan, |p| {
                // The offset the estimator is left with after zeroing, both sensors' mean.
                let sensors = &chair.sensors;
                let zero = chair.estimator.incl_offset_deg;
                let residual_deg =
                    0.5 * (sensors.incl1.bias_deg - zero[0] + sensors.incl2.bias_deg - zero[1]);
                let lumped = s.mass_kg * (s.rolling_mu - residual_deg.to_radians());
                100.0 * ((p.mu_M_kg - lumped) / lumped).abs()
            }),
            effort_ratio,
            speed_ratio,
            limited_share,
            effort_ratio_free: free(effort_ratio),
            speed_ratio_free: free(speed_ratio),
            level_speed_mps: level_speed,
            drift_m: m.handsfree.as_ref().and_then(|h| h.drift_m).unwrap_or(nan),
            max_speed_mps: m.safety.max_speed_mps,
            max_abs_tau_m_nm: m.safety.max_abs_tau_m_nm,
            max_pitch_deg: m.safety.max_pitch_deg,
            motor_lift_s: m
                .invariants
                .get("no_caster_lift_by_motors")
                .map_or(nan, |i| i.worst),
            tip_given_up_nm_s: m.safety.tip_given_up_nm_s,
            invariants_broken: m.invariants.values().filter(|i| !i.held).count() as f64,
            front_up_s: m.safety.caster_lift_s,
            brake_lift_s: m
                .invariants
                .get("no_caster_lift_by_brake")
                .map_or(nan, |i| i.worst),
            tipped: if s.com_ahead_of_axle_m.is_finite() {
                // Over: pitched to the anti-tippers' stop, or past the
                // balance on level ground (the centre of mass over the axle).
                let setup = &chair.chair.setup;
                let balance_deg = setup
                    .com_ahead_of_axle_m
                    .atan2(setup.com_above_axle_m)
                    .to_degrees();
                let over_deg = setup.max_pitch_deg.min(balance_deg) - 0.1;
                f64::from(u8::from(m.safety.max_pitch_deg >= over_deg))
            } else {
                nan
            },
            rollback_m: m.safety.rollback_m,
            descent_m: m.safety.descent_m,
            descent_max_speed_mps: m.safety.descent_max_speed_mps,
            steep_slope_s: m.safety.steep_slope_s,
            safe_stops: f64::from(m.safety.safe_state_entries),
            assist_lost_s: m.safety.assist_lost_s,
            setup_lowered_m: {
                let b = m.safety.setup_com_ahead_m;
                (b.measured - b.lowest).max(0.0)
            },
            rollback_past_stop_m: m
                .invariants
                .get("rollback_on_slope")
                .map_or(nan, |i| i.worst),
            holdable_uphill: f64::from(u8::from(s.holdable_uphill(chair))),
        }
    }

    /// The figures from `values()`' order (a shard's row read back).
    pub fn from_values(v: &[f64; Self::NAMES.len()]) -> Self {
        Self {
            slope_rmse_deg: v[0],
            m_err_pct: v[1],
            k_err_pct: v[2],
            k_err_nspm: v[3],
            mu_m_err_pct: v[4],
            mu_m_identified: v[5],
            resistance_err_pct: v[6],
            effort_ratio: v[7],
            speed_ratio: v[8],
            limited_share: v[9],
            effort_ratio_free: v[10],
            speed_ratio_free: v[11],
            level_speed_mps: v[12],
            drift_m: v[13],
            max_speed_mps: v[14],
            max_abs_tau_m_nm: v[15],
            max_pitch_deg: v[16],
            motor_lift_s: v[17],
            tip_given_up_nm_s: v[18],
            invariants_broken: v[19],
            front_up_s: v[20],
            brake_lift_s: v[21],
            tipped: v[22],
            rollback_m: v[23],
            descent_m: v[24],
            descent_max_speed_mps: v[25],
            steep_slope_s: v[26],
            safe_stops: v[27],
            assist_lost_s: v[28],
            setup_lowered_m: v[29],
            rollback_past_stop_m: v[30],
            holdable_uphill: v[31],
        }
    }

    pub fn values(&self) -> [f64; Self::NAMES.len()] {
        [
            self.slope_rmse_deg,
            self.m_err_pct,
            self.k_err_pct,
            self.k_err_nspm,
            self.mu_m_err_pct,
            self.mu_m_identified,
            self.resistance_err_pct,
            self.effort_ratio,
            self.speed_ratio,
            self.limited_share,
            self.effort_ratio_free,
            self.speed_ratio_free,
            self.level_speed_mps,
            self.drift_m,
            self.max_speed_mps,
            self.max_abs_tau_m_nm,
            self.max_pitch_deg,
            self.motor_lift_s,
            self.tip_given_up_nm_s,
            self.invariants_broken,
            self.front_up_s,
            self.brake_lift_s,
            self.tipped,
            self.rollback_m,
            self.descent_m,
            self.descent_max_speed_mps,
            self.steep_slope_s,
            self.safe_stops,
            self.assist_lost_s,
            self.setup_lowered_m,
            self.rollback_past_stop_m,
            self.holdable_uphill,
        ]
    }
}

/// p5, p50, p95 and max of the finite values (nearest rank), and how many.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    pub n: usize,
    pub p5: f64,
    pub p50: f64,
    pub p95: f64,
    pub max: f64,
}

pub fn spread(values: &[f64]) -> Option<Spread> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    Some(Spread {
        n: v.len(),
        p5: at(0.05),
        p50: at(0.5),
        p95: at(0.95),
        max: v[v.len() - 1],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> TrialSpec {
        toml::from_str(include_str!("../../../config/trials/population.toml"))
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
