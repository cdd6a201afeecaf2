//! A sample's torque and inclinometer readings judged: present, in range,
//! a step a sensor can make, not stuck; the last good reading where one is
//! bad, and what is wrong flagged.

use super::Estimator;
use msgs::{EstimateFlags, SensorSample, SensorStatus};

/// Counts how long a reading has stayed bit-identical. A live sensor whose
/// noise exceeds its resolution step never repeats itself for long; a stuck one
/// (frozen electronics, a dead ADC) repeats forever.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct StuckDetector {
    last: Option<f64>,
    repeats: u32,
}

impl StuckDetector {
    /// Returns true once the reading has repeated more than `limit` times.
    fn update(&mut self, v: f64, present: bool, limit: u32) -> bool {
        if !present {
            return false;
        }
        if self.last == Some(v) {
            self.repeats = self.repeats.saturating_add(1);
        } else {
            self.repeats = 0;
        }
        self.last = Some(v);
        self.repeats > limit
    }
}

/// The last good value of a reading, substituted when the current one is bad.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct LastGood {
    value: f64,
    /// Periods since the last good reading (0: none yet).
    periods_since: u64,
    seen: bool,
}

impl LastGood {
    /// Returns the value to use and whether the reading was good: present,
    /// finite, within `range` and at most `max_step` per period away from
    /// the last good one.
    fn take(
        &mut self,
        v: f64,
        present: bool,
        range: f64,
        max_step: f64,
        periods: u64,
    ) -> (f64, bool) {
        self.periods_since = self.periods_since.saturating_add(periods);
        let reachable = !self.seen
            || (v - self.value).abs() <= max_step * self.periods_since.min(1 << 20) as f64;
        if present && v.is_finite() && v.abs() < range && reachable {
            self.value = v;
            self.periods_since = 0;
            self.seen = true;
            (v, true)
        } else {
            (self.value, false)
        }
    }
}

/// The inclinometers' readings to use (the last good one where this one is
/// bad) and whether each was good.
pub(super) struct Inclinometers {
    pub y: [f64; 2],
    pub ok: [bool; 2],
    /// The hands' torque (the last good readings), for the pitch.
    pub tau_h_total: f64,
}

impl Estimator {
    /// Judges this sample's torque and inclinometer readings (present, in
    /// range, a step a sensor can make, not stuck) and flags what is wrong.
    pub(super) fn assess_readings(
        &mut self,
        s: &SensorSample,
        periods: u64,
        flags: &mut EstimateFlags,
    ) -> Inclinometers {
        let st = s.status;
        let step = self.incl_max_step_rad;
        let (y1, ok1) = self.last_incl[0].take(
            s.incl1_rad,
            st.contains(SensorStatus::INCL1),
            self.incl_range_rad,
            step,
            periods,
        );
        let (y2, ok2) = self.last_incl[1].take(
            s.incl2_rad,
            st.contains(SensorStatus::INCL2),
            self.incl_range_rad,
            step,
            periods,
        );
        // A push-rim torque may change as fast as a hand grips.
        let (tau_l, okl) = self.last_torque[0].take(
            s.tau_h_left_nm,
            st.contains(SensorStatus::TORQUE_LEFT),
            self.torque_range_nm,
            f64::INFINITY,
            periods,
        );
        let (tau_r, okr) = self.last_torque[1].take(
            s.tau_h_right_nm,
            st.contains(SensorStatus::TORQUE_RIGHT),
            self.torque_range_nm,
            f64::INFINITY,
            periods,
        );
        let n = self.stuck_ticks;
        let stuck1 = self.incl_stuck[0].update(s.incl1_rad, st.contains(SensorStatus::INCL1), n);
        let stuck2 = self.incl_stuck[1].update(s.incl2_rad, st.contains(SensorStatus::INCL2), n);
        let ok1 = ok1 && !stuck1;
        let ok2 = ok2 && !stuck2;
        let torque_stuck = [
            (s.tau_h_left_nm, SensorStatus::TORQUE_LEFT),
            (s.tau_h_right_nm, SensorStatus::TORQUE_RIGHT),
        ]
        .iter()
        .zip(&mut self.torque_stuck)
        .fold(false, |any, ((v, bit), d)| {
            d.update(*v, st.contains(*bit), n) || any
        });
        flags.set(EstimateFlags::TORQUE_STUCK, torque_stuck);
        // A rim torque missing, out of range or stuck: the hands are unknown
        // until it has read well for `TORQUE_FAULT_HOLD_S` (a corrupted frame
        // every few ticks is one fault: the safe stop came and went with
        // each, and its brake jolted an active setup's front up).
        // (A reading missing is not ok.)
        // A rim torque that jumps further than a hand moves it (a bias, a
        // stuck value, noise): distrusted until it reads at rest again.
        // (Across skipped ticks, as far as a hand could move it meanwhile.)
        let max_step = self.rim_jump_max_step_nm * periods.min(1 << 20) as f64;
        let at_rest_ticks = self.torque_fault_hold_ticks;
        let [jump_l, jump_r] = &mut self.rim_jump;
        let jumped = jump_l.update(okl.then_some(tau_l), max_step, at_rest_ticks)
            | jump_r.update(okr.then_some(tau_r), max_step, at_rest_ticks);
        let torque_bad = !okl || !okr || torque_stuck || jumped;
        self.torque_fault_ticks = if torque_bad {
            self.torque_fault_hold_ticks
        } else {
            self.torque_fault_ticks.saturating_sub(1)
        };
        flags.set(EstimateFlags::TORQUE_FAULT, self.torque_fault_ticks > 0);
        let encoders = SensorStatus::ENCODER_LEFT | SensorStatus::ENCODER_RIGHT;
        let incl_present = st.intersects(SensorStatus::INCL1 | SensorStatus::INCL2);
        flags.set(
            EstimateFlags::INPUT_MISSING,
            !st.contains(encoders) || !incl_present,
        );
        // No usable inclinometer at all (an encoder's jump: `odometry_step`).
        flags.set(EstimateFlags::IMPLAUSIBLE, incl_present && !ok1 && !ok2);
        // One inclinometer lost: the other carries on alone (degraded).
        flags.set(EstimateFlags::INCL_LOST, ok1 != ok2);
        Inclinometers {
            y: [y1 - self.incl_offset_rad[0], y2 - self.incl_offset_rad[1]],
            ok: [ok1, ok2],
            tau_h_total: tau_l + tau_r,
        }
    }
}
