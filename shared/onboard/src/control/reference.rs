//! The level-ground reference: the chair the user should feel, driven by the
//! measured push-rim torque, `M_r x_d'' + K_r x_d' + mu_r M_r g sgn = tau_H / R`
//! (no rolling backwards: stiction), and its yaw counterpart driven by the
//! difference of the rim torques.

use crate::dynamics::longitudinal_step;
use crate::params::ReferenceDynamics;

/// Desired motion at the current sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Desired {
    pub x_m: f64,
    pub v_mps: f64,
    /// Acceleration the reference has over the coming period.
    pub a_mps2: f64,
    pub yaw_rad: f64,
    pub yaw_rate_radps: f64,
    pub yaw_accel_radps2: f64,
}

#[derive(Debug, Clone, Copy)]
pub struct LevelGroundReference {
    p: ReferenceDynamics,
    wheel_radius_m: f64,
    track_width_m: f64,
    gravity: f64,
    /// The reference never asks for more speed than this (either direction).
    speed_max_mps: f64,
    d: Desired,
    /// Direction of the last motion of the reference (+1 forward, -1 backward, 0 none).
    last_direction: f64,
}

impl LevelGroundReference {
    pub fn new(
        p: &ReferenceDynamics,
        wheel_radius_m: f64,
        track_width_m: f64,
        gravity: f64,
        speed_max_mps: f64,
    ) -> Self {
        Self {
            p: *p,
            wheel_radius_m,
            track_width_m,
            gravity,
            speed_max_mps,
            d: Desired::default(),
            last_direction: 0.0,
        }
    }

    /// Restart the reference from the measured motion (after a hold or a safe stop).
    pub fn resync(&mut self, x_m: f64, v_mps: f64, yaw_rad: f64, yaw_rate_radps: f64) {
        self.d = Desired {
            x_m,
            v_mps: v_mps.clamp(-self.speed_max_mps, self.speed_max_mps),
            a_mps2: 0.0,
            yaw_rad,
            yaw_rate_radps,
            yaw_accel_radps2: 0.0,
        };
    }

    /// Desired motion now given the rim torques now; advances the reference by `t_s`.
    pub fn step(&mut self, tau_h_nm: [f64; 2], t_s: f64) -> Desired {
        let p = &self.p;
        let r = self.wheel_radius_m;
        let f = (tau_h_nm[0] + tau_h_nm[1]) / r;
        let cap = p.rolling_mu * p.mass_kg * self.gravity;
        let step = longitudinal_step(p.mass_kg, p.viscous_nspm, f, cap, self.d.v_mps, t_s);
        let v_next = step.v.clamp(-self.speed_max_mps, self.speed_max_mps);
        let a = (v_next - self.d.v_mps) / t_s;
        let moment = 0.5 * self.track_width_m * (tau_h_nm[1] - tau_h_nm[0]) / r;
        let yaw_accel = (moment - p.yaw_damping_nms * self.d.yaw_rate_radps) / p.yaw_inertia_kgm2;
        let now = Desired {
            a_mps2: a,
            yaw_accel_radps2: yaw_accel,
            ..self.d
        };
        // Trapezoidal position update keeps x_d consistent with the speed clamp.
        if v_next != 0.0 {
            self.last_direction = v_next.signum();
        }
        self.d.x_m += 0.5 * (self.d.v_mps + v_next) * t_s;
        self.d.v_mps = v_next;
        self.d.yaw_rad += self.d.yaw_rate_radps * t_s + 0.5 * yaw_accel * t_s * t_s;
        self.d.yaw_rate_radps += yaw_accel * t_s;
        now
    }

    /// A chair that coasts to a stop with the hands off stays where it stopped:
    /// when the chair is ahead of the reference and either has stopped or the
    /// reference is already at rest, the reference comes to rest at the chair
    /// instead of pulling it back (on a slope: rolling it back).
    pub fn rest_where_the_chair_stops(&mut self, x_m: f64, chair_stopped: bool) {
        let ahead = (x_m - self.d.x_m) * self.last_direction > 0.0;
        if ahead && (self.d.v_mps == 0.0 || chair_stopped) {
            self.d.x_m = x_m;
            self.d.v_mps = 0.0;
        }
    }

    pub fn desired(&self) -> &Desired {
        &self.d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference() -> LevelGroundReference {
        let p = ReferenceDynamics {
            mass_kg: 90.0,
            viscous_nspm: 120.0,
            rolling_mu: 0.01,
            yaw_inertia_kgm2: 6.0,
            yaw_damping_nms: 15.0,
        };
        LevelGroundReference::new(&p, 0.3, 0.56, 9.81, 1.5)
    }

    #[test]
    fn reaches_the_level_ground_steady_speed() {
        let mut r = reference();
        // 30 N m total: (30/0.3 - 0.01*90*9.81)/120 m/s.
        for _ in 0..2000 {
            r.step([15.0, 15.0], 0.01);
        }
        let expected = (30.0 / 0.3 - 0.01 * 90.0 * 9.81) / 120.0;
        assert!((r.desired().v_mps - expected).abs() < 1e-6);
    }

    #[test]
    fn stops_when_the_user_lets_go_and_never_rolls_backwards() {
        let mut r = reference();
        for _ in 0..100 {
            r.step([20.0, 20.0], 0.01);
        }
        let mut min_v = f64::MAX;
        for _ in 0..1000 {
            let d = r.step([0.0, 0.0], 0.01);
            min_v = min_v.min(d.v_mps);
        }
        assert_eq!(r.desired().v_mps, 0.0);
        assert!(min_v >= 0.0);
        let x = r.desired().x_m;
        r.step([0.0, 0.0], 0.01);
        assert_eq!(r.desired().x_m, x);
    }

    #[test]
    fn a_chair_coasting_past_the_rest_position_moves_it_but_never_backwards() {
        let mut r = reference();
        for _ in 0..100 {
            r.step([20.0, 20.0], 0.01);
        }
        for _ in 0..1000 {
            r.step([0.0, 0.0], 0.01);
        }
        let rest = r.desired().x_m;
        r.rest_where_the_chair_stops(rest + 0.02, false);
        assert_eq!(r.desired().x_m, rest + 0.02);
        r.rest_where_the_chair_stops(rest - 0.05, true);
        assert_eq!(
            r.desired().x_m,
            rest + 0.02,
            "a chair rolling back is held, not followed"
        );
    }

    #[test]
    fn is_clamped_to_the_speed_limit() {
        let mut r = reference();
        for _ in 0..2000 {
            r.step([200.0, 200.0], 0.01);
        }
        assert!((r.desired().v_mps - 1.5).abs() < 1e-12);
    }

    #[test]
    fn pushing_the_left_rim_harder_turns_right() {
        let mut r = reference();
        for _ in 0..100 {
            r.step([20.0, 10.0], 0.01);
        }
        assert!(r.desired().yaw_rad < 0.0);
    }
}
