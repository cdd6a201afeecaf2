//! A person propelling the chair by the push rims, with published
//! parameters (docs/USERS.md cites them and marks the assumptions): pushes at
//! a cadence with a contact phase, torque bounded by the person's strength and
//! falling as the rim speed rises (a hand cannot push a rim faster than it can
//! move), regulation towards a self-selected speed through a perception lag,
//! with an effort bounded by what the person is willing to give, arm
//! asymmetry, hands-free episodes, and braking with the hands when the chair
//! runs too fast.

use crate::plant::Human;
use crate::scenario::PropulsionUserParams;

#[derive(Debug, Clone)]
pub struct PropulsionUser {
    p: PropulsionUserParams,
    /// Share of strength of the current push, in [0, comfort_effort].
    effort: f64,
    push: i64,
    perceived_mps: f64,
    last_t: Option<f64>,
    hands_on: bool,
    /// Heading at the first push (what the person keeps), the latest seen,
    /// and the steering balance of the current push.
    heading_goal_rad: Option<f64>,
    heading: (f64, f64),
    steer: f64,
    /// What both hands may put on the rims before the front comes up.
    lift_nm: f64,
}

/// The share of the front-lifting torque a person pushes up to at most
/// (assumption: they feel the front go light and keep a fifth in hand).
const LIGHT_FRONT_SHARE: f64 = 0.8;

impl PropulsionUser {
    pub fn new(p: &PropulsionUserParams) -> Self {
        Self {
            effort: p.initial_effort.clamp(0.0, p.comfort_effort),
            p: p.clone(),
            push: -1,
            perceived_mps: 0.0,
            last_t: None,
            hands_on: false,
            heading_goal_rad: None,
            heading: (0.0, 0.0),
            lift_nm: f64::INFINITY,
            steer: 0.0,
        }
    }

    /// Share of strength the person gives now.
    pub fn effort(&self) -> f64 {
        self.effort
    }

    fn hands_free_at(&self, t: f64) -> bool {
        self.p.hands_free.iter().any(|[a, b]| t >= *a && t < *b)
    }

    /// What one hand can add on a rim moving at `speed` (linear
    /// force-velocity relation: nothing at `max_hand_speed_mps`).
    fn velocity_factor(&self, speed: f64) -> f64 {
        (1.0 - speed.max(0.0) / self.p.max_hand_speed_mps).clamp(0.0, 1.0)
    }
}

impl Human for PropulsionUser {
    fn torque(&mut self, t: f64, speed: f64) -> [f64; 2] {
        let p = &self.p;
        // Speed as the person perceives it: a first-order lag.
        let dt = self.last_t.map_or(0.0, |last| (t - last).max(0.0));
        self.last_t = Some(t);
        let k = if p.reaction_s > 0.0 {
            1.0 - (-dt / p.reaction_s).exp()
        } else {
            1.0
        };
        self.perceived_mps += k * (speed - self.perceived_mps);
        self.hands_on = false;
        if t < p.start_s || self.hands_free_at(t) {
            return [0.0; 2];
        }
        let sides = |steer: f64| {
            let bias = (p.asymmetry + steer).clamp(-0.9, 0.9);
            [1.0 + bias, 1.0 - bias]
        };
        let over = self.perceived_mps - p.target_speed_mps - p.brake_margin_mps;
        if over > 0.0 {
            // Too fast: the hands grip the rims and brake.
            self.hands_on = true;
            let per_hand = (p.brake_gain_nm_per_mps * over).min(p.strength_nm);
            return sides(self.steer).map(|s| -(s * per_hand).min(p.strength_nm));
        }
        let cycles = (t - p.start_s) * p.cadence_hz;
        let push = cycles.floor() as i64;
        if push != self.push {
            // Each push is set from the speed perceived as it begins: bounded
            // by what the person is willing to give, never escalating.
            if self.push >= 0 && p.target_speed_mps > 0.0 {
                let shortfall = (p.target_speed_mps - self.perceived_mps) / p.target_speed_mps;
                self.effort =
                    (self.effort + p.regulation_gain * shortfall).clamp(0.0, p.comfort_effort);
            }
            self.push = push;
            // And the hands' balance, to bring the heading back: more on the
            // left turns right (a turn to the left is a positive yaw).
            let (yaw, rate) = self.heading;
            let goal = *self.heading_goal_rad.get_or_insert(yaw);
            self.steer =
                (p.heading_gain_per_rad * (yaw - goal + p.heading_lead_s * rate)).clamp(-0.5, 0.5);
        }
        let phase = cycles - cycles.floor();
        if phase >= p.contact_fraction {
            return [0.0; 2];
        }
        self.hands_on = true;
        let shape = (std::f64::consts::PI * phase / p.contact_fraction).sin();
        let per_hand = self.effort * p.strength_nm * shape * self.velocity_factor(speed);
        // A person who rides their chair keeps the front down: they push no
        // harder than a share of what lifts it (an active user leans into
        // a climb instead; not modelled).
        let per_hand = per_hand.min(0.5 * LIGHT_FRONT_SHARE * self.lift_nm);
        sides(self.steer).map(|s| (s * per_hand).min(p.strength_nm))
    }

