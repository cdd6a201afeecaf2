//! The shipped chair for unit tests: the chair's own sections of
//! `config/chair.toml` (read at compile time, so a test never copies a
//! constant), with ideal sensors so a test sees its block's own behaviour.

use crate::lti::TfSpec;
use crate::params::*;
use serde::Deserialize;

/// The onboard sections of `config/chair.toml` (the deployment sections are ignored).
#[derive(Debug, Clone, Deserialize)]
pub struct ShippedChair {
    pub rate_hz: f64,
    pub chair: ChairParams,
    pub sensors: SensorParams,
    pub estimator: EstimatorParams,
    pub control: ControlParams,
    pub safety: SafetyParams,
    pub driver: DriverParams,
}

impl ShippedChair {
    pub fn onboard(&self) -> OnboardParams<'_> {
        OnboardParams {
            rate_hz: self.rate_hz,
            chair: &self.chair,
            sensors: &self.sensors,
            estimator: &self.estimator,
            control: &self.control,
            safety: &self.safety,
            driver: &self.driver,
        }
    }

    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }
}

/// The shipped chair with noise-free, unquantised, unbiased sensors.
pub fn chair_config() -> ShippedChair {
    let mut c: ShippedChair = toml::from_str(include_str!("../../../config/chair.toml"))
        .expect("config/chair.toml holds the onboard sections");
    c.sensors = c.sensors.ideal();
    c
}

/// The shipped first inclinometer (UV-1W), ideal.
pub fn uv1w() -> InclinometerParams {
    chair_config().sensors.incl1
}

#[test]
fn the_shipped_inclinometer_is_the_papers_uv1w() {
    let s = uv1w();
    assert_eq!(
        s.g_theta,
        TfSpec {
            num: vec![13.2],
            den: vec![1.0, 13.2]
        }
    );
}
