//! Zeroing the inclinometers at installation by reversal, on any floor: the
//! chair stands still facing one way, then turned half round on the same
//! spot. The floor's pitch under the chair changes sign, a sensor's offset
//! (its zero error and its mounting on the frame) does not, so each offset is
//! the mean of the two means. No level floor is needed, and none is assumed.
//!
//! Why it matters: an offset shared by both sensors is invisible to the
//! estimator (both agree) and to the identifier (forwards only it looks like
//! rolling friction), yet it is the whole of the slope error a trial
//! measures beyond 0.07 deg (docs/USERS.md).

/// What a reversal found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InclinometerZero {
    /// Subtract from each sensor's reading (`estimator.incl_offset_deg`).
    pub offset_deg: [f64; 2],
    /// The floor's pitch under the chair in the first position.
    pub floor_deg: f64,
    /// Largest spread (max - min) of a sensor's readings in either position.
    pub spread_deg: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error("{0} readings per position; a reversal needs at least {MIN_READINGS}")]
    TooFewReadings(usize),
    #[error("a reading is not a number")]
    NonFinite,
    #[error(
        "inclinometer {sensor} moved {spread_deg:.3} deg while the chair should stand still (at most {max_deg} deg): hold the chair still, brakes on, and repeat"
    )]
    NotStill {
        sensor: usize,
        spread_deg: f64,
        max_deg: f64,
    },
    #[error(
        "the two sensors disagree by {deg:.3} deg on the floor's pitch: the chair was not turned on the spot, or a sensor is loose"
    )]
    Inconsistent { deg: f64 },
}

/// Readings per position below which the mean is not trusted (1 s at 100 Hz).
pub const MIN_READINGS: usize = 100;

/// The offsets from still readings (radians, [incl1, incl2] per sample)
/// facing one way and then the other. `max_spread_deg` bounds how much a
/// sensor may move in a position (the chair not still), and the two sensors
/// must agree on the floor within it.
pub fn reversal_zero(
    facing: &[[f64; 2]],
    reversed: &[[f64; 2]],
    max_spread_deg: f64,
) -> Result<InclinometerZero, CalibrationError> {
    let n = facing.len().min(reversed.len());
    if n < MIN_READINGS {
        return Err(CalibrationError::TooFewReadings(n));
    }
    if facing
        .iter()
        .chain(reversed)
        .flatten()
        .any(|v| !v.is_finite())
    {
        return Err(CalibrationError::NonFinite);
    }
    let mut spread_deg = 0.0f64;
    let mut offset_deg = [0.0; 2];
    let mut floor = [0.0; 2];
    for sensor in 0..2 {
        let mut means = [0.0; 2];
        for (k, set) in [facing, reversed].into_iter().enumerate() {
            let v = set.iter().map(|r| r[sensor].to_degrees());
            let (lo, hi) = v
                .clone()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                    (lo.min(x), hi.max(x))
                });
            if hi - lo > max_spread_deg {
                return Err(CalibrationError::NotStill {
                    sensor: sensor + 1,
                    spread_deg: hi - lo,
                    max_deg: max_spread_deg,
                });
            }
            spread_deg = spread_deg.max(hi - lo);
            means[k] = v.sum::<f64>() / set.len() as f64;
        }
        offset_deg[sensor] = 0.5 * (means[0] + means[1]);
        floor[sensor] = 0.5 * (means[0] - means[1]);
    }
    if (floor[0] - floor[1]).abs() > max_spread_deg {
        return Err(CalibrationError::Inconsistent {
            deg: (floor[0] - floor[1]).abs(),
        });
    }
    Ok(InclinometerZero {
        offset_deg,
        floor_deg: 0.5 * (floor[0] + floor[1]),
        spread_deg,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Readings of a floor of `floor_deg` through offsets, with a ripple.
    fn readings(floor_deg: f64, offsets_deg: [f64; 2], n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|k| {
                let ripple = 0.02 * ((k as f64) * 0.7).sin();
                [0, 1].map(|i| (floor_deg + offsets_deg[i] + ripple).to_radians())
            })
            .collect()
    }

    #[test]
    fn finds_each_offset_on_a_sloping_floor() {
        let off = [0.25, -0.4];
        let z = reversal_zero(&readings(2.5, off, 200), &readings(-2.5, off, 200), 0.2).unwrap();
        for (found, truth) in z.offset_deg.iter().zip(off) {
            assert!((found - truth).abs() < 1e-3, "{z:?}");
        }
        assert!((z.floor_deg - 2.5).abs() < 1e-3, "{z:?}");
    }

    #[test]
    fn refuses_a_chair_that_moved_too_few_readings_and_garbage() {
        let off = [0.1, 0.1];
        let mut moving = readings(2.0, off, 200);
        moving[150][1] += 1f64.to_radians();
        let e = reversal_zero(&moving, &readings(-2.0, off, 200), 0.2).unwrap_err();
        assert!(
            matches!(e, CalibrationError::NotStill { sensor: 2, .. }),
            "{e}"
        );
        assert_eq!(
            reversal_zero(&readings(2.0, off, 50), &readings(-2.0, off, 200), 0.2),
            Err(CalibrationError::TooFewReadings(50))
        );
        let mut nan = readings(2.0, off, 200);
        nan[3][0] = f64::NAN;
        assert_eq!(
            reversal_zero(&nan, &readings(-2.0, off, 200), 0.2),
            Err(CalibrationError::NonFinite)
        );
        // Turned, but not on the spot: the two sensors see different floors.
        let mut other = readings(-2.0, off, 200);
        other.iter_mut().for_each(|r| r[0] += 0.5f64.to_radians());
        let e = reversal_zero(&readings(2.0, off, 200), &other, 0.2).unwrap_err();
        assert!(matches!(e, CalibrationError::Inconsistent { .. }), "{e}");
    }
}
