//! The shipped chair for unit tests: `config/chair.toml` (read at compile
//! time, so a test never copies a constant), with ideal sensors so a test sees
//! its block's own behaviour.

use chair_config::ChairConfig;
use onboard::params::InclinometerParams;
use std::path::Path;

/// The shipped chair with noise-free, unquantised, unbiased sensors.
pub fn chair_config() -> ChairConfig {
    let mut c = chair_config::chair_from_str(
        Path::new("config/chair.toml"),
        include_str!("../../../config/chair.toml"),
        &[],
    )
    .expect("config/chair.toml is valid");
    c.sensors.torque.noise_nm = 0.0;
    c.sensors.torque.bias_nm = 0.0;
    c.sensors.torque.resolution_nm = 0.0;
    c.sensors.incl1 = ideal(&c.sensors.incl1);
    c.sensors.incl2 = ideal(&c.sensors.incl2);
    c
}

fn ideal(p: &InclinometerParams) -> InclinometerParams {
    InclinometerParams {
        noise_deg: 0.0,
        bias_deg: 0.0,
        resolution_deg: 0.0,
        ..p.clone()
    }
}

/// The shipped first inclinometer (UV-1W), ideal.
pub fn uv1w() -> InclinometerParams {
    chair_config().sensors.incl1
}