    fn hands_on(&self) -> bool {
        self.hands_on
    }

    fn see_heading(&mut self, yaw_rad: f64, yaw_rate_radps: f64) {
        self.heading = (yaw_rad, yaw_rate_radps);
    }

    fn feel_front(&mut self, lift_nm: f64) {
        self.lift_nm = lift_nm;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person() -> PropulsionUserParams {
        PropulsionUserParams {
            cadence_hz: 1.0,
            contact_fraction: 0.4,
            target_speed_mps: 1.0,
            strength_nm: 60.0,
            comfort_effort: 0.5,
            initial_effort: 0.3,
            regulation_gain: 0.3,
            reaction_s: 0.25,
            max_hand_speed_mps: 3.5,
            asymmetry: 0.1,
            heading_gain_per_rad: 0.0,
            heading_lead_s: 0.5,
            brake_margin_mps: 0.3,
            brake_gain_nm_per_mps: 30.0,
            start_s: 0.0,
            hands_free: vec![[20.0, 25.0]],
        }
    }

    /// Drive the user at a fixed chair speed for `seconds`, at 1 kHz.
    fn drive(u: &mut PropulsionUser, from: f64, seconds: f64, speed: f64) -> Vec<[f64; 2]> {
        (0..(seconds * 1000.0) as usize)
            .map(|i| u.torque(from + i as f64 * 1e-3, speed))
            .collect()
    }

    #[test]
    fn a_person_who_turned_left_pushes_the_left_hand_harder_to_come_back() {
        let mut p = person();
        p.asymmetry = 0.0;
        p.heading_gain_per_rad = 2.0;
        p.heading_lead_s = 0.0;
        let mut u = PropulsionUser::new(&p);
        u.see_heading(0.3, 0.0);
        let [l, r] = u.torque(0.2, 0.0);
        assert!(
            (l - r).abs() < 1e-12,
            "the first push keeps the heading it starts with"
        );
        // Turned 0.1 rad to the left by the next push: 20 % more on the left.
        u.see_heading(0.4, 0.0);
        let [l, r] = u.torque(1.2, 0.0);
        assert!((l / r - 1.2 / 0.8).abs() < 1e-9, "{l} {r}");
    }

    #[test]
    fn pushes_in_the_contact_phase_with_the_left_hand_stronger() {
        let mut u = PropulsionUser::new(&person());
        let [l, r] = u.torque(0.2, 0.0);
        assert!(u.hands_on());
        // Mid-contact, at rest: 0.3 of 60 N m, 10 % more on the left.
        assert!((l - 0.3 * 60.0 * 1.1).abs() < 1e-9, "{l}");
        assert!((r - 0.3 * 60.0 * 0.9).abs() < 1e-9, "{r}");
        assert_eq!(u.torque(0.6, 0.0), [0.0; 2]);
        assert!(!u.hands_on());
    }

    #[test]
    fn a_hand_cannot_push_a_rim_faster_than_it_moves() {
        // A target above these speeds: no braking, only the hands' limit.
        let p = PropulsionUserParams {
            target_speed_mps: 5.0,
            asymmetry: 0.0,
            ..person()
        };
        let mut u = PropulsionUser::new(&p);
        let [half, _] = u.torque(0.2, 1.75);
        assert!(
            (half - 0.5 * 0.3 * 60.0).abs() < 1e-9,
            "half at half the top speed: {half}"
        );
        let mut u = PropulsionUser::new(&p);
        assert_eq!(
            u.torque(0.2, 3.5),
            [0.0, 0.0],
            "nothing at the hand's top speed"
        );
    }

    /// A chair that never gets faster (held by a brake or a governor): the
    /// person's effort rises to what they are willing to give, no further;
    /// torque per hand never beyond their strength.
    #[test]
    fn effort_is_bounded_however_long_the_chair_stays_slow() {
        let mut u = PropulsionUser::new(&person());
        let torques = drive(&mut u, 0.0, 19.0, 0.0);
        assert!((u.effort() - 0.5).abs() < 1e-12, "{}", u.effort());
        let peak = torques.iter().flatten().fold(0.0f64, |m, t| m.max(t.abs()));
        assert!(peak <= 60.0 * 0.5 * 1.1 + 1e-9, "{peak}");
    }

    #[test]
    fn a_chair_too_fast_is_braked_by_the_hands_within_strength() {
        let mut u = PropulsionUser::new(&person());
        let torques = drive(&mut u, 0.0, 2.0, 3.0);
        let [l, r] = *torques.last().unwrap();
        assert!(u.hands_on());
        assert!(l < 0.0 && r < 0.0, "{l} {r}");
        assert!(l.abs() <= 60.0 && r.abs() <= 60.0);
    }

    #[test]
    fn hands_free_episodes_are_hands_off() {
        let mut u = PropulsionUser::new(&person());
        drive(&mut u, 0.0, 20.0, 1.0);
        assert_eq!(u.torque(21.2, 1.0), [0.0; 2]);
        assert!(!u.hands_on());
    }
}
