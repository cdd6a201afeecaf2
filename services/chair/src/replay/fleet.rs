//! `chair replay FOLDER`: every drive log under a folder (a fleet's) through
//! this build's estimator and controller, each as `chair replay` does it
//! alone (its run folder and replay.json under `OUT/drives/`), and one
//! summary of where each drive's commands differ from its recording:
//! `fleet.csv` (one row per drive log) and `fleet.json` (the totals, the
//! drives that differ and those that could not be replayed). With `--shard
//! K/N` a shard replays drive logs K, K + N, ... of the sorted list and
//! writes `fleet-shard-K-of-N.csv`/`.json`; `chair replay merge OUT`
//! gathers the shards into the same fleet.csv and fleet.json. A log that
//! cannot be replayed is a row with its error, not the fleet's end.

use crate::replay::{ReplayOptions, ReplayReport};
use crate::share::Shard;
use crate::whole::write_whole;
use anyhow::{Context, Result, bail};
use chair_config::{ConfigDir, Override};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One drive log's line of the fleet's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriveRow {
    /// The drive log, relative to the fleet's folder.
    pub drive: String,
    pub recorded_build: String,
    pub ticks_replayed: usize,
    pub commands_compared: usize,
    pub commands_identical: bool,
    /// First tick where either wheel's command or the brake differs in any bit.
    pub first_command_diff_tick: Option<u64>,
    /// Largest difference of a wheel's command torque.
    pub max_command_diff_nm: f64,
    pub ticks_beyond_tolerance: usize,
    pub first_tick_beyond_tolerance: Option<u64>,
    /// Compared signals that differ anywhere (of sim::replay::SIGNALS).
    pub signals_changed: usize,
    /// Where the log stopped being readable (replayed up to there), if it did.
    pub damage: String,
    /// Why the drive could not be replayed (empty: it was).
    pub error: String,
}

const COMMAND_SIGNALS: [&str; 3] = ["cmd_tau_m_left_nm", "cmd_tau_m_right_nm", "cmd_brake"];

impl DriveRow {
    fn replayed(drive: String, r: &ReplayReport) -> Self {
        let commands = r
            .signals
            .iter()
            .filter(|s| COMMAND_SIGNALS.contains(&s.signal));
        Self {
            drive,
            recorded_build: r.recorded_build.clone(),
            ticks_replayed: r.ticks_replayed,
            commands_compared: r.commands.compared_ticks,
            commands_identical: r.commands.identical,
            first_command_diff_tick: commands
                .clone()
                .filter_map(|s| s.first_diverging_tick)
                .min(),
            max_command_diff_nm: commands
                .filter(|s| s.signal != "cmd_brake")
                .map(|s| s.max_abs_diff)
                .fold(0.0, f64::max),
            ticks_beyond_tolerance: r.open_loop.ticks_beyond_tolerance,
            first_tick_beyond_tolerance: r.open_loop.first_tick_beyond_tolerance,
            signals_changed: r
                .signals
                .iter()
                .filter(|s| s.first_diverging_tick.is_some())
                .count(),
            damage: r.damage.clone().unwrap_or_default(),
            error: String::new(),
        }
    }

    fn failed(drive: String, e: &anyhow::Error) -> Self {
        Self {
            drive,
            recorded_build: String::new(),
            ticks_replayed: 0,
            commands_compared: 0,
            commands_identical: false,
            first_command_diff_tick: None,
            max_command_diff_nm: f64::NAN,
            ticks_beyond_tolerance: 0,
            first_tick_beyond_tolerance: None,
            signals_changed: 0,
            damage: String::new(),
            error: format!("{e:#}"),
        }
    }
}

/// What a shard replayed: enough to check that shards belong together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Meta {
    fleet: String,
    drives: usize,
    set: Vec<String>,
    tolerance_nm: f64,
    shard: Shard,
}

/// The fleet's totals and the drives worth a look.
#[derive(Serialize)]
struct Summary<'a> {
    fleet: &'a str,
    replay_build: &'static str,
    set: &'a [String],
    tolerance_nm: f64,
    drives: usize,
    replayed: usize,
    identical: usize,
    differing: usize,
    failed: usize,
    damaged: usize,
    /// The drives whose commands differ, earliest difference first.
    differing_drives: Vec<&'a DriveRow>,
    failed_drives: Vec<&'a DriveRow>,
}

