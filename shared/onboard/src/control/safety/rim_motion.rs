//! The rim torque against the chair's motion: a push-rim torque that says
//! the hands hold the rims while the chair moves as if they did not.
//!
//! Eq. (2) gives the torque on the wheels from the motion:
//! `tau = R (M dv/dt + M g sin th + K v + mu M g cos th sgn v)`, and what the
//! motors gave is known, so the hands' torque the motion shows is the rest.
//! A reading biased or stuck by 10 N m on one rim, the hands off, reads as a
//! grip: the hold lets go and the anti-tip rule gives the phantom's share of
//! the casters' margin away, and an active setup held on 10 degrees rolled
//! back 0.16 m (fault matrix). Its jump may be smaller than a push's own
//! (`estimator::rim_jump`); against the motion it is 10 N m.
//!
//! Judged only where a lie is dangerous and eq. (2) describes the chair: a
//! chair rolling back down an uphill slope (the caller's; here: moving
//! backwards throughout `WINDOW_S`, so the rolling friction's sign is
//! known), with the brake open, the front down, a trusted estimate, and
//! the rims' and the motors' torque steady (a grip, or hands off; no step
//! the position's parabola would misread). During a push a person's trunk
//! swings and moves the chair by more than a phantom would (assumption: a
//! 30 kg trunk moving 0.1 m at the cadence is tens of N m); with the hands
//! off or gripping, person and chair move as one body. Judged everywhere,
//! it stopped a person pushing up 4 degrees at 0.7 m/s, their push's top
//! steady for 0.15 s, on a burst of late encoder frames (fault matrix).
//!
//! A reading the motion contradicts beyond the model's error is distrusted
//! until both rims read as no hand holds them (within `hands_off_nm`) for
//! `TRUST_AGAIN_S`: a biased or stuck one never does.

use crate::params::ChairParams;

/// The span eq. (2) is judged over. The acceleration is the curvature of
/// the position over it (a least-squares parabola): the encoders' count
/// (0.46 mm, 0.13 mm RMS) gives it 0.034 m/s^2 RMS over 0.15 s, where the
/// speed estimate's difference (8.7 mm/s RMS, a trial's person) gave
/// 0.12 and stopped a coasting chair every few seconds.
pub const WINDOW_S: f64 = 0.15;

/// Steady: each rim's torque within this over the window (N m). A grip is
/// steady to the sensors' noise (0.4 N m: `config/trials/`); a push rises
/// by more than this in 0.1 s (the SmartWheel records' slowest rise, 12 N m/s
/// at the 5th percentile, is 1.2 N m in 0.1 s: only the tops of pushes pass).
pub const STEADY_NM: f64 = 2.0;

/// Steady motors: their torque (both) within this over the window (N m). A
/// torque stepping within it moves the chair by a kink the parabola
/// misreads (a hold's one-tick 80 N m brace read as a 10 N m phantom).
pub const MOTORS_STEADY_NM: f64 = 10.0;

/// A distrusted reading is trusted again after the rims read at rest this long.
pub const TRUST_AGAIN_S: f64 = 0.5;

/// Rolling back: faster than this backwards throughout the window (the
/// rolling friction's direction is then known; the encoders resolve a few
/// mm/s).
const MOVING_MPS: f64 = 0.01;

/// The model's error, each an assumption: the mass weighed at the fitting
/// (5 %: clothes, a bag), the slope estimate (0.5 deg during the window's
/// accelerations), the rolling friction between floors (0.006 of the
/// weight: tile to short carpet), the viscous coefficient (10 N s/m), the
/// acceleration from the position over the window (0.1 m/s^2: 3 RMS), the
/// motors' torque against their command (5 %, and a tick's lag across the
/// window's change), and a floor for all that is not modelled.
const MASS_TOL: f64 = 0.05;
const SLOPE_TOL_DEG: f64 = 0.5;
/// The slope estimate lags the road where the slope changes (eq. (5)'s
/// F_theta, 25 rad/s at 0.707: 0.057 s of group delay; with room): over
/// the crest of a ramp it was 1.1 deg behind, 8 N m for a 140 kg chair.
const SLOPE_LAG_S: f64 = 0.1;
const MU_TOL: f64 = 0.006;
const VISCOUS_TOL_NSPM: f64 = 10.0;
const ACCEL_TOL_MPS2: f64 = 0.1;
const MOTOR_TOL: f64 = 0.05;
const FLOOR_NM: f64 = 3.0;

