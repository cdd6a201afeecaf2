//! The safety layer's rules, each named once and tested by its name
//! (`tests/rules.rs`: a scenario on fake time per rule), as PX4 writes its
//! failsafe: a tick's input is read into a [`Situation`], then
//!
//! 1. [`FAULTS`]: any that holds is the safe stop, from any state;
//! 2. [`TRANSITIONS`]: the first whose state and condition hold moves the
//!    state machine (a hold released, a safe stop ended, a hold entered);
//! 3. in the hold, the motors stop the chair or the brake holds it
//!    (`anti_tip`'s `stop_with_motors`);
//! 4. otherwise [`ASSIST_STAGES`] shape the control law's request in turn,
//!    and the state is degraded, limited or assist by what they did.
//!
//! Why each rule is as it is stays in its own doc; the incidents that made
//! them are in the tests that keep them fixed and in docs/ARCHITECTURE.md.

use super::{SafetyInput, SafetyLayer};
use crate::dynamics::hold_nm;
use msgs::{EstimateFlags, SafetyReason, SafetyState};

/// A fault: while it holds, the safe stop (`reason` told).
pub(super) struct Fault {
    /// Its scenario's name in `tests/rules.rs` (`names`).
    #[cfg_attr(not(test), allow(dead_code))]
    pub name: &'static str,
    pub reason: SafetyReason,
    pub holds: fn(&SafetyLayer, &SafetyInput) -> bool,
}

pub(super) const FAULTS: [Fault; 6] = [
    // A non-finite speed, slope, rim torque or request: nothing to act on.
    Fault {
        name: "non_finite_input",
        reason: SafetyReason::NON_FINITE_INPUT,
        holds: |_, i| {
            !(i.speed_mps.is_finite()
                && i.slope_rad.is_finite()
                && i.tau_h_nm.iter().all(|v| v.is_finite())
                && i.tau_m_request_nm.iter().all(|v| v.is_finite()))
        },
    },
    // The estimator says its estimate is not to be used.
    Fault {
        name: "estimate_unusable",
        reason: SafetyReason::ESTIMATE_FAULT,
        holds: |_, i| i.flags.intersects(EstimateFlags::UNUSABLE),
    },
    // This cycle's rim torques or wheel encoders did not arrive.
    Fault {
        name: "sensor_missing",
        reason: SafetyReason::SENSOR_MISSING,
        holds: |_, i| !(i.rim_torque_present && i.encoders_present),
    },
    // No estimate for more than `estimate_max_age_ticks`.
    Fault {
        name: "estimate_stale",
        reason: SafetyReason::ESTIMATE_STALE,
        holds: |l, i| i.estimate_age_ticks > u64::from(l.p.estimate_max_age_ticks),
    },
    // A drive or the brake cannot act (io's monitor of the bus).
    Fault {
        name: "actuator_down",
        reason: SafetyReason::ACTUATOR_DOWN,
        holds: |_, i| !i.actuators_ready,
    },
    // The chair's motion contradicts the rim torque (`rim_motion`).
    Fault {
        name: "rim_torque_implausible",
        reason: SafetyReason::RIM_TORQUE_IMPLAUSIBLE,
        holds: |l, _| l.rim_distrusted,
    },
];

/// What one tick's input says, read once for the transitions and the
/// assist's stages.
#[derive(Debug, Clone, Copy)]
pub(super) struct Situation {
    /// Both rims' torque (N m).
    pub tau_h_total: f64,
    /// The hands are on the rims (hysteresis of `hands_on_nm`/`hands_off_nm`).
    pub hands_on: bool,
    /// An inclinometer lost, the estimator warming up, or an estimate held
    /// over from an earlier tick.
    pub degraded: bool,
    /// Steeper than `hold_slope_deg`.
    pub on_slope: bool,
    /// Still for `hold_after_s`.
    pub still_long: bool,
    /// Moving down the slope, either way round, faster than `rollback_speed_mps`.
    pub downhill_motion: bool,
    /// That, backwards down an uphill slope.
    pub rolling_back: bool,
    /// Moving down the slope with the motors shown unable to stop the chair
    /// (`runaway_after_s` braking at their limit), or forwards down one they
    /// could hold only with little to spare.
    pub running_away: bool,
    /// Degraded, moving down the slope and slower than `safe_brake_speed_mps`.
    pub slowed_degraded: bool,
    /// Up a slope the motors cannot hold, or cannot within the casters'
    /// margin, and the brake may stop the chair now.
    pub beyond_motors: bool,
    /// Flatter than half the hold's slope, by a trusted estimate.
    pub level: bool,
}

