//! `chair run`: a scenario on the process set (io, estimator, controller,
//! plant as separate processes over iceoryx2 and CAN), evaluated as `sim`.

use super::{ScenarioArgs, check_bus, print_summary};
use crate::{guard, output, process_set, run_folder};
use anyhow::Result;
use chair_config::ConfigDir;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub args: ScenarioArgs,
    /// SYNC on absolute deadlines (real time) instead of lockstep
    #[arg(long)]
    pub realtime: bool,
    /// Do not start the logger (no recording), for example to measure its cost
    #[arg(long)]
    pub no_record: bool,
    /// Also serve live telemetry (chair-viewer) and open the stock Rerun viewer on it
    #[arg(long)]
    pub view: bool,
    /// Each of io, plant, estimator and controller writes its cycles'
    /// event instants (cycles-SERVICE-MODE.csv) and CPU, memory and
    /// context switches (.proc.json) into --out (chair-bench chain)
    #[arg(long)]
    pub cycle_logs: bool,
    /// The chair's devices are on the bus already (real ones, or
    /// python-canopen's on vcan with can.transport="socketcan"): start no
    /// plant; with no ground truth, write each mode's ticks and what the
    /// chair did (its command stream) instead of an evaluation
    #[arg(long, conflicts_with = "view")]
    pub external_devices: bool,
}

pub fn main(dir: &ConfigDir, r: Args) -> Result<()> {
    let a = &r.args;
    guard::out_apart_from(&a.out, &[("the configuration folder", &dir.0)])?;
    let stop = process_set::prepare(dir)?;
    let config_dir = std::fs::canonicalize(&dir.0)?;
    let rc = ::sim::load::load_run(dir, &a.scenario, &a.set)?;
    guard::out_apart_from(&a.out, &[("the scenario", &rc.scenario_path)])?;
    // io boots this bus: a device file it cannot read is told here,
    // by the file the user gave, not as io's restarts running out.
    if let Some(note) = check_bus(dir, &rc.chair)? {
        tracing::info!("{note}");
    }
    // Written into the folder `run_folder::write` gives.
    let opts = process_set::RunOptions {
        config_dir: &config_dir,
        realtime: r.realtime,
        record: !r.no_record,
        view: r.view,
        out: &a.out,
        stop,
        cycle_logs: r.cycle_logs,
        replay: None,
        services_log: false,
        external_devices: r.external_devices,
    };
    if r.external_devices {
        let summary = run_folder::write(&a.out, |out| {
            process_set::run_against_devices(&rc, &process_set::RunOptions { out, ..opts })
        })?;
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    let summary = run_folder::write(&a.out, |out| {
        process_set::run_scenario(&rc, &process_set::RunOptions { out, ..opts })
    })?;
    print_summary(&summary, a.json)?;
    output::finite(&summary)
}
