//! `chair scenarios`: the scenarios with their descriptions.

use anyhow::Result;
use chair_config::ConfigDir;

pub fn main(dir: &ConfigDir) -> Result<()> {
    for name in dir.scenario_names() {
        match ::sim::load::load_scenario(dir, &name) {
            Ok(s) => println!("{name:28} {}", s.scenario.description),
            Err(e) => println!("{name:28} (invalid: {e})"),
        }
    }
    Ok(())
}
