//! `chair trial TRIAL.toml`: the population's runs (`evaluation::trial`), each
//! `chair sim` in process, on every core, with a progress bar; writes
//! `trial.csv` (one row per run: every sampled input, every figure of every
//! mode), `trial.json` (p5, p50, p95, max of every figure per mode),
//! `trial.png` (the distributions, modes side by side) and the worst runs
//! with the command that re-runs each alone.

mod figure;
mod report;
mod rows;
pub mod shard;
#[cfg(test)]
mod tests;

use anyhow::{Context, Result, bail};
use chair_config::{ChairConfig, ConfigDir, Override};
use evaluation::trial::{RunFigures, Sampled, TrialSpec, evaluate_run, sample};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::path::Path;

use report::{report, table};

/// Read and check a trial file.
pub fn load(path: &Path) -> Result<TrialSpec> {
    let text = bounded::read_text(path, bounded::TEXT_MAX_BYTES)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    parse(&text, path)
}

/// Check a trial file's text (`path` names it in errors).
pub fn parse(text: &str, path: &Path) -> Result<TrialSpec> {
    // As chair.toml is read: the key at fault named, every number finite
    // and of a size that computes.
    let table = chair_config::parse_table(path, text)?;
    chair_config::validate::finite_numbers(&table, "")
        .with_context(|| format!("{}", path.display()))?;
    let spec: TrialSpec = chair_config::typed(&path.display().to_string(), table)?;
    spec.validate()
        .with_context(|| format!("{}", path.display()))?;
    Ok(spec)
}

/// One run: every mode, evaluated with the windows of its own records.
fn run_one(
    spec: &TrialSpec,
    base: &ChairConfig,
    index: usize,
) -> Result<(Sampled, Vec<RunFigures>)> {
    let s = sample(spec, index);
    let scenario = s.scenario(spec);
    let mut figures = Vec::new();
    for mode in &spec.modes {
        let chair = s
            .chair(base, *mode)
            .with_context(|| format!("run {index}"))?;
        let run = sim::run::run(&chair, &scenario, *mode)
            .with_context(|| format!("run {index}, mode {}", mode.name()))?;
        let summary = evaluate_run(&chair, &scenario, &s, &run);
        figures.push(RunFigures::of(&summary, &run.records, &s, &chair));
    }
    Ok((s, figures))
}

/// Keys of chair.toml the trial samples per run: an override would be lost.
const SAMPLED_KEYS: [&str; 7] = [
    "chair.mass_kg",
    "chair.viscous_nspm",
    "chair.rolling_mu",
    "sensors.incl1.bias_deg",
    "sensors.incl2.bias_deg",
    "sensors.torque.noise_nm",
    "control.mode",
];

/// chair.toml with the trial's overrides: only keys the trial does not
/// sample (the scenario of each run is the trial's own).
pub fn base_chair(dir: &ConfigDir, set: &[Override]) -> Result<ChairConfig> {
    if let Some(o) = set
        .iter()
        .find(|o| o.key.starts_with("scenario.") || SAMPLED_KEYS.contains(&o.key.as_str()))
    {
        bail!(
            "--set {}: a trial samples its scenarios and {}; change the trial file instead",
            o.key,
            SAMPLED_KEYS.join(", ")
        );
    }
    Ok(chair_config::load_chair(&dir.chair_file(), set)?)
}

/// The overrides as they are written on a command line.
fn set_args(set: &[Override]) -> String {
    set.iter()
        .map(|o| format!(" --set '{}={}'", o.key, o.value))
        .collect()
}

/// Which runs to do: all of them, or one shard's (`--shard K/N`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Share {
    All,
    Shard(shard::Shard),
}

