//! The wheels' real rolling radius against the nominal one, learnt from the
//! inclinometers while the chair is pushed: a pendulum inclinometer reads
//! `th + a/g` with the chair's true acceleration, the encoders give
//! `a / k` when the wheels roll on `k` times the nominal radius (tyre
//! pressure, wear), so the compensated slope keeps `(k - 1) P c` of the
//! compensation `c` at the push frequency. High-passed (the road's slope
//! changes slowly) both ways, least squares with forgetting finds `k - 1`.
//!
//! Why: a 2 % radius error leaves 0.05 deg of stroke ripple in the slope
//! (0.12 deg peaks at 1 m/s^2) and biases speed and position by 2 %, so
//! the identifier's K and mu M by as much again (docs/USERS.md).

use crate::params::WheelScaleParams;

/// How fast the scale in use follows what is learnt (per second): a tyre's
/// radius changes over minutes (pressure, wear), and a step in the scale
/// is a step in the speed and a kink in the position (the 3.5 % the
/// least squares first gave, taken at once, read as a 0.3 m/s^2 jolt to
/// the rim torque's motion check, `control::safety::rim_motion`).
const SCALE_RATE_PER_S: f64 = 0.01;

#[derive(Debug, Clone, Copy)]
pub struct WheelScale {
    max_err: f64,
    forgetting: f64,
    /// High-pass coefficient tau / (tau + t_s).
    hp: f64,
    /// Least-squares sums needed before the estimate moves.
    min_den: f64,
    /// High-pass state: last inputs and outputs of both signals.
    last_in: Option<(f64, f64)>,
    out: (f64, f64),
    num: f64,
    den: f64,
    scale: f64,
    /// `SCALE_RATE_PER_S` over one period.
    max_step: f64,
}

impl WheelScale {
    pub fn new(p: &WheelScaleParams, t_s: f64) -> Self {
        let tau = 1.0 / (std::f64::consts::TAU * p.highpass_hz.max(1e-6));
        let forgetting = (1.0 - t_s / p.memory_s.max(t_s)).clamp(0.0, 1.0);
        let exc = p.min_excitation_deg.to_radians();
        Self {
            max_err: (p.max_error_pct / 100.0).max(0.0),
            forgetting,
            hp: tau / (tau + t_s),
            min_den: exc * exc / (1.0 - forgetting).max(1e-12),
            last_in: None,
            out: (0.0, 0.0),
            num: 0.0,
            den: 0.0,
            scale: 1.0,
            max_step: SCALE_RATE_PER_S * t_s,
        }
    }

    /// Real radius over nominal (1 until the pushes have told).
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Start the filters over (a restart of the slope path); what was learnt stays.
    pub fn restart(&mut self) {
        self.last_in = None;
        self.out = (0.0, 0.0);
    }

    /// One period: the compensated slope with the current scale and the
    /// compensation's share `P c` (`EncoderCompensated::step_parts`).
    pub fn step(&mut self, slope: f64, share: f64) {
        if self.max_err == 0.0 || !slope.is_finite() || !share.is_finite() {
            return;
        }
        // What the slope would read with the nominal radius: P y - P c.
        let nominal = slope + (self.scale - 1.0) * share;
        let Some((last_n, last_c)) = self.last_in.replace((nominal, share)) else {
            return;
        };
        let hp = self.hp;
        self.out = (
            hp * (self.out.0 + nominal - last_n),
            hp * (self.out.1 + share - last_c),
        );
        let (n, c) = self.out;
        self.num = self.forgetting * self.num + n * c;
        self.den = self.forgetting * self.den + c * c;
        if self.den > self.min_den {
            let learnt = 1.0 + (self.num / self.den).clamp(-self.max_err, self.max_err);
            self.scale += (learnt - self.scale).clamp(-self.max_step, self.max_step);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> WheelScaleParams {
        crate::testutil::chair_config().estimator.wheel_scale
    }

    /// A slope of 3 deg, a stroke ripple in the compensation, wheels `k` of nominal.
    fn learn(k: f64, secs: f64) -> WheelScale {
        let mut w = WheelScale::new(&params(), 0.01);
        for i in 0..(secs * 100.0) as usize {
            let t = i as f64 * 0.01;
            let share = 0.05 * (std::f64::consts::TAU * 0.9 * t).sin();
            // The truth is P y = th + k P c; the estimate subtracts scale * P c.
            let slope = 3f64.to_radians() + k * share - w.scale() * share;
            w.step(slope, share);
        }
        w
    }

    #[test]
    fn learns_the_wheels_radius_from_the_stroke_ripple() {
        for k in [0.98, 1.0, 1.015] {
            let w = learn(k, 60.0);
            assert!((w.scale() - k).abs() < 1e-3, "{k}: {}", w.scale());
        }
    }

    #[test]
    fn stays_nominal_without_pushes_and_within_its_bound() {
        let mut w = WheelScale::new(&params(), 0.01);
        for _ in 0..10_000 {
            w.step(0.05, 0.0);
        }
        assert_eq!(w.scale(), 1.0);
        let w = learn(1.5, 60.0);
        assert!((w.scale() - 1.05).abs() < 1e-12, "{}", w.scale());
        // Followed no faster than a tyre changes: 1 % a second.
        let mut w = WheelScale::new(&params(), 0.01);
        let mut last = w.scale();
        for i in 0..6000 {
            let share = 0.05 * (std::f64::consts::TAU * 0.9 * i as f64 * 0.01).sin();
            w.step(1.05 * share - w.scale() * share, share);
            assert!((w.scale() - last).abs() <= 1e-4 + 1e-15);
            last = w.scale();
        }
        let mut w = WheelScale::new(&params(), 0.01);
        w.step(f64::NAN, 0.1);
        assert_eq!(w.scale(), 1.0);
    }
}
