//! The paper's adaptive controller, eqs. (7)-(8):
//! `tau = Y(x_d'', x_d', th_E) phi_hat - K_D e' - K_P e`,
//! `phi_hat' = -Gamma Y^T S`, `S = e' + lambda e`, `phi = [M, K, mu M]`,
//! with projection of `phi_hat` onto physical bounds.

use crate::params::ControlParams;
use nalgebra::Vector3;

/// What the controller computed this sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AdaptiveOutput {
    /// Total forward torque tau (human plus motor) the chair should get.
    pub tau_nm: f64,
    pub e_m: f64,
    pub e_dot_mps: f64,
    pub s_mps: f64,
}

#[derive(Debug, Clone, Copy)]
pub struct AdaptiveController {
    k_p: f64,
    k_d: f64,
    lambda: f64,
    gamma: Vector3<f64>,
    phi_min: Vector3<f64>,
    phi_max: Vector3<f64>,
    sign_speed: f64,
    wheel_radius_m: f64,
    gravity: f64,
    phi_hat: Vector3<f64>,
}

impl AdaptiveController {
    pub fn new(p: &ControlParams, wheel_radius_m: f64, gravity: f64) -> Self {
        Self {
            k_p: p.k_p,
            k_d: p.k_d,
            lambda: p.lambda,
            gamma: Vector3::from(p.gamma),
            phi_min: Vector3::from(p.phi_min),
            phi_max: Vector3::from(p.phi_max),
            sign_speed: p.friction_sign_speed_mps.max(1e-6),
            wheel_radius_m,
            gravity,
            phi_hat: Vector3::from(p.phi_hat_0),
        }
    }

    /// `[M, K, mu M]` estimates.
    pub fn phi_hat(&self) -> [f64; 3] {
        self.phi_hat.into()
    }

    /// Restart from known estimates (for example the last published ones).
    pub fn set_phi_hat(&mut self, phi: [f64; 3]) {
        self.phi_hat = Vector3::from(phi).zip_zip_map(&self.phi_min, &self.phi_max, |v, lo, hi| {
            if v.is_finite() { v.clamp(lo, hi) } else { lo }
        });
    }

    /// The regressor Y(x_d'', x_d', th_E); the rolling-friction column carries
    /// a smooth sign of the desired speed, so a held chair gets no friction term.
    pub fn regressor(&self, xd_ddot: f64, xd_dot: f64, theta_e: f64) -> Vector3<f64> {
        let r = self.wheel_radius_m;
        let g = self.gravity;
        Vector3::new(
            r * (xd_ddot + g * theta_e.sin()),
            r * xd_dot,
            r * g * theta_e.cos() * (xd_dot / self.sign_speed).tanh(),
        )
    }

    /// One sample. `adapt` false freezes the estimates (hold, safe state).
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        x: f64,
        x_dot: f64,
        x_d: f64,
        xd_dot: f64,
        xd_ddot: f64,
        theta_e: f64,
        t_s: f64,
        adapt: bool,
    ) -> AdaptiveOutput {
        let e = x - x_d;
        let e_dot = x_dot - xd_dot;
        let s = e_dot + self.lambda * e;
        let y = self.regressor(xd_ddot, xd_dot, theta_e);
        let tau = y.dot(&self.phi_hat) - self.k_d * e_dot - self.k_p * e;
        if adapt && s.is_finite() && y.iter().all(|v| v.is_finite()) {
            let phi_dot = -self.gamma.component_mul(&y) * s;
            // Projection onto the box [phi_min, phi_max] (Gamma is diagonal).
            self.phi_hat = (self.phi_hat + phi_dot * t_s).zip_zip_map(
                &self.phi_min,
                &self.phi_max,
                |v, lo, hi| v.clamp(lo, hi),
            );
        }
        AdaptiveOutput {
            tau_nm: tau,
            e_m: e,
            e_dot_mps: e_dot,
            s_mps: s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> ControlParams {
        crate::testutil::chair_config().control
    }

    #[test]
    fn with_true_parameters_and_no_error_it_is_the_inverse_model() {
        let mut c = AdaptiveController::new(&params(), 0.3, 9.81);
        c.set_phi_hat([90.0, 120.0, 0.9]);
        let th = 4f64.to_radians();
        let out = c.step(1.0, 0.8, 1.0, 0.8, 0.5, th, 0.01, false);
        // Eq. (2) with x'' = 0.5, x' = 0.8, moving forward (sign ~ 1).
        let expected = 90.0 * 0.3 * 0.5
            + 120.0 * 0.3 * 0.8
            + 0.9 * 0.3 * 9.81 * th.cos() * (0.8f64 / 0.05).tanh()
            + 90.0 * 0.3 * 9.81 * th.sin();
        assert!((out.tau_nm - expected).abs() < 1e-9);
    }

    #[test]
    fn a_lagging_chair_on_a_slope_raises_the_mass_estimate() {
        let mut c = AdaptiveController::new(&params(), 0.3, 9.81);
        let m0 = c.phi_hat()[0];
        c.step(0.9, 0.7, 1.0, 0.8, 0.0, 4f64.to_radians(), 0.01, true);
        assert!(c.phi_hat()[0] > m0);
    }

    #[test]
    fn estimates_stay_within_their_bounds() {
        let mut c = AdaptiveController::new(&params(), 0.3, 9.81);
        for _ in 0..100_000 {
            c.step(-100.0, -10.0, 0.0, 1.0, 1.0, 0.1, 0.01, true);
        }
        let p = params();
        for i in 0..3 {
            assert!(c.phi_hat()[i] >= p.phi_min[i] && c.phi_hat()[i] <= p.phi_max[i]);
        }
        c.set_phi_hat([f64::NAN, 1e9, -5.0]);
        assert_eq!(c.phi_hat(), [30.0, 400.0, 0.0]);
    }
}
