//! Simulated users: a person propelling the chair by the push rims
//! ([`propulsion`]), the paper's periodic push strokes regulated towards a
//! target speed, a recorded torque profile, or nobody.

pub mod propulsion;

pub use propulsion::PropulsionUser;

use crate::plant::Human;
use crate::scenario::{StrokeUserParams, TorqueProfile, UserParams};

/// Push strokes at `stroke_hz` with a half-sine contact phase; the peak of the
/// next stroke is raised or lowered by how far the last stroke's mean speed
/// fell short of the target (a person pushing "at a constant pace").
#[derive(Debug, Clone)]
pub struct StrokeUser {
    p: StrokeUserParams,
    peak_nm: f64,
    stroke: i64,
    speed_sum: f64,
    speed_samples: u32,
    hands_on: bool,
}

impl StrokeUser {
    pub fn new(p: &StrokeUserParams) -> Self {
        Self {
            p: p.clone(),
            peak_nm: p.initial_peak_nm,
            stroke: -1,
            speed_sum: 0.0,
            speed_samples: 0,
            hands_on: false,
        }
    }

    fn hands_free_at(&self, t: f64) -> bool {
        self.p.hands_free.iter().any(|[a, b]| t >= *a && t < *b)
    }
}

impl Human for StrokeUser {
    fn torque(&mut self, t: f64, speed: f64) -> [f64; 2] {
        let p = &self.p;
        self.hands_on = false;
        if t < p.start_s || self.hands_free_at(t) {
            // Hands off: a later stroke starts from the current amplitude, fresh average.
            self.speed_samples = 0;
            self.speed_sum = 0.0;
            return [0.0; 2];
        }
        let cycles = (t - p.start_s) * p.stroke_hz;
        let stroke = cycles.floor() as i64;
        if stroke != self.stroke {
            if self.speed_samples > 0 {
                let mean = self.speed_sum / f64::from(self.speed_samples);
                self.peak_nm = (self.peak_nm
                    + p.regulation_nm_per_mps * (p.target_speed_mps - mean))
                    .clamp(0.0, p.max_peak_nm);
            }
            self.stroke = stroke;
            self.speed_sum = 0.0;
            self.speed_samples = 0;
        }
        self.speed_sum += speed;
        self.speed_samples += 1;
        let phase = cycles - cycles.floor();
        if phase >= p.contact_fraction {
            return [0.0; 2];
        }
        self.hands_on = true;
        let total = self.peak_nm * (std::f64::consts::PI * phase / p.contact_fraction).sin();
        [
            0.5 * total * (1.0 + p.steer_bias),
            0.5 * total * (1.0 - p.steer_bias),
        ]
    }

    fn hands_on(&self) -> bool {
        self.hands_on
    }
}

/// A recorded push-rim torque profile, linearly interpolated, zero outside it.
#[derive(Debug, Clone)]
pub struct ProfileUser {
    profile: TorqueProfile,
    hands_on: bool,
}

impl ProfileUser {
    /// Hands count as on the rims above this total torque.
    const HANDS_ON_NM: f64 = 0.5;

    pub fn new(profile: &TorqueProfile) -> Self {
        Self {
            profile: profile.clone(),
            hands_on: false,
        }
    }
}

impl Human for ProfileUser {
    fn torque(&mut self, t: f64, _speed: f64) -> [f64; 2] {
        let p = &self.profile;
        let n = p.time_s.len();
        let value = if n == 0 || t < p.time_s[0] || t > p.time_s[n - 1] {
            [0.0; 2]
        } else {
            let i = p.time_s.partition_point(|x| *x <= t).clamp(1, n - 1);
            let (t0, t1) = (p.time_s[i - 1], p.time_s[i]);
            let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
            let lerp = |v: &[f64]| v[i - 1] + (v[i] - v[i - 1]) * f.clamp(0.0, 1.0);
            [lerp(&p.left_nm), lerp(&p.right_nm)]
        };
        self.hands_on = (value[0] + value[1]).abs() > Self::HANDS_ON_NM;
        value
    }

    fn hands_on(&self) -> bool {
        self.hands_on
    }
}

/// Nobody pushes.
#[derive(Debug, Clone, Default)]
pub struct NoUser;

impl Human for NoUser {
    fn torque(&mut self, _t: f64, _speed: f64) -> [f64; 2] {
        [0.0; 2]
    }
    fn hands_on(&self) -> bool {
        false
    }
}

/// The fastest a modelled hand's torque changes on its rim (N m/s,
/// assumption): 3.4 times the steepest change in the SmartWheel records
/// (2.9 N m within 10 ms, docs/USERS.md), room for a strong person on a
/// ramp (the records are of level pushing).
/// Without it a hands-free episode ending mid-push put the half-sine's
/// 20 N m on the rims at once, a jump no hand makes (and one the
/// estimator's `rim_jump` check takes for a sensor's fault).
pub const HAND_RATE_NM_PER_S: f64 = 1000.0;

