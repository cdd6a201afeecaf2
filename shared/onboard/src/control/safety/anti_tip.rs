//! The anti-tip rule (docs/ARCHITECTURE.md, "Holding near the tip"): the
//! casters' load the chair keeps by its setup, what the motors may give
//! forward within the margin, how they stop a rollback and when the brake
//! may take over, the setup learnt from a lift, and a slope too steep to
//! hold on.

use super::{SafetyInput, SafetyLayer, SafetyOutput, TipView};
use crate::dynamics::{caster_load_n, com_ahead_balanced_m, hold_nm, lift_per_nm};
use crate::params::AntiTipParams;
use msgs::{EstimateFlags, SafetyReason};

/// The frame's rate is followed over this long (the slope estimate's
/// noise, a few hundredths of a degree a tick, is a degree a second).
const FRAME_RATE_S: f64 = 0.05;

/// How far a frame turning nose up onto a ramp may carry its front up by
/// its own momentum once the rear wheels reach the ramp and its turn stops
/// (half of what counts as the front up): the casters' load, less the
/// margin, must stop it within this (`turning_margin_n`).
const TURN_LIFT_DEG: f64 = 0.25;

/// Once too steep to hold on, a slope is one the chair can be held on again
/// when it could be held with the margin on one this much steeper (the
/// slope estimate's noise at rest is about 0.1 deg).
const STEEP_HYSTERESIS_DEG: f64 = 0.5;

/// The pitch a brake's jolt may give the frame (`brake_may_stop`): half
/// of what counts as the front up (0.5 deg), for the setup's error.
const JOLT_PITCH_DEG: f64 = 0.25;

/// Rolling back this much faster than `CREEP_TIME_S` ago with the motors
/// at their cap throughout, the chair is not being stopped (the speed
/// estimate's noise is a few mm/s).
const GAINING_BACK_MPS: f64 = 0.005;

/// The fastest a chair still going up may be braked (`brake_may_stop`):
/// a stop from 5 cm/s is gentle, and a 180 kg chair its motors could not
/// hold, caught only rolling back, ran down 4.7 m to 0.97 m/s.
const UPHILL_STOP_MPS: f64 = 0.05;

impl SafetyLayer {
    /// The casters' load with the frame down when the wheels get
    /// `tau_total` in all, by the setup the rule uses (`dynamics::caster_load_n`),
    /// less what the frame's tilt beyond the wheels' grade takes off it.
    pub(super) fn caster_load_n(&self, i: &SafetyInput, tau_total: f64) -> f64 {
        caster_load_n(
            &self.chair,
            self.tip_ahead_m,
            i.slope_rad,
            i.speed_mps,
            tau_total,
        ) - self.road.shortfall_n(i, self.p.rollback_speed_mps)
    }

    pub(super) fn remember_torque(&mut self, tau_total: f64, motors_forward: bool) {
        self.recent_torque.push((tau_total, motors_forward));
    }

    /// The front came up while the motors pushed forward, and the rule had
    /// not predicted it: the setup is not the one configured (measured
    /// wrong, or the user moved). The largest torque of the lift's lead-up
    /// lifted it at most, so the centre of mass sits no further ahead than
    /// that torque balances (`N = 0`); the rule keeps 10 % below that from
    /// now on (until the controller restarts: the setup should be measured
    /// again), but never below the measured setup less its error
    /// (`anti_tip.setup_error_m`). Learnt only once the estimator tells the
    /// lift was one (`CASTER_LANDED`: the front came down soon, before the
    /// chair had rolled half a wheelbase): a crease or a lip under the
    /// casters pitches the frame as a lift does, and taught a standard
    /// setup it was an active one (issue 33). A lift by hand with the
    /// motors idle teaches nothing.
    pub(super) fn learn_from_lift(&mut self, i: &SafetyInput) {
        let lifted = i.flags.contains(EstimateFlags::CASTER_LIFT);
        let onset = lifted && !self.was_lifted;
        self.was_lifted = lifted;
        if !self.p.anti_tip.enabled {
            return;
        }
        if i.flags.contains(EstimateFlags::CASTER_LANDED) {
            if let Some(lesson) = self.lift_lesson_m.take() {
                self.tip_ahead_m = self.tip_ahead_m.min(lesson.max(self.tip_ahead_least_m));
            }
        } else if !lifted {
            self.lift_lesson_m = None;
        }
        if !onset {
            return;
        }
        let Some(peak) = self
            .recent_torque
            .iter()
            .filter(|(_, motors_forward)| *motors_forward)
            .map(|(tau, _)| *tau)
            .reduce(f64::max)
        else {
            return;
        };
        let balanced = com_ahead_balanced_m(&self.chair, i.slope_rad, i.speed_mps, peak);
        if balanced.is_finite() {
            self.lift_lesson_m = Some((0.9 * balanced).max(0.0));
        }
    }

