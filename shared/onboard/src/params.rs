//! Parameters of every block, as read from `config/chair.toml`. Units are in
//! the field names; angles in config are in degrees where a person writes them
//! (`_deg`) and converted once, here.

use crate::lti::TfSpec;
use serde::{Deserialize, Serialize};

/// What the chair's own algorithms read of `chair.toml` (the deployment
/// settings beside them are `chair_config::ChairConfig`'s).
#[derive(Debug, Clone, Copy)]
pub struct OnboardParams<'a> {
    /// Control rate (SYNC rate of the CAN bus).
    pub rate_hz: f64,
    pub chair: &'a ChairParams,
    pub sensors: &'a SensorParams,
    pub estimator: &'a EstimatorParams,
    pub control: &'a ControlParams,
    pub safety: &'a SafetyParams,
    pub driver: &'a DriverParams,
}

impl OnboardParams<'_> {
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }
}

/// Table I plus the geometry the paper leaves implicit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChairParams {
    /// M: total mass of user and chair.
    pub mass_kg: f64,
    /// K: viscous coefficient.
    pub viscous_nspm: f64,
    /// mu: rolling-friction coefficient.
    pub rolling_mu: f64,
    /// R: rear-wheel radius.
    pub wheel_radius_m: f64,
    /// Distance between the two rear wheels.
    pub track_width_m: f64,
    /// Yaw inertia of chair and user about the vertical axis.
    pub yaw_inertia_kgm2: f64,
    /// Viscous yaw friction (tyre scrub).
    pub yaw_damping_nms: f64,
    pub gravity_mps2: f64,
    /// Largest torque (both wheels together) the parking brake holds.
    pub brake_torque_nm: f64,
    /// Integration steps of the plant per control period.
    pub substeps: u32,
    /// Where the fitting puts the centre of mass of chair and user.
    pub setup: SetupParams,
}

/// The chair's setup as fitted to its user (issue 17): where the centre of
/// mass of chair and user sits against the rear axle, which sets how much
/// torque on the wheels lifts the front casters (ISO 7176-1 measures the
/// resulting static stability). The anti-tip rule reads it; the simulated
/// chair pitches by it unless a scenario's `[tip]` says the real setup differs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetupParams {
    /// d: ahead of the rear axle (an active setup: a few centimetres).
    pub com_ahead_of_axle_m: f64,
    /// h: above the rear axle.
    pub com_above_axle_m: f64,
    /// L: from the rear axle to the casters' contact.
    pub caster_base_m: f64,
    /// Chair and user about the rear axle.
    pub pitch_inertia_kgm2: f64,
    /// Where the anti-tippers (or the ground) stop the pitch.
    pub max_pitch_deg: f64,
    /// The front casters' radius: how they roll over a lip or a crease.
    #[serde(default = "SetupParams::default_caster_radius_m")]
    pub caster_radius_m: f64,
}

impl SetupParams {
    /// A 6 inch caster (assumption: manual chairs ride on 3-8 inch ones).
    pub fn default_caster_radius_m() -> f64 {
        0.076
    }