impl Situation {
    fn hands_off_on_slope(&self) -> bool {
        !self.hands_on && self.on_slope
    }
}

/// A move of the state machine: from one of `from`, when `when` holds, to
/// `to` with `reason` told. The first that applies is taken.
pub(super) struct Transition {
    #[cfg_attr(not(test), allow(dead_code))]
    pub name: &'static str,
    pub from: &'static [SafetyState],
    pub when: fn(&Situation) -> bool,
    pub to: SafetyState,
    pub reason: SafetyReason,
}

const HELD: &[SafetyState] = &[SafetyState::Hold, SafetyState::SafeStop];
const ASSISTING: &[SafetyState] = &[
    SafetyState::Assist,
    SafetyState::Limited,
    SafetyState::Degraded,
];

pub(super) const TRANSITIONS: [Transition; 8] = [
    // Hands on release a hold or an ended safe stop always, degraded too.
    Transition {
        name: "released_by_the_hands",
        from: HELD,
        when: |s| s.hands_on,
        to: SafetyState::Assist,
        reason: SafetyReason::EMPTY,
    },
    // Only a trusted estimate may say "level" and release the brake of a
    // chair held with the hands off. Half the hold's slope: on a slope at
    // the threshold the estimate's noise let a heavy chair go and caught it
    // again, 0.1 m back in 20 s.
    Transition {
        name: "released_on_level_ground",
        from: HELD,
        when: |s| s.level,
        to: SafetyState::Assist,
        reason: SafetyReason::EMPTY,
    },
    // A safe stop whose fault is gone holds the chair until released.
    Transition {
        name: "safe_stop_ends_in_hold",
        from: &[SafetyState::SafeStop],
        when: |_| true,
        to: SafetyState::Hold,
        reason: SafetyReason::EMPTY,
    },
    // Backwards down an uphill slope with the hands off: the hold at once.
    Transition {
        name: "hold_rolling_back",
        from: ASSISTING,
        when: |s| s.hands_off_on_slope() && s.rolling_back,
        to: SafetyState::Hold,
        reason: SafetyReason::ROLLBACK,
    },
    // Forwards or backwards down a slope the motors cannot stop the chair
    // on. Forwards down one they cannot hold the chair on, they have
    // nothing to show: a heavy chair let go on 10 degrees ran 10 cm past
    // its coast while they tried; nor where they would hold it with little
    // to spare: with a tenth of their torque left, a 135 kg chair let go at
    // 1.5 m/s on 11.3 degrees ran 31 mm past its coast in the wait.
    Transition {
        name: "hold_running_away",
        from: ASSISTING,
        when: |s| s.hands_off_on_slope() && s.running_away,
        to: SafetyState::Hold,
        reason: SafetyReason::RUNAWAY,
    },
    // Let go and still on a slope for `hold_after_s`: the hill hold.
    Transition {
        name: "hold_still_on_a_slope",
        from: ASSISTING,
        when: |s| s.hands_off_on_slope() && s.still_long,
        to: SafetyState::Hold,
        reason: SafetyReason::HILL_HOLD,
    },
    // Degraded, the governor brings a hands-off chair moving down a slope
    // to rest; slow enough, the brake takes over, as in the safe stop (the
    // fallback law has no hold of its own).
    Transition {
        name: "hold_slowed_while_degraded",
        from: ASSISTING,
        when: |s| s.hands_off_on_slope() && s.slowed_degraded,
        to: SafetyState::Hold,
        reason: SafetyReason::HILL_HOLD,
    },
    // Up a slope the motors cannot hold, the brake closes as the chair
    // comes to rest (caught rolling back at 3.5 cm/s, its jolt lifted a
    // heavy chair's front 0.8 degrees); so too where the casters' margin
    // lets them give less than holds it (caught only rolling back, a 56 kg
    // active setup on 10.9 degrees rolled 7 cm under motors that only
    // slowed it).
    Transition {
        name: "hold_beyond_the_motors",
        from: ASSISTING,
        when: |s| s.hands_off_on_slope() && s.beyond_motors,
        to: SafetyState::Hold,
        reason: SafetyReason::HILL_HOLD,
    },
];

