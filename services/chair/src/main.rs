//! `chair`: the lab's launcher. Runs a scenario in one process (`chair sim`)
//! or on the process set (`chair run`), evaluates it and writes the run folder
//! (`summary.json`, `ticks.csv`, the resolved configuration, the recording).
//! Also: the fault matrix, the virtual trial, replay, fault injection into a
//! running set, the paper's figures. On the chair, `chair-supervisor` (not
//! this) starts and supervises the set.

mod bus_load;
mod columnar;
mod doc;
mod eds;
mod fault_cmd;
mod fleet;
mod guard;
mod matrix;
mod output;
mod pushrim;
mod recorder;
mod recording;
mod replay;
mod replay_set;
mod report;
mod resolved;
mod run;
mod run_folder;
mod schema;
mod shard;
mod timing;
mod trial;
mod whole;

use anyhow::{Context, Result};
use chair_config::{ConfigDir, Override};
use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "chair",
    version,
    about = "Slope-aware power-assisted wheelchair: simulate, run the process set, evaluate",
    after_help = "Examples:\n  chair sim paper-estimation --out runs/est\n  chair sim uphill-effort --set control.k_p=120 --set scenario.seed=7\n  chair scenarios\n  chair check --set estimator.mode=two-sensor"
)]
struct Cli {
    /// Folder with chair.toml and scenarios/ [default: $CHAIR_CONFIG_DIR, ./config, or the repository's config/]
    #[arg(long, global = true, value_name = "DIR")]
    config: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

/// What `sim` and `run` share.
#[derive(clap::Args)]
struct ScenarioArgs {
    /// Scenario name (in config/scenarios/) or path to a scenario .toml
    #[arg(default_value = "hands-free-hold")]
    scenario: String,
    /// Where summary.json and ticks.csv go
    #[arg(long, value_name = "DIR", default_value = "runs/latest")]
    out: PathBuf,
    /// Override a configuration key, e.g. control.k_p=120 or scenario.seed=7 (repeatable)
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
    set: Vec<Override>,
    /// Print the summary as JSON instead of a table
    #[arg(long)]
    json: bool,
}

/// What `chair trial` does besides running a trial.
#[derive(Subcommand)]
enum TrialAction {
    /// Gather the shards in DIR (every shard-K-of-N of one trial) into the
    /// trial.csv, trial.json and trial.png an unsharded run writes
    Merge {
        /// The folder the shards wrote into (their --out)
        dir: PathBuf,
        #[command(flatten)]
        files: TrialFiles,
    },
}

#[derive(Subcommand)]
enum ReplayAction {
    /// Gather a fleet replay's shards in DIR (every fleet-shard-K-of-N) into
    /// the fleet.csv and fleet.json an unsharded replay writes
    Merge {
        /// The folder the shards wrote into (their --out)
        dir: PathBuf,
    },
}

/// Where a trial's table and figure go besides its folder.
#[derive(clap::Args)]
struct TrialFiles {
    /// Also write the table into this markdown file between its marks
    /// (docs/USERS.md), with the command, date, commit and machine
    #[arg(long, value_name = "FILE")]
    doc: Option<PathBuf>,
    /// TrueType font for trial.png's text
    #[arg(
        long,
        default_value = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"
    )]
    font: PathBuf,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario in one process (plant, sensors, estimator, controller) and evaluate it.
    Sim(ScenarioArgs),
    /// Run a scenario on the process set (io, estimator, controller, plant as
    /// separate processes over iceoryx2 and CAN) and evaluate it like `sim`.
    Run {
        #[command(flatten)]
        args: ScenarioArgs,
        /// SYNC on absolute deadlines (real time) instead of lockstep
        #[arg(long)]
        realtime: bool,
        /// Do not start the logger (no recording), for example to measure its cost
        #[arg(long)]
        no_record: bool,
        /// Also serve live telemetry (chair-viewer) and open the stock Rerun viewer on it
        #[arg(long)]
        view: bool,
        /// Each of io, plant, estimator and controller writes its cycles'
        /// event instants (cycles-SERVICE-MODE.csv) and CPU, memory and
        /// context switches (.proc.json) into --out (chair-bench chain)
        #[arg(long)]
        cycle_logs: bool,
        /// The chair's devices are on the bus already (real ones, or
        /// python-canopen's on vcan with can.transport="socketcan"): start no
        /// plant; with no ground truth, write each mode's ticks and what the
        /// chair did (its command stream) instead of an evaluation
        #[arg(long, conflicts_with = "view")]
        external_devices: bool,
    },
    /// Validate chair.toml (and a scenario, if given) with overrides, and report.
    Check {
        /// A scenario (name or file) whose `[set]` is applied too
        scenario: Option<String>,
        /// Set a chair.toml key (repeatable), as `chair sim --set` does
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
        set: Vec<Override>,
        /// Print the configuration the chair would run with (every base,
        /// scenario `[set]` and `--set` applied) as TOML, instead of the report
        #[arg(long)]
        resolved: bool,
        /// Print the range each number of chair.toml must lie within (a
        /// markdown table, as docs/INPUTS.md shows it), instead of the report
        #[arg(long, conflicts_with_all = ["resolved", "scenario", "set"])]
        ranges: bool,
    },
    /// List the scenarios with their descriptions.
    Scenarios,
    /// A virtual trial: runs sampled from a population of users, chairs and
    /// roads (config/trials/), each in one process, on every core; writes
    /// trial.csv, trial.json and the worst runs' commands. `chair trial
    /// merge DIR` gathers the shards of `--shard` runs.
    #[command(args_conflicts_with_subcommands = true)]
    Trial {
        #[command(subcommand)]
        action: Option<TrialAction>,
        /// The trial file, e.g. config/trials/population.toml
        #[arg(required = true)]
        file: Option<PathBuf>,
        /// Run only shard K of N (0-based) of the runs, into
        /// shard-K-of-N.csv/.json; with N alone, K from JOB_COMPLETION_INDEX
        /// (Kubernetes) or SLURM_ARRAY_TASK_ID (Slurm)
        #[arg(long, value_name = "K/N", conflicts_with_all = ["run", "doc"])]
        shard: Option<String>,
        /// Where trial.csv and trial.json go (or, with --run, the run's folder)
        #[arg(long, value_name = "DIR", default_value = "runs/trial")]
        out: PathBuf,
        /// Only this many runs (the first N of the trial's)
        #[arg(long)]
        runs: Option<usize>,
        /// Re-run run N of the trial alone and write its run folder (with
        /// the --runs the trial ran with, when past the file's own)
        #[arg(long, value_name = "N")]
        run: Option<usize>,
        /// Override a key of chair.toml for every run, e.g. control.law=gradient (repeatable)
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
        set: Vec<Override>,
        #[command(flatten)]
        files: TrialFiles,
    },
    /// Run every applicable fault on each base scenario at seeded times
    /// (lockstep process set) and report the invariants; fails if any broke.
    FaultMatrix {
        /// Where each run's outputs and matrix.json go
        #[arg(long, value_name = "DIR", default_value = "runs/fault-matrix")]
        out: PathBuf,
        /// Injection times per fault and base scenario
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=20))]
        times: u64,
        /// Only faults or bases whose name contains this, e.g. "controller kill"
        #[arg(long)]
        only: Option<String>,
        /// Also write the table into this markdown file between its marks
        /// (docs/FAULTS.md), with the date, commit and machine
        #[arg(long, value_name = "FILE")]
        doc: Option<PathBuf>,
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
        set: Vec<Override>,
    },
    /// Re-run a recorded drive's sensor samples through this build's estimator
    /// and controller (open loop) and compare with what was recorded. Given a
    /// folder of drive logs (a fleet's), replays every one and writes one
    /// summary (fleet.csv, fleet.json); `chair replay merge DIR` gathers the
    /// shards of `--shard` runs.
    #[command(args_conflicts_with_subcommands = true)]
    Replay {
        #[command(subcommand)]
        action: Option<ReplayAction>,
        /// A drive log (.drive), the .rrd it sits beside, a run folder, or a
        /// folder of drive logs (searched below it)
        #[arg(required = true)]
        recording: Option<PathBuf>,
        /// Where the replay's run folder and replay.json go (a fleet's:
        /// fleet.csv, fleet.json, and each drive's folder under drives/)
        #[arg(long, value_name = "DIR", default_value = "runs/replay")]
        out: PathBuf,
        /// A fleet only: replay shard K of N (0-based) of its sorted drive
        /// logs, into fleet-shard-K-of-N.csv/.json; with N alone, K from
        /// JOB_COMPLETION_INDEX (Kubernetes) or SLURM_ARRAY_TASK_ID (Slurm)
        #[arg(long, value_name = "K/N", conflicts_with = "process_set")]
        shard: Option<String>,
        /// Override a key of the recorded configuration, e.g. estimator.mode=kalman (repeatable)
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
        set: Vec<Override>,
        /// Through the real services over iceoryx2 (lockstep) instead of in one process
        #[arg(long)]
        process_set: bool,
        /// A new command further than this from the recorded one (N m, either
        /// wheel) is where the recorded future stops being what it would have seen
        #[arg(long, default_value_t = 0.5)]
        tolerance_nm: f64,
        /// TrueType font for the overlay figures' text
        #[arg(
            long,
            default_value = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"
        )]
        font: PathBuf,
    },
    /// The paper's figures (PNG) from a run's ticks.csv and summary.json, into the run's folder.
    Report {
        /// A folder written by `chair sim` or `chair run`
        run_dir: PathBuf,
        /// TrueType font for the figures' text
        #[arg(
            long,
            default_value = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"
        )]
        font: PathBuf,
    },
    /// Real people's push-rim recordings (SmartWheel CSV) beside simulated
    /// runs: pushes, the person's own chair identified, a recording as a profile.
    #[command(subcommand)]
    Pushrim(pushrim::PushrimCommand),
    /// The CANopen bus's cyclic load (config/canopen/bus.toml and its EDS
    /// files): each frame's worst-case bits and rate, the share of 250 and
    /// 500 kbit/s at the control rate
    BusLoad {
        /// Also write the table into this markdown file between its marks (docs/CANOPEN.md)
        #[arg(long, value_name = "FILE")]
        doc: Option<PathBuf>,
    },
    /// Read device files (EDS or DCF, CiA 306) as the master boots them:
    /// per file its identity, its number of objects and each PDO (COB-ID,
    /// valid, RTR, transmission type, mapped objects and bits), or the error
    /// naming file, object and reason; non-zero exit if a file cannot be read
    Eds {
        #[arg(required = true, value_name = "FILE")]
        files: Vec<PathBuf>,
        /// The node id `$NODEID` stands for
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=127))]
        node: u8,
    },
    /// The columns of ticks.parquet and trial.parquet (name, Arrow type, unit)
    Schema {
        /// Also write them into this markdown file between its marks (docs/DATA.md)
        #[arg(long, value_name = "FILE")]
        doc: Option<PathBuf>,
    },
    /// Inject a fault into a running set (refused unless faults.enabled = true).
    Fault {
        /// io, estimator, controller, logger, viewer (kill, stall); torque-left,
        /// torque-right, encoder-left, encoder-right, incl1, incl2, bus (the rest)
        target: String,
        /// kill, stall, can-drop, can-corrupt, can-delay, can-babble,
        /// sensor-stuck, sensor-bias, noise-burst, torque-stuck, incl-disconnect
        kind: String,
        /// How long it lasts (all kinds but kill)
        #[arg(long, default_value_t = 1.0)]
        duration_s: f64,
        /// Bias (deg or N m), noise (deg or N m), stuck torque (N m) or babbling frames per cycle
        #[arg(long, default_value_t = 0.0)]
        magnitude: f64,
        /// The running set's prefix (`chair` on the chair; `chair-run-PID-MODE` for `chair run`)
        #[arg(long, default_value = "chair")]
        prefix: String,
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
        set: Vec<Override>,
    },
}

