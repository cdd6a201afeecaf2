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

/// Every shard of one trial, read back row by row in the trial's order
/// (run `i` is row `i / N` of shard `i % N`, as `write` leaves them), each
/// run once and none missing: an iterator of the runs' figures.
pub struct Shards {
    pub meta: Meta,
    pub header: Vec<String>,
    readers: Vec<(PathBuf, csv::Reader<std::fs::File>)>,
    next: usize,
    record: csv::StringRecord,
}

impl Shards {
    /// Open every `shard-K-of-N` in `dir`: all N of one trial, the same
    /// columns in each.
    pub fn open(dir: &Path) -> Result<Self> {
        let meta: Meta =
            crate::share::one_complete_job(dir, "", "trial", "run chair trial --shard first")?;
        let count = meta.shard.count;
        let mut header: Option<Vec<String>> = None;
        let mut readers = Vec::with_capacity(count);
        for k in 0..count {
            let path = dir.join(format!("{}.csv", Shard { index: k, count }.stem()));
            let mut r = csv::Reader::from_path(&path)
                .with_context(|| format!("reading {}", path.display()))?;
            let h: Vec<String> = r.headers()?.iter().map(str::to_string).collect();
            if header.as_ref().is_some_and(|x| *x != h) {
                bail!("{}: its columns differ from shard 0's", path.display());
            }
            header = Some(h);
            readers.push((path, r));
        }
        Ok(Self {
            meta,
            header: header.unwrap_or_default(),
            readers,
            next: 0,
            record: csv::StringRecord::new(),
        })
    }

    /// Run `index`'s row, read from its shard.
    fn read(&mut self, index: usize) -> Result<(usize, Vec<RunFigures>)> {
        let count = self.meta.shard.count;
        let runs = self.meta.runs;
        let (path, reader) = &mut self.readers[index % count];
        let missing = || format!("run {index}: not in {}, whose run it is", path.display());
        if !reader
            .read_record(&mut self.record)
            .with_context(|| format!("reading {}", path.display()))?
        {
            bail!("{}", missing());
        }
        let (got, figures) =
            parse_row(&self.record, runs).with_context(|| format!("{}: a row", path.display()))?;
        if got % count != index % count {
            bail!(
                "{}: run {got} is not shard {}/{count}'s",
                path.display(),
                index % count
            );
        }
        if got < index {
            bail!("{}: run {got} twice, or out of order", path.display());
        }
        if got > index {
            bail!("{}", missing());
        }
        Ok((got, figures))
    }

    /// After the last run: no shard holds a row more.
    fn check_ended(&mut self) -> Result<()> {
        for (path, reader) in &mut self.readers {
            if reader
                .read_record(&mut self.record)
                .with_context(|| format!("reading {}", path.display()))?
            {
                let extra = parse_row(&self.record, usize::MAX)
                    .map_or_else(|_| "a row".to_string(), |(i, _)| format!("run {i}"));
                bail!(
                    "{}: {extra} beyond the trial's {} runs, or twice",
                    path.display(),
                    self.meta.runs
                );
            }
        }
        Ok(())
    }
}

impl Iterator for Shards {
    type Item = Result<(usize, Vec<RunFigures>)>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next > self.meta.runs {
            return None;
        }
        let index = self.next;
        self.next += 1;
        if index == self.meta.runs {
            return self.check_ended().err().map(Err);
        }
        let row = self.read(index);
        if row.is_err() {
            // One error ends the merge.
            self.next = self.meta.runs + 1;
        }
        Some(row)
    }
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