/// One tick as the check keeps it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MotionTick {
    /// Measured push-rim torques, [left, right] (N m).
    pub tau_h_nm: [f64; 2],
    /// Both motors' torque over the period from this tick (the layer's
    /// output, N m).
    pub tau_m_nm: f64,
    pub speed_mps: f64,
    /// The odometry's position (m): its curvature is the acceleration.
    pub position_m: f64,
    pub slope_rad: f64,
    /// Eq. (2) holds: the estimate trusted, the brake open, the front down.
    pub judged: bool,
}

/// What the check says this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// The measured hands' torque less the motion's (N m, both rims; NaN
    /// where not judged), and the model's error allowed for it.
    pub residual_nm: f64,
    pub tolerance_nm: f64,
    pub distrusted: bool,
}

#[derive(Debug, Clone)]
pub struct RimMotion {
    t_s: f64,
    /// The last `WINDOW_S` of ticks (a ring, allocated once).
    ticks: Vec<MotionTick>,
    next: usize,
    filled: usize,
    distrusted: bool,
    at_rest_ticks: u32,
    trust_again_ticks: u32,
}

impl RimMotion {
    pub fn new(t_s: f64) -> Self {
        let n = ((WINDOW_S / t_s).round() as usize).max(2);
        Self {
            t_s,
            ticks: vec![MotionTick::default(); n],
            next: 0,
            filled: 0,
            distrusted: false,
            at_rest_ticks: 0,
            trust_again_ticks: (TRUST_AGAIN_S / t_s).ceil() as u32,
        }
    }

    /// Judge this tick's reading (`now`: its torque output not known yet,
    /// so `now.tau_m_nm` is unused) against the window before it.
    /// `hands_off_nm`: what a rim no hand holds reads within.
    pub fn judge(&mut self, chair: &ChairParams, now: &MotionTick, hands_off_nm: f64) -> Verdict {
        let (residual_nm, tolerance_nm) = self.residual(chair, now);
        if residual_nm.abs() > tolerance_nm {
            self.distrusted = true;
            self.at_rest_ticks = 0;
        } else if self.distrusted {
            let at_rest = now.tau_h_nm.iter().all(|t| t.abs() < hands_off_nm);
            self.at_rest_ticks = if at_rest { self.at_rest_ticks + 1 } else { 0 };
            if self.at_rest_ticks >= self.trust_again_ticks {
                self.distrusted = false;
            }
        }
        Verdict {
            residual_nm,
            tolerance_nm,
            distrusted: self.distrusted,
        }
    }

    /// Keep this tick, with the torque the motors give over its period.
    pub fn keep(&mut self, tick: MotionTick) {
        self.ticks[self.next] = tick;
        self.next = (self.next + 1) % self.ticks.len();
        self.filled = (self.filled + 1).min(self.ticks.len());
    }

    /// Twice the quadratic coefficient of the least-squares parabola through
    /// the window's positions and this tick's (times centred, so the odd
    /// powers drop out): `c2 = (S0 sum t^2 x - S2 sum x) / (S0 S4 - S2^2)`.
    fn curvature(&self, now: &MotionTick) -> f64 {
        let n = self.ticks.len();
        let positions = (0..n)
            .map(|k| self.ticks[(self.next + k) % n].position_m)
            .chain(std::iter::once(now.position_m));
        let mid = n as f64 / 2.0;
        let (mut s0, mut s2, mut s4, mut sx, mut s2x) = (0.0, 0.0, 0.0, 0.0, 0.0);
        // Relative to the oldest: the products stay small.
        let x0 = self.ticks[self.next].position_m;
        for (k, x) in positions.enumerate() {
            let t = (k as f64 - mid) * self.t_s;
            let x = x - x0;
            s0 += 1.0;
            s2 += t * t;
            s4 += t * t * t * t;
            sx += x;
            s2x += t * t * x;
        }
        2.0 * (s0 * s2x - s2 * sx) / (s0 * s4 - s2 * s2)
    }

