//! Least-squares identification of `phi = [M, K, mu M]` from what the chair
//! did with the torque it was given: eq. (2) integrated over a sliding window
//! of `window_s` (so the speed appears only as its change across the window,
//! never differentiated), then averaged over `average_s` (so that change is
//! taken between two mean speeds, exact from the position), then recursive
//! least squares with exponential forgetting:
//!
//! ```text
//! M (V_k - V_{k-n} + avg int g sin th) + K avg dx + mu M avg int g cos th sgn(v)
//!     = avg int (tau_H + tau_M) / R dt,       V_k = (x_k - x_{k-m}) / (m t_s)
//! ```
//!
//! Why windows and not a first-order low-pass on the speed: the encoder
//! speed's noise (about 7 mm/s per tick) through a 0.1 s filter's derivative
//! biases M by 13 % low (errors in variables); the windowed change between
//! mean speeds leaves under 0.5 %.
//!
//! Unlike eq. (8), which adapts on the tracking error, this uses the torque
//! the motors were actually commanded: a command cut by the torque limit or
//! the speed governor is still a known input, so saturation does not wind
//! the estimates up. It learns only from windows in which eq. (2) held every
//! period: brake open, the chair rolling one way (no stiction, a defined
//! friction sign), the slope trusted and steady (within
//! `max_slope_change_deg` across the window: on a transition the slope
//! estimate lags the road).
//!
//! Identifiability: the covariance `P` (parameter variance given the assumed
//! force noise) says how well each parameter is determined by the excitation
//! so far; a parameter is reported identified when its standard deviation is
//! within `identified_rel_sd` of its value. `mu M` has a blind spot no
//! covariance shows: an inclinometer offset `b` adds `M g b cos th` to the
//! force, the same column as rolling friction while the chair only rolls
//! forwards, so the third estimate is `mu M - M b` (what the control law
//! needs: it compensates both) and `mu M` alone is identified only once the
//! chair has also rolled backwards ([`Identifier::mu_m_separable`]).

use crate::params::IdentifierParams;
use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};
use std::collections::VecDeque;

/// What happened over one control period, as the controller saw it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PeriodInput {
    /// Estimated position and speed at this tick.
    pub position_m: f64,
    pub speed_mps: f64,
    /// Estimated slope at this tick.
    pub slope_rad: f64,
    /// Measured rim torque at this tick, both wheels.
    pub tau_h_total_nm: f64,
    /// Motor torque commanded at the previous tick (both wheels): what drove
    /// the chair over the period that ends now.
    pub tau_m_total_nm: f64,
    /// The period ending now was driven as eq. (2) says: brake open, the
    /// command the control law's own (not a safe stop), the slope trusted.
    pub usable: bool,
}

/// Updates between two assessments of what is identified.
const ASSESS_EVERY_UPDATES: u64 = 100;

/// Identifiability of each parameter: bit 0 M, bit 1 K, bit 2 mu M.
pub const IDENTIFIED_M: u8 = 1;
pub const IDENTIFIED_K: u8 = 2;
pub const IDENTIFIED_MU_M: u8 = 4;

/// Running integrals at a tick, from the start of the current usable stretch.
#[derive(Debug, Clone, Copy)]
struct Tick {
    position_m: f64,
    slope_rad: f64,
    speed_mps: f64,
    tau_h_total_nm: f64,
    /// int g sin th dt, int g cos th sgn dt, int force dt.
    gravity: f64,
    friction: f64,
    impulse: f64,
}

#[derive(Debug, Clone)]
pub struct Identifier {
    p: IdentifierParams,
    t_s: f64,
    wheel_radius_m: f64,
    gravity: f64,
    /// Window and averaging lengths in periods.
    n: usize,
    m: usize,
    /// Forgetting factor per sample, 1 - t_s / memory.
    forgetting: f64,
    /// The current usable stretch, newest last (at most n + m + 1 ticks).
    ticks: VecDeque<Tick>,
    phi: Vector3<f64>,
    cov: Matrix3<f64>,
    phi_min: Vector3<f64>,
    phi_max: Vector3<f64>,
    /// Information of the augmented model (with the inclinometer-offset
    /// column), forgotten at the same rate: how well `mu M` is told apart.
    info_aug: Matrix4<f64>,
    updates: u64,
    identified: u8,
}

