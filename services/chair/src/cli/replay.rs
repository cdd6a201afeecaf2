//! `chair replay`: a recorded drive's sensor samples through this build's
//! estimator and controller (open loop), compared with what was recorded;
//! a folder of drive logs (a fleet's) replayed each, and its shards merged.

use super::{DEFAULT_FONT, parse_override};
use crate::replay::fleet;
use crate::{guard, run_folder, share};
use anyhow::{Context, Result};
use chair_config::{ConfigDir, Override};
use clap::Subcommand;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum Action {
    /// Gather a fleet replay's shards in DIR (every fleet-shard-K-of-N) into
    /// the fleet.csv and fleet.json an unsharded replay writes
    Merge {
        /// The folder the shards wrote into (their --out)
        dir: PathBuf,
    },
}

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    #[command(subcommand)]
    pub action: Option<Action>,
    /// A drive log (.drive), the .rrd it sits beside, a run folder, or a
    /// folder of drive logs (searched below it)
    #[arg(required = true)]
    pub recording: Option<PathBuf>,
    /// Where the replay's run folder and replay.json go (a fleet's:
    /// fleet.csv, fleet.json, and each drive's folder under drives/)
    #[arg(long, value_name = "DIR", default_value = "runs/replay")]
    pub out: PathBuf,
    /// A fleet only: replay shard K of N (0-based) of its sorted drive
    /// logs, into fleet-shard-K-of-N.csv/.json; with N alone, K from
    /// JOB_COMPLETION_INDEX (Kubernetes) or SLURM_ARRAY_TASK_ID (Slurm)
    #[arg(long, value_name = "K/N", conflicts_with = "process_set")]
    pub shard: Option<String>,
    /// Override a key of the recorded configuration, e.g. estimator.mode=kalman (repeatable)
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
    pub set: Vec<Override>,
    /// Through the real services over iceoryx2 (lockstep) instead of in one process
    #[arg(long)]
    pub process_set: bool,
    /// A new command further than this from the recorded one (N m, either
    /// wheel) is where the recorded future stops being what it would have seen
    #[arg(long, default_value_t = 0.5)]
    pub tolerance_nm: f64,
    /// TrueType font for the overlay figures' text
    #[arg(long, default_value = DEFAULT_FONT)]
    pub font: PathBuf,
}

pub fn main(dir: &ConfigDir, a: Args) -> Result<()> {
    if let Some(Action::Merge { dir: shards }) = &a.action {
        return fleet::merge(shards);
    }
    let tolerance_nm = a.tolerance_nm;
    if !(tolerance_nm >= 0.0 && tolerance_nm.is_finite()) {
        anyhow::bail!("--tolerance-nm must be a finite number >= 0, not {tolerance_nm}");
    }
    let recording = a
        .recording
        .context("chair replay: give a drive log, or `merge DIR`")?;
    let shard = a
        .shard
        .map(|text| share::Shard::parse(&text, &|v| std::env::var(v).ok()))
        .transpose()?;
    if fleet::is_fleet(&recording) {
        if a.process_set {
            anyhow::bail!(
                "--process-set replays one drive; {} is a folder of drive logs",
                recording.display()
            );
        }
        return fleet::run(
            dir,
            &fleet::FleetOptions {
                fleet: &recording,
                out: &a.out,
                set: &a.set,
                tolerance_nm,
                font: &a.font,
                shard,
            },
        );
    }
    if shard.is_some() {
        anyhow::bail!(
            "--shard shares a fleet's drive logs out; {} is one drive",
            recording.display()
        );
    }
    guard::out_apart_from(
        &a.out,
        &[
            ("the recording", &recording),
            ("the configuration folder", &dir.0),
        ],
    )?;
    run_folder::write(&a.out, |out| {
        crate::replay::run(
            dir,
            &crate::replay::ReplayOptions {
                recording: &recording,
                out,
                set: &a.set,
                process_set: a.process_set,
                tolerance_nm,
                font: &a.font,
                figures: true,
            },
        )
    })
}
