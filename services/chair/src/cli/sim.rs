//! `chair sim`: a scenario in one process (plant, sensors, estimator,
//! controller), evaluated.

use super::{ScenarioArgs, print_summary};
use crate::{guard, output, run_folder};
use anyhow::{Context, Result};
use chair_config::ConfigDir;

pub fn main(dir: &ConfigDir, a: ScenarioArgs) -> Result<()> {
    guard::out_apart_from(&a.out, &[("the configuration folder", &dir.0)])?;
    let rc = ::sim::load::load_run(dir, &a.scenario, &a.set)?;
    guard::out_apart_from(&a.out, &[("the scenario", &rc.scenario_path)])?;
    let summary = run_folder::write(&a.out, |out| {
        output::simulate(&rc, &dir.0, out).with_context(|| format!("scenario {}", rc.scenario.name))
    })?;
    print_summary(&summary, a.json)?;
    output::finite(&summary)
}
