//! A trial split for a batch engine (issue 27): shard K of N runs the
//! trial's runs K, K + N, K + 2N, ... (each seeded by its index alone, as
//! unsharded), and writes `shard-K-of-N.csv` (trial.csv's header and its
//! rows) and `shard-K-of-N.json` (the trial it ran) into the output folder,
//! each by a rename so a retried shard replaces itself whole. `merge`
//! gathers every shard of one trial back into the rows of an unsharded run.
//! K comes from `--shard K/N`, or with `--shard N` from the batch engine:
//! Kubernetes Indexed Jobs' `JOB_COMPLETION_INDEX`, Slurm job arrays'
//! `SLURM_ARRAY_TASK_ID` (both 0 to N - 1 here).

use super::csv_row;
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use sim::trial::{RunFigures, Sampled};
use std::fmt;
use std::path::{Path, PathBuf};

/// Shard `index` of `count` (0-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

/// The batch engines' index variables, in the order they are read.
pub const INDEX_VARS: [&str; 2] = ["JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID"];

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// `K/N`, or `N` with K from the environment (`env` looks a variable up).
    pub fn parse(text: &str, env: &dyn Fn(&str) -> Option<String>) -> Result<Self> {
        let number = |s: &str, what: &str| -> Result<usize> {
            s.trim()
                .parse()
                .with_context(|| format!("--shard {text}: {what} {s:?} is not a whole number"))
        };
        let (index, count) = match text.split_once('/') {
            Some((k, n)) => (number(k, "K")?, number(n, "N")?),
            None => {
                let count = number(text, "N")?;
                let Some((var, k)) = INDEX_VARS.iter().find_map(|v| env(v).map(|k| (*v, k))) else {
                    bail!(
                        "--shard {text}: no shard index: give K/N, or set {}",
                        INDEX_VARS.join(" or ")
                    );
                };
                (number(&k, var)?, count)
            }
        };
        if count == 0 {
            bail!("--shard {text}: N must be at least 1");
        }
        if index >= count {
            bail!("--shard {text}: K must be below N (0 to {})", count - 1);
        }
        Ok(Self { index, count })
    }

    /// This shard's runs of a trial of `runs`.
    pub fn runs(self, runs: usize) -> impl Iterator<Item = usize> {
        (self.index..runs).step_by(self.count)
    }

    fn stem(self) -> String {
        format!("shard-{}-of-{}", self.index, self.count)
    }
}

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

/// Replace `path` whole: a shard killed while writing leaves the old file or
/// none, never half of one.
fn write_whole(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))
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
    let mut metas: Vec<Meta> = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let path = entry?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.starts_with("shard-") && name.ends_with(".json") {
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("reading {}", path.display()))?;
            metas.push(
                serde_json::from_str(&text)
                    .with_context(|| format!("{}: not a shard's description", path.display()))?,
            );
        }
    }
    let Some(first) = metas.first().cloned() else {
        bail!(
            "{}: no shard-K-of-N.json (run chair trial --shard first)",
            dir.display()
        );
    };
    let count = first.shard.count;
    for m in &metas {
        let same = Meta {
            shard: first.shard,
            ..m.clone()
        };
        if same != first || m.shard.count != count {
            bail!(
                "{}: shards of different trials (shard {} and shard {} differ in the trial, its runs, --set or N)",
                dir.display(),
                first.shard,
                m.shard
            );
        }
    }
    let mut have: Vec<usize> = metas.iter().map(|m| m.shard.index).collect();
    have.sort_unstable();
    have.dedup();
    let missing: Vec<String> = (0..count)
        .filter(|k| have.binary_search(k).is_err())
        .map(|k| format!("{k}/{count}"))
        .collect();
    if !missing.is_empty() {
        bail!("{}: shards missing: {}", dir.display(), missing.join(", "));
    }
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
            r.map(|f| (i, f))
                .with_context(|| format!("run {i}: in no shard"))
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
/// sampled inputs, 27 per mode).
fn parse_row(record: &csv::StringRecord, runs: usize) -> Result<(usize, Vec<RunFigures>)> {
    const SAMPLED: usize = 19;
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
            let mut v = [0.0; 27];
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

#[cfg(test)]
mod tests {
    use super::*;

    fn no_env(_: &str) -> Option<String> {
        None
    }

    #[test]
    fn a_shard_is_k_of_n_or_n_with_k_from_the_batch_engine() {
        assert_eq!(
            Shard::parse("2/4", &no_env).unwrap(),
            Shard { index: 2, count: 4 }
        );
        let k8s = |v: &str| (v == "JOB_COMPLETION_INDEX").then(|| "3".to_string());
        assert_eq!(
            Shard::parse("4", &k8s).unwrap(),
            Shard { index: 3, count: 4 }
        );
        let slurm = |v: &str| (v == "SLURM_ARRAY_TASK_ID").then(|| "1".to_string());
        assert_eq!(
            Shard::parse("4", &slurm).unwrap(),
            Shard { index: 1, count: 4 }
        );
        for bad in ["4/4", "1/0", "x/4", "4"] {
            let e = Shard::parse(bad, &no_env).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--shard {bad}")), "{bad}: {e}");
        }
    }

    #[test]
    fn the_shards_take_every_run_once() {
        let mut all: Vec<usize> = (0..4)
            .flat_map(|k| Shard { index: k, count: 4 }.runs(10))
            .collect();
        all.sort_unstable();
        assert_eq!(all, (0..10).collect::<Vec<_>>());
        assert_eq!(Shard { index: 3, count: 4 }.runs(3).count(), 0);
    }
}