    /// The rear static tip angle with the wheels held: the slope on which the
    /// centre of mass stands over the wheels' contact, `tan = d / (h + R)`.
    pub fn static_tip_deg(&self, wheel_radius_m: f64) -> f64 {
        (self.com_ahead_of_axle_m / (self.com_above_axle_m + wheel_radius_m))
            .atan()
            .to_degrees()
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorParams {
    pub torque: TorqueSensorParams,
    pub encoder: EncoderParams,
    pub incl1: InclinometerParams,
    pub incl2: InclinometerParams,
}

impl SensorParams {
    /// The same sensors without noise, bias or quantisation: what a test of
    /// one block wants, so that it sees the block's own behaviour.
    pub fn ideal(&self) -> Self {
        let ideal_incl = |p: &InclinometerParams| InclinometerParams {
            noise_deg: 0.0,
            bias_deg: 0.0,
            resolution_deg: 0.0,
            ..p.clone()
        };
        Self {
            torque: TorqueSensorParams {
                noise_nm: 0.0,
                bias_nm: 0.0,
                resolution_nm: 0.0,
                ..self.torque
            },
            encoder: self.encoder.clone(),
            incl1: ideal_incl(&self.incl1),
            incl2: ideal_incl(&self.incl2),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorqueSensorParams {
    pub noise_nm: f64,
    pub bias_nm: f64,
    /// Quantisation step.
    pub resolution_nm: f64,
    /// Largest magnitude the sensor reports (it saturates beyond).
    pub range_nm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderParams {
    pub counts_per_rev: u32,
}

impl EncoderParams {
    /// How far the chair rolls per count on wheels of `wheel_radius_m`.
    pub fn metres_per_count(&self, wheel_radius_m: f64) -> f64 {
        std::f64::consts::TAU * wheel_radius_m / f64::from(self.counts_per_rev.max(1))
    }
}

/// One inclinometer: `y = G_th(s) th + G_A(s) x''` plus noise, bias and quantisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InclinometerParams {
    /// Model name, for reports.
    pub model: String,
    /// Transfer function from slope (rad) to output (rad).
    pub g_theta: TfSpec,
    /// Transfer function from acceleration (m/s^2) to output (rad).
    pub g_accel: TfSpec,
    /// True when `g_accel` is assumed rather than identified (the paper's copy lacks it).
    pub g_accel_assumed: bool,
    pub noise_deg: f64,
    pub bias_deg: f64,
    pub resolution_deg: f64,
    pub range_deg: f64,
}

/// How the acceleration input `u2` of eq. (5) is obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum EstimatorMode {
    /// Wheel-encoder acceleration, time-aligned with the inclinometer (default).
    #[default]
    Encoder,
    /// The paper's coupled eqs. (5)+(6) with two inclinometers.
    TwoSensor,
    /// No acceleration compensation.
    Raw,
    /// Kalman-filter baseline with a static sensor model.
    Kalman,
}

impl EstimatorMode {
    pub const ALL: [Self; 4] = [Self::Encoder, Self::TwoSensor, Self::Raw, Self::Kalman];
    pub fn name(self) -> &'static str {
        match self {
            Self::Encoder => "encoder",
            Self::TwoSensor => "two-sensor",
            Self::Raw => "raw",
            Self::Kalman => "kalman",
        }
    }
}

/// A second-order low-pass `w^2 / (s^2 + 2 zeta w s + w^2)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LowPassParams {
    pub omega_radps: f64,
    pub zeta: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorParams {
    pub mode: EstimatorMode,
    /// F_theta of eq. (5).
    pub filter_theta: LowPassParams,
    /// F_A of eq. (6) (two-sensor mode).
    pub filter_accel: LowPassParams,
    /// Redundancy check: compensated slopes of the two inclinometers may differ by this much...
    pub disagree_deg: f64,
    /// ...for at most this long before the fault is raised.
    pub disagree_s: f64,
    /// Largest condition number of the two-sensor pair accepted by validation.
    pub two_sensor_max_condition: f64,
    /// Time after start during which the estimate is flagged as warming up.
    pub warmup_s: f64,
    /// A torque or inclinometer reading that stays bit-identical this long is
    /// stuck (assumes each sensor's noise exceeds its resolution step).
    pub stuck_s: f64,
    /// Fastest a wheel rim can move; an encoder step beyond it is implausible.
    pub max_wheel_speed_mps: f64,
    /// Fastest an inclinometer's reading can change (its own dynamics with
    /// any real slope and acceleration); a step beyond it is implausible.
    pub incl_max_rate_dps: f64,
    /// Each inclinometer's offset, subtracted from its readings: found by
    /// zeroing on the chair (`estimator::calibration`, reversal on any floor).
    pub incl_offset_deg: [f64; 2],
    pub wheel_scale: WheelScaleParams,
    pub pitch: PitchParams,
    pub motion: MotionFilterParams,
    pub kalman: SlopeKalmanParams,
}

/// The wheels' real radius learnt from the inclinometers (`estimator::WheelScale`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheelScaleParams {
    /// Below this the road's slope changes; above it, the pushes.
    pub highpass_hz: f64,
    /// Memory of the least squares (s).
    pub memory_s: f64,
    /// The radius may be off the nominal by at most this much (0: never learnt).
    pub max_error_pct: f64,
    /// RMS of the high-passed compensation needed before it is learnt.
    pub min_excitation_deg: f64,
}

/// A lifted front told from a change of road (`estimator::RoadPitch`): the
/// road's slope changes only as the chair travels, the frame's pitch also
/// at rest.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PitchParams {
    /// Fastest the road's slope changes along the path.
    pub road_curvature_deg_per_m: f64,
    /// Steepest slope the chair turns on: turning, the slope ahead changes
    /// by up to its tangent per radian of heading, without travelling.
    pub turn_slope_deg: f64,
    /// Fastest the slope estimate itself moves with the chair at rest.
    pub drift_dps: f64,
    /// More pitch than the road explains: the front is lifted.
    pub lift_deg: f64,
    /// A lift seen longer than this is taken for road after all.
    pub lift_max_s: f64,
    /// The steepest grade break the chair is rated to meet (a crease): its
    /// casters roll onto it first and the frame turns by it over the
    /// wheelbase, so past a lift the hands cannot explain the road follows
    /// at up to this over `chair.setup.caster_base_m` per metre.
    #[serde(default = "PitchParams::default_max_break_deg")]
    pub max_break_deg: f64,
}

impl PitchParams {
    fn default_max_break_deg() -> f64 {
        15.0
    }
}

/// Constant-acceleration Kalman filter on the encoder position (speed, acceleration).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionFilterParams {
    /// Spectral density of the jerk driving the model ((m/s^3)^2 s).
    pub jerk_psd: f64,
}

