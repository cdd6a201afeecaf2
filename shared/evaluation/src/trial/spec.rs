//! What a trial file says: its distributions of users, chairs and roads,
//! and their checks (each distribution's own, then every run it can draw,
//! by the scenario's and the configuration's ranges).

use super::{Sampled, drawn};
use chair_config::{ChairConfig, ConfigError};
use onboard::params::ControlModeParam;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use sim::load::validate_scenario;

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

pub(super) fn no_error() -> Dist {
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

/// The inclinometers zeroed at installation (`sim::calibration`): still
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
                sim::load::held_in_memory(&c, &s.scenario(self))?;
            }
            Ok(())
        })
    }
}
