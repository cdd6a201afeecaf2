//! `chair replay RECORDING --out DIR [--set KEY=VALUE ...] [--process-set]`:
//! a recorded drive's sensor samples through this build's estimator and
//! controller (`sim::replay`), open loop, and what changed: a normal run
//! folder (ticks.csv, summary.json, config/, a drive log of the replay) plus
//! `replay.json` (per signal the RMS and largest difference and the first
//! tick that differs; the ticks where the new command leaves the recorded
//! one; what differs between the recording's build and configuration and
//! this one's) and an overlay figure of every signal that changed.

pub mod fleet;
mod process_set;

use crate::output;
use anyhow::{Context, Result, bail};
use chair_config::{ChairConfig, ConfigDir, Override};
use drive_log::{DriveLog, Entry, LogHeader, LogWriter};
use serde::Serialize;
use sim::record::TickRecord;
use sim::replay::{RecordedTick, ReplayedTick, SignalChange};
use std::path::{Path, PathBuf};

pub struct ReplayOptions<'a> {
    pub recording: &'a Path,
    pub out: &'a Path,
    pub set: &'a [Override],
    pub process_set: bool,
    /// A command further than this from the recorded one (either wheel)
    /// means the recorded future is no longer what the new controller saw.
    pub tolerance_nm: f64,
    pub font: &'a Path,
    /// Draw an overlay of every signal that changed (a fleet's replay does not).
    pub figures: bool,
}

/// The drive log of a recording: the file itself, the `.drive` beside an
/// `.rrd`, or `recording.drive` in a run folder.
pub fn drive_log_path(recording: &Path) -> Result<PathBuf> {
    let candidate = if recording.is_dir() {
        recording
            .join("recording")
            .with_extension(drive_log::EXTENSION)
    } else if recording.extension().is_some_and(|e| e == "rrd") {
        recording.with_extension(drive_log::EXTENSION)
    } else {
        recording.to_path_buf()
    };
    if !candidate.exists() {
        bail!(
            "{}: no drive log at {} (recordings made before the drive log existed cannot be replayed)",
            recording.display(),
            candidate.display()
        );
    }
    Ok(candidate)
}

#[derive(Serialize)]
struct ConfigChange {
    key: String,
    recorded: String,
    replayed: String,
}

#[derive(Serialize)]
struct CheckoutDiff {
    key: String,
    in_recording: String,
    in_checkout: String,
}

#[derive(Serialize)]
pub struct ReplayReport {
    pub recording: String,
    pub recorded_build: String,
    replay_build: String,
    how_recorded: String,
    /// Where the recording stopped being readable, if it did.
    pub damage: Option<String>,
    notes: Vec<String>,
    /// What the replay changed of the recorded configuration (`--set`).
    config_changes: Vec<ConfigChange>,
    /// How the recorded configuration differs from this checkout's chair.toml.
    recorded_config_against_current: Vec<CheckoutDiff>,
    ticks_recorded: usize,
    pub ticks_replayed: usize,
    /// Wall time of the replay itself, and how much faster than the drive.
    replay_wall_s: f64,
    faster_than_real_time: f64,
    first_tick: Option<u64>,
    last_tick: Option<u64>,
    /// The command streams over the ticks where both have a command.
    pub commands: sim::replay::CommandComparison,
    /// `commands.identical`, kept for readers of earlier reports.
    commands_identical: bool,
    pub open_loop: OpenLoop,
    pub signals: Vec<SignalChange>,
    figures: Vec<String>,
}

#[derive(Serialize)]
pub struct OpenLoop {
    statement: &'static str,
    tolerance_nm: f64,
    /// Ticks whose new command is further than the tolerance from the recorded one.
    pub ticks_beyond_tolerance: usize,
    /// From this tick on, the recorded drive is not what the new controller would have driven.
    pub first_tick_beyond_tolerance: Option<u64>,
}

const OPEN_LOOP: &str = "open loop: the recorded chair does not react to the replayed commands; \
     after the first tick where they differ beyond the tolerance, the recorded sensors are no \
     longer what the new controller would have seen";

/// Replay one drive log and print what changed.
pub fn run(dir: &ConfigDir, o: &ReplayOptions) -> Result<()> {
    let report = replay(dir, o)?;
    print!("{}", table(&report));
    Ok(())
}

