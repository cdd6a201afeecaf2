//! A push-rim torque that jumps tick to tick by more than hands can: the
//! RMS of its steps over a short window. Hands are smooth: a push rises at
//! 28 N m/s on average and 69 N m/s at most in the SmartWheel records
//! (docs/USERS.md), under 0.7 N m per 10 ms tick, and a sensor's own noise
//! (0.1-0.4 N m, docs/USERS.md) steps about 0.6 N m at most; a hand gripping
//! a rim at once is one step, not a window of them. A noisy sensor (the
//! fault matrix's noise burst, 10 N m) steps 14 N m RMS.

/// The RMS of a reading's tick-to-tick steps over the last `window` ticks.
#[derive(Debug, Clone)]
pub struct Roughness {
    squares: Vec<f64>,
    next: usize,
    last: Option<f64>,
}

impl Roughness {
    /// A window of `window_ticks` steps (allocated once).
    pub fn new(window_ticks: usize) -> Self {
        Self {
            squares: vec![0.0; window_ticks.max(1)],
            next: 0,
            last: None,
        }
    }

    /// One tick's reading (`None`: missing or not accepted, so no step is
    /// taken across it); returns the window's RMS step.
    pub fn update(&mut self, reading: Option<f64>) -> f64 {
        let step = match (self.last, reading) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        };
        self.last = reading;
        self.squares[self.next] = step * step;
        self.next = (self.next + 1) % self.squares.len();
        (self.squares.iter().sum::<f64>() / self.squares.len() as f64).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_push_and_a_grip_are_smooth_and_a_noisy_reading_is_not() {
        let mut r = Roughness::new(10);
        // A hard push: 0 to 20 N m in 0.3 s, with 0.4 N m of sensor noise.
        let noise = [0.4, -0.4, 0.3, -0.2, 0.4, -0.4, 0.1, -0.3, 0.4, -0.4];
        let worst = (0..100)
            .map(|k| r.update(Some((k as f64 * 0.67).min(20.0) + noise[k % 10])))
            .fold(0.0, f64::max);
        assert!(worst < 1.5, "{worst}");
        // A grip: 12 N m in one tick, then held.
        let mut r = Roughness::new(10);
        let grip = (0..30)
            .map(|k| r.update(Some(if k < 10 { 0.0 } else { 12.0 })))
            .fold(0.0, f64::max);
        assert!(grip < 4.0, "one step in a window: {grip}");
        // Noise of 10 N m: alternating readings as far apart.
        let mut r = Roughness::new(10);
        let rough = (0..30)
            .map(|k| r.update(Some(if k % 2 == 0 { 10.0 } else { -5.0 })))
            .last()
            .unwrap();
        assert!(rough > 10.0, "{rough}");
        // A gap takes no step across it.
        let mut r = Roughness::new(2);
        r.update(Some(0.0));
        r.update(None);
        assert_eq!(r.update(Some(30.0)), 0.0);
    }
}