    fn residual(&self, chair: &ChairParams, now: &MotionTick) -> (f64, f64) {
        let n = self.ticks.len();
        let not_judged = (f64::NAN, f64::INFINITY);
        if self.filled < n || !now.judged || !self.ticks.iter().all(|t| t.judged) {
            return not_judged;
        }
        let window = || self.ticks.iter().chain(std::iter::once(now));
        for side in 0..2 {
            if spread(window().map(|t| t.tau_h_nm[side])) > STEADY_NM {
                return not_judged;
            }
        }
        let accel = self.curvature(now);
        let mean = |f: fn(&MotionTick) -> f64| self.ticks.iter().map(f).sum::<f64>() / n as f64;
        let tau_m = mean(|t| t.tau_m_nm);
        let tau_h = mean(|t| t.tau_h_nm[0] + t.tau_h_nm[1]);
        let v = mean(|t| t.speed_mps);
        let th = mean(|t| t.slope_rad);
        let motors_spread = spread(self.ticks.iter().map(|t| t.tau_m_nm));
        if motors_spread > MOTORS_STEADY_NM || !window().all(|t| t.speed_mps < -MOVING_MPS) {
            return not_judged;
        }
        let c = chair;
        let (m, g, r) = (c.mass_kg, c.gravity_mps2, c.wheel_radius_m);
        let rolling_nm = r * c.rolling_mu * m * g * th.cos();
        // Eq. (2)'s wheel torque, rolling backwards (the friction forwards).
        let wheels_nm = r * (m * accel + m * g * th.sin() + c.viscous_nspm * v) - rolling_nm;
        let residual = tau_h - (wheels_nm - tau_m);
        let weight_nm = r * m * g;
        let oldest = &self.ticks[self.next];
        let slope_rate = (now.slope_rad - oldest.slope_rad) / (n as f64 * self.t_s);
        let errors = [
            weight_nm * MASS_TOL * th.sin(),
            weight_nm * (SLOPE_TOL_DEG.to_radians() + SLOPE_LAG_S * slope_rate.abs()),
            weight_nm * MU_TOL * th.cos(),
            r * VISCOUS_TOL_NSPM * v.abs(),
            r * m * ACCEL_TOL_MPS2,
            MOTOR_TOL * tau_m.abs() + motors_spread / n as f64,
        ];
        let tolerance = FLOOR_NM + errors.iter().map(|e| e * e).sum::<f64>().sqrt();
        (residual, tolerance)
    }
}