pub struct FleetOptions<'a> {
    pub fleet: &'a Path,
    pub out: &'a Path,
    pub set: &'a [Override],
    pub tolerance_nm: f64,
    pub font: &'a Path,
    pub shard: Option<Shard>,
}

/// Is `path` a fleet's folder (drive logs below it) rather than one drive's
/// run folder (`recording.drive` in it)?
pub fn is_fleet(path: &Path) -> bool {
    path.is_dir()
        && !path
            .join("recording")
            .with_extension(drive_log::EXTENSION)
            .exists()
}

/// Every drive log under `root`, relative to it, sorted (every shard lists
/// the same).
pub fn drive_logs(root: &Path) -> Result<Vec<PathBuf>> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
        for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
            let path = entry?.path();
            if path.is_dir() {
                walk(root, &path, out)?;
            } else if path.extension().is_some_and(|e| e == drive_log::EXTENSION) {
                out.push(path.strip_prefix(root).unwrap_or(&path).to_path_buf());
            }
        }
        Ok(())
    }
    let mut logs = Vec::new();
    walk(root, root, &mut logs)?;
    logs.sort();
    Ok(logs)
}

pub fn run(dir: &ConfigDir, o: &FleetOptions) -> Result<()> {
    let started = std::time::Instant::now();
    let logs = drive_logs(o.fleet)?;
    if logs.is_empty() {
        bail!(
            "{}: no drive log (*.{}) in it or below it, and it is no run folder (no recording.{})",
            o.fleet.display(),
            drive_log::EXTENSION,
            drive_log::EXTENSION
        );
    }
    // Each replay writes a drive log of its own: inside the fleet's folder
    // they would be replayed as the fleet's next time.
    crate::guard::out_apart_from(
        o.out,
        &[
            ("the fleet's folder", o.fleet),
            ("the configuration folder", &dir.0),
        ],
    )?;
    // Shards write their own files whole into the folder they share; the
    // whole fleet's folder is written beside and renamed into place.
    let folder = match o.shard {
        None => Some(crate::run_folder::Staged::begin(o.out)?),
        Some(_) => {
            std::fs::create_dir_all(o.out)
                .with_context(|| format!("creating {}", o.out.display()))?;
            None
        }
    };
    let into = folder.as_ref().map_or(o.out, |f| f.path());
    let indices: Vec<usize> = match o.shard {
        Some(sh) => sh.runs(logs.len()).collect(),
        None => (0..logs.len()).collect(),
    };
    let bar = ProgressBar::new(indices.len() as u64).with_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} drives, {elapsed} (eta {eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    let name = o.fleet.display().to_string();
    bar.set_message(match o.shard {
        Some(sh) => format!("{name} shard {sh}"),
        None => name.clone(),
    });
    let rows: Vec<DriveRow> = indices
        .into_par_iter()
        .map(|i| {
            let rel = &logs[i];
            let drive = rel.display().to_string();
            let out = into.join("drives").join(rel.with_extension(""));
            let opts = ReplayOptions {
                recording: &o.fleet.join(rel),
                out: &out,
                set: o.set,
                process_set: false,
                tolerance_nm: o.tolerance_nm,
                font: o.font,
                figures: false,
            };
            let row = match crate::replay::replay(dir, &opts) {
                Ok(report) => DriveRow::replayed(drive, &report),
                Err(e) => DriveRow::failed(drive, &e),
            };
            bar.inc(1);
            row
        })
        .collect();
    bar.finish_and_clear();
    let set: Vec<String> = o
        .set
        .iter()
        .map(|s| format!("{}={}", s.key, s.value))
        .collect();
    let took = started.elapsed().as_secs_f64();
    if let Some(shard) = o.shard {
        let meta = Meta {
            fleet: name,
            drives: logs.len(),
            set,
            tolerance_nm: o.tolerance_nm,
            shard,
        };
        let stem = format!("fleet-{}", shard.stem());
        write_whole(&o.out.join(format!("{stem}.csv")), &csv_bytes(&rows)?)?;
        let json = serde_json::to_string_pretty(&meta)? + "\n";
        write_whole(&o.out.join(format!("{stem}.json")), json.as_bytes())?;
        println!(
            "shard {shard}: {} of {} drive logs replayed in {took:.1} s: {}",
            rows.len(),
            logs.len(),
            o.out.join(format!("{stem}.csv")).display()
        );
        return Ok(());
    }
    let folder = folder.context("the whole fleet's folder")?;
    finish(folder.path(), &name, &set, o.tolerance_nm, &rows)
        .map_err(|e| folder.told_as_dest(e))?;
    folder.commit()?;
    println!(
        "{} drive logs in {took:.1} s: {}, {}",
        rows.len(),
        o.out.join("fleet.csv").display(),
        o.out.join("fleet.json").display()
    );
    Ok(())
}

/// Gather a sharded fleet replay's shards in `out` into fleet.csv and fleet.json.
pub fn merge(out: &Path) -> Result<()> {
    let first: Meta = crate::share::one_complete_job(
        out,
        "fleet-",
        "fleet replay",
        "run chair replay FOLDER --shard K/N first",
    )?;
    let count = first.shard.count;
    let mut rows = Vec::new();
    for k in 0..count {
        let shard = Shard { index: k, count };
        let path = out.join(format!("fleet-{}.csv", shard.stem()));
        let mut r =
            csv::Reader::from_path(&path).with_context(|| format!("reading {}", path.display()))?;
        let before = rows.len();
        for row in r.deserialize::<DriveRow>() {
            rows.push(row.with_context(|| format!("{}: a row", path.display()))?);
        }
        let want = shard.runs(first.drives).count();
        if rows.len() - before != want {
            bail!(
                "{}: {} drives, shard {shard} of {} drive logs has {want}",
                path.display(),
                rows.len() - before,
                first.drives
            );
        }
    }
    finish(out, &first.fleet, &first.set, first.tolerance_nm, &rows)?;
    println!(
        "{} drive logs merged from {count} shards: {}, {}",
        rows.len(),
        out.join("fleet.csv").display(),
        out.join("fleet.json").display()
    );
    Ok(())
}

fn csv_bytes(rows: &[DriveRow]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for row in rows {
        w.serialize(row)?;
    }
    w.into_inner().context("the fleet's rows")
}

/// fleet.csv, fleet.json and the printed summary from every drive's row.
fn finish(
    out: &Path,
    fleet: &str,
    set: &[String],
    tolerance_nm: f64,
    rows: &[DriveRow],
) -> Result<()> {
    let mut rows: Vec<DriveRow> = rows.to_vec();
    rows.sort_by(|a, b| a.drive.cmp(&b.drive));
    write_whole(&out.join("fleet.csv"), &csv_bytes(&rows)?)?;
    let ok = |r: &&DriveRow| r.error.is_empty();
    let mut differing: Vec<&DriveRow> = rows
        .iter()
        .filter(ok)
        .filter(|r| !r.commands_identical)
        .collect();
    differing.sort_by_key(|r| {
        (
            r.first_command_diff_tick.unwrap_or(u64::MAX),
            r.drive.clone(),
        )
    });
    let failed: Vec<&DriveRow> = rows.iter().filter(|r| !r.error.is_empty()).collect();
    let summary = Summary {
        fleet,
        replay_build: drive_log::BUILD,
        set,
        tolerance_nm,
        drives: rows.len(),
        replayed: rows.iter().filter(ok).count(),
        identical: rows
            .iter()
            .filter(ok)
            .filter(|r| r.commands_identical)
            .count(),
        differing: differing.len(),
        failed: failed.len(),
        damaged: rows.iter().filter(|r| !r.damage.is_empty()).count(),
        differing_drives: differing,
        failed_drives: failed,
    };
    write_whole(
        &out.join("fleet.json"),
        (serde_json::to_string_pretty(&summary)? + "\n").as_bytes(),
    )?;
    print!("{}", table(&summary));
    Ok(())
}

fn table(s: &Summary) -> String {
    use std::fmt::Write as _;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "fleet {}: {} drive logs, {} replayed ({} damaged, replayed up to the damage), {} failed",
        s.fleet, s.drives, s.replayed, s.damaged, s.failed
    );
    let _ = writeln!(
        t,
        "commands identical to the recording in {} drives, different in {}",
        s.identical, s.differing
    );
    for r in &s.differing_drives {
        let _ = writeln!(
            t,
            "  {}: first differs at tick {}, at most {:.3} N m, {} ticks beyond {} N m",
            r.drive,
            r.first_command_diff_tick
                .map_or("-".into(), |t| t.to_string()),
            r.max_command_diff_nm,
            r.ticks_beyond_tolerance,
            s.tolerance_nm
        );
    }
    for r in &s.failed_drives {
        let _ = writeln!(t, "  {}: NOT REPLAYED: {}", r.drive, r.error);
    }
    t
}

crate::share::shard_description!(Meta);
