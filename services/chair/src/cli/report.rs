//! `chair report`: the paper's figures (PNG) from a run's ticks.csv and
//! summary.json, into the run's folder.

use super::DEFAULT_FONT;
use anyhow::Result;
use chair_config::ConfigDir;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// A folder written by `chair sim` or `chair run`
    pub run_dir: PathBuf,
    /// TrueType font for the figures' text
    #[arg(long, default_value = DEFAULT_FONT)]
    pub font: PathBuf,
}

pub fn main(dir: &ConfigDir, a: Args) -> Result<()> {
    // True parameter values for Fig. 9 come from the configuration.
    let cfg = chair_config::load_chair(&dir.chair_file(), &[])?;
    for f in crate::report::report(&a.run_dir, &cfg, &a.font)? {
        println!("{}", f.display());
    }
    Ok(())
}
