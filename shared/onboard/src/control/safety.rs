//! The safety layer around every control mode, one small state machine:
//!
//! ```text
//!   assist/limited --degrading input--> degraded --input restored--> assist
//!        |   \__hands off on a slope: still, rolling back, or running away__> hold --hands on / level--> assist
//!        \______________any fault (from any state)____________> safe stop
//!   safe stop --fault gone--> hold (hands off on a slope) | assist | degraded
//! ```
//!
//! Faults: non-finite input, an unusable estimate, a missing torque or encoder
//! reading, no estimate for more than `estimate_max_age_ticks`, a rim torque
//! the chair's motion contradicts (`rim_motion`). Degrading
//! inputs: one inclinometer lost, the estimator warming up, an estimate held
//! over from an earlier tick. Degraded assists with at most
//! `degraded_torque_fraction` of the torque limit (adaptation frozen by the
//! controller), except on an estimate only held over: the controller then
//! holds its last command, at the full limit. Whatever it is given, its
//! output torque is finite and within the limit, and it never drives the
//! motors with the brake closed.

mod rim_motion;
mod road_under;

use crate::dynamics::{caster_load_n, com_ahead_balanced_m, hold_nm, lift_per_nm};
use crate::params::{AntiTipParams, ChairParams, SafetyParams};
use msgs::{EstimateFlags, SafetyReason, SafetyState};
use rim_motion::{MotionTick, RimMotion};
use road_under::RoadUnder;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyInput {
    /// What the control law asks of the motors, [left, right].
    pub tau_m_request_nm: [f64; 2],
    /// Measured push-rim torques.
    pub tau_h_nm: [f64; 2],
    pub speed_mps: f64,
    /// The odometry's position (m), for the rim torque's motion check.
    pub position_m: f64,
    pub slope_rad: f64,
    /// The odometry's heading (rad): the frame's slope is along it.
    pub yaw_rad: f64,
    pub flags: EstimateFlags,
    /// This cycle's push-rim torque readings and wheel encoder readings
    /// arrived (inclinometers are the estimator's business: see `INCL_LOST`).
    pub rim_torque_present: bool,
    pub encoders_present: bool,
    /// Both drives and the brake can act (io's monitor of the bus).
    pub actuators_ready: bool,
    /// Ticks between this cycle and the estimate used (0: this tick's own).
    pub estimate_age_ticks: u64,
    /// The estimate's acceleration, and the torque the drives applied over
    /// the last period (both together): the grade the wheels roll on, by
    /// eq. (2), against the frame's (`wheel_grade`).
    pub accel_mps2: f64,
    pub tau_m_applied_nm: f64,
}