    /// What the casters carry with the chair held at rest on this slope by
    /// its wheels (motors or brake holding `M g R sin th`): below the margin
    /// the chair cannot be held there with its casters down
    /// (docs/ARCHITECTURE.md, "Holding near the tip").
    pub(super) fn held_load_n(&self, i: &SafetyInput) -> f64 {
        let held = SafetyInput {
            speed_mps: 0.0,
            ..*i
        };
        // At rest the frame's tilt over the wheels' grade takes nothing
        // off: the hold is what the wheels' own grade asks.
        self.caster_load_n(&held, hold_nm(&self.chair, i.slope_rad))
            + self.road.shortfall_n(i, self.p.rollback_speed_mps)
    }

    /// Facing up a slope the chair cannot be held on with its casters
    /// down: the casters held at rest would keep less than the margin (and,
    /// once too steep, until they would on a slope `STEEP_HYSTERESIS_DEG`
    /// steeper: at the boundary the estimate's noise flipped a heavy chair
    /// between the brake and a descent, and the brake's jolt lifted its
    /// front).
    pub(super) fn update_too_steep(&mut self, i: &SafetyInput) {
        let a = &self.p.anti_tip;
        let judged = SafetyInput {
            slope_rad: i.slope_rad
                + if self.too_steep {
                    STEEP_HYSTERESIS_DEG.to_radians()
                } else {
                    0.0
                },
            ..*i
        };
        self.too_steep =
            a.enabled && i.slope_rad > 0.0 && self.held_load_n(&judged) < a.caster_margin_n;
    }

    pub(super) fn too_steep_to_hold(&self) -> bool {
        self.too_steep
    }

