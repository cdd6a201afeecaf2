//! `chair check`: the configuration (with a scenario's `[set]`, if given)
//! loaded and its bus checked, then reported, printed resolved, or its
//! ranges printed.

use super::{check_bus, parse_override};
use anyhow::{Context, Result};
use chair_config::{ConfigDir, Override};

#[derive(clap::Args)]
pub struct Args {
    /// A scenario (name or file) whose `[set]` is applied too
    pub scenario: Option<String>,
    /// Set a chair.toml key (repeatable), as `chair sim --set` does
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
    pub set: Vec<Override>,
    /// Print the configuration the chair would run with (every base,
    /// scenario `[set]` and `--set` applied) as TOML, instead of the report
    #[arg(long)]
    pub resolved: bool,
    /// Print the range each number of chair.toml must lie within (a
    /// markdown table, as docs/INPUTS.md shows it), instead of the report
    #[arg(long, conflicts_with_all = ["resolved", "scenario", "set"])]
    pub ranges: bool,
}

pub fn main(dir: &ConfigDir, a: Args) -> Result<()> {
    if a.ranges {
        print!("{}", chair_config::validate::ranges_markdown());
        return Ok(());
    }
    let (chair, what) = match a.scenario.as_deref() {
        Some(s) => {
            let rc = ::sim::load::load_run(dir, s, &a.set)?;
            let what = format!(
                "{} with {} ({} control mode(s), estimator {})",
                rc.scenario_path.display(),
                dir.chair_file().display(),
                rc.scenario.modes.len(),
                rc.chair.estimator.mode.name()
            );
            (rc.chair, what)
        }
        None => {
            let c = chair_config::load_chair(&dir.chair_file(), &a.set)?;
            let what = format!(
                "{} ({} Hz, estimator {}, control {})",
                dir.chair_file().display(),
                c.rate_hz,
                c.estimator.mode.name(),
                c.control.mode.name()
            );
            (c, what)
        }
    };
    let note = check_bus(dir, &chair)?;
    if a.resolved {
        print!(
            "{}",
            toml::to_string(&chair).context("the configuration as TOML")?
        );
        return Ok(());
    }
    if let Some(note) = note {
        println!("note: {note}");
    }
    println!("ok: {what}");
    Ok(())
}