/// The state and reason the first applicable transition gives, if any.
pub(super) fn transition(state: SafetyState, s: &Situation) -> Option<(SafetyState, SafetyReason)> {
    TRANSITIONS
        .iter()
        .find(|t| t.from.contains(&state) && (t.when)(s))
        .map(|t| (t.to, t.reason))
}

/// The control law's request on its way to the motors, and what the
/// stages did to it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Shaping {
    pub tau: [f64; 2],
    pub reasons: SafetyReason,
    /// The speed governor or the anti-tip rule cut the request.
    pub limited: bool,
    /// The common-mode torque the anti-tip rule took off (N m).
    pub tip_cut_nm: f64,
}

/// One step of the assist's shaping of the request.
pub(super) struct Stage {
    #[cfg_attr(not(test), allow(dead_code))]
    pub name: &'static str,
    pub apply: fn(&mut SafetyLayer, &SafetyInput, &Situation, &mut Shaping),
}

pub(super) const ASSIST_STAGES: [Stage; 4] = [
    // Hands on, trusted, rolling back: the motors help the hands stop it.
    Stage {
        name: "help_the_hands_stop_a_rollback",
        apply: |l, i, s, o| {
            if s.hands_on && s.rolling_back && !s.degraded {
                l.help_the_hands_stop_a_rollback(i, s.tau_h_total, &mut o.tau, &mut o.reasons);
            }
        },
    },
    // Above the soft speed limit (lower downhill) the chair is slowed by
    // eq. (2). Degraded, the fallback law (proportional to the rim torque)
    // cannot hold a chair the hands have let go of: moving down a slope,
    // the governor brings it to rest (and `hold_slowed_while_degraded`
    // then closes the brake).
    Stage {
        name: "govern_speed",
        apply: |l, i, s, o| {
            let to_rest = s.degraded && !s.hands_on && s.downhill_motion;
            o.limited = l.govern_speed(i, s.tau_h_total, to_rest, &mut o.tau, &mut o.reasons);
        },
    },
    // What would lift the front past the casters' margin is taken off
    // (`anti_tip`).
    Stage {
        name: "keep_the_casters_down",
        apply: |l, i, s, o| {
            o.tip_cut_nm = l.keep_the_casters_down(i, s.tau_h_total, &mut o.tau, &mut o.reasons);
            o.limited = o.tip_cut_nm > 0.0 || o.limited;
        },
    },
    // Each motor within its limit. Degraded limits what drives the chair,
    // not what brakes it when the speed is trusted (a halved limit let a
    // user pushing down 6 degrees on a lost inclinometer reach 1.87 m/s).
    // An estimate merely held over (a tick or three late) degrades what the
    // speed says, not the slope: the law's held command keeps its limit
    // (halved, a chair held on 10 degrees rolled back). Which way
    // "braking" is comes from the speed estimate: not to be trusted while
    // the estimator warms up (after an encoder gap it was 2.5 m/s off, and
    // full torque "against" it drove the push) or when the estimate is an
    // old one. The time the motors brake at their limit and the chair
    // still runs down the slope is counted here (`hold_running_away`).
    Stage {
        name: "limit_torque",
        apply: |l, i, s, o| {
            let p = l.p;
            if s.degraded {
                o.reasons.insert(SafetyReason::DEGRADED_INPUT);
            }
            let full = p.motor_torque_max_nm;
            let drive_max = if i.flags.intersects(EstimateFlags::DEGRADING) {
                full * p.degraded_torque_fraction
            } else {
                full
            };
            let common = o.tau[0] + o.tau[1];
            let braking_saturated = common * i.speed_mps < 0.0 && common.abs() > 2.0 * full;
            l.runaway_s = if !s.hands_on && s.downhill_motion && braking_saturated {
                l.runaway_s + l.t_s
            } else {
                0.0
            };
            let speed_trusted =
                !i.flags.contains(EstimateFlags::WARMING_UP) && i.estimate_age_ticks == 0;
            let moving = i.speed_mps.abs() >= p.still_speed_mps;
            for t in &mut o.tau {
                let max = if speed_trusted && moving && *t * i.speed_mps < 0.0 {
                    full
                } else {
                    drive_max
                };
                if t.abs() > max {
                    o.reasons.insert(SafetyReason::TORQUE_LIMIT);
                    *t = t.clamp(-max, max);
                }
            }
        },
    },
];