    /// Stopping a chair that rolls back down an uphill slope, and holding
    /// it (docs/ARCHITECTURE.md, "Holding near the tip"). The parking brake
    /// locking moving wheels pitches the frame back (an active setup on 8
    /// degrees went over at 0.29 m/s: fault matrix), so the motors stop it,
    /// braking as hard as the casters' load allows however long it takes,
    /// and the brake closes once it has been still for `hold_after_s`. The
    /// casters keep the margin, or moving faster than half of
    /// `descent_speed_mps` less, down to `descent_floor_n` by that speed.
    /// Only where the motors cannot hold the slope does the brake stop it
    /// at once (at the lowest speed it will have: the motors could only
    /// slow its roll back), and only while it is slow: let go already
    /// rolling back faster, it descends with the motors at their limit
    /// (`STEEP_SLOPE`; the brake's jolt would tip it). Where even at rest the wheels cannot
    /// hold it with the casters keeping the margin (too steep for this
    /// chair, `STEEP_SLOPE`), neither may the brake: the motors brake as
    /// much as the casters allow and the chair descends backwards, its
    /// speed bounded wherever the chair held at rest would keep more than
    /// the floor, until the slope is one it can be held on. (The motors
    /// once gave way to the brake after a second: on 8 degrees the jolt of
    /// it still lifted an active setup.) `None`: the brake holds.
    pub(super) fn stop_with_motors(
        &mut self,
        i: &SafetyInput,
        tau_h_total: f64,
        mut reasons: SafetyReason,
    ) -> Option<SafetyOutput> {
        let a = self.p.anti_tip;
        if !a.enabled || i.slope_rad <= 0.0 {
            return None;
        }
        let holdable = !self.too_steep_to_hold();
        // Still as long as the hill hold waits: a brake closing on a chair
        // the estimate (warming up, lagging) only thinks at rest, 4 cm/s
        // backwards on 12 degrees, lifted a standard setup's front.
        let settled = self.still_s >= self.p.hold_after_s;
        let hold = hold_nm(&self.chair, i.slope_rad);
        let full = 2.0 * self.p.motor_torque_max_nm;
        let motors_hold = hold < full;
        let brake_may_stop = self.brake_may_stop(i);
        let lifted = i.flags.contains(EstimateFlags::CASTER_LIFT);
        // A brake that closed stays closed at rest or slow (a jolt's pitch
        // reads as a steeper slope, its speed as a creep: letting go then
        // was a second jolt).
        let at_rest = i.speed_mps.abs() < self.p.still_speed_mps;
        let mut cap = self.stop_cap_nm(i, tau_h_total);
        // The most the casters' margin lets the motors give does not even
        // hold the chair (a setup near its tip, the rear wheels on a grade
        // below the frame's): rolling, they only slow its roll back.
        let short_of_hold = cap < hold;
        if lifted {
            // The front is up (a jolt, a setup wrong): braking keeps it up,
            // and holding it there tipped a heavy chair over. Let the
            // wheels roll until it lands; then the stop goes on.
            cap = 0.0;
        }
        if i.speed_mps > -self.p.still_speed_mps {
            // Still going up, or still: no more than holds it (its
            // resistance stops it). At rest the estimate's noise (a few
            // mm/s back) once had the full stop's 40 N m a wheel for a
            // tick every few, a jolt of 1.25 m/s^2 (population trial).
            cap = cap.min(hold.max(0.0));
        }
        // Where the motors cannot hold, they brace before the brake closes:
        // its torque then steps from theirs, not from nothing (from nothing,
        // at 2 cm/s, the jolt lifted a heavy chair's front a degree).
        let braced = self.last_common_nm >= 0.9 * cap.min(full);
        let not_stopping = self.not_stopping(i, braced);
        // Where the motors cannot hold it within the margin, or at their
        // cap have not stopped it (a lip's edge under the rear wheels asks
        // more than the slope: the fault-free ramps trial rolled a 154 kg
        // chair back off one, 5 cm, at 40 N m a wheel), the brake does
        // while slow enough: at rest it asks only what the wheels' grade
        // does of the casters.
        let motors_fail = !motors_hold || short_of_hold || not_stopping;
        if (self.braked && (at_rest || brake_may_stop) && !lifted)
            || (holdable && brake_may_stop && (settled || (motors_fail && braced && !lifted)))
        {
            self.at_cap_ticks = 0;
            return None;
        }
        if cap < full {
            reasons.insert(SafetyReason::TIP_LIMIT);
        }
        let per_wheel = (0.5 * cap).min(self.p.motor_torque_max_nm);
        if !holdable || !motors_hold {
            reasons.insert(SafetyReason::STEEP_SLOPE);
        }
        Some(SafetyOutput {
            tau_m_nm: [per_wheel; 2],
            brake: false,
            state: self.state,
            reasons,
            tip: TipView {
                margin_n: self.caster_margin_n(i, tau_h_total + 2.0 * per_wheel),
                given_up_nm: 0.0,
                com_ahead_m: self.tip_ahead_m,
            },
        })
    }

    /// The motors have braked a rollback at their cap for `CREEP_TIME_S`
    /// and the chair rolls back faster than when they began: they are not
    /// stopping it. (Counts this tick's output as at the cap if the last
    /// one was.)
    pub(super) fn not_stopping(&mut self, i: &SafetyInput, braced: bool) -> bool {
        let rolling_back = i.speed_mps < -self.p.still_speed_mps;
        self.at_cap_ticks = if braced && rolling_back {
            self.at_cap_ticks + 1
        } else {
            0
        };
        self.at_cap_ticks >= self.recent_speed.values.len()
            && i.speed_mps < self.recent_speed.oldest() - GAINING_BACK_MPS
    }