/// The largest less the smallest of `values`.
fn spread(values: impl Iterator<Item = f64>) -> f64 {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    hi - lo
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::hold_nm;
    use crate::testutil::chair_config;

    /// The chair of `chair_config()` over `ticks` of 10 ms: its true motion
    /// by eq. (2) under `hands_nm` (both rims) and `motors_nm`, read with
    /// `phantom_nm` more on the right rim; returns the verdicts.
    fn drive(
        slope_deg: f64,
        v0: f64,
        hands_nm: f64,
        motors_nm: f64,
        phantom_nm: f64,
        ticks: usize,
    ) -> Vec<Verdict> {
        drive_on(
            &mut RimMotion::new(0.01),
            slope_deg,
            v0,
            hands_nm,
            motors_nm,
            phantom_nm,
            ticks,
        )
    }

    fn drive_on(
        check: &mut RimMotion,
        slope_deg: f64,
        v0: f64,
        hands_nm: f64,
        motors_nm: f64,
        phantom_nm: f64,
        ticks: usize,
    ) -> Vec<Verdict> {
        let c = chair_config().chair;
        let th = slope_deg.to_radians();
        let (mut v, mut x) = (v0, 0.0);
        (0..ticks)
            .map(|_| {
                let tick = MotionTick {
                    tau_h_nm: [hands_nm / 2.0, hands_nm / 2.0 + phantom_nm],
                    tau_m_nm: motors_nm,
                    speed_mps: v,
                    position_m: x,
                    slope_rad: th,
                    judged: true,
                };
                let verdict = check.judge(&c, &tick, 2.0);
                check.keep(tick);
                let friction = c.rolling_mu * c.mass_kg * c.gravity_mps2 * th.cos() * v.signum();
                let force = (hands_nm + motors_nm) / c.wheel_radius_m
                    - c.mass_kg * c.gravity_mps2 * th.sin()
                    - c.viscous_nspm * v
                    - friction;
                let a = force / c.mass_kg;
                x += v * 0.01 + 0.5 * a * 1e-4;
                v += a * 0.01;
                verdict
            })
            .collect()
    }

    #[test]
    fn a_grip_the_motion_agrees_with_is_trusted() {
        // Rolling back down 10 degrees, the hands braking with 20 N m and
        // the motors with 20 more: the motion is theirs.
        let v = drive(10.0, -0.3, 20.0, 20.0, 0.0, 100);
        assert!(
            v[20..]
                .iter()
                .all(|v| v.residual_nm.abs() < 0.5 && !v.distrusted),
            "{v:?}"
        );
    }

    #[test]
    fn only_a_chair_rolling_back_is_judged() {
        // Held by the motors on 10 degrees, hands off, a 10 N m phantom:
        // at rest nothing is judged (the hold is not let go by it: the
        // reading must also move the chair, which then rolls back).
        let hold = hold_nm(&chair_config().chair, 10f64.to_radians());
        let v = drive(10.0, 0.0, 0.0, hold, 10.0, 100);
        assert!(v.iter().all(|v| v.residual_nm.is_nan() && !v.distrusted));
        // Pushed up it, the hands' steady 40 N m the motion does not show
        // (a burst of late encoder frames): not judged either.
        let v = drive(4.0, 0.7, 40.0, 10.0, 0.0, 100);
        assert!(v.iter().all(|v| v.residual_nm.is_nan()));
    }

    #[test]
    fn a_phantom_grip_on_a_chair_rolling_back_is_distrusted() {
        // The hands off, the motors giving less than holds the chair, the
        // right rim reading 10 N m: the chair rolls back as if it were not.
        let hold = hold_nm(&chair_config().chair, 10f64.to_radians());
        let v = drive(10.0, -0.02, 0.0, hold - 10.0, 10.0, 100);
        let told = v.iter().position(|v| v.distrusted).expect("told");
        assert!(told <= 17, "told at tick {told}");
        assert!(v[told].residual_nm > v[told].tolerance_nm);
        assert!(
            v[told..].iter().all(|v| v.distrusted),
            "until the rims read at rest"
        );
    }

    #[test]
    fn a_push_or_an_untrusted_tick_is_not_judged() {
        let c = chair_config().chair;
        let mut check = RimMotion::new(0.01);
        for k in 0..30 {
            // A push against a roll back: 3 N m more each tick.
            let tick = MotionTick {
                tau_h_nm: [1.5 * k as f64; 2],
                speed_mps: -0.3,
                judged: true,
                ..Default::default()
            };
            assert!(check.judge(&c, &tick, 2.0).residual_nm.is_nan());
            check.keep(tick);
        }
        let tick = MotionTick {
            tau_h_nm: [20.0, 20.0],
            judged: false,
            ..Default::default()
        };
        assert!(check.judge(&c, &tick, 2.0).residual_nm.is_nan());
    }

    #[test]
    fn a_distrusted_reading_is_trusted_again_after_the_rims_read_at_rest() {
        let hold = hold_nm(&chair_config().chair, 10f64.to_radians());
        let c = chair_config().chair;
        let mut check = RimMotion::new(0.01);
        // Told, as above; then braked (not judged), the rims at rest.
        let v = drive_on(&mut check, 10.0, -0.02, 0.0, hold - 10.0, 10.0, 40);
        assert!(v.last().unwrap().distrusted);
        let rest = MotionTick {
            tau_h_nm: [0.1, -0.1],
            judged: false,
            ..Default::default()
        };
        let trusted_after = (0..100)
            .position(|_| !check.judge(&c, &rest, 2.0).distrusted)
            .expect("trusted again");
        assert_eq!(trusted_after + 1, 50, "after 0.5 s at rest");
    }
}
