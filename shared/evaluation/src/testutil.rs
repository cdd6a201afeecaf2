//! The shipped chair for unit tests, as `sim`'s tests have it.

use chair_config::ChairConfig;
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
