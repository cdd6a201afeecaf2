//! A share of a batch job's work (issue 27): shard K of N takes items K,
//! K + N, K + 2N, ... of a list every shard builds alike (a trial's runs, a
//! fleet's drive logs), so an item's result does not depend on the sharding.
//! K comes from `--shard K/N`, or with `--shard N` from the batch engine:
//! Kubernetes Indexed Jobs' `JOB_COMPLETION_INDEX`, Slurm job arrays'
//! `SLURM_ARRAY_TASK_ID` (both 0 to N - 1 here). A shard's files are
//! replaced whole, so a retried shard overwrites itself.

use anyhow::{Context, Result, bail};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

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

    /// This shard's items of a list of `items` (a trial's runs, a fleet's drives).
    pub fn runs(self, runs: usize) -> impl Iterator<Item = usize> {
        (self.index..runs).step_by(self.count)
    }

    /// `shard-K-of-N`: the stem of a shard's files.
    pub fn stem(self) -> String {
        format!("shard-{}-of-{}", self.index, self.count)
    }
}

/// A shard's description: which shard it is of which job (two shards of
/// one job are described alike but for their shard).
pub trait Description: DeserializeOwned + Clone + PartialEq {
    fn shard(&self) -> Shard;
    fn with_shard(&self, shard: Shard) -> Self;
}

/// `Description` for a job's description whose `shard` field is its shard.
macro_rules! shard_description {
    ($t:ty) => {
        impl crate::share::Description for $t {
            fn shard(&self) -> crate::share::Shard {
                self.shard
            }
            fn with_shard(&self, shard: crate::share::Shard) -> Self {
                Self {
                    shard,
                    ..self.clone()
                }
            }
        }
    };
}
pub(crate) use shard_description;

/// The descriptions `{prefix}shard-K-of-N.json` in `dir` of one sharded
/// job: all N there and alike but for their shard. Returns one of them;
/// `job` names the job in errors and `hint` says how shards are made.
pub fn one_complete_job<M: Description>(
    dir: &Path,
    prefix: &str,
    job: &str,
    hint: &str,
) -> Result<M> {
    let mut found: Vec<M> = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let path = entry?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.starts_with(&format!("{prefix}shard-")) && name.ends_with(".json") {
            let text = bounded::read_text(&path, bounded::TEXT_MAX_BYTES)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            let m: M = serde_json::from_str(&text)
                .with_context(|| format!("{}: not a {job} shard's description", path.display()))?;
            // A shard's file copied over another's names one shard and holds another.
            let named = format!("{prefix}{}.json", m.shard().stem());
            if name != named {
                bail!(
                    "{}: holds shard {}'s description, which is written as {named}: a copy of another shard's file?",
                    path.display(),
                    m.shard()
                );
            }
            found.push(m);
        }
    }
    if found.is_empty() {
        bail!("{}: no {prefix}shard-K-of-N.json ({hint})", dir.display());
    }
    let first = found[0].shard();
    if let Some(other) = found
        .iter()
        .find(|m| m.shard().count != first.count || m.with_shard(first) != found[0])
    {
        bail!(
            "{}: shards of different {job}s (shard {first} and shard {} differ in more than their shard)",
            dir.display(),
            other.shard()
        );
    }
    let missing: Vec<String> = (0..first.count)
        .filter(|k| !found.iter().any(|m| m.shard().index == *k))
        .map(|k| {
            let shard = Shard {
                index: k,
                count: first.count,
            };
            format!("{shard} (no {prefix}{}.json)", shard.stem())
        })
        .collect();
    if !missing.is_empty() {
        bail!("{}: shards missing: {}", dir.display(), missing.join(", "));
    }
    Ok(found.swap_remove(0))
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

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct Job {
        what: String,
        shard: Shard,
    }

    impl Description for Job {
        fn shard(&self) -> Shard {
            self.shard
        }
        fn with_shard(&self, shard: Shard) -> Self {
            Self {
                shard,
                ..self.clone()
            }
        }
    }

    fn write_job(dir: &Path, what: &str, index: usize, count: usize) {
        let shard = Shard { index, count };
        let job = Job {
            what: what.into(),
            shard,
        };
        let path = dir.join(format!("x-{}.json", shard.stem()));
        std::fs::write(path, serde_json::to_string(&job).unwrap()).unwrap();
    }

    fn complete(dir: &Path) -> Result<Job> {
        one_complete_job(dir, "x-", "test job", "make some")
    }

    #[test]
    fn a_job_is_merged_only_whole_and_of_one_kind() {
        let d = tempfile::tempdir().unwrap();
        let e = complete(d.path()).unwrap_err().to_string();
        assert!(e.contains("no x-shard-K-of-N.json (make some)"), "{e}");
        write_job(d.path(), "a", 0, 3);
        write_job(d.path(), "a", 2, 3);
        let e = complete(d.path()).unwrap_err().to_string();
        assert!(
            e.ends_with("shards missing: 1/3 (no x-shard-1-of-3.json)"),
            "{e}"
        );
        // Issue 35, item 8: shard 0's file copied over shard 1's was told
        // as shard 1 missing, though its file was there.
        std::fs::copy(
            d.path().join("x-shard-0-of-3.json"),
            d.path().join("x-shard-1-of-3.json"),
        )
        .unwrap();
        let e = complete(d.path()).unwrap_err().to_string();
        assert!(
            e.contains("x-shard-1-of-3.json: holds shard 0/3's description")
                && e.contains("a copy of another shard's file?"),
            "{e}"
        );
        write_job(d.path(), "b", 1, 3);
        let e = complete(d.path()).unwrap_err().to_string();
        assert!(e.contains("shards of different test jobs"), "{e}");
        write_job(d.path(), "a", 1, 3);
        assert_eq!(complete(d.path()).unwrap().what, "a");
        std::fs::write(d.path().join("x-shard-9-of-9.json"), "{").unwrap();
        let e = format!("{:#}", complete(d.path()).unwrap_err());
        assert!(e.contains("not a test job shard's description"), "{e}");
    }
}
