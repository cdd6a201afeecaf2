//! A scenario: the road, the user, how long, which control modes, what to evaluate.

pub use crate::plant::{RigKind, RigParams, RoadParams};
use onboard::params::ControlModeParam;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub duration_s: f64,
    /// Seed of every random source of the run (sensor noise).
    pub seed: u64,
    /// Control modes to run; the first is the primary one (top-level summary, `ticks.csv`).
    pub modes: Vec<ControlModeParam>,
    pub road: RoadParams,
    pub user: UserParams,
    #[serde(default)]
    pub evaluation: EvaluationParams,
    /// An identification bench instead of a road (`[rig]`): the paper's
    /// rotary or translational experiment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig: Option<RigParams>,
    /// Faults injected during the run (`[[faults]]`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<crate::faults::FaultSpec>,
    /// How far the wheels' real rolling radius (tyre pressure, wear) is from
    /// chair.toml's nominal `chair.wheel_radius_m`, in percent; the chair's
    /// software keeps computing with the nominal one.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub wheel_radius_error_pct: f64,
    /// The frame pitches about the rear axle when the casters unload
    /// (`[tip]`: the configured setup, or key by key a real one that
    /// differs); without it the casters never lift.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip: Option<crate::plant::TipSpec>,
}

/// Who pushes the rims.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum UserParams {
    /// Periodic push strokes with a contact phase, amplitude regulated towards
    /// a target speed (the paper's scenarios).
    Strokes(StrokeUserParams),
    /// A person propelling the chair with published push-rim parameters.
    Propulsion(PropulsionUserParams),
    /// A recorded push-rim torque profile, `time_s,left_nm,right_nm` per row.
    Csv {
        path: String,
        /// Filled in by the loader; not written in the scenario file.
        #[serde(skip)]
        profile: TorqueProfile,
    },
    /// A real person's SmartWheel recording (`sim::pushrim`): the
    /// instrumented wheel's propulsive moment Mz on both rims.
    Smartwheel {
        path: String,
        /// Begin this far into the recording.
        #[serde(default, skip_serializing_if = "is_zero")]
        from_s: f64,
        /// Filled in by the loader; not written in the scenario file.
        #[serde(skip)]
        profile: TorqueProfile,
    },
    /// Nobody pushes.
    None,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StrokeUserParams {
    pub stroke_hz: f64,
    /// Fraction of each stroke period with the hands on the rims.
    pub contact_fraction: f64,
    pub target_speed_mps: f64,
    /// Peak torque of both hands together in the first stroke.
    pub initial_peak_nm: f64,
    pub max_peak_nm: f64,
    /// Change of peak torque per stroke per m/s of speed shortfall.
    pub regulation_nm_per_mps: f64,
    /// Left rim gets (1 + bias), right rim (1 - bias) of the torque.
    #[serde(default)]
    pub steer_bias: f64,
    /// Time of the first stroke.
    #[serde(default)]
    pub start_s: f64,
    /// `[from_s, to_s]` intervals with the hands off the rims.
    #[serde(default)]
    pub hands_free: Vec<[f64; 2]>,
}

impl UserParams {
    /// The intervals the user has the hands off the rims on purpose.
    pub fn hands_free(&self) -> &[[f64; 2]] {
        match self {
            Self::Strokes(u) => &u.hands_free,
            Self::Propulsion(u) => &u.hands_free,
            Self::Csv { .. } | Self::Smartwheel { .. } | Self::None => &[],
        }
    }

    /// A recorded profile's file (relative to the scenario) and the profile.
    pub fn recorded(&self) -> Option<(&str, &TorqueProfile)> {
        match self {
            Self::Csv { path, profile } | Self::Smartwheel { path, profile, .. } => {
                Some((path, profile))
            }
            _ => None,
        }
    }

    fn recorded_mut(&mut self) -> Option<(&mut String, &mut TorqueProfile)> {
        match self {
            Self::Csv { path, profile } | Self::Smartwheel { path, profile, .. } => {
                Some((path, profile))
            }
            _ => None,
        }
    }

    /// The recorded file's path, to be made absolute by the caller.
    pub fn recorded_path_mut(&mut self) -> Option<&mut String> {
        self.recorded_mut().map(|(p, _)| p)
    }

    /// Set the loaded profile (the loader's).
    pub fn set_profile(&mut self, loaded: TorqueProfile) {
        if let Some((_, p)) = self.recorded_mut() {
            *p = loaded;
        }
    }

    /// How much harder the left hand pushes than the right (0: evenly).
    pub fn steer_bias(&self) -> f64 {
        match self {
            Self::Strokes(u) => u.steer_bias,
            Self::Propulsion(u) => u.asymmetry,
            Self::Csv { .. } | Self::Smartwheel { .. } | Self::None => 0.0,
        }
    }
}

