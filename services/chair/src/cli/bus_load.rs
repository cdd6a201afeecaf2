//! `chair bus-load`: the CANopen bus's cyclic load by its device files.

use anyhow::Result;
use chair_config::ConfigDir;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Also write the table into this markdown file between its marks (docs/CANOPEN.md)
    #[arg(long, value_name = "FILE")]
    pub doc: Option<PathBuf>,
}

pub fn main(dir: &ConfigDir, a: Args) -> Result<()> {
    let cfg = chair_config::load_chair(&dir.chair_file(), &[])?;
    let table = crate::bus_load::table(&dir.0.join(&cfg.can.bus), 1.0 / cfg.period_s())?;
    print!("{table}");
    if let Some(doc) = a.doc {
        crate::doc::write_between_marks(&doc, "bus-load", "`chair bus-load`", &table)?;
    }
    Ok(())
}
