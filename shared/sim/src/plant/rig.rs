//! The paper's identification rigs, for a chair clamped on a test bench: the
//! bench moves the chair, not its wheels, so motor and rim torque do nothing.
//!
//! - rotary: a PRBS slope (degrees), no acceleration: identifies `G_theta`;
//! - translational: a PRBS acceleration (m/s^2) on level ground: identifies
//!   `G_A`. A free PRBS acceleration would let the speed wander off, so the
//!   bench centres the chair with a weak spring and damper (1 rad/s, critical):
//!   the input is the acceleration the bench applies, recorded as the truth.
//!
//! Each value is held over a control period, as the identification's
//! zero-order hold assumes.

use crate::prbs::Prbs;
use serde::{Deserialize, Serialize};

/// The paper's identification experiments: the chair clamped on a bench that
/// tilts it (rotary) or moves it (translational) with a PRBS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigParams {
    pub kind: RigKind,
    /// Degrees of slope (rotary) or m/s^2 (translational).
    pub amplitude: f64,
    /// PRBS order (period `2^order - 1` bits).
    #[serde(default = "RigParams::default_order")]
    pub order: u32,
    /// Control periods each bit is held.
    #[serde(default = "RigParams::default_hold")]
    pub hold: usize,
    /// The PRBS starts here (the sensors settle at rest before).
    #[serde(default = "RigParams::default_start_s")]
    pub start_s: f64,
}

impl RigParams {
    fn default_order() -> u32 {
        12
    }
    fn default_hold() -> usize {
        4
    }
    fn default_start_s() -> f64 {
        1.0
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RigKind {
    /// Slope input, zero acceleration (`G_theta`).
    Rotary,
    /// Acceleration input, zero slope (`G_A`).
    Translational,
}

/// Natural frequency of the translational bench's centring (rad/s).
const CENTRING_RAD_S: f64 = 1.0;

#[derive(Debug, Clone)]
pub struct Rig {
    kind: RigKind,
    prbs: Prbs,
    start_s: f64,
}

/// What the rig imposes over one period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigMotion {
    pub slope_rad: f64,
    pub a_mps2: f64,
}

impl Rig {
    pub fn new(p: &RigParams) -> Result<Self, String> {
        let amplitude = match p.kind {
            RigKind::Rotary => p.amplitude.to_radians(),
            RigKind::Translational => p.amplitude,
        };
        Ok(Self {
            kind: p.kind,
            prbs: Prbs::new(p.order, amplitude, p.hold)?,
            start_s: p.start_s,
        })
    }

    /// The motion over the period starting at `t_s`, the chair at `x_m`
    /// moving at `v_mps` (the translational bench's centring).
    pub fn motion(&mut self, t_s: f64, x_m: f64, v_mps: f64) -> RigMotion {
        // Half a period of tolerance: t_s is a multiple of the period.
        let u = if t_s + 1e-9 >= self.start_s {
            self.prbs.next_sample()
        } else {
            0.0
        };
        match self.kind {
            RigKind::Rotary => RigMotion {
                slope_rad: u,
                a_mps2: 0.0,
            },
            RigKind::Translational => {
                let w = CENTRING_RAD_S;
                RigMotion {
                    slope_rad: 0.0,
                    a_mps2: u - 2.0 * w * v_mps - w * w * x_m,
                }
            }
        }
    }
}
