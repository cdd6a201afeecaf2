//! `chair-bench merge`: the peak memory and the time of `chair trial
//! merge` as a trial grows (issue 39), beside a baseline binary on the same
//! shards. The shards are real: one shard of `--seed-runs` runs of the
//! trial is run, and each larger trial's shards repeat its rows' figures
//! under their own run indices (the merge samples each run's inputs from
//! its index, and its cost does not depend on the figures' values). The
//! merge runs as a child process; its peak resident memory is the kernel's
//! (`wait4`'s `ru_maxrss`).
//!
//! ```sh
//! cargo build --release -p chair -p bench
//! target/release/chair-bench merge --runs 10000,100000 --baseline /tmp/chair-old
//! ```

use anyhow::{Context, Result, bail};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Options {
    /// The chair binary whose merge is measured
    #[arg(long, default_value = "target/release/chair")]
    chair: PathBuf,
    /// Another chair binary (an older build) merging the same shards, told beside it
    #[arg(long)]
    baseline: Option<PathBuf>,
    /// Trial sizes, in runs (people)
    #[arg(long, value_delimiter = ',', default_value = "10000,100000")]
    runs: Vec<usize>,
    /// Shards per trial
    #[arg(long, default_value_t = 8)]
    shards: usize,
    /// Real runs whose figures the trials' rows repeat
    #[arg(long, default_value_t = 24)]
    seed_runs: usize,
    /// The trial whose runs are merged
    #[arg(long, default_value = "config/trials/ramps.toml")]
    trial: PathBuf,
    /// Where the shards, merge.md and merge.json go
    #[arg(long, default_value = "runs/bench-merge")]
    out: PathBuf,
}

struct Measured {
    runs: usize,
    binary: String,
    peak_mib: f64,
    wall_s: f64,
}

pub fn run(o: &Options) -> Result<()> {
    if o.shards == 0 || o.seed_runs == 0 || o.runs.is_empty() {
        bail!("need at least one shard, one seed run and one trial size");
    }
    std::fs::create_dir_all(&o.out).with_context(|| format!("creating {}", o.out.display()))?;
    let seed = o.out.join("seed");
    let status = Command::new(&o.chair)
        .arg("trial")
        .arg(&o.trial)
        .args([
            "--runs",
            &o.seed_runs.to_string(),
            "--shard",
            "0/1",
            "--out",
        ])
        .arg(&seed)
        .stdout(Stdio::null())
        .status()
        .with_context(|| format!("running {}", o.chair.display()))?;
    if !status.success() {
        bail!("the seed shard failed: {status}");
    }
    let seed_csv = std::fs::read_to_string(seed.join("shard-0-of-1.csv"))?;
    let mut lines = seed_csv.lines();
    let header = lines.next().context("the seed shard has no header")?;
    let rows: Vec<&str> = lines.collect();
    if rows.len() != o.seed_runs {
        bail!(
            "the seed shard has {} rows, not {}",
            rows.len(),
            o.seed_runs
        );
    }
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(seed.join("shard-0-of-1.json"))?)?;
    let mut measured = Vec::new();
    for &runs in &o.runs {
        let dir = o.out.join(format!("runs-{runs}"));
        write_shards(&dir, header, &rows, &meta, runs, o.shards)?;
        let mut merged: Vec<(String, Vec<u8>)> = Vec::new();
        for binary in std::iter::once(&o.chair).chain(&o.baseline) {
            let (peak_mib, wall_s) = merge_once(binary, &dir)?;
            let name = binary.display().to_string();
            println!("{runs} runs, {name}: peak {peak_mib:.1} MiB, {wall_s:.1} s");
            merged.push((name.clone(), std::fs::read(dir.join("trial.csv"))?));
            measured.push(Measured {
                runs,
                binary: name,
                peak_mib,
                wall_s,
            });
        }
        if merged.windows(2).any(|w| w[0].1 != w[1].1) {
            bail!("{runs} runs: the binaries' merged trial.csv differ");
        }
    }
    let md = markdown(o, &measured);
    print!("{md}");
    std::fs::write(o.out.join("merge.md"), &md)?;
    let json: Vec<serde_json::Value> = measured
        .iter()
        .map(|m| {
            serde_json::json!({"runs": m.runs, "binary": m.binary,
                "peak_rss_mib": m.peak_mib, "wall_s": m.wall_s})
        })
        .collect();
    std::fs::write(
        o.out.join("merge.json"),
        serde_json::to_string_pretty(&json)? + "\n",
    )?;
    Ok(())
}

/// `runs` runs in `shards` shards: run `i` is shard `i % shards`'s, with
/// the figures of seed row `i % seed rows`.
fn write_shards(
    dir: &Path,
    header: &str,
    rows: &[&str],
    meta: &serde_json::Value,
    runs: usize,
    shards: usize,
) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    for k in 0..shards {
        let stem = format!("shard-{k}-of-{shards}");
        let mut w =
            std::io::BufWriter::new(std::fs::File::create(dir.join(format!("{stem}.csv")))?);
        writeln!(w, "{header}")?;
        for i in (k..runs).step_by(shards) {
            let row = rows[i % rows.len()];
            let rest = row.split_once(',').map_or("", |(_, rest)| rest);
            writeln!(w, "{i},{rest}")?;
        }
        w.flush()?;
        let mut m = meta.clone();
        m["runs"] = runs.into();
        m["shard"]["index"] = k.into();
        m["shard"]["count"] = shards.into();
        std::fs::write(
            dir.join(format!("{stem}.json")),
            serde_json::to_string_pretty(&m)? + "\n",
        )?;
    }
    Ok(())
}

/// One `BINARY trial merge DIR`: its peak resident memory (MiB) and its
/// wall-clock time (s).
fn merge_once(binary: &Path, dir: &Path) -> Result<(f64, f64)> {
    let started = Instant::now();
    let child = Command::new(binary)
        .args(["trial", "merge"])
        .arg(dir)
        .stdout(Stdio::null())
        .spawn()
        .with_context(|| format!("running {}", binary.display()))?;
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value to be written over.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: the child is ours, not yet reaped; both pointers are valid.
    let pid = unsafe { libc::wait4(child.id() as libc::pid_t, &mut status, 0, &mut usage) };
    let wall_s = started.elapsed().as_secs_f64();
    if pid < 0 {
        bail!("wait4: {}", std::io::Error::last_os_error());
    }
    if !(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0) {
        bail!(
            "{} trial merge {} failed ({status})",
            binary.display(),
            dir.display()
        );
    }
    // Linux gives ru_maxrss in KiB.
    Ok((usage.ru_maxrss as f64 / 1024.0, wall_s))
}

fn markdown(o: &Options, measured: &[Measured]) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "`chair trial merge` of {} shards ({} real runs of {} repeated):\n",
        o.shards,
        o.seed_runs,
        o.trial.display()
    );
    let _ = writeln!(t, "| runs | binary | peak memory (MiB) | time (s) |");
    let _ = writeln!(t, "|---|---|---|---|");
    for m in measured {
        let _ = writeln!(
            t,
            "| {} | {} | {:.1} | {:.1} |",
            m.runs, m.binary, m.peak_mib, m.wall_s
        );
    }
    t
}
