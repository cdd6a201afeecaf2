//! The estimator on the simulated chair: what eq. (5) and eqs. (5)+(6) remove
//! from the inclinometers' readings while the chair surges.

use crate::plant::{DriveInput, Human, Plant, Road};
use crate::scenario::RoadParams;
use crate::sensors::Sensors;
use crate::testutil::{chair_config, uv1w};
use chair_config::ChairConfig;
use onboard::estimator::{Estimator, assess_pair};
use onboard::lti::TfSpec;
use onboard::params::{EstimatorMode, InclinometerParams};

/// Pushes that make the chair surge back and forth: strong accelerations.
struct Surging;
impl Human for Surging {
    fn torque(&mut self, t: f64, _v: f64) -> [f64; 2] {
        let tau = 40.0 + 35.0 * (std::f64::consts::TAU * 0.7 * t).sin();
        [tau / 2.0; 2]
    }
    fn hands_on(&self) -> bool {
        true
    }
}

/// Worst |slope error| of estimate and raw reading after `settle_s`, on a
/// constant `slope_deg`.
fn worst_errors(cfg: &ChairConfig, slope_deg: f64, settle_s: f64) -> (f64, f64) {
    let mut plant = Plant::new(
        &cfg.chair,
        [&cfg.sensors.incl1, &cfg.sensors.incl2],
        Road::new(&RoadParams::grades(vec![[0.0, slope_deg]])).unwrap(),
        cfg.period_s(),
    )
    .unwrap();
    let mut sensors = Sensors::new(&cfg.sensors, 0.3, 0.56, 1);
    let mut est = Estimator::new(cfg.onboard()).unwrap();
    let mut human = Surging;
    plant.start(&mut human);
    let (mut worst, mut worst_raw) = (0.0f64, 0.0f64);
    for tick in 0..1000 {
        let s = sensors.sample(tick, 0, &plant);
        let e = est.step(&s);
        let truth = plant.state().slope_rad;
        if tick as f64 * cfg.period_s() > settle_s {
            worst = worst.max((e.slope_rad - truth).abs());
            worst_raw = worst_raw.max((e.slope_raw_rad - truth).abs());
        }
        plant.advance(DriveInput::default(), &mut human);
    }
    (worst.to_degrees(), worst_raw.to_degrees())
}

#[test]
fn encoder_compensation_removes_the_acceleration_from_the_reading() {
    // A fine encoder isolates the method's own error; with 4096 counts per
    // revolution the quantisation adds about 0.17 degrees peak (scenarios cover it).
    let mut cfg = chair_config();
    cfg.sensors.encoder.counts_per_rev = 1_000_000;
    let (worst, worst_raw) = worst_errors(&cfg, 4.0, 1.0);
    assert!(
        worst_raw > 5.0,
        "the surge must disturb the raw reading ({worst_raw} deg)"
    );
    assert!(worst < 0.01, "compensated error {worst} deg");
    cfg.sensors.encoder.counts_per_rev = 4096;
    let (worst, _) = worst_errors(&cfg, 4.0, 1.0);
    assert!(
        worst < 0.25,
        "compensated error with 4096 counts/rev {worst} deg"
    );
}

#[test]
fn raw_mode_is_the_uncompensated_reading() {
    let mut cfg = chair_config();
    cfg.estimator.mode = EstimatorMode::Raw;
    let (worst, worst_raw) = worst_errors(&cfg, 4.0, 1.0);
    assert_eq!(worst, worst_raw);
}

/// A sensor with a tenth of the UV-1W's acceleration response (assumed model).
fn low_accel_sensor() -> InclinometerParams {
    InclinometerParams {
        model: "low-accel".into(),
        g_theta: TfSpec {
            num: vec![20.0],
            den: vec![1.0, 20.0],
        },
        g_accel: TfSpec {
            num: vec![0.1 * 36.0 / 9.81],
            den: vec![1.0, 8.4, 36.0],
        },
        ..uv1w()
    }
}

#[test]
fn two_sensor_mode_solves_eqs_5_and_6_for_a_pair_that_differs() {
    let mut cfg = chair_config();
    cfg.estimator.mode = EstimatorMode::TwoSensor;
    cfg.sensors.incl1 = low_accel_sensor();
    cfg.sensors.encoder.counts_per_rev = 1_000_000;
    let (worst, worst_raw) = worst_errors(&cfg, 4.0, 1.0);
    assert!(
        worst < 0.2,
        "two-sensor error {worst} deg (raw {worst_raw})"
    );
}

#[test]
fn an_identical_pair_is_singular_and_a_differing_pair_is_not() {
    let cfg = chair_config();
    let e = &cfg.estimator;
    let same = assess_pair(&uv1w(), &uv1w(), &e.filter_theta, &e.filter_accel, 9.81).unwrap();
    assert!(same.max_condition > 1e6, "{same:?}");
    let differ = assess_pair(
        &low_accel_sensor(),
        &uv1w(),
        &e.filter_theta,
        &e.filter_accel,
        9.81,
    )
    .unwrap();
    assert!(differ.max_condition < 50.0, "{differ:?}");
    assert!(differ.max_loop_gain < 1.0, "{differ:?}");
    // Swapped, the coupled loop would be unstable.
    let swapped = assess_pair(
        &uv1w(),
        &low_accel_sensor(),
        &e.filter_theta,
        &e.filter_accel,
        9.81,
    )
    .unwrap();
    assert!(swapped.max_loop_gain > 1.0, "{swapped:?}");
}