    /// The hands brake a rollback up a slope (a forward torque, rolling
    /// back: a push losing the climb, or a grip): the motors help them stop
    /// it, as hard as the stop of the hold would, whatever the law asked,
    /// within the casters' margin (`keep_the_casters_down`, after this).
    /// Left to the hands, unassisted chairs rolled back at 0.3 m/s, too fast
    /// for the brake once let go, and rolled on under the hold for
    /// decimetres, their rear wheels meeting the ramp's foot with a jolt
    /// that lifted the front under the motors (ramps trial, issue 33).
    pub(super) fn help_the_hands_stop_a_rollback(
        &self,
        i: &SafetyInput,
        tau_h_total: f64,
        tau: &mut [f64; 2],
        reasons: &mut SafetyReason,
    ) {
        if tau_h_total <= 0.0 || !self.p.anti_tip.enabled {
            return;
        }
        let stop_nm = self
            .stop_cap_nm(i, tau_h_total)
            .min(2.0 * self.p.motor_torque_max_nm);
        let common = tau[0] + tau[1];
        if common < stop_nm {
            let shift = 0.5 * (stop_nm - common);
            tau[0] += shift;
            tau[1] += shift;
            reasons.insert(SafetyReason::ROLLBACK);
        }
    }

    /// Whether the parking brake may stop the chair at its speed. Locking
    /// the wheels of a chair rolling back gives the frame the nose-up
    /// angular impulse `M v (h + R)`, which the casters' load held at rest
    /// (`N L` against the pitch) must absorb within `JOLT_PITCH_DEG`: near
    /// the tip that is 2 cm/s, far from it a few; a heavy chair let go at
    /// 0.47 m/s on 11 degrees, braked, went over. The rollback speed is the
    /// fastest of the last `CREEP_TIME_S`, so the estimate's noise does not
    /// open the way. Stopping a chair still going up is a nose-down jolt
    /// (it presses the casters): allowed up to `UPHILL_STOP_MPS`, so a chair
    /// the motors cannot hold is caught before it rolls back at all.
    pub(super) fn brake_may_stop(&self, i: &SafetyInput) -> bool {
        let c = &self.chair;
        let t = &c.setup;
        let absorbed = 2.0
            * self.held_load_n(i).max(0.0)
            * t.caster_base_m
            * JOLT_PITCH_DEG.to_radians()
            * t.pitch_inertia_kgm2;
        let v_max = absorbed.sqrt() / (c.mass_kg * (t.com_above_axle_m + c.wheel_radius_m));
        let rolling_back = self
            .recent_speed
            .iter()
            .fold(-i.speed_mps, |a, &v| a.max(-v))
            .max(0.0);
        !self.p.anti_tip.enabled || (rolling_back <= v_max && i.speed_mps <= UPHILL_STOP_MPS)
    }

    /// The most the motors may brake a chair rolling back (N m, both): what
    /// keeps the casters' load at [`stop_keep_n`] with the hands' torque.
    pub(super) fn stop_cap_nm(&self, i: &SafetyInput, tau_h_total: f64) -> f64 {
        let keep_n = stop_keep_n(&self.p.anti_tip, i.speed_mps);
        ((self.caster_load_n(i, tau_h_total) - keep_n) / lift_per_nm(&self.chair)).max(0.0)
    }

    pub(super) fn caster_margin_n(&self, i: &SafetyInput, tau_total: f64) -> f64 {
        let a = &self.p.anti_tip;
        if a.enabled {
            self.caster_load_n(i, tau_total) - a.caster_margin_n - self.turning_margin_n(i)
        } else {
            f64::NAN
        }
    }

    /// How fast the frame turns nose up (the slope estimate's rate): the
    /// casters rolling onto a ramp first turn it, and when the rear wheels
    /// reach the ramp its turn stops at once.
    pub(super) fn follow_frame_rate(&mut self, i: &SafetyInput) {
        let rate = match self.last_slope_rad {
            Some(last) if i.slope_rad.is_finite() => (i.slope_rad - last) / self.t_s,
            _ => 0.0,
        };
        self.last_slope_rad = i.slope_rad.is_finite().then_some(i.slope_rad);
        let k = (self.t_s / FRAME_RATE_S).min(1.0);
        self.frame_rate_radps += k * (rate - self.frame_rate_radps);
    }

