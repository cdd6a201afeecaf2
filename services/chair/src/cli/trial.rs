//! `chair trial`: a virtual trial, runs sampled from a population of
//! users, chairs and roads, each in one process, on every core; one run
//! again alone; a shard of it; its shards merged.

use super::{DEFAULT_FONT, parse_override};
use crate::{guard, run_folder, share, trial};
use anyhow::Result;
use chair_config::{ConfigDir, Override};
use clap::Subcommand;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum Action {
    /// Gather the shards in DIR (every shard-K-of-N of one trial) into the
    /// trial.csv, trial.json and trial.png an unsharded run writes
    Merge {
        /// The folder the shards wrote into (their --out)
        dir: PathBuf,
        #[command(flatten)]
        files: Files,
    },
}

/// Where a trial's table and figure go besides its folder.
#[derive(clap::Args)]
pub struct Files {
    /// Also write the table into this markdown file between its marks
    /// (docs/USERS.md), with the command, date, commit and machine
    #[arg(long, value_name = "FILE")]
    pub doc: Option<PathBuf>,
    /// TrueType font for trial.png's text
    #[arg(long, default_value = DEFAULT_FONT)]
    pub font: PathBuf,
}

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    #[command(subcommand)]
    pub action: Option<Action>,
    /// The trial file, e.g. config/trials/population.toml
    #[arg(required = true)]
    pub file: Option<PathBuf>,
    /// Run only shard K of N (0-based) of the runs, into
    /// shard-K-of-N.csv/.json; with N alone, K from JOB_COMPLETION_INDEX
    /// (Kubernetes) or SLURM_ARRAY_TASK_ID (Slurm)
    #[arg(long, value_name = "K/N", conflicts_with_all = ["run", "doc"])]
    pub shard: Option<String>,
    /// Where trial.csv and trial.json go (or, with --run, the run's folder)
    #[arg(long, value_name = "DIR", default_value = "runs/trial")]
    pub out: PathBuf,
    /// Only this many runs (the first N of the trial's)
    #[arg(long)]
    pub runs: Option<usize>,
    /// Re-run run N of the trial alone and write its run folder (with
    /// the --runs the trial ran with, when past the file's own)
    #[arg(long, value_name = "N")]
    pub run: Option<usize>,
    /// Override a key of chair.toml for every run, e.g. control.law=gradient (repeatable)
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
    pub set: Vec<Override>,
    #[command(flatten)]
    pub files: Files,
}

pub fn main(dir: &ConfigDir, a: Args) -> Result<()> {
    if let Some(Action::Merge {
        dir: shards,
        files: Files { doc, font },
    }) = &a.action
    {
        return trial::merge(shards, doc.as_deref(), font);
    }
    let Some(file) = &a.file else {
        anyhow::bail!("chair trial: give a trial file, or `merge DIR`")
    };
    guard::out_apart_from(
        &a.out,
        &[
            ("the configuration folder", &dir.0),
            ("the trial file", file),
        ],
    )?;
    if let Some(index) = a.run {
        return run_folder::write(&a.out, |out| {
            trial::run_alone(dir, file, index, a.runs, &a.set, out)
        });
    }
    let share = match &a.shard {
        Some(text) => trial::Share::Shard(share::Shard::parse(text, &|v| std::env::var(v).ok())?),
        None => trial::Share::All,
    };
    trial::run(
        dir,
        file,
        &a.out,
        a.runs,
        &a.set,
        a.files.doc.as_deref(),
        &a.files.font,
        share,
    )
}