/// Replay one drive log into `o.out` (its run folder and replay.json).
pub fn replay(dir: &ConfigDir, o: &ReplayOptions) -> Result<ReplayReport> {
    let path = drive_log_path(o.recording)?;
    let bytes = bounded::read(&path, bounded::LOG_MAX_BYTES)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let log = DriveLog::read(&bytes).with_context(|| format!("{}", path.display()))?;
    let recorded_cfg = chair_config::chair_from_str(
        &path.join("chair.toml"),
        &log.header.chair_toml,
        &[],
    )
    .map_err(|e| {
        anyhow::anyhow!(
            "{}: its configuration does not load in this build ({e}); it was recorded by {}",
            path.display(),
            log.header.build
        )
    })?;
    let cfg =
        chair_config::chair_from_str(&path.join("chair.toml"), &log.header.chair_toml, o.set)?;
    let (recorded, mut notes) = sim::replay::by_tick(&log.entries);
    for f in &log.foreign {
        notes.push(format!(
            "{} {} entries of {} bytes left out: another build's layout (this one reads {})",
            f.count,
            drive_log::kind_name(f.kind),
            f.length,
            drive_log::this_builds_size(f.kind)
                .map_or("none".to_string(), |n| format!("{n} bytes"))
        ));
    }
    let current_cfg = match chair_config::load_chair(&dir.chair_file(), &[]) {
        Ok(c) => Some(c),
        Err(e) => {
            notes.push(format!("this checkout's chair.toml not compared: {e}"));
            None
        }
    };
    let sensor_ticks = recorded.iter().filter(|r| r.sensors.is_some()).count();
    if sensor_ticks == 0 {
        bail!(
            "{}: no sensor sample could be read: nothing to replay",
            path.display()
        );
    }
    if log.header.build != drive_log::BUILD {
        notes.push(format!(
            "recorded by build {}, replayed by {}: the code differs",
            log.header.build,
            drive_log::BUILD
        ));
    }
    std::fs::create_dir_all(o.out.join("config"))
        .with_context(|| format!("creating {}", o.out.display()))?;
    let scenario = scenario_of(o.out, &log.header, &cfg, &recorded)?;
    let started = std::time::Instant::now();
    let (now, replayed) = if o.process_set {
        let now = crate::replay::process_set::replay(
            dir,
            &cfg,
            &recorded,
            scenario.clone(),
            &path,
            o.out,
        )?;
        (now, None)
    } else {
        let replayed = sim::replay::replay(&cfg, &recorded).context("the estimator's filters")?;
        (
            sim::replay::records(&cfg, &recorded, &replayed).1,
            Some(replayed),
        )
    };
    let replay_s = started.elapsed().as_secs_f64();
    let ticks: Vec<u64> = now.iter().map(|r| r.tick).collect();
    let was = sim::replay::recorded_records(&cfg, &recorded, &ticks);
    let inputs = Inputs {
        path: &path,
        log: &log,
        recorded_cfg: &recorded_cfg,
        cfg: &cfg,
        recorded: &recorded,
        scenario,
        notes,
        current_cfg,
        replay_s,
    };
    write(o, &inputs, was, now, replayed.as_deref())
}

/// What a replay starts from.
struct Inputs<'a> {
    path: &'a Path,
    log: &'a DriveLog,
    recorded_cfg: &'a ChairConfig,
    cfg: &'a ChairConfig,
    recorded: &'a [RecordedTick],
    scenario: sim::scenario::Scenario,
    notes: Vec<String>,
    /// This checkout's chair.toml, to say how the recording's differs.
    current_cfg: Option<ChairConfig>,
    /// Wall time of the replay itself (reading and writing files apart).
    replay_s: f64,
}

