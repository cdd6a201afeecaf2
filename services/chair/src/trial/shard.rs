//! A trial split for a batch engine (issue 27): shard K of N runs the
//! trial's runs K, K + N, K + 2N, ... (each seeded by its index alone, as
//! unsharded), and writes `shard-K-of-N.csv` (trial.csv's header and its
//! rows) and `shard-K-of-N.json` (the trial it ran) into the output folder,
//! each by a rename so a retried shard replaces itself whole. `merge`
//! gathers every shard of one trial back into the rows of an unsharded run.
//! K comes from `--shard K/N` or the batch engine ([`crate::share`]).

use super::csv_row;
pub use crate::share::Shard;
use crate::whole::write_whole;
use anyhow::{Context, Result, bail};
use evaluation::trial::{RunFigures, Sampled};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What a shard ran: enough to merge it without the trial file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    pub trial_file: String,
    pub trial_text: String,
    pub runs: usize,
    pub set: Vec<String>,
    pub shard: Shard,
}

/// Write a shard's files into `out`; returns the CSV's path.
pub fn write(
    out: &Path,
    meta: &Meta,
    header: &[String],
    results: &[(Sampled, Vec<RunFigures>)],
) -> Result<PathBuf> {
    let stem = meta.shard.stem();
    let csv_path = out.join(format!("{stem}.csv"));
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header)?;
    for (s, figures) in results {
        w.write_record(csv_row(s, figures))?;
    }
    let bytes = w.into_inner().context("the shard's rows")?;
    write_whole(&csv_path, &bytes)?;
    let json = serde_json::to_string_pretty(meta)? + "\n";
    write_whole(&out.join(format!("{stem}.json")), json.as_bytes())?;
    Ok(csv_path)
}

/// Every shard of one trial, read back.
pub struct Merged {
    pub meta: Meta,
    pub shards: usize,
    pub header: Vec<String>,
    /// Every run of the trial, in order: its index and its figures per mode.
    pub rows: Vec<(usize, Vec<RunFigures>)>,
}

/// Read every `shard-K-of-N` in `dir`: all N of one trial, each run once.
pub fn gather(dir: &Path) -> Result<Merged> {
    let first: Meta =
        crate::share::one_complete_job(dir, "", "trial", "run chair trial --shard first")?;
    let count = first.shard.count;
    let mut header: Option<Vec<String>> = None;
    let mut rows: Vec<Option<Vec<RunFigures>>> = vec![None; first.runs];
    for k in 0..count {
        let path = dir.join(format!("{}.csv", Shard { index: k, count }.stem()));
        let mut r =
            csv::Reader::from_path(&path).with_context(|| format!("reading {}", path.display()))?;
        let h: Vec<String> = r.headers()?.iter().map(str::to_string).collect();
        if header.as_ref().is_some_and(|x| *x != h) {
            bail!("{}: its columns differ from shard 0's", path.display());
        }
        for record in r.records() {
            let record = record.with_context(|| format!("reading {}", path.display()))?;
            let (index, figures) = parse_row(&record, first.runs)
                .with_context(|| format!("{}: a row", path.display()))?;
            if index % count != k {
                bail!("{}: run {index} is not shard {k}/{count}'s", path.display());
            }
            if rows[index].replace(figures).is_some() {
                bail!("{}: run {index} twice", path.display());
            }
        }
        header = Some(h);
    }
    let rows = rows
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            r.map(|f| (i, f)).with_context(|| {
                let shard = Shard {
                    index: i % count,
                    count,
                };
                format!(
                    "run {i}: not in {}, whose run it is",
                    dir.join(format!("{}.csv", shard.stem())).display()
                )
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Merged {
        meta: first,
        shards: count,
        header: header.unwrap_or_default(),
        rows,
    })
}

/// A row's run index and its figures per mode (the columns after the
/// sampled inputs, `RunFigures::NAMES` per mode).
pub(super) fn parse_row(
    record: &csv::StringRecord,
    runs: usize,
) -> Result<(usize, Vec<RunFigures>)> {
    // The run itself is the first of `SAMPLED_COLUMNS`.
    const SAMPLED: usize = super::SAMPLED_COLUMNS.len() - 1;
    let n = RunFigures::NAMES.len();
    let index: usize = record
        .get(0)
        .unwrap_or("")
        .parse()
        .context("the run index")?;
    if index >= runs {
        bail!("run {index} beyond the trial's {runs}");
    }
    let values = record.iter().skip(1 + SAMPLED).collect::<Vec<_>>();
    if values.is_empty() || values.len() % n != 0 {
        bail!(
            "run {index}: {} figures, not a multiple of {n}",
            values.len()
        );
    }
    let figures = values
        .chunks(n)
        .map(|chunk| {
            let mut v = [0.0; RunFigures::NAMES.len()];
            for (slot, text) in v.iter_mut().zip(chunk) {
                *slot = text
                    .parse()
                    .with_context(|| format!("run {index}: {text:?} is not a number"))?;
            }
            Ok(RunFigures::from_values(&v))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((index, figures))
}

crate::share::shard_description!(Meta);