impl Default for SafetyInput {
    /// Nothing asked, nothing measured, and the acceleration unknown (so
    /// the grade the wheels roll on is the frame's).
    fn default() -> Self {
        Self {
            tau_m_request_nm: [0.0; 2],
            tau_h_nm: [0.0; 2],
            speed_mps: 0.0,
            position_m: 0.0,
            slope_rad: 0.0,
            yaw_rad: 0.0,
            flags: EstimateFlags::EMPTY,
            rim_torque_present: false,
            encoders_present: false,
            actuators_ready: false,
            estimate_age_ticks: 0,
            accel_mps2: f64::NAN,
            tau_m_applied_nm: 0.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SafetyOutput {
    pub tau_m_nm: [f64; 2],
    pub brake: bool,
    pub state: SafetyState,
    pub reasons: SafetyReason,
    /// The anti-tip rule's view: the casters' predicted load over its
    /// margin with this output (N; NaN with the rule off or the brake
    /// holding), and the common-mode torque it took off the request (N m).
    pub tip: TipView,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipView {
    pub margin_n: f64,
    pub given_up_nm: f64,
    /// The setup the rule uses now: `chair.setup`'s, or lower after a lift
    /// it did not predict.
    pub com_ahead_m: f64,
}

impl Default for TipView {
    fn default() -> Self {
        Self {
            margin_n: f64::NAN,
            given_up_nm: 0.0,
            com_ahead_m: f64::NAN,
        }
    }
}

pub struct SafetyLayer {
    p: SafetyParams,
    chair: ChairParams,
    t_s: f64,
    state: SafetyState,
    hands_on: bool,
    still_s: f64,
    /// How long the chair has been running away downhill (see `runaway_after_s`).
    runaway_s: f64,
    safe_state_entries: u32,
    /// The anti-tip rule's setup: the centre of mass ahead of the axle,
    /// lowered by every lift its prediction missed (`learn_from_lift`),
    /// never below `tip_ahead_least_m`; and what a lift seen now would
    /// teach, once the estimator tells it was one (it landed).
    tip_ahead_m: f64,
    tip_ahead_least_m: f64,
    lift_lesson_m: Option<f64>,
    /// The total torque on the wheels over the last `LIFT_LOOKBACK_S`, and
    /// whether the motors pushed forward then (a ring).
    recent_torque: Recent<(f64, bool)>,
    was_lifted: bool,
    /// Time since the hands alone last lifted the front, by the prediction.
    since_hand_lift_s: f64,
    /// Up a slope too steep to hold the chair on (`update_too_steep`).
    too_steep: bool,
    /// The last output closed the brake, and the motors' common-mode torque.
    braked: bool,
    last_common_nm: f64,
    /// Ticks the motors have braked a rollback at their cap in a row
    /// (`stop_with_motors`).
    at_cap_ticks: usize,
    /// The speed estimates of the last `CREEP_TIME_S` (a ring, m/s): a
    /// rollback the estimate's noise and lag hide from one tick.
    recent_speed: Recent<f64>,
    /// The rim torque against the motion, and whether it is distrusted now.
    rim_motion: RimMotion,
    rim_distrusted: bool,
    /// The last output was for a slope too steep (`STEEP_SLOPE`).
    steep_output: bool,
    /// The slope estimate of the last tick and how fast the frame turns
    /// nose up (rad/s, low-passed over `FRAME_RATE_S`).
    last_slope_rad: Option<f64>,
    frame_rate_radps: f64,
    /// The grades under the chair (`road_under`).
    road: RoadUnder,
}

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

/// How long the chair must have been slow before the brake may stop it
/// (`recent_speed`): one tick's speed estimate said 1.5 cm/s of a heavy
/// chair's 3.4 cm/s rollback, the brake closed, and its jolt lifted the
/// front 0.9 deg.
const CREEP_TIME_S: f64 = 0.25;

/// Rolling back this much faster than `CREEP_TIME_S` ago with the motors
/// at their cap throughout, the chair is not being stopped (the speed
/// estimate's noise is a few mm/s).
const GAINING_BACK_MPS: f64 = 0.005;

/// The fastest a chair still going up may be braked (`brake_may_stop`):
/// a stop from 5 cm/s is gentle, and a 180 kg chair its motors could not
/// hold, caught only rolling back, ran down 4.7 m to 0.97 m/s.
const UPHILL_STOP_MPS: f64 = 0.05;

/// Forwards downhill, the motors are not waited for where the hold takes
/// more than this share of their torque: what is left slows the chair by
/// a fraction of a m/s^2 (0.2 for 135 kg), seconds of travel.
const MOTORS_STOP_SHARE: f64 = 0.9;

/// Below this common-mode torque the motors are not pushing (sensor noise).
const MOTORS_PUSHING_NM: f64 = 0.5;

/// How far back a lift the estimator sees began: the inclinometers' and
/// the slope filter's lag, with room.
const LIFT_LOOKBACK_S: f64 = 0.3;

/// The last values of a fixed span of ticks (a ring, allocated once).
#[derive(Debug, Clone)]
struct Recent<T> {
    values: Vec<T>,
    next: usize,
}

impl<T: Copy> Recent<T> {
    fn new(span_s: f64, t_s: f64, fill: T) -> Self {
        Self {
            values: vec![fill; (span_s / t_s).ceil().max(1.0) as usize],
            next: 0,
        }
    }

    fn push(&mut self, v: T) {
        self.values[self.next] = v;
        self.next = (self.next + 1) % self.values.len();
    }

    fn iter(&self) -> impl Iterator<Item = &T> {
        self.values.iter()
    }

    fn fill(&mut self, v: T) {
        self.values.fill(v);
    }

    /// The value pushed longest ago (the span's start).
    fn oldest(&self) -> T {
        self.values[self.next]
    }
}

impl SafetyLayer {
    pub fn new(p: &SafetyParams, chair: &ChairParams, t_s: f64) -> Self {
        Self {
            p: *p,
            chair: chair.clone(),
            t_s,
            state: SafetyState::Assist,
            hands_on: false,
            still_s: 0.0,
            runaway_s: 0.0,
            safe_state_entries: 0,
            tip_ahead_m: chair.setup.com_ahead_of_axle_m,
            tip_ahead_least_m: (chair.setup.com_ahead_of_axle_m - p.anti_tip.setup_error_m)
                .max(0.0),
            lift_lesson_m: None,
            recent_torque: Recent::new(LIFT_LOOKBACK_S, t_s, (0.0, false)),
            was_lifted: false,
            since_hand_lift_s: f64::INFINITY,
            too_steep: false,
            braked: false,
            last_common_nm: 0.0,
            at_cap_ticks: 0,
            recent_speed: Recent::new(CREEP_TIME_S, t_s, 0.0),
            rim_motion: RimMotion::new(t_s),
            rim_distrusted: false,
            steep_output: false,
            last_slope_rad: None,
            frame_rate_radps: 0.0,
            road: RoadUnder::new(chair, t_s),
        }
    }

    pub fn state(&self) -> SafetyState {
        self.state
    }

    pub fn safe_state_entries(&self) -> u32 {
        self.safe_state_entries
    }

    pub fn step(&mut self, i: &SafetyInput) -> SafetyOutput {
        self.learn_from_lift(i);
        self.follow_frame_rate(i);
        self.road.observe(i, self.braked);
        self.update_too_steep(i);
        // A non-finite speed counts as rolling back fast (the safe stop has it anyway).
        self.recent_speed.push(if i.speed_mps.is_finite() {
            i.speed_mps
        } else {
            f64::NEG_INFINITY
        });
        let now = MotionTick {
            tau_h_nm: i.tau_h_nm,
            tau_m_nm: 0.0,
            speed_mps: i.speed_mps,
            position_m: i.position_m,
            slope_rad: i.slope_rad,
            judged: self.motion_as_eq2(i),
        };
        self.rim_distrusted = self
            .rim_motion
            .judge(&self.chair, &now, self.p.hands_off_nm)
            .distrusted;
        let before = self.at_cap_ticks;
        let out = self.decide(i);
        if self.at_cap_ticks == before {
            // No motor stop this tick (`not_stopping` counts each one).
            self.at_cap_ticks = 0;
        }
        self.braked = out.brake;
        self.last_common_nm = out.tau_m_nm[0] + out.tau_m_nm[1];
        self.steep_output = out.reasons.contains(SafetyReason::STEEP_SLOPE);
        self.rim_motion.keep(MotionTick {
            tau_m_nm: self.last_common_nm,
            judged: now.judged && !out.brake,
            ..now
        });
        out
    }

    /// Whether this tick is one for the rim torque's motion check: up a
    /// slope (where a phantom grip lets a chair roll back), every input
    /// here and finite, the estimate this tick's own and trusted (a rim
    /// torque's own fault aside), the front down, the brake open since the
    /// last tick, and no slope too steep to hold on: a
    /// descent keeps the casters' load down to `descent_floor_n`, where the
    /// front lifts by the setup's error and the frame's pitching is no part
    /// of eq. (2) (braking a heavy chair's descent through a ramp's foot,
    /// the check took the pitching for a phantom and the safe stop's
    /// brake tipped the chair: the 100 000-person steep trial's run 77727).
    fn motion_as_eq2(&self, i: &SafetyInput) -> bool {
        let finite = i.speed_mps.is_finite()
            && i.position_m.is_finite()
            && i.slope_rad.is_finite()
            && i.tau_h_nm.iter().all(|v| v.is_finite());
        let unusable =
            i.flags.bits & EstimateFlags::UNUSABLE.bits & !EstimateFlags::RIM_TORQUE.bits;
        self.p.rim_motion_check
            && i.slope_rad > self.p.hold_slope_deg.to_radians()
            && finite
            && i.rim_torque_present
            && i.encoders_present
            && i.estimate_age_ticks == 0
            && unusable == 0
            && !i.flags.intersects(EstimateFlags::DEGRADING)
            && !self.braked
            && !self.steep_output
            && !self.too_steep
            && !self.road.across_grade_change(i)
    }

    fn decide(&mut self, i: &SafetyInput) -> SafetyOutput {
        let p = self.p;
        let mut reasons = SafetyReason::EMPTY;
        let finite = i.speed_mps.is_finite()
            && i.slope_rad.is_finite()
            && i.tau_h_nm.iter().all(|v| v.is_finite())
            && i.tau_m_request_nm.iter().all(|v| v.is_finite());
        if !finite {
            reasons.insert(SafetyReason::NON_FINITE_INPUT);
        }
        if i.flags.intersects(EstimateFlags::UNUSABLE) {
            reasons.insert(SafetyReason::ESTIMATE_FAULT);
        }
        if !(i.rim_torque_present && i.encoders_present) {
            reasons.insert(SafetyReason::SENSOR_MISSING);
        }
        if i.estimate_age_ticks > u64::from(p.estimate_max_age_ticks) {
            reasons.insert(SafetyReason::ESTIMATE_STALE);
        }
        if !i.actuators_ready {
            reasons.insert(SafetyReason::ACTUATOR_DOWN);
        }
        if self.rim_distrusted {
            reasons.insert(SafetyReason::RIM_TORQUE_IMPLAUSIBLE);
        }
        if !reasons.is_empty() {
            if self.state != SafetyState::SafeStop {
                self.safe_state_entries += 1;
            }
            self.state = SafetyState::SafeStop;
            // A rim torque's fault (stuck, corrupted, missing) leaves the
            // speed and the slope trusted: a chair rolling back near its tip
            // is stopped by the motors within the casters' margin, the hands
            // taken as off, and braked once slow, as in the hold. The brake
            // at once, at 9 cm/s back on 10 degrees, jolted an active
            // setup's front past its tip. Going up, the motors give nothing
            // (the hands are unknown: with a person pushing, the hold's
            // torque lifted the front) and the brake's jolt presses the
            // casters down.
            // (Nor can motors that cannot act stop a chair.)
            let other_faults = SafetyReason::NON_FINITE_INPUT
                .union(SafetyReason::ESTIMATE_STALE)
                .union(SafetyReason::ACTUATOR_DOWN);
            let only_the_rim_torque = !reasons.intersects(other_faults)
                && i.encoders_present
                && i.flags.bits & EstimateFlags::UNUSABLE.bits & !EstimateFlags::RIM_TORQUE.bits
                    == 0;
            if only_the_rim_torque
                && i.speed_mps < 0.0
                && let Some(out) = self.stop_with_motors(i, 0.0, reasons)
            {
                return out;
            }
            // Brake when slow or on a slope (or when the slope is unknown);
            // otherwise coast: viscous friction stops the chair without a jolt.
            return SafetyOutput {
                tau_m_nm: [0.0; 2],
                brake: fallback_brake(&p, i.speed_mps, Some(i.slope_rad)),
                state: self.state,
                reasons,
                tip: TipView::default(),
            };
        }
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
        // Moving down the slope, either way round. Backwards down an uphill
        // slope the brake closes at once; forwards down one only when the
        // motors have shown they cannot stop the chair (a brake at speed is
        // a jolt), or when degraded and slow.
        let downhill_motion =
            on_slope && i.speed_mps * i.slope_rad < 0.0 && i.speed_mps.abs() > p.rollback_speed_mps;
        let rolling_back = downhill_motion && i.slope_rad > 0.0;
        // Forwards down a slope the motors cannot hold the chair on, they
        // have nothing to show: a heavy chair let go on 10 degrees ran 10 cm
        // past its coast while they tried (braking forwards presses the
        // casters down, it lifts nothing).
        // Nor where they would hold it with little to spare: with a tenth
        // of their torque left to slow a 135 kg chair let go at 1.5 m/s on
        // 11.3 degrees, it ran 31 mm past its coast in the wait (steep trial).
        let hold = hold_nm(&self.chair, i.slope_rad.abs());
        let motors_cannot_hold = hold >= 2.0 * p.motor_torque_max_nm;
        let motors_cannot_stop = hold >= MOTORS_STOP_SHARE * 2.0 * p.motor_torque_max_nm;
        let running_away = downhill_motion
            && (self.runaway_s >= p.runaway_after_s || (i.slope_rad < 0.0 && motors_cannot_stop));
        // Degraded, the governor brings a hands-off chair moving down a slope
        // to rest (below); slow enough, the brake takes over, as in the safe
        // stop (the fallback law has no hold of its own).
        let slowed_degraded =
            degraded && downhill_motion && i.speed_mps.abs() < p.safe_brake_speed_mps;
        // Up a slope the motors cannot hold, the brake closes as the chair
        // comes to rest: caught rolling back at 3.5 cm/s, its jolt lifted a
        // heavy chair's front 0.8 degrees.
        // So too where the casters' margin lets them give less than holds
        // it (`stop_with_motors`): caught only rolling back, a 56 kg active
        // setup on 10.9 degrees was at 6 cm/s by the estimate, too fast for
        // the brake, and rolled 7 cm under motors that only slowed it.
        let beyond_motors = on_slope
            && i.slope_rad > 0.0
            && (motors_cannot_hold
                || (p.anti_tip.enabled
                    && !self.too_steep_to_hold()
                    && self.stop_cap_nm(i, tau_h_total) < hold))
            && self.brake_may_stop(i);

        // Only a trusted estimate may say "level" and release the brake of a
        // chair held with the hands off; hands on release it always. Level
        // is half the hold's slope: on a slope at the threshold the
        // estimate's noise let a heavy chair go and caught it again, 0.1 m
        // back in 20 s.
        let level = i.slope_rad.abs() < 0.5 * p.hold_slope_deg.to_radians() && !degraded;
        match self.state {
            SafetyState::Hold | SafetyState::SafeStop if self.hands_on || level => {
                self.state = SafetyState::Assist;
            }
            SafetyState::SafeStop => self.state = SafetyState::Hold,
            SafetyState::Assist | SafetyState::Limited | SafetyState::Degraded
                if !self.hands_on
                    && on_slope
                    && (self.still_s >= p.hold_after_s
                        || rolling_back
                        || running_away
                        || slowed_degraded
                        || beyond_motors) =>
            {
                self.state = SafetyState::Hold;
                reasons.insert(if rolling_back {
                    SafetyReason::ROLLBACK
                } else if running_away {
                    SafetyReason::RUNAWAY
                } else {
                    SafetyReason::HILL_HOLD
                });
            }
            _ => {}
        }
        if self.state == SafetyState::Hold {
            self.runaway_s = 0.0;
            reasons.insert(SafetyReason::HILL_HOLD);
            if let Some(out) = self.stop_with_motors(i, tau_h_total, reasons) {
                return out;
            }
            return SafetyOutput {
                tau_m_nm: [0.0; 2],
                brake: true,
                state: self.state,
                reasons,
                tip: TipView::default(),
            };
        }

        let mut tau = i.tau_m_request_nm;
        // The hands brake a rollback up a slope (a forward torque, rolling
        // back: a push losing the climb, or a grip): the motors help them
        // stop it, as hard as the stop of the hold would, whatever the law
        // asked, within the casters' margin (the anti-tip rule below). Left
        // to the hands, unassisted chairs rolled back at 0.3 m/s, too fast
        // for the brake once let go, and rolled on under the hold for
        // decimetres, their rear wheels meeting the ramp's foot with a jolt
        // that lifted the front under the motors (ramps trial, issue 33).
        if self.hands_on && rolling_back && tau_h_total > 0.0 && p.anti_tip.enabled && !degraded {
            let stop_nm = self
                .stop_cap_nm(i, tau_h_total)
                .min(2.0 * p.motor_torque_max_nm);
            let common = tau[0] + tau[1];
            if common < stop_nm {
                let shift = 0.5 * (stop_nm - common);
                tau[0] += shift;
                tau[1] += shift;
                reasons.insert(SafetyReason::ROLLBACK);
            }
        }
        // Degraded, the fallback law (proportional to the rim torque) cannot
        // hold a chair the hands have let go of: moving down a slope, the
        // governor brings it to rest (and hill hold then closes the brake).
        let stop_it = degraded && !self.hands_on && downhill_motion;
        let limited = self.govern_speed(i, tau_h_total, stop_it, &mut tau, &mut reasons);
        let tip_cut = self.keep_the_casters_down(i, tau_h_total, &mut tau, &mut reasons);
        let limited = tip_cut > 0.0 || limited;
        let full = p.motor_torque_max_nm;
        // Degraded limits what drives the chair, not what brakes it when the
        // speed is trusted (a halved limit let a user pushing down 6 degrees
        // on a lost inclinometer reach 1.87 m/s).
        // An estimate merely held over (a tick or three late) degrades what
        // the speed says, not the slope: the law's held command keeps its
        // limit (halved, a chair held on 10 degrees rolled back).
        if degraded {
            reasons.insert(SafetyReason::DEGRADED_INPUT);
        }
        let drive_max = if i.flags.intersects(EstimateFlags::DEGRADING) {
            full * p.degraded_torque_fraction
        } else {
            full
        };
        // The common-mode torque asked for brakes the motion harder than the
        // motors can (after the governor, which asks for braking itself).
        let common = tau[0] + tau[1];
        let braking_saturated = common * i.speed_mps < 0.0 && common.abs() > 2.0 * full;
        self.runaway_s = if !self.hands_on && downhill_motion && braking_saturated {
            self.runaway_s + self.t_s
        } else {
            0.0
        };
        // Which way "braking" is comes from the speed estimate: not to be
        // trusted while the estimator warms up (after an encoder gap it was
        // 2.5 m/s off, and full torque "against" it drove the push) or when
        // the estimate is an old one.
        let speed_trusted =
            !i.flags.contains(EstimateFlags::WARMING_UP) && i.estimate_age_ticks == 0;
        let moving = i.speed_mps.abs() >= p.still_speed_mps;
        for t in &mut tau {
            let max = if speed_trusted && moving && *t * i.speed_mps < 0.0 {
                full
            } else {
                drive_max
            };
            if t.abs() > max {
                reasons.insert(SafetyReason::TORQUE_LIMIT);
                *t = t.clamp(-max, max);
            }
        }
        self.state = if degraded {
            SafetyState::Degraded
        } else if limited {
            SafetyState::Limited
        } else {
            SafetyState::Assist
        };
        let tip = TipView {
            margin_n: self.caster_margin_n(i, tau_h_total + tau[0] + tau[1]),
            given_up_nm: tip_cut,
            com_ahead_m: self.tip_ahead_m,
        };
        self.remember_torque(
            tau_h_total + tau[0] + tau[1],
            tau[0] + tau[1] > MOTORS_PUSHING_NM,
        );
        SafetyOutput {
            tau_m_nm: tau,
            brake: false,
            state: self.state,
            reasons,
            tip,
        }
    }

    /// Cap the common-mode motor torque so that above the soft speed limit the
    /// chair decelerates at `governor_gain * overspeed` by the nominal model.
    fn govern_speed(
        &self,
        i: &SafetyInput,
        tau_h_total: f64,
        to_rest: bool,
        tau: &mut [f64; 2],
        reasons: &mut SafetyReason,
    ) -> bool {
        let p = &self.p;
        let c = &self.chair;
        let downhill = i.slope_rad * i.speed_mps.signum() < -p.downhill_slope_deg.to_radians();
        let soft = if to_rest {
            0.0
        } else if downhill {
            p.downhill_speed_soft_mps.min(p.speed_soft_mps)
        } else {
            p.speed_soft_mps
        };
        let speed = i.speed_mps.abs();
        if speed <= soft {
            return false;
        }
        let dir = i.speed_mps.signum();
        let g = c.gravity_mps2;
        // Forward-positive total torque that gives the wanted deceleration, by eq. (2).
        let wanted_accel = -dir * p.governor_gain_per_s * (speed - soft);
        let resist = c.viscous_nspm * i.speed_mps
            + c.mass_kg * g * (c.rolling_mu * i.slope_rad.cos() * dir + i.slope_rad.sin());
        let tau_total_cap = c.wheel_radius_m * (c.mass_kg * wanted_accel + resist);
        let tau_m_cap = tau_total_cap - tau_h_total;
        let common = tau[0] + tau[1];
        let over = if dir > 0.0 {
            common > tau_m_cap
        } else {
            common < tau_m_cap
        };
        if over {
            let shift = 0.5 * (tau_m_cap - common);
            tau[0] += shift;
            tau[1] += shift;
            reasons.insert(if downhill {
                SafetyReason::DOWNHILL_LIMIT
            } else {
                SafetyReason::SPEED_LIMIT
            });
        }
        true
    }
}

impl SafetyLayer {
    /// The casters' load with the frame down when the wheels get
    /// `tau_total` in all, by the setup the rule uses (`dynamics::caster_load_n`),
    /// less what the frame's tilt beyond the wheels' grade takes off it.
    fn caster_load_n(&self, i: &SafetyInput, tau_total: f64) -> f64 {
        caster_load_n(
            &self.chair,
            self.tip_ahead_m,
            i.slope_rad,
            i.speed_mps,
            tau_total,
        ) - self.road.shortfall_n(i, self.p.rollback_speed_mps)
    }

    fn remember_torque(&mut self, tau_total: f64, motors_forward: bool) {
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
    fn learn_from_lift(&mut self, i: &SafetyInput) {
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
    fn held_load_n(&self, i: &SafetyInput) -> f64 {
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
    fn update_too_steep(&mut self, i: &SafetyInput) {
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

    fn too_steep_to_hold(&self) -> bool {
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
    fn stop_with_motors(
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
    fn not_stopping(&mut self, i: &SafetyInput, braced: bool) -> bool {
        let rolling_back = i.speed_mps < -self.p.still_speed_mps;
        self.at_cap_ticks = if braced && rolling_back {
            self.at_cap_ticks + 1
        } else {
            0
        };
        self.at_cap_ticks >= self.recent_speed.values.len()
            && i.speed_mps < self.recent_speed.oldest() - GAINING_BACK_MPS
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
    fn brake_may_stop(&self, i: &SafetyInput) -> bool {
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
    fn stop_cap_nm(&self, i: &SafetyInput, tau_h_total: f64) -> f64 {
        let keep_n = stop_keep_n(&self.p.anti_tip, i.speed_mps);
        ((self.caster_load_n(i, tau_h_total) - keep_n) / lift_per_nm(&self.chair)).max(0.0)
    }

    fn caster_margin_n(&self, i: &SafetyInput, tau_total: f64) -> f64 {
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
    fn follow_frame_rate(&mut self, i: &SafetyInput) {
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
    fn turning_margin_n(&self, i: &SafetyInput) -> f64 {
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
    fn keep_the_casters_down(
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

/// The brake rule of every safe state, in the controller and in io's own
/// fallback when no command comes: brake when slow or on a slope, or when
/// either is unknown; otherwise coast (viscous friction stops the chair
/// without the jolt of locking moving wheels).
pub fn fallback_brake(p: &SafetyParams, speed_mps: f64, slope_rad: Option<f64>) -> bool {
    let slow = !speed_mps.is_finite() || speed_mps.abs() < p.safe_brake_speed_mps;
    let steep =
        slope_rad.is_none_or(|th| !th.is_finite() || th.abs() > p.hold_slope_deg.to_radians());
    slow || steep
}

#[cfg(test)]
mod tests;