/// Kalman-filter slope baseline: states [x, v, a, th], static inclinometer model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlopeKalmanParams {
    pub jerk_psd: f64,
    /// Spectral density of the slope random walk (rad^2/s).
    pub slope_psd: f64,
    /// Measurement noise of the inclinometer as the filter assumes it.
    pub incl_noise_deg: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ControlModeParam {
    None,
    Proportional,
    #[default]
    Adaptive,
}

impl ControlModeParam {
    pub fn to_msg(self) -> msgs::ControlMode {
        match self {
            Self::None => msgs::ControlMode::None,
            Self::Proportional => msgs::ControlMode::Proportional,
            Self::Adaptive => msgs::ControlMode::Adaptive,
        }
    }
    pub fn name(self) -> &'static str {
        self.to_msg().name()
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlParams {
    pub mode: ControlModeParam,
    /// How phi_hat adapts (adaptive mode).
    pub law: AdaptationLaw,
    /// K_P of eq. (7) (N m per m of tracking error).
    pub k_p: f64,
    /// K_D of eq. (7) (N m per m/s).
    pub k_d: f64,
    /// lambda of eq. (8) (1/s).
    pub lambda: f64,
    /// Diagonal of Gamma, eq. (8), for [M, K, mu M].
    pub gamma: [f64; 3],
    /// Initial parameter estimates [M kg, K N s/m, mu M kg].
    pub phi_hat_0: [f64; 3],
    /// Projection bounds of the estimates.
    pub phi_min: [f64; 3],
    pub phi_max: [f64; 3],
    /// Speed below which the rolling-friction regressor fades to zero (smooth sign).
    pub friction_sign_speed_mps: f64,
    /// Proportional baseline: tau_M = gain * tau_H per wheel.
    pub proportional_gain: f64,
    pub reference: ReferenceParams,
    pub yaw: YawControlParams,
    pub identifier: IdentifierParams,
}

/// The adaptation law of phi_hat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum AdaptationLaw {
    /// The paper's eq. (8): gradient on the tracking error S.
    Gradient,
    /// Eq. (8) plus the least-squares identifier's correction on the same
    /// estimates (composite adaptation).
    Composite,
    /// The least-squares identifier alone (certainty equivalence).
    #[default]
    LeastSquares,
}

