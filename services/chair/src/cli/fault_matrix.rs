//! `chair fault-matrix`: every applicable fault on each base scenario at
//! seeded times (lockstep process set), the invariants reported.

use super::parse_override;
use crate::{matrix, process_set, run_folder};
use anyhow::Result;
use chair_config::{ConfigDir, Override};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Where each run's outputs and matrix.json go
    #[arg(long, value_name = "DIR", default_value = "runs/fault-matrix")]
    pub out: PathBuf,
    /// Injection times per fault and base scenario
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=20))]
    pub times: u64,
    /// Only faults or bases whose name contains this, e.g. "controller kill"
    #[arg(long)]
    pub only: Option<String>,
    /// Also write the table into this markdown file between its marks
    /// (docs/FAULTS.md), with the date, commit and machine
    #[arg(long, value_name = "FILE")]
    pub doc: Option<PathBuf>,
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
    pub set: Vec<Override>,
}

pub fn main(dir: &ConfigDir, a: Args) -> Result<()> {
    let stop = process_set::prepare(dir)?;
    crate::guard::out_apart_from(&a.out, &[("the configuration folder", &dir.0)])?;
    // Broken invariants are results: the folder is kept.
    let (table, all_held) = run_folder::write(&a.out, |out| {
        matrix::run_matrix(&matrix::MatrixOptions {
            dir,
            overrides: &a.set,
            out,
            times: a.times as usize,
            only: a.only.as_deref(),
            stop,
        })
    })?;
    print!("{table}");
    if let Some(doc) = &a.doc {
        matrix::write_doc(doc, &table)?;
    }
    if !all_held {
        anyhow::bail!(
            "invariants broke; see {}",
            a.out.join("matrix.json").display()
        );
    }
    Ok(())
}
