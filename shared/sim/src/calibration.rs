//! The chair zeroed in simulation as a fitter would zero it
//! (`onboard::estimator::calibration`): standing still with the brakes on,
//! facing one way on a floor of some slope, then turned half round on the
//! same spot; the readings come through the same sensor models (noise,
//! offset, resolution) as in a run.

use crate::devices::SimError;
use crate::plant::{Plant, Road, RoadParams};
use crate::sensors::Sensors;
use chair_config::ChairConfig;
use onboard::estimator::calibration::{InclinometerZero, reversal_zero};

/// How much a still chair's readings may spread (noise and resolution of
/// the UV-1W class, with margin).
pub const MAX_SPREAD_DEG: f64 = 0.5;

/// Zero `cfg`'s inclinometers on a floor of `floor_deg`, `still_s` in each
/// position; `seed` draws the sensors' noise.
pub fn zero_inclinometers(
    cfg: &ChairConfig,
    floor_deg: f64,
    still_s: f64,
    seed: u64,
) -> Result<InclinometerZero, SimError> {
    let n = (still_s * cfg.rate_hz).round().max(1.0) as u64;
    let mut sensors = Sensors::new(
        &cfg.sensors,
        cfg.chair.wheel_radius_m,
        cfg.chair.track_width_m,
        seed,
    );
    let mut position = |slope_deg: f64| -> Result<Vec<[f64; 2]>, SimError> {
        let road = Road::new(&RoadParams::grades(vec![
            [0.0, slope_deg],
            [1.0, slope_deg],
        ]))?;
        let plant = Plant::new(
            &cfg.chair,
            [&cfg.sensors.incl1, &cfg.sensors.incl2],
            road,
            cfg.period_s(),
        )?;
        Ok((0..n)
            .map(|tick| {
                let s = sensors.sample(tick, 0, &plant);
                [s.incl1_rad, s.incl2_rad]
            })
            .collect())
    };
    let facing = position(floor_deg)?;
    let reversed = position(-floor_deg)?;
    reversal_zero(&facing, &reversed, MAX_SPREAD_DEG)
        .map_err(|e| SimError::Calibration(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeroing_recovers_the_offsets_within_the_sensors_resolution() {
        let mut cfg = crate::testutil::chair_config();
        cfg.sensors.incl1.bias_deg = 0.27;
        cfg.sensors.incl2.bias_deg = -0.18;
        let z = zero_inclinometers(&cfg, 2.4, 2.0, 7).unwrap();
        assert!((z.offset_deg[0] - 0.27).abs() < 0.01, "{z:?}");
        assert!((z.offset_deg[1] + 0.18).abs() < 0.01, "{z:?}");
        assert!((z.floor_deg - 2.4).abs() < 0.01, "{z:?}");
    }
}
