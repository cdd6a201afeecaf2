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

mod anti_tip;
mod rim_motion;
mod road_under;
mod rules;

use crate::params::{ChairParams, SafetyParams};
use msgs::{EstimateFlags, SafetyReason, SafetyState};
use rim_motion::{MotionTick, RimMotion};
use road_under::RoadUnder;
use rules::{Shaping, Situation};

pub use anti_tip::stop_keep_n;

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

/// How long the chair must have been slow before the brake may stop it
/// (`recent_speed`): one tick's speed estimate said 1.5 cm/s of a heavy
/// chair's 3.4 cm/s rollback, the brake closed, and its jolt lifted the
/// front 0.9 deg.
const CREEP_TIME_S: f64 = 0.25;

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
        // Every tick, so the span is the last `LIFT_LOOKBACK_S` whatever the
        // state; only the assist's torque counts as the motors pushing. Kept
        // by the assist alone, a lift the estimator read on a braked chair
        // at rest (its frame across a crease, 0.7 s into a hold) was taught
        // by the pushes before the hold, and the setup lowered 3.5 cm with
        // the front never up (ramps trial run 441, issue 33).
        let assisting = matches!(
            out.state,
            SafetyState::Assist | SafetyState::Limited | SafetyState::Degraded
        );
        self.remember_torque(
            i.tau_h_nm[0] + i.tau_h_nm[1] + self.last_common_nm,
            assisting && self.last_common_nm > MOTORS_PUSHING_NM,
        );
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

    /// One tick of the rules (`rules`): a fault's safe stop, else the
    /// state machine's move, then the hold's output or the assist's.
    fn decide(&mut self, i: &SafetyInput) -> SafetyOutput {
        let faults = self.faults(i);
        if !faults.is_empty() {
            return self.safe_stop(i, faults);
        }
        let s = self.situation(i);
        let mut reasons = SafetyReason::EMPTY;
        if let Some((to, reason)) = rules::transition(self.state, &s) {
            self.state = to;
            reasons.insert(reason);
        }
        if self.state == SafetyState::Hold {
            return self.hold(i, s.tau_h_total, reasons);
        }
        self.assist(i, &s, reasons)
    }

    /// The safe stop for `reasons` (each a fault of `rules::FAULTS`).
    fn safe_stop(&mut self, i: &SafetyInput, reasons: SafetyReason) -> SafetyOutput {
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
            && i.flags.bits & EstimateFlags::UNUSABLE.bits & !EstimateFlags::RIM_TORQUE.bits == 0;
        if only_the_rim_torque
            && i.speed_mps < 0.0
            && let Some(out) = self.stop_with_motors(i, 0.0, reasons)
        {
            return out;
        }
        // Brake when slow or on a slope (or when the slope is unknown);
        // otherwise coast: viscous friction stops the chair without a jolt.
        SafetyOutput {
            tau_m_nm: [0.0; 2],
            brake: fallback_brake(&self.p, i.speed_mps, Some(i.slope_rad)),
            state: self.state,
            reasons,
            tip: TipView::default(),
        }
    }

    /// The hold: the motors stop the chair where they may, else the brake.
    fn hold(
        &mut self,
        i: &SafetyInput,
        tau_h_total: f64,
        mut reasons: SafetyReason,
    ) -> SafetyOutput {
        self.runaway_s = 0.0;
        reasons.insert(SafetyReason::HILL_HOLD);
        if let Some(out) = self.stop_with_motors(i, tau_h_total, reasons) {
            return out;
        }
        SafetyOutput {
            tau_m_nm: [0.0; 2],
            brake: true,
            state: self.state,
            reasons,
            tip: TipView::default(),
        }
    }

    /// The assist: the request through `rules::ASSIST_STAGES`, the state by
    /// what they did.
    fn assist(&mut self, i: &SafetyInput, s: &Situation, reasons: SafetyReason) -> SafetyOutput {
        let mut o = Shaping {
            tau: i.tau_m_request_nm,
            reasons,
            limited: false,
            tip_cut_nm: 0.0,
        };
        for stage in &rules::ASSIST_STAGES {
            (stage.apply)(self, i, s, &mut o);
        }
        let tau = o.tau;
        self.state = if s.degraded {
            SafetyState::Degraded
        } else if o.limited {
            SafetyState::Limited
        } else {
            SafetyState::Assist
        };
        let tip = TipView {
            margin_n: self.caster_margin_n(i, s.tau_h_total + tau[0] + tau[1]),
            given_up_nm: o.tip_cut_nm,
            com_ahead_m: self.tip_ahead_m,
        };
        SafetyOutput {
            tau_m_nm: tau,
            brake: false,
            state: self.state,
            reasons: o.reasons,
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
