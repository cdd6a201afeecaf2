//! `chair`: the lab's launcher. Runs a scenario in one process (`chair sim`)
//! or on the process set (`chair run`), evaluates it and writes the run folder
//! (`summary.json`, `ticks.csv`, the resolved configuration, the recording).
//! Also: the fault matrix, the virtual trial, replay, fault injection into a
//! running set, the paper's figures. On the chair, `chair-supervisor` (not
//! this) starts and supervises the set.

mod bus_load;
mod cli;
mod columnar;
mod doc;
mod eds;
mod fault_cmd;
mod guard;
mod matrix;
mod output;
mod process_set;
mod pushrim;
mod replay;
mod report;
mod resolved;
mod run_folder;
mod schema;
mod share;
mod trial;
mod whole;

use anyhow::Result;
use chair_config::ConfigDir;
use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "chair",
    version,
    about = "Slope-aware power-assisted wheelchair: simulate, run the process set, evaluate",
    after_help = "Examples:\n  chair sim paper-estimation --out runs/est\n  chair sim uphill-effort --set control.k_p=120 --set scenario.seed=7\n  chair scenarios\n  chair check --set estimator.mode=two-sensor"
)]
struct Cli {
    /// Folder with chair.toml and scenarios/ [default: $CHAIR_CONFIG_DIR, ./config, or the repository's config/]
    #[arg(long, global = true, value_name = "DIR")]
    config: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

/// Each subcommand's arguments and action are its module's (`cli`).
#[derive(Subcommand)]
enum Command {
    /// Run a scenario in one process (plant, sensors, estimator, controller) and evaluate it.
    Sim(cli::ScenarioArgs),
    /// Run a scenario on the process set (io, estimator, controller, plant as
    /// separate processes over iceoryx2 and CAN) and evaluate it like `sim`.
    Run(cli::run::Args),
    /// Validate chair.toml (and a scenario, if given) with overrides, and report.
    Check(cli::check::Args),
    /// List the scenarios with their descriptions.
    Scenarios,
    /// A virtual trial: runs sampled from a population of users, chairs and
    /// roads (config/trials/), each in one process, on every core; writes
    /// trial.csv, trial.json and the worst runs' commands. `chair trial
    /// merge DIR` gathers the shards of `--shard` runs.
    Trial(cli::trial::Args),
    /// Run every applicable fault on each base scenario at seeded times
    /// (lockstep process set) and report the invariants; fails if any broke.
    FaultMatrix(cli::fault_matrix::Args),
    /// Re-run a recorded drive's sensor samples through this build's estimator
    /// and controller (open loop) and compare with what was recorded. Given a
    /// folder of drive logs (a fleet's), replays every one and writes one
    /// summary (fleet.csv, fleet.json); `chair replay merge DIR` gathers the
    /// shards of `--shard` runs.
    Replay(cli::replay::Args),
    /// The paper's figures (PNG) from a run's ticks.csv and summary.json, into the run's folder.
    Report(cli::report::Args),
    /// Real people's push-rim recordings (SmartWheel CSV) beside simulated
    /// runs: pushes, the person's own chair identified, a recording as a profile.
    #[command(subcommand)]
    Pushrim(pushrim::PushrimCommand),
    /// The CANopen bus's cyclic load (config/canopen/bus.toml and its EDS
    /// files): each frame's worst-case bits and rate, the share of 250 and
    /// 500 kbit/s at the control rate
    BusLoad(cli::bus_load::Args),
    /// Read device files (EDS or DCF, CiA 306) as the master boots them:
    /// per file its identity, its number of objects and each PDO (COB-ID,
    /// valid, RTR, transmission type, mapped objects and bits), or the error
    /// naming file, object and reason; non-zero exit if a file cannot be read
    Eds(cli::eds::Args),
    /// The columns of ticks.parquet and trial.parquet (name, Arrow type, unit)
    Schema(cli::schema::Args),
    /// Inject a fault into a running set (refused unless faults.enabled = true).
    Fault(cli::fault::Args),
}

fn config_dir(flag: Option<PathBuf>) -> ConfigDir {
    if let Some(dir) = flag.or_else(|| std::env::var_os("CHAIR_CONFIG_DIR").map(PathBuf::from)) {
        return ConfigDir(dir);
    }
    let local = PathBuf::from("config");
    if local.join("chair.toml").exists() {
        return ConfigDir(local);
    }
    ConfigDir(PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config"
    )))
}

fn main() -> std::process::ExitCode {
    service::log::init("chair", "info");
    lab::end(run(Cli::parse()))
}

fn run(cli: Cli) -> Result<()> {
    let dir = config_dir(cli.config);
    match cli.command {
        Command::Sim(a) => cli::sim::main(&dir, a),
        Command::Run(a) => cli::run::main(&dir, a),
        Command::Check(a) => cli::check::main(&dir, a),
        Command::Scenarios => cli::scenarios::main(&dir),
        Command::Trial(a) => cli::trial::main(&dir, a),
        Command::FaultMatrix(a) => cli::fault_matrix::main(&dir, a),
        Command::Replay(a) => cli::replay::main(&dir, a),
        Command::Report(a) => cli::report::main(&dir, a),
        Command::Pushrim(cmd) => {
            let cfg = chair_config::load_chair(&dir.chair_file(), &[])?;
            pushrim::run(cmd, &cfg)
        }
        Command::BusLoad(a) => cli::bus_load::main(&dir, a),
        Command::Eds(a) => cli::eds::main(a),
        Command::Schema(a) => cli::schema::main(a),
        Command::Fault(a) => cli::fault::main(&dir, a),
    }
}