fn print_summary(summary: &sim::metrics::Summary, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(summary)?);
    } else {
        print!("{}", output::table(summary));
    }
    Ok(())
}

fn parse_override(s: &str) -> Result<Override, String> {
    s.parse()
        .map_err(|e: chair_config::ConfigError| e.to_string())
}

fn config_dir(flag: Option<PathBuf>) -> ConfigDir {
    if let Some(dir) = flag.or_else(|| std::env::var_os("CHAIR_CONFIG_DIR").map(PathBuf::from)) {
        return ConfigDir(dir);
    }
    let local = PathBuf::from("config");
    if local.join("chair.toml").exists() {
        return ConfigDir(local);
    }
    ConfigDir(PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config"
    )))
}

fn main() -> std::process::ExitCode {
    service::log::init("chair", "info");
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    let dir = config_dir(cli.config);
    match cli.command {
        Command::Sim(a) => {
            guard::out_apart_from(&a.out, &[("the configuration folder", &dir.0)])?;
            let rc = sim::load::load_run(&dir, &a.scenario, &a.set)?;
            guard::out_apart_from(&a.out, &[("the scenario", &rc.scenario_path)])?;
            let summary = run_folder::write(&a.out, |out| {
                output::simulate(&rc, &dir.0, out)
                    .with_context(|| format!("scenario {}", rc.scenario.name))
            })?;
            print_summary(&summary, a.json)?;
            output::finite(&summary)
        }
        Command::Run {
            args: a,
            realtime,
            no_record,
            view,
            cycle_logs,
            external_devices,
        } => {
            guard::out_apart_from(&a.out, &[("the configuration folder", &dir.0)])?;
            let stop = run::prepare(&dir)?;
            let config_dir = std::fs::canonicalize(&dir.0)?;
            let rc = sim::load::load_run(&dir, &a.scenario, &a.set)?;
            guard::out_apart_from(&a.out, &[("the scenario", &rc.scenario_path)])?;
            // io boots this bus: a device file it cannot read is told here,
            // by the file the user gave, not as io's restarts running out.
            if let Some(note) = check_bus(&dir, &rc.chair)? {
                tracing::info!("{note}");
            }
            // Written into the folder `run_folder::write` gives.
            let opts = run::RunOptions {
                config_dir: &config_dir,
                realtime,
                record: !no_record,
                view,
                out: &a.out,
                stop,
                cycle_logs,
                replay: None,
                services_log: false,
                external_devices,
            };
            if external_devices {
                let summary = run_folder::write(&a.out, |out| {
                    run::run_against_devices(&rc, &run::RunOptions { out, ..opts })
                })?;
                println!("{}", serde_json::to_string_pretty(&summary)?);
                return Ok(());
            }
            let summary = run_folder::write(&a.out, |out| {
                run::run_scenario(&rc, &run::RunOptions { out, ..opts })
            })?;
            print_summary(&summary, a.json)?;
            output::finite(&summary)
        }
        Command::Check { ranges: true, .. } => {
            print!("{}", chair_config::validate::ranges_markdown());
            Ok(())
        }
        Command::Check {
            scenario,
            set,
            resolved,
            ranges: false,
        } => check(&dir, scenario.as_deref(), &set, resolved),
        Command::FaultMatrix {
            out,
            times,
            only,
            doc,
            set,
        } => {
            let stop = run::prepare(&dir)?;
            guard::out_apart_from(&out, &[("the configuration folder", &dir.0)])?;
            // Broken invariants are results: the folder is kept.
            let (table, all_held) = run_folder::write(&out, |out| {
                matrix::run_matrix(&matrix::MatrixOptions {
                    dir: &dir,
                    overrides: &set,
                    out,
                    times: times as usize,
                    only: only.as_deref(),
                    stop,
                })
            })?;
            print!("{table}");
            if let Some(doc) = &doc {
                matrix::write_doc(doc, &table)?;
            }
            if !all_held {
                anyhow::bail!(
                    "invariants broke; see {}",
                    out.join("matrix.json").display()
                );
            }
            Ok(())
        }
        Command::Replay {
            action: Some(ReplayAction::Merge { dir: shards }),
            ..
        } => fleet::merge(&shards),
        Command::Replay {
            action: None,
            recording,
            out,
            shard,
            set,
            process_set,
            tolerance_nm,
            font,
        } => {
            if !(tolerance_nm >= 0.0 && tolerance_nm.is_finite()) {
                anyhow::bail!("--tolerance-nm must be a finite number >= 0, not {tolerance_nm}");
            }
            let recording = recording.context("chair replay: give a drive log, or `merge DIR`")?;
            let shard = shard
                .map(|text| shard::Shard::parse(&text, &|v| std::env::var(v).ok()))
                .transpose()?;
            if fleet::is_fleet(&recording) {
                if process_set {
                    anyhow::bail!(
                        "--process-set replays one drive; {} is a folder of drive logs",
                        recording.display()
                    );
                }
                return fleet::run(
                    &dir,
                    &fleet::FleetOptions {
                        fleet: &recording,
                        out: &out,
                        set: &set,
                        tolerance_nm,
                        font: &font,
                        shard,
                    },
                );
            }
            if shard.is_some() {
                anyhow::bail!(
                    "--shard shares a fleet's drive logs out; {} is one drive",
                    recording.display()
                );
            }
            guard::out_apart_from(
                &out,
                &[
                    ("the recording", &recording),
                    ("the configuration folder", &dir.0),
                ],
            )?;
            run_folder::write(&out, |out| {
                replay::run(
                    &dir,
                    &replay::ReplayOptions {
                        recording: &recording,
                        out,
                        set: &set,
                        process_set,
                        tolerance_nm,
                        font: &font,
                        figures: true,
                    },
                )
            })
        }
        Command::Report { run_dir, font } => {
            // True parameter values for Fig. 9 come from the configuration.
            let cfg = chair_config::load_chair(&dir.chair_file(), &[])?;
            for f in report::report(&run_dir, &cfg, &font)? {
                println!("{}", f.display());
            }
            Ok(())
        }
        Command::Fault {
            target,
            kind,
            duration_s,
            magnitude,
            prefix,
            set,
        } => {
            let cfg = chair_config::load_chair(&dir.chair_file(), &set)?;
            fault_cmd::inject_fault(&dir, &cfg, &prefix, &target, &kind, duration_s, magnitude)
        }
        Command::Trial {
            file,
            out,
            runs,
            run,
            set,
            files: TrialFiles { doc, font },
            action,
            shard,
        } => match (action, file) {
            (
                Some(TrialAction::Merge {
                    dir: shards,
                    files: TrialFiles { doc, font },
                }),
                _,
            ) => trial::merge(&shards, doc.as_deref(), &font),
            (None, Some(file)) => match (run, shard) {
                _ if let Err(e) = guard::out_apart_from(
                    &out,
                    &[
                        ("the configuration folder", &dir.0),
                        ("the trial file", &file),
                    ],
                ) =>
                {
                    Err(e)
                }
                (Some(index), _) => run_folder::write(&out, |out| {
                    trial::run_alone(&dir, &file, index, runs, &set, out)
                }),
                (None, shard) => {
                    let share = match shard {
                        Some(text) => trial::Share::Shard(shard::Shard::parse(&text, &|v| {
                            std::env::var(v).ok()
                        })?),
                        None => trial::Share::All,
                    };
                    trial::run(&dir, &file, &out, runs, &set, doc.as_deref(), &font, share)
                }
            },
            (None, None) => anyhow::bail!("chair trial: give a trial file, or `merge DIR`"),
        },
        Command::Pushrim(cmd) => {
            let cfg = chair_config::load_chair(&dir.chair_file(), &[])?;
            pushrim::run(cmd, &cfg)
        }
        Command::BusLoad { doc } => {
            let cfg = chair_config::load_chair(&dir.chair_file(), &[])?;
            let table = bus_load::table(&dir.0.join(&cfg.can.bus), 1.0 / cfg.period_s())?;
            print!("{table}");
            if let Some(doc) = doc {
                doc::write_between_marks(&doc, "bus-load", "`chair bus-load`", &table)?;
            }
            Ok(())
        }
        Command::Eds { files, node } => eds::run(&files, node),
        Command::Schema { doc } => {
            let tables = schema::schema_doc()?;
            print!("{tables}");
            if let Some(doc) = doc {
                doc::write_between_marks(&doc, "schema", "`chair schema`", &tables)?;
            }
            Ok(())
        }
        Command::Scenarios => {
            for name in dir.scenario_names() {
                match sim::load::load_scenario(&dir, &name) {
                    Ok(s) => println!("{name:28} {}", s.scenario.description),
                    Err(e) => println!("{name:28} (invalid: {e})"),
                }
            }
            Ok(())
        }
    }
}

