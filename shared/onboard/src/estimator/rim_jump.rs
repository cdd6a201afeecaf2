//! A push-rim torque that jumps further in one tick than a hand can move
//! it: a sensor's fault (a bias switched in, a reading stuck at a value, a
//! burst of noise, a corrupted frame within range), not a person.
//!
//! Hands are smooth at the control rate: the steepest change of Mz within
//! 10 ms in the SmartWheel records is 2.9 N m, grips, releases and impacts
//! included (docs/USERS.md, `chair pushrim analyse`); a torque sensor's own
//! noise (0.1-0.4 N m) adds a step of a couple of N m at most. A reading
//! that jumps by more than `TORQUE_JUMP_NM_PER_S` allows is distrusted, and
//! stays so until it reads as a rim no hand holds (within
//! `RIM_AT_REST_NM`) for a while: a reading biased or stuck away from the
//! truth never returns there, and one that is only noisy rarely stays there.

/// The fastest a push-rim torque may change (N m/s). The steepest change
/// in the SmartWheel records is 2.9 N m within 10 ms (their own sensor's
/// noise in it), but those are of level pushing: a strong person on a ramp
/// (95 N m per hand over a 0.23 s push, the trials' strongest) would rise at
/// 1240 N m/s, and the modelled hands change at up to 1000
/// (`sim::user::HAND_RATE_NM_PER_S`). So: what no hand does, with room. At
/// 100 Hz: 15 N m per tick; a reading noisy by 10 N m steps beyond it on
/// three ticks in ten. A bias or a stuck value smaller than a push's own
/// steps is the motion check's (`control::safety::rim_motion`).
pub const TORQUE_JUMP_NM_PER_S: f64 = 1500.0;

/// A rim no hand holds reads within this (N m): the sensors' noise with room.
pub const RIM_AT_REST_NM: f64 = 2.0;

/// One rim's jump check.
#[derive(Debug, Clone, Copy, Default)]
pub struct RimJump {
    last: Option<f64>,
    distrusted: bool,
    /// Ticks in a row the reading has been at rest while distrusted.
    at_rest_ticks: u32,
}

impl RimJump {
    /// One tick's reading (`None`: missing or refused, so no step is taken
    /// across it). `max_step_nm` is what a hand may change it by in a tick;
    /// a distrusted reading is trusted again after `at_rest_for_ticks` at
    /// rest. Returns whether the reading is distrusted.
    pub fn update(
        &mut self,
        reading: Option<f64>,
        max_step_nm: f64,
        at_rest_for_ticks: u32,
    ) -> bool {
        if let (Some(a), Some(b)) = (self.last, reading)
            && (b - a).abs() > max_step_nm
        {
            self.distrusted = true;
            self.at_rest_ticks = 0;
        }
        self.last = reading;
        if self.distrusted {
            if reading.is_some_and(|v| v.abs() < RIM_AT_REST_NM) {
                self.at_rest_ticks += 1;
            } else {
                self.at_rest_ticks = 0;
            }
            if self.at_rest_ticks >= at_rest_for_ticks {
                self.distrusted = false;
            }
        }
        self.distrusted
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STEP: f64 = TORQUE_JUMP_NM_PER_S * 0.01;

    fn run(readings: impl IntoIterator<Item = f64>) -> Vec<bool> {
        let mut j = RimJump::default();
        readings
            .into_iter()
            .map(|v| j.update(Some(v), STEP, 50))
            .collect()
    }

    #[test]
    fn a_hard_push_with_a_noisy_sensor_is_a_hand() {
        // 0 to 120 N m in 0.1 s (a strong person's two hands, a hundred
        // times the records' median rate of rise), held, let go in 0.1 s,
        // with 0.5 N m of sensor noise.
        let noise = [0.5, -0.5, 0.4, -0.3, 0.5, -0.5, 0.2, -0.4, 0.5, -0.5];
        let push = (0..100).map(|k| {
            let t = match k {
                0..10 => 12.0 * k as f64,
                10..50 => 120.0,
                50..60 => 120.0 - 12.0 * (k - 50) as f64,
                _ => 0.0,
            };
            t + noise[k % 10]
        });
        assert!(run(push).iter().all(|d| !d));
    }

    #[test]
    fn a_value_switched_in_is_distrusted_until_the_rim_reads_at_rest_again() {
        // At rest, then 20 N m for a second (stuck, or a bias), then at rest.
        let readings = (0..200).map(|k| if (20..120).contains(&k) { 20.0 } else { 0.1 });
        let d = run(readings);
        assert!(!d[19] && d[20], "told at the jump");
        assert!(
            d[20..169].iter().all(|d| *d),
            "held while biased and 0.5 s after"
        );
        assert!(!d[169], "trusted after 50 ticks at rest");
    }

    #[test]
    fn a_noisy_reading_stays_distrusted_while_it_is_noisy() {
        // Alternating 20 N m apart (a burst of noise) for 100 ticks.
        let readings = (0..100).map(|k| if k % 2 == 0 { 11.0 } else { -9.0 });
        let d = run(readings);
        assert!(d[1..].iter().all(|d| *d));
    }

    #[test]
    fn a_gap_takes_no_step_across_it() {
        let mut j = RimJump::default();
        j.update(Some(0.0), STEP, 50);
        j.update(None, STEP, 50);
        assert!(!j.update(Some(30.0), STEP, 50));
    }
}
