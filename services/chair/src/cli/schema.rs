//! `chair schema`: the columns of ticks.parquet and trial.parquet.

use anyhow::Result;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Also write them into this markdown file between its marks (docs/DATA.md)
    #[arg(long, value_name = "FILE")]
    pub doc: Option<PathBuf>,
}

pub fn main(a: Args) -> Result<()> {
    let tables = crate::schema::schema_doc()?;
    print!("{tables}");
    if let Some(doc) = a.doc {
        crate::doc::write_between_marks(&doc, "schema", "`chair schema`", &tables)?;
    }
    Ok(())
}