/// A person propelling the chair by the push rims (`sim::user::propulsion`):
/// sources and assumptions in docs/USERS.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PropulsionUserParams {
    /// Push frequency (pushes per second, both hands together).
    pub cadence_hz: f64,
    /// Fraction of each push cycle with the hands on the rims.
    pub contact_fraction: f64,
    /// The speed the person settles at on level ground.
    pub target_speed_mps: f64,
    /// The largest torque one hand can put on its rim at rest (maximal effort).
    pub strength_nm: f64,
    /// The largest share of `strength_nm` the person gives to keep the speed
    /// (they do not push at their limit to cruise).
    #[serde(default = "defaults::comfort_effort")]
    pub comfort_effort: f64,
    /// Share of `strength_nm` in the first push.
    #[serde(default = "defaults::initial_effort")]
    pub initial_effort: f64,
    /// Change of effort per push per unit of relative speed shortfall.
    #[serde(default = "defaults::regulation_gain")]
    pub regulation_gain: f64,
    /// Time constant of the person's perception of speed.
    #[serde(default = "defaults::reaction_s")]
    pub reaction_s: f64,
    /// Rim speed at which a hand can no longer add torque.
    #[serde(default = "defaults::max_hand_speed_mps")]
    pub max_hand_speed_mps: f64,
    /// Left hand pushes (1 + asymmetry), right (1 - asymmetry) of the effort.
    #[serde(default)]
    pub asymmetry: f64,
    /// The person keeps the heading they started with: each push shifts the
    /// balance of the hands by this much per radian of heading error (plus
    /// `heading_lead_s` of its rate), against the asymmetry. 0: never steers.
    #[serde(default = "defaults::heading_gain_per_rad")]
    pub heading_gain_per_rad: f64,
    #[serde(default = "defaults::heading_lead_s")]
    pub heading_lead_s: f64,
    /// Above the target speed by more than this, the hands brake on the rims.
    #[serde(default = "defaults::brake_margin_mps")]
    pub brake_margin_mps: f64,
    /// Braking torque per hand per m/s beyond the margin (bounded by strength).
    #[serde(default = "defaults::brake_gain_nm_per_mps")]
    pub brake_gain_nm_per_mps: f64,
    /// Time of the first push.
    #[serde(default)]
    pub start_s: f64,
    /// `[from_s, to_s]` intervals with the hands off the rims.
    #[serde(default)]
    pub hands_free: Vec<[f64; 2]>,
}

/// Values marked as assumptions in docs/USERS.md.
mod defaults {
    pub fn comfort_effort() -> f64 {
        0.5
    }
    pub fn initial_effort() -> f64 {
        0.3
    }
    pub fn regulation_gain() -> f64 {
        0.3
    }
    pub fn reaction_s() -> f64 {
        0.25
    }
    pub fn max_hand_speed_mps() -> f64 {
        3.5
    }
    pub fn brake_margin_mps() -> f64 {
        0.3
    }
    pub fn brake_gain_nm_per_mps() -> f64 {
        30.0
    }
    pub fn heading_gain_per_rad() -> f64 {
        2.0
    }
    pub fn heading_lead_s() -> f64 {
        0.5
    }
}

/// Push-rim torque samples, linearly interpolated.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TorqueProfile {
    pub time_s: Vec<f64>,
    pub left_nm: Vec<f64>,
    pub right_nm: Vec<f64>,
}

/// What the evaluation measures and over which windows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvaluationParams {
    /// Slope and acceleration errors are taken from this time on.
    pub from_s: f64,
    /// Band for `slope.settle_s`.
    pub settle_band_deg: f64,
    /// Window of level-ground strokes for the effort comparison.
    #[serde(default)]
    pub level_window_s: Option<[f64; 2]>,
    /// Window of uphill strokes for the effort comparison.
    #[serde(default)]
    pub uphill_window_s: Option<[f64; 2]>,
    /// Strokes that count in each effort window (the paper's: skip 1, keep 4).
    #[serde(default)]
    pub strokes: Selection,
}

impl Default for EvaluationParams {
    fn default() -> Self {
        Self {
            from_s: 1.0,
            settle_band_deg: 0.2,
            level_window_s: None,
            uphill_window_s: None,
            strokes: Selection::default(),
        }
    }
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Which strokes of a condition count.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Selection {
    /// Strokes dropped at the start of the condition.
    pub skip: usize,
    /// Strokes kept after those.
    pub keep: usize,
}

impl Default for Selection {
    /// The paper's: the first stroke dropped, the next four kept.
    fn default() -> Self {
        Self { skip: 1, keep: 4 }
    }
}

impl Selection {
    /// The strokes that count, in order.
    pub fn apply<T: Copy>(&self, all: &[T]) -> Vec<T> {
        all.iter()
            .skip(self.skip)
            .take(self.keep)
            .copied()
            .collect()
    }
}
