//! `chair`'s subcommands, each a module with its arguments (`Args`) and
//! its action (`main`), as cargo's commands are; what several share is here.

pub mod bus_load;
pub mod check;
pub mod eds;
pub mod fault;
pub mod fault_matrix;
pub mod replay;
pub mod report;
pub mod run;
pub mod scenarios;
pub mod schema;
pub mod sim;
pub mod trial;

use anyhow::Result;
use chair_config::Override;
use std::path::PathBuf;

pub use plotfont::DEFAULT_FONT;

/// What `sim` and `run` share.
#[derive(clap::Args)]
pub struct ScenarioArgs {
    /// Scenario name (in config/scenarios/) or path to a scenario .toml
    #[arg(default_value = "hands-free-hold")]
    pub scenario: String,
    /// Where summary.json and ticks.csv go
    #[arg(long, value_name = "DIR", default_value = "runs/latest")]
    pub out: PathBuf,
    /// Override a configuration key, e.g. control.k_p=120 or scenario.seed=7 (repeatable)
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
    pub set: Vec<Override>,
    /// Print the summary as JSON instead of a table
    #[arg(long)]
    pub json: bool,
}

pub fn print_summary(summary: &::evaluation::metrics::Summary, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(summary)?);
    } else {
        print!("{}", crate::output::table(summary));
    }
    Ok(())
}

pub fn parse_override(s: &str) -> Result<Override, String> {
    s.parse()
        .map_err(|e: chair_config::ConfigError| e.to_string())
}

/// The bus io boots, loaded and fitted to the chair as io does it (every
/// device file read, the PDOs the chair uses found and scaled); a note
/// where the drives' files say they cannot carry the chair's torque.
pub fn check_bus(
    dir: &chair_config::ConfigDir,
    cfg: &chair_config::ChairConfig,
) -> anyhow::Result<Option<String>> {
    let path = dir.0.join(&cfg.can.bus);
    let bus = canopen::bus::Bus::load(&path).map_err(|e| anyhow::anyhow!(e))?;
    let codec =
        can::Codec::before_boot(&bus, &cfg.can, cfg.rate_hz, cfg.safety.motor_torque_max_nm)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(codec.fits().err().map(|e| {
        format!(
            "{}: by the devices' files, {e}; io reads the drives' own scale at boot and stops there if they agree with their files",
            path.display()
        )
    }))
}
