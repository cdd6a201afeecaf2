//! Eq. (2)'s forward motion over one step, shared by the simulated chair
//! (`sim::plant`) and the level-ground reference the controller tracks: both
//! must treat stiction and the zero crossing of friction alike. And what
//! that motion leaves on the front casters (the anti-tip rule, the estimator).

use crate::params::ChairParams;

/// Result of one integration step of a 1-D body with viscous and Coulomb friction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LongitudinalStep {
    pub v: f64,
    pub dx: f64,
    /// Mean acceleration over the step.
    pub a: f64,
}

/// Advance `m v' = f - k v - cap sgn(v)` over `h` with the force `f` held.
///
/// `cap` is the Coulomb friction (rolling friction plus any brake): when the
/// body is at rest it stays at rest while `|f| <= cap` (stiction), and friction
/// never reverses the motion: a body slowing down stops at zero speed instead
/// of being pushed backwards.
pub fn longitudinal_step(m: f64, k: f64, f: f64, cap: f64, v: f64, h: f64) -> LongitudinalStep {
    let f_c = if v == 0.0 {
        if f.abs() <= cap {
            return LongitudinalStep {
                v: 0.0,
                dx: 0.0,
                a: 0.0,
            };
        }
        f - cap * f.signum()
    } else {
        f - cap * v.signum()
    };
    let (mut v_new, mut dx) = if k > 0.0 {
        let tau = m / k;
        let v_inf = f_c / k;
        let decay = (-h / tau).exp();
        (
            v_inf + (v - v_inf) * decay,
            v_inf * h + (v - v_inf) * tau * (1.0 - decay),
        )
    } else {
        (v + f_c / m * h, v * h + 0.5 * f_c / m * h * h)
    };
    if v != 0.0 && v_new.signum() != v.signum() {
        // Friction changes sign at zero speed: stop there (linear estimate of
        // the crossing), and for the rest of the step start from rest, which
        // moves on only under a force beyond the stiction. A near-zero speed
        // of the wrong sign must not cost a whole step of a strong push.
        let t0 = h * v / (v - v_new);
        let rest = longitudinal_step(m, k, f, cap, 0.0, h - t0);
        dx = 0.5 * v * t0 + rest.dx;
        v_new = rest.v;
    }
    LongitudinalStep {
        v: v_new,
        dx,
        a: (v_new - v) / h,
    }
}

/// Below this speed the chair counts as at rest for its rolling friction's
/// direction (the encoders' resolution: a few mm/s).
const ROLLING_MPS: f64 = 0.005;

/// The front casters' load with the frame down when the wheels get
/// `tau_total_nm` in all (hands, motors), with the centre of mass
/// `com_ahead_m` ahead of the rear axle (`chair.setup` for the rest). The
/// torque both reacts on the frame and accelerates the chair by eq. (2),
/// whose centre of mass lags; about the rear axle (`sim::plant::tip`, the
/// slope's sine cancels):
/// `N = [M g cos th d + h (K v + mu M g cos th sgn v) - tau (1 + h / R)] / L`.
/// The resistance opposes the motion: rolling backwards it lowers the load
/// (a chair rolling back, braked by its motors at the margin this formula
/// once gave with forward friction, lifted its front: 2 h mu M g / L, 38 N
/// for 134 kg); at rest it is none (what holds the chair is the wheels'
/// torque). Negative: the front lifts.
pub fn caster_load_n(
    chair: &ChairParams,
    com_ahead_m: f64,
    slope_rad: f64,
    speed_mps: f64,
    tau_total_nm: f64,
) -> f64 {
    let c = chair;
    let t = &c.setup;
    let (weight_n, resist_n) = weight_and_resistance_n(c, slope_rad, speed_mps);
    (weight_n * com_ahead_m + t.com_above_axle_m * resist_n) / t.caster_base_m
        - tau_total_nm * lift_per_nm(c)
}

/// The weight's component normal to the road and the resistance to
/// rolling at `speed_mps` (viscous, and rolling friction while rolling), N.
fn weight_and_resistance_n(c: &ChairParams, slope_rad: f64, speed_mps: f64) -> (f64, f64) {
    let weight_n = c.mass_kg * c.gravity_mps2 * slope_rad.cos();
    let rolling = if speed_mps.abs() < ROLLING_MPS {
        0.0
    } else {
        speed_mps.signum()
    };
    let resist_n = c.viscous_nspm * speed_mps + c.rolling_mu * weight_n * rolling;
    (weight_n, resist_n)
}

/// The moment pitching the frame up about the rear axle (N m, nose up
/// positive) with its front `pitch_rad` off the road and nothing on the
/// casters, the wheels getting `tau_total_nm` in all (`sim::plant::tip`'s
/// moment with the axle's acceleration by eq. (2)): negative, the front
/// falls back; positive, it stays up or goes on up. At `pitch_rad` 0 it is
/// `-caster_load_n * L`.
pub fn lift_moment_nm(
    chair: &ChairParams,
    com_ahead_m: f64,
    slope_rad: f64,
    pitch_rad: f64,
    speed_mps: f64,
    tau_total_nm: f64,
) -> f64 {
    let c = chair;
    let h = c.setup.com_above_axle_m;
    let (weight_n, resist_n) = weight_and_resistance_n(c, slope_rad, speed_mps);
    // M (g sin th + a) by eq. (2): what accelerates the chair along the road.
    let along_n = tau_total_nm / c.wheel_radius_m - resist_n;
    let (sin, cos) = pitch_rad.sin_cos();
    -weight_n * (com_ahead_m * cos - h * sin)
        + along_n * (com_ahead_m * sin + h * cos)
        + tau_total_nm
}