/// The bus io boots, loaded and fitted to the chair as io does it (every
/// device file read, the PDOs the chair uses found and scaled); a note
/// where the drives' files say they cannot carry the chair's torque.
fn check_bus(
    dir: &chair_config::ConfigDir,
    cfg: &chair_config::ChairConfig,
) -> anyhow::Result<Option<String>> {
    let path = dir.0.join(&cfg.can.bus);
    let bus = canopen::bus::Bus::load(&path).map_err(|e| anyhow::anyhow!(e))?;
    let codec =
        can::Codec::before_boot(&bus, &cfg.can, cfg.rate_hz, cfg.safety.motor_torque_max_nm)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(codec.fits().err().map(|e| {
        format!(
            "{}: by the devices' files, {e}; io reads the drives' own scale at boot and stops there if they agree with their files",
            path.display()
        )
    }))
}

/// `chair check`: the configuration (with a scenario's `[set]`, if given)
/// loaded and its bus checked, then reported, or printed resolved.
fn check(dir: &ConfigDir, scenario: Option<&str>, set: &[Override], resolved: bool) -> Result<()> {
    let (chair, what) = match scenario {
        Some(s) => {
            let rc = sim::load::load_run(dir, s, set)?;
            let what = format!(
                "{} with {} ({} control mode(s), estimator {})",
                rc.scenario_path.display(),
                dir.chair_file().display(),
                rc.scenario.modes.len(),
                rc.chair.estimator.mode.name()
            );
            (rc.chair, what)
        }
        None => {
            let c = chair_config::load_chair(&dir.chair_file(), set)?;
            let what = format!(
                "{} ({} Hz, estimator {}, control {})",
                dir.chair_file().display(),
                c.rate_hz,
                c.estimator.mode.name(),
                c.control.mode.name()
            );
            (c, what)
        }
    };
    let note = check_bus(dir, &chair)?;
    if resolved {
        print!(
            "{}",
            toml::to_string(&chair).context("the configuration as TOML")?
        );
        return Ok(());
    }
    if let Some(note) = note {
        println!("note: {note}");
    }
    println!("ok: {what}");
    Ok(())
}
