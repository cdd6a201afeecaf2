//! The control path allocates nothing per step: estimator, controller, plant
//! and sensors run under an allocator that aborts the test on any allocation.

mod common;

use assert_no_alloc::{AllocDisabler, assert_no_alloc};
use onboard::control::Controller;
use onboard::estimator::Estimator;
use onboard::params::EstimatorMode;
use sim::plant::DriveInput;
use sim::sensors::Sensors;

#[global_allocator]
static ALLOCATOR: AllocDisabler = AllocDisabler;

#[test]
fn estimator_and_controller_steps_do_not_allocate() {
    for mode in EstimatorMode::ALL {
        let mut cfg = common::shipped_config();
        cfg.estimator.mode = mode;
        if mode == EstimatorMode::TwoSensor {
            cfg.sensors.incl1.g_theta.num = vec![20.0];
            cfg.sensors.incl1.g_theta.den = vec![1.0, 20.0];
            cfg.sensors.incl1.g_accel.num = vec![0.36697];
            cfg.sensors.incl1.g_accel.den = vec![1.0, 8.4, 36.0];
        }
        let samples = common::samples(&cfg, 3000);
        let mut est = Estimator::new(cfg.onboard()).unwrap();
        let mut ctl = Controller::new(cfg.onboard());
        let mut checksum = 0.0;
        assert_no_alloc(|| {
            for s in &samples {
                let e = est.step(s);
                let (cmd, _tel) = ctl.step(s, &e);
                checksum += cmd.tau_m_left_nm;
            }
        });
        assert!(checksum.is_finite(), "{mode:?}");
    }
}

#[test]
fn plant_and_sensor_steps_do_not_allocate() {
    let cfg = common::shipped_config();
    let mut plant = common::plant(&cfg);
    let mut sensors = Sensors::new(&cfg.sensors, 0.3, 0.56, 1);
    let mut user = common::stroke_user();
    plant.start(&mut user);
    assert_no_alloc(|| {
        for tick in 0..3000 {
            let s = sensors.sample(tick, 0, &plant);
            plant.advance(
                DriveInput {
                    tau_m_nm: [s.tau_h_left_nm * 0.1, s.tau_h_right_nm * 0.1],
                    brake: false,
                },
                &mut user,
            );
        }
    });
    assert!(plant.state().x_m > 1.0);
}
