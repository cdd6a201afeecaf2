//! `chair eds`: device files read as the master boots them.

use anyhow::Result;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[arg(required = true, value_name = "FILE")]
    pub files: Vec<PathBuf>,
    /// The node id `$NODEID` stands for
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=127))]
    pub node: u8,
}

pub fn main(a: Args) -> Result<()> {
    crate::eds::run(&a.files, a.node)
}