impl Identifier {
    pub fn new(
        p: &IdentifierParams,
        phi_0: [f64; 3],
        phi_min: [f64; 3],
        phi_max: [f64; 3],
        wheel_radius_m: f64,
        gravity: f64,
        t_s: f64,
    ) -> Self {
        let sd = Vector3::from(p.prior_sd);
        let periods = |s: f64| ((s / t_s).round() as usize).max(1);
        let (n, m) = (periods(p.window_s), periods(p.average_s));
        Self {
            p: *p,
            t_s,
            wheel_radius_m,
            gravity,
            n,
            m,
            forgetting: (1.0 - t_s / p.memory_s).clamp(0.0, 1.0),
            ticks: VecDeque::with_capacity(n + m + 2),
            phi: Vector3::from(phi_0),
            cov: Matrix3::from_diagonal(&sd.component_mul(&sd)),
            phi_min: Vector3::from(phi_min),
            phi_max: Vector3::from(phi_max),
            info_aug: Matrix4::zeros(),
            updates: 0,
            identified: 0,
        }
    }

    pub fn phi_hat(&self) -> [f64; 3] {
        self.phi.into()
    }

    /// Take over estimates from elsewhere (a restarted controller, the
    /// gradient law of the composite law), projected onto the bounds.
    pub fn set_phi_hat(&mut self, phi: [f64; 3]) {
        self.phi = Vector3::from(phi).zip_zip_map(&self.phi_min, &self.phi_max, |v, lo, hi| {
            if v.is_finite() { v.clamp(lo, hi) } else { lo }
        });
    }

