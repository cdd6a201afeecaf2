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
}

/// Who pushes the rims.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum UserParams {
    /// Periodic push strokes with a contact phase, amplitude regulated towards a target speed.
    Strokes(StrokeUserParams),
    /// A recorded push-rim torque profile, `time_s,left_nm,right_nm` per row.
    Csv {
        path: String,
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
    pub strokes: crate::effort::Selection,
}

impl Default for EvaluationParams {
    fn default() -> Self {
        Self {
            from_s: 1.0,
            settle_band_deg: 0.2,
            level_window_s: None,
            uphill_window_s: None,
            strokes: crate::effort::Selection::default(),
        }
    }
}