impl AdaptationLaw {
    pub fn name(self) -> &'static str {
        match self {
            Self::Gradient => "gradient",
            Self::Composite => "composite",
            Self::LeastSquares => "least-squares",
        }
    }
}

/// The least-squares identifier of eq. (2) (`control::Identifier`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentifierParams {
    /// Eq. (2) is integrated over windows this long (s)...
    pub window_s: f64,
    /// ...and averaged over this long (the speeds are mean speeds over it).
    pub average_s: f64,
    /// Memory of the exponential forgetting (s).
    pub memory_s: f64,
    /// Learn only while the chair rolls faster than this (no stiction).
    pub min_speed_mps: f64,
    /// Learn only from windows over which the slope estimate changed less
    /// than this (on a transition the estimate lags the road).
    pub max_slope_change_deg: f64,
    /// Assumed standard deviation of the force balance's residual (N).
    pub force_noise_n: f64,
    /// Standard deviation of the initial estimates [M kg, K N s/m, mu M kg].
    pub prior_sd: [f64; 3],
    /// A parameter is identified once its standard deviation is within this
    /// fraction of its value.
    pub identified_rel_sd: f64,
    /// mu M is told from an inclinometer offset once the augmented
    /// information matrix's condition number is below this.
    pub max_condition: f64,
}

/// The level-ground chair the user should feel: a chair of the user's own
/// mass (`chair.mass_kg`, chair and user as weighed at the fitting) with the
/// resistance of the assist level a clinician chose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceParams {
    /// The assist level: one of `levels`.
    pub level: String,
    /// Each assist level's reference chair.
    pub levels: std::collections::BTreeMap<String, ReferenceChair>,
    pub yaw_inertia_kgm2: f64,
    pub yaw_damping_nms: f64,
}

/// What an assist level's reference chair resists with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceChair {
    pub viscous_nspm: f64,
    pub rolling_mu: f64,
}

/// The reference chair as the controller renders it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceDynamics {
    pub mass_kg: f64,
    pub viscous_nspm: f64,
    pub rolling_mu: f64,
    pub yaw_inertia_kgm2: f64,
    pub yaw_damping_nms: f64,
}

impl ReferenceParams {
    /// The chosen level's chair at `mass_kg` (validation makes sure the
    /// level exists; a missing one renders nothing to resist: never shipped).
    pub fn dynamics(&self, mass_kg: f64) -> ReferenceDynamics {
        let chair = self
            .levels
            .get(&self.level)
            .copied()
            .unwrap_or(ReferenceChair {
                viscous_nspm: 0.0,
                rolling_mu: 0.0,
            });
        ReferenceDynamics {
            mass_kg,
            viscous_nspm: chair.viscous_nspm,
            rolling_mu: chair.rolling_mu,
            yaw_inertia_kgm2: self.yaw_inertia_kgm2,
            yaw_damping_nms: self.yaw_damping_nms,
        }
    }

