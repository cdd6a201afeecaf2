//! Wheel odometry: the 32-bit counters unwrapped into distance, and the
//! speed io falls back on.

/// Unwraps the 32-bit wheel counters into distance.
#[derive(Debug, Clone, Copy, Default)]
pub struct Odometry {
    last: Option<[i32; 2]>,
    total: [i64; 2],
    /// Periods since the last accepted reading (the wheels may have turned
    /// through every one of them).
    periods_since: u64,
}

impl Odometry {
    /// Whether the step to `counts` is physically possible: at most
    /// `max_counts` per wheel and period since the last accepted reading (a
    /// corrupted frame jumps by far more).
    pub fn plausible(&self, counts: [i32; 2], max_counts: i64) -> bool {
        let bound = max_counts.saturating_mul(self.periods_since.clamp(1, 1 << 20) as i64);
        self.last.is_none_or(|last| {
            (0..2).all(|i| i64::from(counts[i].wrapping_sub(last[i])).abs() <= bound)
        })
    }

    /// Another `periods` pass; returns the periods since the last accepted reading.
    pub fn elapse(&mut self, periods: u64) -> u64 {
        self.periods_since = self.periods_since.saturating_add(periods);
        self.periods_since
    }

    pub fn update(&mut self, counts: [i32; 2]) -> [i64; 2] {
        if let Some(last) = self.last {
            for i in 0..2 {
                self.total[i] += i64::from(counts[i].wrapping_sub(last[i]));
            }
        } else {
            self.total = counts.map(i64::from);
        }
        self.last = Some(counts);
        self.periods_since = 0;
        self.total
    }

    /// Periods since the last accepted reading.
    pub fn periods_since(&self) -> u64 {
        self.periods_since
    }
}

/// Forward speed from the wheel encoders alone, one reading a period: io's
/// view of the chair for its fallback brake when no command comes, from the
/// same odometry the estimator uses. NaN while the encoders are missing or
/// before a second reading.
#[derive(Debug, Clone, Copy)]
pub struct EncoderSpeed {
    odometry: Odometry,
    metres_per_count: f64,
    period_s: f64,
    speed_mps: f64,
}

impl EncoderSpeed {
    pub fn new(metres_per_count: f64, period_s: f64) -> Self {
        Self {
            odometry: Odometry::default(),
            metres_per_count,
            period_s,
            speed_mps: f64::NAN,
        }
    }

    /// One period's reading; `None` when the encoder frames are missing.
    pub fn observe(&mut self, counts: Option<[i32; 2]>) -> f64 {
        let periods = self.odometry.elapse(1);
        let Some(counts) = counts else {
            self.speed_mps = f64::NAN;
            return self.speed_mps;
        };
        let before = self.odometry.last.map(|_| self.odometry.total);
        let now = self.odometry.update(counts);
        self.speed_mps = match before {
            Some(b) => {
                let d = (now[0] - b[0] + now[1] - b[1]) as f64;
                0.5 * d * self.metres_per_count / (periods as f64 * self.period_s)
            }
            None => f64::NAN,
        };
        self.speed_mps
    }

    pub fn speed_mps(&self) -> f64 {
        self.speed_mps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speed_is_the_mean_wheel_travel_over_the_periods_since_the_last_reading() {
        let mut v = EncoderSpeed::new(0.001, 0.01);
        assert!(v.observe(Some([0, 0])).is_nan());
        assert_eq!(v.observe(Some([10, 30])), 2.0);
        // A missing reading: unknown, then the travel over both periods.
        assert!(v.observe(None).is_nan());
        assert_eq!(v.observe(Some([30, 50])), 1.0);
        // Counters wrap without a jump.
        let mut w = EncoderSpeed::new(0.001, 0.01);
        w.observe(Some([i32::MAX, i32::MAX]));
        assert_eq!(w.observe(Some([i32::MIN + 9, i32::MIN + 9])), 1.0);
    }
}
