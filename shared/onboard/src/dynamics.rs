//! Eq. (2)'s forward motion over one step, shared by the simulated chair
//! (`sim::plant`) and the level-ground reference the controller tracks: both
//! must treat stiction and the zero crossing of friction alike.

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
