//! `chair schema`: the columns of ticks.parquet and trial.parquet as
//! markdown tables (name, Arrow type, unit, the flags' bits), from the types
//! the files are written with, for docs/DATA.md.

use crate::columnar::{ticks_fields, trial_schema, unit};
use anyhow::Result;

/// The columns of both files as markdown tables (docs/DATA.md).
pub fn schema_doc() -> Result<String> {
    let mut out = String::from(
        "`ticks.parquet` (beside every `ticks.csv`, `ticks-MODE.csv` and \
         `ticks-recorded.csv`; one row per control tick):\n\n\
         | column | Arrow type | unit |\n|---|---|---|\n",
    );
    for f in ticks_fields()? {
        out += &format!(
            "| `{}` | {} | {} |\n",
            f.name(),
            f.data_type(),
            unit(f.name())
        );
    }
    let bits = |named: &[(&str, u32)]| {
        named
            .iter()
            .map(|(name, bit)| format!("{bit} `{name}`"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let estimate: Vec<(&str, u32)> = msgs::EstimateFlags::NAMED
        .iter()
        .map(|(n, b)| (*n, b.bits))
        .collect();
    let safety: Vec<(&str, u32)> = msgs::SafetyReason::NAMED
        .iter()
        .map(|(n, b)| (*n, b.bits))
        .collect();
    out += &format!(
        "\nBits of `estimate_flags`: {}.\n\nBits of `safety_reasons`: {}.\n",
        bits(&estimate),
        bits(&safety)
    );
    out += "\n`trial.parquet` (beside `trial.csv`; one row per person): the run's \
            index and what was sampled, then every figure once per mode of the trial, \
            `MODE` its name (`adaptive`, `proportional`, `none`):\n\n\
            | column | Arrow type | unit |\n|---|---|---|\n";
    let mut header: Vec<String> = crate::trial::SAMPLED_COLUMNS
        .iter()
        .map(|s| s.to_string())
        .collect();
    header.extend(
        evaluation::trial::RunFigures::NAMES
            .iter()
            .map(|n| format!("MODE_{n}")),
    );
    for f in trial_schema(&header).fields() {
        out += &format!(
            "| `{}` | {} | {} |\n",
            f.name(),
            f.data_type(),
            unit(f.name())
        );
    }
    Ok(out)
}
