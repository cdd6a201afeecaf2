//! Eq. (5) and eqs. (5)+(6) of the paper, discretised with Tustin.

use crate::lti::{ContinuousTf, DiscreteTf, LtiError};
use crate::params::{InclinometerParams, LowPassParams};
use nalgebra::{Complex, Matrix2, Vector2};

pub(crate) fn low_pass(p: &LowPassParams) -> Result<ContinuousTf, LtiError> {
    ContinuousTf::second_order_low_pass(1.0, p.omega_radps, p.zeta)
}

/// Eq. (5) with the acceleration measured by the wheel encoders:
/// `th_E = G_th^-1 F_th [y - G_A x'']`.
///
/// `G_A x''` is computed as `(s^2 G_A)(s) x` straight from the encoder position:
/// the same sampling instant as the inclinometer, no differentiation delay, and
/// a proper filter (no noise-amplifying double difference).
#[derive(Debug, Clone, Copy)]
pub struct EncoderCompensated {
    /// G_th^-1 F_th.
    p: DiscreteTf,
    /// s^2 G_A, applied to position.
    accel_path: DiscreteTf,
    /// P applied to the compensation alone (`step_parts`).
    p_c: DiscreteTf,
    /// G_A x'' of the last step.
    last_compensation: f64,
}

impl EncoderCompensated {
    pub fn new(
        sensor: &InclinometerParams,
        f_theta: &LowPassParams,
        t_s: f64,
    ) -> Result<Self, LtiError> {
        let g_theta = sensor.g_theta.build()?;
        let g_accel = sensor.g_accel.build()?;
        let p = g_theta.inverse_times(&low_pass(f_theta)?)?.tustin(t_s)?;
        Ok(Self {
            p_c: p,
            p,
            accel_path: g_accel.times_s_pow(2)?.tustin(t_s)?,
            last_compensation: 0.0,
        })
    }

    /// Start at rest on a slope reading `y` at position `x`.
    pub fn settle(&mut self, y: f64, x: f64) {
        self.p.settle_at(y);
        self.p_c.settle_at(0.0);
        self.accel_path.settle_at(x);
        self.last_compensation = 0.0;
    }

    /// Start rolling on a slope reading `y`, at `x` and `dx` metres per
    /// period: the acceleration path runs through a ramp that ends one
    /// period before `x`, so a steady roll shows no acceleration.
    pub fn settle_rolling(&mut self, y: f64, x: f64, dx: f64) {
        // Longer than the slowest transient of s^2 G_A (seconds at most).
        const PERIODS: u32 = 400;
        self.p.settle_at(y);
        self.accel_path.settle_at(x - dx * f64::from(PERIODS + 1));
        for k in (1..=PERIODS).rev() {
            self.last_compensation = self.accel_path.step(x - dx * f64::from(k));
        }
        self.p_c.settle_at(self.last_compensation);
    }

    /// The reading is back after being held: restart the slope path from
    /// it. The acceleration path saw every position meanwhile and is right.
    pub fn restart_reading(&mut self, y: f64) {
        self.p.settle_at(y - self.last_compensation);
    }

    pub fn step(&mut self, y: f64, position_m: f64) -> f64 {
        let (slope, _) = self.step_parts(y, position_m, 1.0);
        slope
    }

    /// One step with the acceleration path scaled by `wheel_scale` (the
    /// wheels' real radius over the nominal one): the slope, and `P c`, the
    /// compensation's share of it before scaling (what the scale multiplies).
    pub fn step_parts(&mut self, y: f64, position_m: f64, wheel_scale: f64) -> (f64, f64) {
        let compensation = self.accel_path.step(position_m);
        self.last_compensation = compensation * wheel_scale;
        let share = self.p_c.step(compensation);
        (self.p.step(y - self.last_compensation), share)
    }
}

/// The paper's coupled estimator, eqs. (5) and (6):
/// `u1 = G_th1^-1 F_th [y1 - G_A1 u2]`, `u2 = G_A2^-1 F_A [y2 - G_th2 u1]`.
///
/// Both are discretised and the algebraic coupling through the direct
/// feed-through terms is solved exactly each sample (a 2x2 system), so there is
/// no one-sample loop delay.
#[derive(Debug, Clone, Copy)]
pub struct TwoSensor {
    /// G_th1^-1 F_th applied to y1.
    p1: DiscreteTf,
    /// G_th1^-1 F_th G_A1 applied to u2.
    q1: DiscreteTf,
    /// G_A2^-1 F_A applied to y2.
    p2: DiscreteTf,
    /// G_A2^-1 F_A G_th2 applied to u1.
    q2: DiscreteTf,
    coupling: Matrix2<f64>,
}

/// The continuous operators of the coupled estimator.
struct Operators {
    p1: ContinuousTf,
    q1: ContinuousTf,
    p2: ContinuousTf,
    q2: ContinuousTf,
}