/// Run the whole trial into `out` (or one shard's runs).
#[allow(clippy::too_many_arguments)]
pub fn run(
    dir: &ConfigDir,
    trial_file: &Path,
    out: &Path,
    runs: Option<usize>,
    set: &[Override],
    doc: Option<&Path>,
    font: &Path,
    share: Share,
) -> Result<()> {
    // Only the whole trial draws trial.png (a shard needs no font).
    if share == Share::All {
        plotfont::register(font)?;
    }
    let text = bounded::read_text(trial_file, bounded::TEXT_MAX_BYTES)
        .map_err(|e| anyhow::anyhow!("{}: {e}", trial_file.display()))?;
    let mut spec = parse(&text, trial_file)?;
    if let Some(n) = runs {
        spec.runs = n;
        spec.validate()?;
    }
    let base = base_chair(dir, set)?;
    spec.validate_on(&base)
        .with_context(|| format!("{}", trial_file.display()))?;
    // A shard writes its own file whole into the folder the shards share;
    // the whole trial writes its folder beside and renames it into place.
    let folder = match share {
        Share::All => Some(crate::run_folder::Staged::begin(out)?),
        Share::Shard(_) => {
            std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
            None
        }
    };
    let indices: Vec<usize> = match share {
        Share::All => (0..spec.runs).collect(),
        Share::Shard(sh) => sh.runs(spec.runs).collect(),
    };
    let bar = ProgressBar::new(indices.len() as u64).with_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} runs, {elapsed} (eta {eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_message(match share {
        Share::All => spec.name.clone(),
        Share::Shard(sh) => format!("{} shard {sh}", spec.name),
    });
    let started = std::time::Instant::now();
    let results: Vec<Result<(Sampled, Vec<RunFigures>)>> = indices
        .into_par_iter()
        .map(|i| {
            let r = run_one(&spec, &base, i);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let results: Vec<(Sampled, Vec<RunFigures>)> = results.into_iter().collect::<Result<_>>()?;
    if let Share::Shard(sh) = share {
        let meta = shard::Meta {
            trial_file: trial_file.display().to_string(),
            trial_text: text,
            runs: spec.runs,
            set: set
                .iter()
                .map(|o| format!("{}={}", o.key, o.value))
                .collect(),
            shard: sh,
        };
        let written = shard::write(out, &meta, &csv_header(&spec), &results)?;
        println!(
            "shard {sh}: {} runs x {} modes in {:.0} s: {}",
            results.len(),
            spec.modes.len(),
            started.elapsed().as_secs_f64(),
            written.display()
        );
        return Ok(());
    }
    let took = format!(
        "{} runs x {} modes in {:.0} s",
        spec.runs,
        spec.modes.len(),
        started.elapsed().as_secs_f64()
    );
    let folder = folder.context("the whole trial's folder")?;
    let written = Written {
        into: folder.path(),
        out,
    };
    let mut rows = results.into_iter().map(Ok);
    finish(
        &spec,
        &mut rows,
        trial_file,
        runs,
        set,
        &written,
        doc,
        &|| took.clone(),
    )
    .map_err(|e| folder.told_as_dest(e))?;
    folder.commit()
}

/// Where a trial's files go (`into`) and the folder they are told as
/// (`out`, the user's): the same for a merge, apart while the whole trial's
/// folder is written beside its destination.
struct Written<'a> {
    into: &'a Path,
    out: &'a Path,
}

/// Gather a sharded trial's shards in `dir` into its trial.csv, trial.json
/// and trial.png, as the unsharded run writes them: the shards' rows read
/// in the trial's order and written as they are read, nothing of a run kept
/// (issue 39: memory flat in the number of people).
pub fn merge(dir: &Path, doc: Option<&Path>, font: &Path) -> Result<()> {
    plotfont::register(font)?;
    let started = std::time::Instant::now();
    let shards = shard::Shards::open(dir)?;
    let meta = shards.meta.clone();
    let trial_file = std::path::PathBuf::from(&meta.trial_file);
    let spec = {
        let mut spec = parse(&meta.trial_text, &trial_file)?;
        spec.runs = meta.runs;
        spec
    };
    let set: Vec<Override> = meta
        .set
        .iter()
        .map(|s| s.parse())
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("a shard's --set: {e}"))?;
    if csv_header(&spec) != shards.header {
        bail!("the shards' columns are not this build's trial.csv columns");
    }
    let count = meta.shard.count;
    let runs = (spec.runs != parse(&meta.trial_text, &trial_file)?.runs).then_some(spec.runs);
    let took = || {
        format!(
            "{} runs x {} modes merged from {count} shards in {:.0} s",
            spec.runs,
            spec.modes.len(),
            started.elapsed().as_secs_f64()
        )
    };
    let written = Written {
        into: dir,
        out: dir,
    };
    let mut rows = shards.map(|row| row.map(|(index, figures)| (sample(&spec, index), figures)));
    finish(
        &spec,
        &mut rows,
        &trial_file,
        runs,
        &set,
        &written,
        doc,
        &took,
    )
}

/// The trial's files from its rows (every run, in order), written as they
/// come: trial.csv and trial.parquet, then the spreads and trial.png from
/// the Parquet file's columns, one at a time.
#[allow(clippy::too_many_arguments)]
fn finish(
    spec: &TrialSpec,
    rows: &mut dyn Iterator<Item = Result<(Sampled, Vec<RunFigures>)>>,
    trial_file: &Path,
    runs: Option<usize>,
    set: &[Override],
    written: &Written,
    doc: Option<&Path>,
    took: &dyn Fn() -> String,
) -> Result<()> {
    let (into, out) = (written.into, written.out);
    let csv_path = into.join("trial.csv");
    let parquet = csv_path.with_extension("parquet");
    let mut tally = report::Tally::new(spec);
    let mut sink = rows::RowSink::create(&csv_path, &csv_header(spec))?;
    let streamed = (|| -> Result<()> {
        for row in rows {
            let (s, figures) = row?;
            sink.push(
                s.index as u64,
                &csv_row(&s, &figures),
                &row_values(&s, &figures),
            )?;
            tally.add(&s, &figures);
        }
        Ok(())
    })();
    if let Err(e) = streamed {
        sink.abandon();
        return Err(e);
    }
    sink.finish()?;
    let mut column =
        |name: &str, feed: &mut dyn FnMut(f64)| rows::read_column(&parquet, name, feed);
    // Drawn beside and renamed (the backend takes its format from the name).
    let png = into.join("trial.png");
    let drawing = into.join("trial.partial.png");
    figure::draw(&drawing, &spec.modes, &mut column)?;
    std::fs::rename(&drawing, &png).with_context(|| format!("renaming to {}", png.display()))?;
    let mut spread_of = |name: &str| {
        evaluation::trial::spread_in_passes(|feed| {
            rows::read_column(&parquet, name, feed).map_err(|e| format!("{e:#}"))
        })
        .map_err(|e| anyhow::anyhow!("the spread of {name}: {e}"))
    };
    let report = report(spec, tally, &mut spread_of, trial_file, runs, set, out)?;
    crate::whole::write_whole(
        &into.join("trial.json"),
        (serde_json::to_string_pretty(&report)? + "\n").as_bytes(),
    )?;
    let table = table(&report, spec);
    let took = took();
    print!("{table}");
    println!(
        "{took}: {}, {}",
        out.join("trial.csv").display(),
        out.join("trial.json").display()
    );
    if let Some(doc) = doc {
        let command = format!(
            "`chair trial {}{}{}`",
            trial_file.display(),
            runs.map_or(String::new(), |n| format!(" --runs {n}")),
            set_args(set)
        );
        // Each trial its own block (`<!-- begin: chair trial NAME`).
        let tool = format!("trial {}", spec.name);
        crate::doc::write_between_marks(doc, &tool, &command, &format!("{table}\n{took}.\n"))?;
        println!("table written into {}", doc.display());
    }
    println!("figures: {}", out.join("trial.png").display());
    Ok(())
}

/// Re-run one run of the trial alone, as `chair sim` would: its run folder
/// (ticks.csv, summary.json, its resolved configuration) in `out`.
pub fn run_alone(
    dir: &ConfigDir,
    trial_file: &Path,
    index: usize,
    runs: Option<usize>,
    set: &[Override],
    out: &Path,
) -> Result<()> {
    let mut spec = load(trial_file)?;
    if let Some(n) = runs {
        spec.runs = n;
        spec.validate()?;
    }
    if index >= spec.runs {
        bail!(
            "the trial has {} runs (0 to {}){}",
            spec.runs,
            spec.runs - 1,
            if runs.is_none() {
                "; a run of a longer trial needs its --runs"
            } else {
                ""
            }
        );
    }
    let base = base_chair(dir, set)?;
    spec.validate_on(&base)
        .with_context(|| format!("{}", trial_file.display()))?;
    let s = sample(&spec, index);
    let scenario = s.scenario(&spec);
    std::fs::create_dir_all(out)?;
    let chairs = spec
        .modes
        .iter()
        .map(|mode| s.chair(&base, *mode))
        .collect::<Result<Vec<_>, _>>()?;
    let mut runs = Vec::new();
    for (mode, chair) in spec.modes.iter().zip(&chairs) {
        runs.push(sim::run::run(chair, &scenario, *mode)?);
    }
    let (level, uphill) = evaluation::trial::windows(&runs[0].records, &s);
    let mut scenario = scenario;
    scenario.evaluation.level_window_s = level;
    scenario.evaluation.uphill_window_s = uphill;
    let rc = sim::load::RunConfig {
        chair: chairs[0].clone(),
        scenario,
        scenario_path: trial_file.to_path_buf(),
    };
    for (mode, chair) in spec.modes.iter().zip(&chairs) {
        crate::resolved::write(
            &out.join(crate::resolved::folder(&rc, *mode)),
            &dir.0,
            chair,
            Some((&rc.scenario, &rc.scenario_path)),
        )?;
    }
    let summary = crate::output::write_outputs(&rc, out, &runs, None)?;
    print!("{}", crate::output::table(&summary));
    Ok(())
}

/// trial.csv's first columns: the run, then what was sampled (in
/// [`row_values`]'s order).
pub const SAMPLED_COLUMNS: [&str; 23] = [
    "run",
    "mass_kg",
    "viscous_nspm",
    "rolling_mu",
    "incl_bias_deg",
    "torque_noise_nm",
    "level_m",
    "transition_m",
    "slope_deg",
    "cadence_hz",
    "contact_fraction",
    "target_speed_mps",
    "strength_nm",
    "comfort_effort",
    "reaction_s",
    "asymmetry",
    "wheel_radius_err_pct",
    "calibration_floor_deg",
    "com_ahead_of_axle_m",
    "com_above_axle_m",
    "gutter_deg",
    "gutter_m",
    "lip_m",
];

/// trial.csv's columns: the run, what was sampled, each mode's figures.
fn csv_header(spec: &TrialSpec) -> Vec<String> {
    let mut header: Vec<String> = SAMPLED_COLUMNS.iter().map(|s| s.to_string()).collect();
    for mode in &spec.modes {
        for name in RunFigures::NAMES {
            header.push(format!("{}_{name}", mode.name()));
        }
    }
    header
}

/// One run's row of trial.csv. Floats in Rust's shortest form that reads
/// back to the same bits (a shard's rows are merged from their text).
fn csv_row(s: &Sampled, figures: &[RunFigures]) -> Vec<String> {
    let mut row = vec![s.index.to_string()];
    row.extend(row_values(s, figures).iter().map(|v| format!("{v}")));
    row
}

/// One run's values after its index, in trial.csv's columns: what was
/// sampled, then each mode's figures.
fn row_values(s: &Sampled, figures: &[RunFigures]) -> Vec<f64> {
    let u = &s.user;
    let mut values = vec![
        s.mass_kg,
        s.viscous_nspm,
        s.rolling_mu,
        s.incl_bias_deg,
        s.torque_noise_nm,
        s.level_m,
        s.transition_m,
        s.slope_deg,
        u.cadence_hz,
        u.contact_fraction,
        u.target_speed_mps,
        u.strength_nm,
        u.comfort_effort,
        u.reaction_s,
        u.asymmetry,
        s.wheel_radius_err_pct,
        s.calibration_floor_deg,
        s.com_ahead_of_axle_m,
        s.com_above_axle_m,
        s.gutter_deg,
        s.gutter_m,
        s.lip_m,
    ];
    for f in figures {
        values.extend(f.values());
    }
    values
}