/// A modelled person whose hands change their torque no faster than
/// [`HAND_RATE_NM_PER_S`].
#[derive(Debug, Clone)]
pub struct Hands<H> {
    person: H,
    last: Option<(f64, [f64; 2])>,
}

impl<H: Human> Hands<H> {
    pub fn new(person: H) -> Self {
        Self { person, last: None }
    }
}

impl<H: Human> Human for Hands<H> {
    fn torque(&mut self, t: f64, speed: f64) -> [f64; 2] {
        let wanted = self.person.torque(t, speed);
        let (last_t, last) = self.last.unwrap_or((t, [0.0; 2]));
        let step = HAND_RATE_NM_PER_S * (t - last_t).max(0.0);
        let out = [0, 1].map(|i| last[i] + (wanted[i] - last[i]).clamp(-step, step));
        self.last = Some((t, out));
        out
    }

    fn hands_on(&self) -> bool {
        self.person.hands_on()
    }

    fn see_heading(&mut self, yaw_rad: f64, yaw_rate_radps: f64) {
        self.person.see_heading(yaw_rad, yaw_rate_radps);
    }

    fn feel_front(&mut self, lift_nm: f64) {
        self.person.feel_front(lift_nm);
    }
}

/// The user a scenario describes (a recording's hands as recorded).
pub fn from_params(p: &UserParams) -> Box<dyn Human> {
    match p {
        UserParams::Strokes(s) => Box::new(Hands::new(StrokeUser::new(s))),
        UserParams::Propulsion(p) => Box::new(Hands::new(PropulsionUser::new(p))),
        UserParams::Csv { profile, .. } | UserParams::Smartwheel { profile, .. } => {
            Box::new(ProfileUser::new(profile))
        }
        UserParams::None => Box::new(NoUser),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strokes() -> StrokeUserParams {
        StrokeUserParams {
            stroke_hz: 0.5,
            contact_fraction: 0.4,
            target_speed_mps: 1.0,
            initial_peak_nm: 40.0,
            max_peak_nm: 100.0,
            regulation_nm_per_mps: 20.0,
            steer_bias: 0.2,
            start_s: 0.0,
            hands_free: vec![[10.0, 12.0]],
        }
    }

    #[test]
    fn pushes_in_the_contact_phase_only_and_steers_with_the_bias() {
        let mut u = StrokeUser::new(&strokes());
        let [l, r] = u.torque(0.4, 1.0);
        assert!(u.hands_on());
        assert!((l + r - 40.0).abs() < 1e-9, "peak at mid-contact");
        assert!(l > r);
        assert_eq!(u.torque(1.0, 1.0), [0.0; 2]);
        assert!(!u.hands_on());
        assert_eq!(u.torque(10.4, 1.0), [0.0; 2], "hands-free interval");
    }

    #[test]
    fn a_slow_chair_makes_the_next_stroke_stronger() {
        let mut u = StrokeUser::new(&strokes());
        let mut t = 0.0;
        while t < 2.0 {
            u.torque(t, 0.5);
            t += 0.01;
        }
        let [l, r] = u.torque(2.4, 0.5);
        assert!((l + r - (40.0 + 20.0 * 0.5)).abs() < 1e-6);
    }

    #[test]
    fn hands_change_their_torque_no_faster_than_a_hand() {
        // Hands free until mid-stroke: the half-sine's peak is not there at once.
        let mut p = strokes();
        p.hands_free = vec![[0.0, 0.4]];
        let mut u = Hands::new(StrokeUser::new(&p));
        let (mut last, mut steepest) = (u.torque(0.0, 0.0), 0.0f64);
        for k in 1..250 {
            let now = u.torque(k as f64 * 0.002, 0.0);
            steepest = steepest
                .max((now[0] - last[0]).abs())
                .max((now[1] - last[1]).abs());
            last = now;
        }
        assert!(steepest <= HAND_RATE_NM_PER_S * 0.002 + 1e-12, "{steepest}");
        assert!(
            last[0] > 15.0,
            "the push still comes (20 N m at 0.4 s): {last:?}"
        );
    }

    #[test]
    fn a_profile_is_interpolated_and_zero_outside() {
        let mut u = ProfileUser::new(&TorqueProfile {
            time_s: vec![0.0, 1.0],
            left_nm: vec![0.0, 10.0],
            right_nm: vec![0.0, 20.0],
        });
        assert_eq!(u.torque(0.5, 0.0), [5.0, 10.0]);
        assert_eq!(u.torque(2.0, 0.0), [0.0, 0.0]);
    }
}