fn write(
    o: &ReplayOptions,
    i: &Inputs,
    was: Vec<TickRecord>,
    now: Vec<TickRecord>,
    replayed: Option<&[ReplayedTick]>,
) -> Result<ReplayReport> {
    let (path, log, cfg) = (i.path, i.log, i.cfg);
    // The run folder: the configuration replayed, its ticks and summary.
    std::fs::write(o.out.join("config/chair.toml"), toml::to_string(cfg)?)?;
    let rc = sim::load::RunConfig {
        chair: cfg.clone(),
        scenario: i.scenario.clone(),
        scenario_path: path.to_path_buf(),
    };
    let runs = [sim::run::SimRun::from_records(
        cfg.control.mode,
        now.clone(),
    )];
    output::write_outputs(&rc, o.out, &runs, None)?;
    output::write_ticks(&o.out.join("ticks-recorded.csv"), &was)?;
    // In one process the replay writes its own drive log; the process set's
    // logger has written recording.rrd and recording.drive.
    if let Some(replayed) = replayed {
        write_drive_log(o.out, log, cfg, i.recorded, replayed)?;
    }

    // Overlays of an earlier replay into the same folder would be taken for this one's.
    for e in std::fs::read_dir(o.out)?.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("replay-") && name.ends_with(".png") {
            std::fs::remove_file(e.path())?;
        }
    }
    let signals = sim::replay::compare(&was, &now);
    let breaks = sim::replay::open_loop_breaks(&was, &now, o.tolerance_nm);
    let mut figures = Vec::new();
    if o.figures {
        plotfont::register(o.font)?;
    }
    for s in signals
        .iter()
        .filter(|s| o.figures && s.first_diverging_tick.is_some())
    {
        let get = sim::replay::SIGNALS
            .iter()
            .find(|(name, ..)| *name == s.signal)
            .map(|(.., get)| *get)
            .expect("a compared signal");
        // Named within the run folder: the folder is written elsewhere and
        // renamed into place.
        let name = format!("replay-{}.png", s.signal);
        let file = o.out.join(&name);
        crate::report::overlay(
            &file,
            s.signal,
            s.unit,
            was.iter().map(|r| (r.t_s, get(r))).collect(),
            now.iter().map(|r| (r.t_s, get(r))).collect(),
        )?;
        figures.push(name);
    }
    let commands = sim::replay::compare_commands(&was, &now);
    let report = ReplayReport {
        recording: path.display().to_string(),
        recorded_build: log.header.build.clone(),
        replay_build: drive_log::BUILD.to_string(),
        how_recorded: log.header.how.clone(),
        damage: log.damage.as_ref().map(ToString::to_string),
        notes: i.notes.clone(),
        config_changes: config_changes(i.recorded_cfg, cfg)?,
        recorded_config_against_current: match &i.current_cfg {
            Some(current) => config_changes(current, i.recorded_cfg)?
                .into_iter()
                .map(|c| CheckoutDiff {
                    key: c.key,
                    in_checkout: c.recorded,
                    in_recording: c.replayed,
                })
                .collect(),
            None => Vec::new(),
        },
        ticks_recorded: i.recorded.len(),
        ticks_replayed: now.len(),
        replay_wall_s: i.replay_s,
        faster_than_real_time: now.len() as f64 / cfg.rate_hz / i.replay_s.max(1e-9),
        first_tick: now.first().map(|r| r.tick),
        last_tick: now.last().map(|r| r.tick),
        commands_identical: commands.identical,
        commands,
        open_loop: OpenLoop {
            statement: OPEN_LOOP,
            tolerance_nm: o.tolerance_nm,
            ticks_beyond_tolerance: breaks.len(),
            first_tick_beyond_tolerance: breaks.first().copied(),
        },
        signals,
        figures,
    };
    std::fs::write(
        o.out.join("replay.json"),
        serde_json::to_string_pretty(&report)? + "\n",
    )?;
    Ok(report)
}

/// The scenario the drive ran (a simulated one), or a stand-in for a drive
/// on the chair (its figures that need ground truth are then empty).
fn scenario_of(
    out: &Path,
    header: &LogHeader,
    cfg: &ChairConfig,
    recorded: &[RecordedTick],
) -> Result<sim::scenario::Scenario> {
    if let Some(text) = &header.scenario_toml {
        let file = out.join("config/scenario.toml");
        std::fs::write(&file, text)?;
        let dir = ConfigDir(out.join("config"));
        let f = chair_config::read_scenario(&dir, &file.display().to_string())?;
        return Ok(sim::load::scenario_of(&f, &[])?);
    }
    let end = recorded.last().map_or(0.0, |r| r.tick as f64 / cfg.rate_hz);
    Ok(sim::scenario::Scenario {
        name: "replay".into(),
        description: "a drive recorded on the chair".into(),
        duration_s: end.max(cfg.period_s()),
        seed: 0,
        modes: vec![cfg.control.mode],
        road: sim::plant::RoadParams::grades(vec![[0.0, 0.0], [1.0, 0.0]]),
        user: sim::scenario::UserParams::None,
        evaluation: Default::default(),
        rig: None,
        faults: Vec::new(),
        wheel_radius_error_pct: 0.0,
        tip: None,
    })
}