    /// The load the casters need beyond the margin to stop a frame turning
    /// nose up once its turn stops (the rear wheels on the ramp), within
    /// `TURN_LIFT_DEG`: its energy `I w^2 / 2` over that angle and the
    /// wheelbase (N). At 1 m/s onto an 8 degree crease (0.33 rad/s) about
    /// 150 N: rolling fast onto a ramp the front floated while the motors
    /// pushed at the margin (issue 33).
    pub(super) fn turning_margin_n(&self, i: &SafetyInput) -> f64 {
        let w = self.frame_rate_radps;
        if w <= 0.0 || i.speed_mps <= 0.0 {
            return 0.0;
        }
        let t = &self.chair.setup;
        t.pitch_inertia_kgm2 * w * w / (2.0 * TURN_LIFT_DEG.to_radians() * t.caster_base_m)
    }

    /// The anti-tip rule: the motors' common-mode torque is cut so that the
    /// casters' predicted load keeps the margin, and to nothing forward while
    /// the estimator sees the front lifted or for `land_s` after the hands
    /// alone lifted it by the prediction. The motors never push beyond it
    /// on their own; a person can still lift the front by hand (the motors
    /// then give nothing forward). Returns the torque it took off (N m).
    pub(super) fn keep_the_casters_down(
        &mut self,
        i: &SafetyInput,
        tau_h_total: f64,
        tau: &mut [f64; 2],
        reasons: &mut SafetyReason,
    ) -> f64 {
        let a = &self.p.anti_tip;
        if !a.enabled {
            return 0.0;
        }
        // What the hands leave of the margin is the motors' to use.
        let hands_margin_n = self.caster_margin_n(i, tau_h_total);
        let mut tau_m_max = (hands_margin_n / lift_per_nm(&self.chair)).max(0.0);
        // The hands alone lift the front (a wheelie, or a hard push): it is
        // up until it has had time to land, though the prediction (with the
        // frame down) clears as soon as the push eases.
        self.since_hand_lift_s = if hands_margin_n + a.caster_margin_n < 0.0 {
            0.0
        } else {
            self.since_hand_lift_s + self.t_s
        };
        let front_up =
            i.flags.contains(EstimateFlags::CASTER_LIFT) || self.since_hand_lift_s < a.land_s;
        if front_up {
            tau_m_max = 0.0;
        }
        // Up a slope the chair cannot be held on with its casters down, no
        // forward assist at all: the chair goes no further up than the
        // person takes it alone, for wherever it stops it cannot stay
        // (it descends, `stop_with_motors`).
        // Rolling back there, the motors may brake it as a descent would be
        // (the hands' torque counted): that takes it no further up.
        let too_steep = self.too_steep_to_hold();
        if too_steep {
            let rolling_back = i.speed_mps < -self.p.rollback_speed_mps;
            tau_m_max = if rolling_back && !front_up {
                self.stop_cap_nm(i, tau_h_total)
            } else {
                0.0
            };
            reasons.insert(SafetyReason::STEEP_SLOPE);
        }
        let common = tau[0] + tau[1];
        if common <= tau_m_max {
            return 0.0;
        }
        let shift = 0.5 * (tau_m_max - common);
        tau[0] += shift;
        tau[1] += shift;
        reasons.insert(SafetyReason::TIP_LIMIT);
        // What the motors did not give: the request as the torque limit
        // would have let it through, less what the rule let through (a
        // request beyond the motors, a law wound up against the cut, is not
        // torque given up).
        let full = 2.0 * self.p.motor_torque_max_nm;
        (common.min(full) - tau_m_max.min(full)).max(0.0)
    }
}

/// The load the casters keep while the motors stop a chair rolling back at
/// `speed_mps` (N): the margin, and moving faster than half of
/// `descent_speed_mps` less, down to `descent_floor_n` by that speed. A stop
/// from there lasts seconds, not a hold: the margin is for a setup measured
/// wrong (a slow stop at the floor lifted one), the floor bounds the speed.
pub fn stop_keep_n(a: &AntiTipParams, speed_mps: f64) -> f64 {
    let half = 0.5 * a.descent_speed_mps;
    let over = ((speed_mps.abs() - half) / half).clamp(0.0, 1.0);
    a.caster_margin_n - over * (a.caster_margin_n - a.descent_floor_n)
}
