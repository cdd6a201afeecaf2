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
    c.sensors = c.sensors.ideal();
    c
}

/// The shipped first inclinometer (UV-1W), ideal.
pub fn uv1w() -> InclinometerParams {
    chair_config().sensors.incl1
}