fn operators(
    s1: &InclinometerParams,
    s2: &InclinometerParams,
    f_theta: &LowPassParams,
    f_accel: &LowPassParams,
) -> Result<Operators, LtiError> {
    let (gt1, ga1) = (s1.g_theta.build()?, s1.g_accel.build()?);
    let (gt2, ga2) = (s2.g_theta.build()?, s2.g_accel.build()?);
    let p1 = gt1.inverse_times(&low_pass(f_theta)?)?;
    let p2 = ga2.inverse_times(&low_pass(f_accel)?)?;
    Ok(Operators {
        q1: p1.mul(&ga1)?,
        q2: p2.mul(&gt2)?,
        p1,
        p2,
    })
}

impl TwoSensor {
    pub fn new(
        s1: &InclinometerParams,
        s2: &InclinometerParams,
        f_theta: &LowPassParams,
        f_accel: &LowPassParams,
        t_s: f64,
    ) -> Result<Self, LtiError> {
        let ops = operators(s1, s2, f_theta, f_accel)?;
        let (p1, q1) = (ops.p1.tustin(t_s)?, ops.q1.tustin(t_s)?);
        let (p2, q2) = (ops.p2.tustin(t_s)?, ops.q2.tustin(t_s)?);
        let coupling = Matrix2::new(1.0, q1.b0(), q2.b0(), 1.0);
        Ok(Self {
            p1,
            q1,
            p2,
            q2,
            coupling,
        })
    }

    /// Start at rest: slope `th`, zero acceleration.
    pub fn settle(&mut self, y1: f64, y2: f64, th: f64) {
        self.p1.settle_at(y1);
        self.p2.settle_at(y2);
        self.q1.settle_at(0.0);
        self.q2.settle_at(th);
    }

    /// One sample: returns (th_E, x''_E).
    pub fn step(&mut self, y1: f64, y2: f64) -> (f64, f64) {
        let r1 = self.p1.step(y1) - self.q1.free_response();
        let r2 = self.p2.step(y2) - self.q2.free_response();
        let u = self
            .coupling
            .lu()
            .solve(&Vector2::new(r1, r2))
            .unwrap_or_else(|| Vector2::new(r1, r2));
        self.q1.step(u[1]);
        self.q2.step(u[0]);
        (u[0], u[1])
    }
}

/// How well a pair of inclinometers separates slope from acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairAssessment {
    /// Largest condition number of `[[G_th1, g G_A1], [G_th2, g G_A2]](jw)` over
    /// the filters' band (infinite for a singular pair).
    pub max_condition: f64,
    /// Largest loop gain |G_th1^-1 F_th G_A1 G_A2^-1 F_A G_th2 (jw)| of the
    /// coupled eqs. (5)+(6); the loop is stable (small gain) below 1.
    pub max_loop_gain: f64,
}

/// Assess a sensor pair for the two-sensor mode (used by config validation).
pub fn assess_pair(
    s1: &InclinometerParams,
    s2: &InclinometerParams,
    f_theta: &LowPassParams,
    f_accel: &LowPassParams,
    gravity_mps2: f64,
) -> Result<PairAssessment, LtiError> {
    let (gt1, ga1) = (s1.g_theta.build()?, s1.g_accel.build()?);
    let (gt2, ga2) = (s2.g_theta.build()?, s2.g_accel.build()?);
    let ops = operators(s1, s2, f_theta, f_accel)?;
    let band = f_theta.omega_radps.max(f_accel.omega_radps);
    let mut max_condition: f64 = 0.0;
    let mut max_loop_gain: f64 = 0.0;
    for i in 0..=400 {
        // Log-spaced from 1e-3 rad/s to 10x the band, plus DC.
        let w = if i == 0 {
            0.0
        } else {
            1e-3 * (10.0 * band / 1e-3).powf(f64::from(i) / 400.0)
        };
        let m = [
            [gt1.freq_response(w), ga1.freq_response(w) * gravity_mps2],
            [gt2.freq_response(w), ga2.freq_response(w) * gravity_mps2],
        ];
        if w <= band {
            max_condition = max_condition.max(condition_2x2(m));
        }
        let loop_gain = (ops.q1.freq_response(w) * ops.q2.freq_response(w)).norm();
        max_loop_gain = max_loop_gain.max(loop_gain);
    }
    Ok(PairAssessment {
        max_condition,
        max_loop_gain,
    })
}

/// 2-norm condition number of a complex 2x2 matrix (ratio of singular values).
fn condition_2x2(m: [[Complex<f64>; 2]; 2]) -> f64 {
    let [[a, b], [c, d]] = m;
    let fro2 = a.norm_sqr() + b.norm_sqr() + c.norm_sqr() + d.norm_sqr();
    let det = (a * d - b * c).norm();
    // s1^2 + s2^2 = fro2, s1 s2 = det.
    let disc = (fro2 * fro2 - 4.0 * det * det).max(0.0).sqrt();
    let s1 = ((fro2 + disc) / 2.0).sqrt();
    let s2 = ((fro2 - disc) / 2.0).max(0.0).sqrt();
    if s2 <= s1 * 1e-12 {
        f64::INFINITY
    } else {
        s1 / s2
    }
}