    /// Distance the reference chair coasts from `v0_mps` with the hands off
    /// on level ground until it stops (`gravity` the chair's).
    pub fn coast_m(d: &ReferenceDynamics, v0_mps: f64, gravity: f64) -> f64 {
        let v0 = v0_mps.max(0.0);
        let b = d.rolling_mu * gravity;
        let c = d.viscous_nspm / d.mass_kg;
        if c <= 1e-12 {
            return if b > 0.0 {
                v0 * v0 / (2.0 * b)
            } else {
                f64::INFINITY
            };
        }
        if b <= 0.0 {
            return v0 / c;
        }
        // v' = -c v - b: stops at t* = ln(1 + c v0 / b) / c, having rolled v0/c - (b/c) t*.
        let t_stop = (1.0 + c * v0 / b).ln() / c;
        v0 / c - b / c * t_stop
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct YawControlParams {
    /// N m per rad of heading error.
    pub k_p: f64,
    /// N m per rad/s of yaw-rate error.
    pub k_d: f64,
}

/// The motor driver's own protection, independent of the software.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverParams {
    /// No complete command for this long: zero torque and brake.
    pub watchdog_s: f64,
    /// The driver never applies more than this per wheel.
    pub torque_max_nm: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyParams {
    /// Largest motor torque per wheel.
    pub motor_torque_max_nm: f64,
    /// Speed limit (6 km/h).
    pub speed_max_mps: f64,
    /// Speed above which the governor starts to brake.
    pub speed_soft_mps: f64,
    /// Lower soft limit when going downhill.
    pub downhill_speed_soft_mps: f64,
    /// Slope beyond which "downhill" applies.
    pub downhill_slope_deg: f64,
    /// Deceleration the governor asks for per m/s over the soft limit (1/s).
    pub governor_gain_per_s: f64,
    /// Total push-rim torque above which the hands are on the rims...
    pub hands_on_nm: f64,
    /// ...and below which they are off (hysteresis).
    pub hands_off_nm: f64,
    /// Slope beyond which hill hold is armed.
    pub hold_slope_deg: f64,
    /// Speed below which the chair counts as still.
    pub still_speed_mps: f64,
    /// Hill hold brakes after the chair is still, hands off, this long.
    pub hold_after_s: f64,
    /// Backward speed on an uphill slope, hands off, that counts as rolling back.
    pub rollback_speed_mps: f64,
    /// Hands off, moving downhill, with the motors asked for more braking
    /// than they have for this long: the slope is beyond what they can hold,
    /// and the brake closes (the chair would otherwise run away).
    pub runaway_after_s: f64,
    /// In the safe state the brake closes below this speed (or on a slope).
    pub safe_brake_speed_mps: f64,
    /// An estimate may be reused for this many ticks (degraded) before the
    /// missing estimates put the chair in the safe state.
    pub estimate_max_age_ticks: u32,
    /// Fraction of `motor_torque_max_nm` allowed in the degraded state.
    pub degraded_torque_fraction: f64,
    /// Judge the push-rim torque against the chair's motion by eq. (2)
    /// (`control::safety::rim_motion`): off only for a chair whose mass and
    /// resistance are not known (its model's error is then unbounded).
    pub rim_motion_check: bool,
    pub anti_tip: AntiTipParams,
}

/// The anti-tip rule (issue 17): the motors never make the front casters'
/// predicted load (by the chair's setup, `chair.setup`) fall below a margin,
/// and give nothing forward while the estimator sees the front lifted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AntiTipParams {
    pub enabled: bool,
    /// Load the casters keep at least (N).
    pub caster_margin_n: f64,
    /// After the hands alone lifted the front (by the prediction), the
    /// motors give nothing forward for this long: the frame's time to land.
    pub land_s: f64,
    /// The motors stopping a chair rolling back, or braking its descent
    /// from a slope too steep to hold it on: up to half this speed they
    /// keep `caster_margin_n` on the casters; by this speed, down to
    /// `descent_floor_n`, which bounds a descent's speed wherever the chair
    /// held at rest would keep more than that (`safety::stop_keep_n`).
    pub descent_speed_mps: f64,
    pub descent_floor_n: f64,
    /// How far the real setup may lie behind the measured one
    /// (`chair.setup.com_ahead_of_axle_m` less this): what the estimator
    /// holds a lift must be explainable by, and the least the setup learnt
    /// from lifts goes down to.
    #[serde(default = "AntiTipParams::default_setup_error_m")]
    pub setup_error_m: f64,
}

impl AntiTipParams {
    fn default_setup_error_m() -> f64 {
        0.06
    }
}