/// The replay as a drive log itself: the recorded sensors and truth with
/// the new estimates, commands and telemetry (so a replay replays).
fn write_drive_log(
    out: &Path,
    log: &DriveLog,
    cfg: &ChairConfig,
    recorded: &[RecordedTick],
    replayed: &[ReplayedTick],
) -> Result<()> {
    let path = out.join("recording").with_extension(drive_log::EXTENSION);
    let f = std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let header = LogHeader {
        build: drive_log::BUILD.to_string(),
        chair_toml: toml::to_string(cfg)?,
        scenario_toml: log.header.scenario_toml.clone(),
        how: format!("replay of a drive ({})", log.header.how),
        started_unix_s: log.header.started_unix_s,
    };
    let mut w = LogWriter::create(std::io::BufWriter::new(f), &header)?;
    let by: std::collections::BTreeMap<u64, &RecordedTick> =
        recorded.iter().map(|r| (r.tick, r)).collect();
    for n in replayed {
        let r = by[&n.tick];
        if let Some(t) = r.truth {
            w.write(&Entry::Truth(t))?;
        }
        if let Some(s) = r.sensors {
            w.write(&Entry::Sensors(s))?;
        }
        w.write(&Entry::Estimate(n.estimate))?;
        w.write(&Entry::Command(n.command))?;
        w.write(&Entry::Control(n.control))?;
    }
    w.flush()?;
    Ok(())
}

/// Every key whose value differs between the two configurations.
fn config_changes(recorded: &ChairConfig, now: &ChairConfig) -> Result<Vec<ConfigChange>> {
    fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    flatten(&key, v, out);
                }
            }
            other => out.push((prefix.to_string(), other.to_string())),
        }
    }
    let (mut a, mut b) = (Vec::new(), Vec::new());
    flatten("", &toml::Value::try_from(recorded)?, &mut a);
    flatten("", &toml::Value::try_from(now)?, &mut b);
    let a: std::collections::BTreeMap<_, _> = a.into_iter().collect();
    let b: std::collections::BTreeMap<_, _> = b.into_iter().collect();
    let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    let none = "(none)".to_string();
    Ok(keys
        .into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| ConfigChange {
            key: k.clone(),
            recorded: a.get(k).unwrap_or(&none).clone(),
            replayed: b.get(k).unwrap_or(&none).clone(),
        })
        .collect())
}

fn table(r: &ReplayReport) -> String {
    use std::fmt::Write as _;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "replay of {} ({}, build {}), {} ticks (ticks {}-{}) in {:.3} s: {:.0}x real time",
        r.recording,
        r.how_recorded,
        r.recorded_build,
        r.ticks_replayed,
        r.first_tick.unwrap_or(0),
        r.last_tick.unwrap_or(0),
        r.replay_wall_s,
        r.faster_than_real_time
    );
    if let Some(d) = &r.damage {
        let _ = writeln!(t, "DAMAGED: replayed up to the damage: {d}");
    }
    for n in &r.notes {
        let _ = writeln!(t, "note: {n}");
    }
    if r.config_changes.is_empty() {
        let _ = writeln!(t, "configuration: as recorded");
    }
    for c in &r.config_changes {
        let _ = writeln!(
            t,
            "configuration: {} = {} (recorded {})",
            c.key, c.replayed, c.recorded
        );
    }
    for c in &r.recorded_config_against_current {
        let _ = writeln!(
            t,
            "recorded with {} = {} (this checkout's chair.toml: {})",
            c.key, c.in_recording, c.in_checkout
        );
    }
    let c = &r.commands;
    let _ = writeln!(
        t,
        "commands: {} over {} ticks (recorded {}, replayed {}){}",
        if c.identical {
            "identical, bit for bit"
        } else {
            "DIFFERENT"
        },
        c.compared_ticks,
        &c.recorded_sha256[..12],
        &c.replayed_sha256[..12],
        if c.not_recorded_ticks > 0 {
            format!(
                "; {} replayed ticks have no recorded command, not compared",
                c.not_recorded_ticks
            )
        } else {
            String::new()
        }
    );
    let _ = writeln!(
        t,
        "{:22} {:>10} {:>12} {:>12} {:>14}",
        "signal", "unit", "rms diff", "max diff", "first differs"
    );
    for s in &r.signals {
        let _ = writeln!(
            t,
            "{:22} {:>10} {:>12.3e} {:>12.3e} {:>14}",
            s.signal,
            s.unit,
            s.rms_diff,
            s.max_abs_diff,
            s.first_diverging_tick
                .map_or("-".to_string(), |k| format!("tick {k}"))
        );
    }
    let ol = &r.open_loop;
    let _ = writeln!(t, "{}", ol.statement);
    match ol.first_tick_beyond_tolerance {
        Some(k) => {
            let _ = writeln!(
                t,
                "{} ticks with a command more than {} N m from the recorded one, the first at tick {k}",
                ol.ticks_beyond_tolerance, ol.tolerance_nm
            );
        }
        None => {
            let _ = writeln!(
                t,
                "no command further than {} N m from the recorded one",
                ol.tolerance_nm
            );
        }
    }
    t
}
