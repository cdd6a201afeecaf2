//! A realistic stream of sensor samples from the shipped configuration.

use chair_config::ChairConfig;
use msgs::SensorSample;
use sim::plant::{DriveInput, Plant, Road};
use sim::scenario::RoadParams;
use sim::sensors::Sensors;
use sim::user::StrokeUser;
use std::path::Path;

pub fn shipped_config() -> ChairConfig {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/chair.toml"
    ));
    chair_config::load_chair(path, &[]).expect("config/chair.toml")
}

pub fn stroke_user() -> StrokeUser {
    StrokeUser::new(&sim::scenario::StrokeUserParams {
        stroke_hz: 0.5,
        contact_fraction: 0.5,
        target_speed_mps: 0.6,
        initial_peak_nm: 70.0,
        max_peak_nm: 200.0,
        regulation_nm_per_mps: 40.0,
        steer_bias: 0.02,
        start_s: 0.2,
        hands_free: vec![[30.0, 40.0]],
    })
}

pub fn plant(cfg: &ChairConfig) -> Plant {
    let road = Road::new(&RoadParams::grades(vec![
        [0.0, 0.0],
        [3.0, 0.0],
        [3.5, 4.0],
    ]))
    .unwrap();
    Plant::new(
        &cfg.chair,
        [&cfg.sensors.incl1, &cfg.sensors.incl2],
        road,
        cfg.period_s(),
    )
    .unwrap()
}

/// `n` samples of a chair pushed up a 4 degree slope (open loop, no assist).
pub fn samples(cfg: &ChairConfig, n: usize) -> Vec<SensorSample> {
    let mut plant = plant(cfg);
    let mut sensors = Sensors::new(
        &cfg.sensors,
        cfg.chair.wheel_radius_m,
        cfg.chair.track_width_m,
        1,
    );
    let mut user = stroke_user();
    plant.start(&mut user);
    (0..n as u64)
        .map(|tick| {
            let s = sensors.sample(tick, tick * 10_000_000, &plant);
            plant.advance(DriveInput::default(), &mut user);
            s
        })
        .collect()
}