/// Forwards downhill, the motors are not waited for where the hold takes
/// more than this share of their torque: what is left slows the chair by
/// a fraction of a m/s^2 (0.2 for 135 kg), seconds of travel.
const MOTORS_STOP_SHARE: f64 = 0.9;

/// Every rule's name, in the order the layer applies them.
#[cfg(test)]
pub(super) fn names() -> impl Iterator<Item = &'static str> {
    FAULTS
        .iter()
        .map(|f| f.name)
        .chain(TRANSITIONS.iter().map(|t| t.name))
        .chain(ASSIST_STAGES.iter().map(|s| s.name))
}

impl SafetyLayer {
    /// The reasons of every fault that holds now.
    pub(super) fn faults(&self, i: &SafetyInput) -> SafetyReason {
        let mut reasons = SafetyReason::EMPTY;
        for f in FAULTS.iter().filter(|f| (f.holds)(self, i)) {
            reasons.insert(f.reason);
        }
        reasons
    }

    /// This tick's input read for the rules; the hands and the time still
    /// followed.
    pub(super) fn situation(&mut self, i: &SafetyInput) -> Situation {
        let p = self.p;
        let degraded = i.flags.intersects(EstimateFlags::DEGRADING) || i.estimate_age_ticks > 0;
        let tau_h_total = i.tau_h_nm[0] + i.tau_h_nm[1];
        if tau_h_total.abs() > p.hands_on_nm {
            self.hands_on = true;
        } else if tau_h_total.abs() < p.hands_off_nm {
            self.hands_on = false;
        }
        if i.speed_mps.abs() < p.still_speed_mps {
            self.still_s += self.t_s;
        } else {
            self.still_s = 0.0;
        }
        let on_slope = i.slope_rad.abs() > p.hold_slope_deg.to_radians();
        let downhill_motion =
            on_slope && i.speed_mps * i.slope_rad < 0.0 && i.speed_mps.abs() > p.rollback_speed_mps;
        let hold = hold_nm(&self.chair, i.slope_rad.abs());
        let motors_cannot_hold = hold >= 2.0 * p.motor_torque_max_nm;
        let motors_cannot_stop = hold >= MOTORS_STOP_SHARE * 2.0 * p.motor_torque_max_nm;
        let beyond_motors = on_slope
            && i.slope_rad > 0.0
            && (motors_cannot_hold
                || (p.anti_tip.enabled
                    && !self.too_steep_to_hold()
                    && self.stop_cap_nm(i, tau_h_total) < hold))
            && self.brake_may_stop(i);
        Situation {
            tau_h_total,
            hands_on: self.hands_on,
            degraded,
            on_slope,
            still_long: self.still_s >= p.hold_after_s,
            downhill_motion,
            rolling_back: downhill_motion && i.slope_rad > 0.0,
            running_away: downhill_motion
                && (self.runaway_s >= p.runaway_after_s
                    || (i.slope_rad < 0.0 && motors_cannot_stop)),
            slowed_degraded: degraded
                && downhill_motion
                && i.speed_mps.abs() < p.safe_brake_speed_mps,
            beyond_motors,
            level: i.slope_rad.abs() < 0.5 * p.hold_slope_deg.to_radians() && !degraded,
        }
    }
}