    /// Standard deviation of each estimate, from the covariance.
    pub fn sd(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| self.cov[(i, i)].max(0.0).sqrt())
    }

    /// Updates made so far (windows that were usable throughout).
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// `mu M` can be told from an inclinometer offset: the augmented
    /// information matrix is well enough conditioned (only after rolling
    /// both ways).
    pub fn mu_m_separable(&self) -> bool {
        self.augmented_condition() < self.p.max_condition
    }

    /// Condition number of the augmented information matrix (columns
    /// normalised by the prior's spread); infinite before any update.
    pub fn augmented_condition(&self) -> f64 {
        let sd = Vector4::new(
            self.p.prior_sd[0],
            self.p.prior_sd[1],
            self.p.prior_sd[2],
            self.p.prior_sd[2],
        );
        let scaled = Matrix4::from_diagonal(&sd) * self.info_aug * Matrix4::from_diagonal(&sd);
        let eig = scaled.symmetric_eigenvalues();
        let (lo, hi) = eig.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &e| {
            (lo.min(e), hi.max(e))
        });
        if lo > 0.0 && hi.is_finite() {
            hi / lo
        } else {
            f64::INFINITY
        }
    }

    /// Bits of the parameters identified so far ([`IDENTIFIED_M`], ...), as
    /// of the last assessment (the controller publishes them every tick; the
    /// eigenvalues behind them are worked out once a second of updates).
    pub fn identified(&self) -> u8 {
        self.identified
    }

    fn assess(&self) -> u8 {
        let sd = self.sd();
        let rel = self.p.identified_rel_sd;
        let mut bits = 0;
        for (i, bit) in [IDENTIFIED_M, IDENTIFIED_K, IDENTIFIED_MU_M]
            .into_iter()
            .enumerate()
        {
            let ok = self.updates > 0 && sd[i] <= rel * self.phi[i].abs().max(1e-9);
            if ok && (bit != IDENTIFIED_MU_M || self.mu_m_separable()) {
                bits |= bit;
            }
        }
        bits
    }

    /// One control period.
    pub fn step(&mut self, i: &PeriodInput) {
        let finite = [
            i.position_m,
            i.speed_mps,
            i.slope_rad,
            i.tau_h_total_nm,
            i.tau_m_total_nm,
        ]
        .iter()
        .all(|v| v.is_finite());
        let gate = self.p.min_speed_mps;
        let prev = self.ticks.back().copied();
        let rolling = prev.is_some_and(|p| {
            p.speed_mps.abs() > gate
                && i.speed_mps.abs() > gate
                && p.speed_mps.signum() == i.speed_mps.signum()
        });
        let start = Tick {
            position_m: i.position_m,
            slope_rad: i.slope_rad,
            speed_mps: i.speed_mps,
            tau_h_total_nm: i.tau_h_total_nm,
            gravity: 0.0,
            friction: 0.0,
            impulse: 0.0,
        };
        let (Some(prev), true, true) = (prev, finite && i.usable, rolling) else {
            // Eq. (2) did not hold over this period: a new stretch starts here.
            self.ticks.clear();
            if finite {
                self.ticks.push_back(start);
            }
            return;
        };
        let (g, ts) = (self.gravity, self.t_s);
        let th = 0.5 * (i.slope_rad + prev.slope_rad);
        let sgn = (i.position_m - prev.position_m).signum();
        // The rim torque over the period: trapezoid of its two samples.
        let tau = 0.5 * (prev.tau_h_total_nm + i.tau_h_total_nm) + i.tau_m_total_nm;
        self.ticks.push_back(Tick {
            gravity: prev.gravity + g * th.sin() * ts,
            friction: prev.friction + g * th.cos() * sgn * ts,
            impulse: prev.impulse + tau / self.wheel_radius_m * ts,
            ..start
        });
        let (n, m) = (self.n, self.m);
        if self.ticks.len() > n + m + 1 {
            self.ticks.pop_front();
        }
        // Where the slope changes the estimate lags it, and the lag's false
        // gravity would be learnt as mass: only windows on a steady slope.
        let steady = self.ticks.front().is_some_and(|first| {
            (i.slope_rad - first.slope_rad).abs() <= self.p.max_slope_change_deg.to_radians()
        });
        if self.ticks.len() == n + m + 1 && steady {
            let (w, z) = self.window();
            self.update(w, z, g * th.cos());
        }
    }

    /// The windowed, averaged eq. (2) at the newest tick: regressor and force.
    fn window(&self) -> (Vector3<f64>, f64) {
        let (n, m, ts) = (self.n, self.m, self.t_s);
        let t = |j: usize| &self.ticks[j];
        let last = n + m;
        // Mean speed over the m periods ending at tick j.
        let mean_speed = |j: usize| (t(j).position_m - t(j - m).position_m) / (m as f64 * ts);
        // Trapezoid average over ticks last-m..=last of (q_j - q_{j-n}).
        let avg = |q: &dyn Fn(&Tick) -> f64| {
            let d = |j: usize| q(t(j)) - q(t(j - n));
            let inner: f64 = (last - m + 1..last).map(d).sum();
            (0.5 * (d(last - m) + d(last)) + inner) / m as f64
        };
        let window_s = n as f64 * ts;
        let w = Vector3::new(
            mean_speed(last) - mean_speed(last - n) + avg(&|k| k.gravity),
            avg(&|k| k.position_m),
            avg(&|k| k.friction),
        ) / window_s;
        (w, avg(&|k| k.impulse) / window_s)
    }

    fn update(&mut self, w: Vector3<f64>, z: f64, offset_column: f64) {
        let noise_var = self.p.force_noise_n * self.p.force_noise_n;
        let pw = self.cov * w;
        let denom = noise_var + w.dot(&pw);
        let gain = pw / denom;
        let err = z - w.dot(&self.phi);
        self.phi =
            (self.phi + gain * err)
                .zip_zip_map(&self.phi_min, &self.phi_max, |v, lo, hi| v.clamp(lo, hi));
        let mut cov = self.cov - gain * pw.transpose();
        // Forget only while the covariance is small: no windup when the
        // excitation stops (P grows back at most to the prior's size).
        let prior_trace: f64 = self.p.prior_sd.iter().map(|s| s * s).sum();
        if cov.trace() < prior_trace {
            cov /= self.forgetting;
        }
        self.cov = 0.5 * (cov + cov.transpose());
        let w4 = Vector4::new(w[0], w[1], w[2], offset_column);
        self.info_aug = self.info_aug * self.forgetting + w4 * w4.transpose() / noise_var;
        self.updates += 1;
        // Identifiability changes slowly: assessed once a second of updates.
        if self.updates % ASSESS_EVERY_UPDATES == 1 {
            self.identified = self.assess();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::longitudinal_step;

    fn params() -> IdentifierParams {
        crate::testutil::chair_config().control.identifier
    }

    /// A chair of eq. (2) pushed by strokes on `slope_deg`, seen through an
    /// inclinometer offset of `bias_deg`; `back` rolls it backwards half the time.
    fn drive(phi: [f64; 3], slope_deg: f64, bias_deg: f64, back: bool, secs: f64) -> Identifier {
        let t_s = 0.01;
        let (r, g) = (0.3, 9.81);
        let mut id = Identifier::new(
            &params(),
            [75.0, 90.0, 0.5],
            [30.0, 0.0, 0.0],
            [250.0, 400.0, 20.0],
            r,
            g,
            t_s,
        );
        let th = slope_deg.to_radians();
        // The push of a person: strokes, and on a slope the hold against gravity.
        let push = |t: f64| {
            let dir = if back && (t / 10.0) as usize % 2 == 1 {
                -1.0
            } else {
                1.0
            };
            let stroke = 30.0 * (std::f64::consts::TAU * 0.9 * t).sin().max(0.0);
            (dir, dir * stroke + phi[0] * g * th.sin() * r)
        };
        let mut v = 0.0;
        let mut x = 0.0;
        let mut tau_m = 0.0;
        let substeps = 10;
        for k in 0..(secs / t_s) as usize {
            let t = k as f64 * t_s;
            let (dir, tau_h) = push(t);
            id.step(&PeriodInput {
                position_m: x,
                speed_mps: v,
                slope_rad: th + bias_deg.to_radians(),
                tau_h_total_nm: tau_h,
                tau_m_total_nm: tau_m,
                usable: true,
            });
            // A motor command of its own, uncorrelated with the strokes.
            tau_m = dir * (8.0 * (std::f64::consts::TAU * 0.23 * t).sin() + 6.0);
            // The plant integrates finer than the control period, as sim's does.
            let h = t_s / f64::from(substeps);
            for i in 0..substeps {
                let (_, tau_h) = push(t + f64::from(i) * h);
                let f = (tau_h + tau_m) / r - phi[0] * g * th.sin();
                let cap = phi[2] * g * th.cos();
                let step = longitudinal_step(phi[0], phi[1], f, cap, v, h);
                (v, x) = (step.v, x + step.dx);
            }
        }
        id
    }

    fn rel_err(a: f64, b: f64) -> f64 {
        (a - b).abs() / b
    }

    #[test]
    fn identifies_the_chair_from_strokes_on_level_ground_and_on_a_slope() {
        for (phi, slope) in [([90.0, 120.0, 0.9], 0.0), ([150.0, 70.0, 2.5], 6.0)] {
            let id = drive(phi, slope, 0.0, false, 60.0);
            let est = id.phi_hat();
            assert!(rel_err(est[0], phi[0]) < 0.02, "{est:?} vs {phi:?}");
            assert!(rel_err(est[1], phi[1]) < 0.05, "{est:?} vs {phi:?}");
            assert!(rel_err(est[2], phi[2]) < 0.10, "{est:?} vs {phi:?}");
            assert_eq!(id.identified() & (IDENTIFIED_M | IDENTIFIED_K), 3);
        }
    }

    #[test]
    fn an_inclinometer_offset_is_taken_for_rolling_friction_until_the_chair_rolls_back() {
        let (phi, bias_deg) = ([100.0, 100.0, 1.0], 0.2);
        let id = drive(phi, 3.0, bias_deg, false, 60.0);
        // Forward only: the third estimate is mu M - M b, and it says so.
        let lumped = phi[2] - phi[0] * bias_deg.to_radians();
        assert!((id.phi_hat()[2] - lumped).abs() < 0.1, "{:?}", id.phi_hat());
        assert!(!id.mu_m_separable(), "cond {}", id.augmented_condition());
        assert_eq!(id.identified() & IDENTIFIED_MU_M, 0);
        // Rolling both ways tells them apart (the condition number says so).
        let id = drive(phi, 3.0, bias_deg, true, 80.0);
        assert!(id.mu_m_separable(), "cond {}", id.augmented_condition());
    }

    #[test]
    fn learns_nothing_while_held_or_still_and_never_leaves_its_bounds() {
        let mut id = Identifier::new(
            &params(),
            [75.0, 90.0, 0.5],
            [30.0, 0.0, 0.0],
            [250.0, 400.0, 20.0],
            0.3,
            9.81,
            0.01,
        );
        for k in 0..1000 {
            id.step(&PeriodInput {
                position_m: f64::from(k) * 0.005,
                speed_mps: if k % 2 == 0 { 0.0 } else { 0.5 },
                slope_rad: 0.1,
                tau_h_total_nm: 500.0,
                tau_m_total_nm: 80.0,
                usable: k % 3 != 0,
            });
        }
        assert_eq!(id.updates(), 0);
        assert_eq!(id.phi_hat(), [75.0, 90.0, 0.5]);
        // Absurd torques while rolling: the estimates stay within bounds.
        for k in 0..5000 {
            id.step(&PeriodInput {
                position_m: f64::from(k) * 0.005,
                speed_mps: 0.5 + 0.1 * (f64::from(k) * 0.1).sin(),
                slope_rad: 0.0,
                tau_h_total_nm: 1e6,
                tau_m_total_nm: f64::from(k % 7),
                usable: true,
            });
        }
        let est = id.phi_hat();
        assert!(
            est[0] <= 250.0 && est[1] <= 400.0 && est[2] <= 20.0,
            "{est:?}"
        );
        id.step(&PeriodInput {
            speed_mps: f64::NAN,
            ..PeriodInput::default()
        });
        assert!(id.phi_hat().iter().all(|v| v.is_finite()));
    }
}