/// The torque that holds the chair at rest on `slope_rad` (N m, both wheels).
pub fn hold_nm(chair: &ChairParams, slope_rad: f64) -> f64 {
    chair.mass_kg * chair.gravity_mps2 * chair.wheel_radius_m * slope_rad.sin()
}

/// The deceleration (m/s^2, along the slope) wheels limited to
/// `tau_max_total_nm` can give a chair rolling back down `slope_rad` while
/// its casters keep `keep_n` (the resistance's help left out): the torque
/// beyond the hold that the casters' load held at rest affords, over `M R`.
/// 0 where the chair held at rest would already keep less than `keep_n`.
pub fn rollback_stop_mps2(
    chair: &ChairParams,
    com_ahead_m: f64,
    slope_rad: f64,
    keep_n: f64,
    tau_max_total_nm: f64,
) -> f64 {
    let hold = hold_nm(chair, slope_rad);
    let held_n = caster_load_n(chair, com_ahead_m, slope_rad, 0.0, hold);
    let beyond_nm = ((held_n - keep_n) / lift_per_nm(chair)).min(tau_max_total_nm - hold);
    (beyond_nm / (chair.mass_kg * chair.wheel_radius_m)).max(0.0)
}

/// How much the casters' load falls per N m on the wheels (N per N m).
pub fn lift_per_nm(chair: &ChairParams) -> f64 {
    let t = &chair.setup;
    (1.0 + t.com_above_axle_m / chair.wheel_radius_m) / t.caster_base_m
}

/// The centre of mass ahead of the axle at which `tau_total_nm` just lifts
/// the front (`caster_load_n` = 0): what a lift teaches of the setup.
pub fn com_ahead_balanced_m(
    chair: &ChairParams,
    slope_rad: f64,
    speed_mps: f64,
    tau_total_nm: f64,
) -> f64 {
    let l = chair.setup.caster_base_m;
    let weight_n = chair.mass_kg * chair.gravity_mps2 * slope_rad.cos();
    // The load is linear in d: N(d) = N(0) + weight d / L.
    -caster_load_n(chair, 0.0, slope_rad, speed_mps, tau_total_nm) * l / weight_n
}

/// The grade the rear wheels roll on by eq. (2): what the wheels got (the
/// hands' and the drives' torque) against the chair's acceleration and its
/// resistance, low-passed over `WheelGrade::FOLLOW_S`. Known only while
/// rolling (at rest the friction holds what it holds) with every input at
/// hand. The estimator bounds the road by it rolling back; the anti-tip
/// rule takes what it says off the casters.
#[derive(Debug, Clone)]
pub struct WheelGrade {
    k: f64,
    sin: Option<f64>,
}

impl WheelGrade {
    /// Rolling slower than this the rolling friction's direction is in doubt.
    pub const FROM_MPS: f64 = 0.05;
    /// Followed over this long (the acceleration's noise).
    pub const FOLLOW_S: f64 = 0.05;

    pub fn new(t_s: f64) -> Self {
        Self {
            k: (t_s / Self::FOLLOW_S).min(1.0),
            sin: None,
        }
    }

    /// This tick's sine of the grade (`None`: not rolling, an input not
    /// known, or not `usable`). `cos_slope` weighs the rolling friction.
    pub fn step(
        &mut self,
        c: &ChairParams,
        tau_total_nm: f64,
        speed_mps: f64,
        accel_mps2: f64,
        cos_slope: f64,
        usable: bool,
    ) -> Option<f64> {
        let known = [tau_total_nm, speed_mps, accel_mps2, cos_slope]
            .iter()
            .all(|v| v.is_finite());
        if !(usable && known && speed_mps.abs() > Self::FROM_MPS) {
            self.sin = None;
            return None;
        }
        let weight = c.mass_kg * c.gravity_mps2;
        let resist =
            c.viscous_nspm * speed_mps + c.rolling_mu * weight * cos_slope * speed_mps.signum();
        let sin = ((tau_total_nm / c.wheel_radius_m - resist - c.mass_kg * accel_mps2) / weight)
            .clamp(-1.0, 1.0);
        let last = self.sin.unwrap_or(sin);
        let now = last + self.k * (sin - last);
        self.sin = Some(now);
        Some(now)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::chair_config;

    #[test]
    fn the_lift_moment_level_with_the_road_is_the_casters_load_over_the_base() {
        let c = chair_config().chair;
        for (slope, v, tau) in [(0.0, 0.0, 0.0), (0.1, 0.8, 40.0), (0.15, -0.3, 60.0)] {
            let n = caster_load_n(&c, 0.12, slope, v, tau);
            let m = lift_moment_nm(&c, 0.12, slope, 0.0, v, tau);
            assert!((m + n * c.setup.caster_base_m).abs() < 1e-9, "{m} {n}");
        }
        // Up past the balance (atan(d / h)) the weight holds it up.
        let d = 0.12;
        let balance = (d / c.setup.com_above_axle_m).atan();
        assert!(lift_moment_nm(&c, d, 0.0, balance - 0.05, 0.0, 0.0) < 0.0);
        assert!(lift_moment_nm(&c, d, 0.0, balance + 0.05, 0.0, 0.0) > 0.0);
    }
}
