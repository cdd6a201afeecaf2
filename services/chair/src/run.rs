//! `chair run`: the process set. Starts plant, estimator and controller, waits
//! until each reports ready, starts io (the clock master), records every
//! topic of every tick, stops everything, and evaluates the run exactly as
//! `chair sim` does. No child outlives the launcher (each dies with it by
//! `PR_SET_PDEATHSIG`), and what dead processes leave in iceoryx2 is cleaned
//! before a run starts.

use anyhow::{Context, Result, bail};
use bus::{Bus, BusConfig};
use chair_config::{Override, RunConfig};
use model::metrics::{LatencyUs, TimingSummary};
use model::params::ControlModeParam;
use model::sim::{SimRun, TickRecord, ticks_of};
use msgs::{ControllerTelemetry, Estimate, MotorCommand, PlantTruth, SensorSample};
use service::recorder::{Sample, TopicRecorder};
use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

pub struct RunOptions<'a> {
    pub config_dir: &'a Path,
    pub overrides: &'a [Override],
    pub realtime: bool,
    /// Start the logger and write a recording.
    pub record: bool,
    /// Start the viewer service (live telemetry over gRPC).
    pub view: bool,
    pub out: &'a Path,
    pub stop: Arc<AtomicBool>,
}

/// One started service process.
struct Proc {
    name: &'static str,
    child: Child,
}

fn bin_dir() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the chair executable")?;
    Ok(exe
        .parent()
        .context("executable has no folder")?
        .to_path_buf())
}

fn spawn(name: &'static str, args: &[String]) -> Result<Proc> {
    let path = bin_dir()?.join(format!("chair-{name}"));
    if !path.exists() {
        bail!(
            "{} not found next to chair: build every binary (cargo build --workspace)",
            path.display()
        );
    }
    let mut cmd = Command::new(&path);
    cmd.args(args);
    // SAFETY: prctl is async-signal-safe; it only sets this child's death signal.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let child = cmd
        .spawn()
        .with_context(|| format!("starting {}", path.display()))?;
    tracing::debug!(service = name, pid = child.id(), "started");
    Ok(Proc { name, child })
}

fn signal(p: &Proc, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(p.child.id() as libc::pid_t, sig) };
}

/// SIGTERM everyone, wait, SIGKILL whoever is left; reap all.
fn stop_all(procs: &mut Vec<Proc>) {
    // Every sample is in the logger's buffers by now; it drains them on SIGTERM.
    for p in procs.iter() {
        signal(p, libc::SIGTERM);
    }
    let deadline = Instant::now() + Duration::from_secs(3);
    while Instant::now() < deadline
        && procs
            .iter_mut()
            .any(|p| matches!(p.child.try_wait(), Ok(None)))
    {
        std::thread::sleep(Duration::from_millis(10));
    }
    for p in procs.iter_mut() {
        if matches!(p.child.try_wait(), Ok(None)) {
            tracing::warn!(service = p.name, "did not stop on SIGTERM; killing it");
            let _ = p.child.kill();
        }
        let _ = p.child.wait();
    }
    procs.clear();
}

/// Everything recorded of one tick.
#[derive(Default)]
struct Partial {
    truth: Option<PlantTruth>,
    sensors: Option<SensorSample>,
    estimate: Option<Estimate>,
    command: Option<MotorCommand>,
    control: Option<ControllerTelemetry>,
}

struct Recorder {
    topics: TopicRecorder,
    ticks: BTreeMap<u64, Partial>,
    ready: [bool; 8],
}

impl Recorder {
    fn new(bus: &Bus) -> Result<Self> {
        Ok(Self {
            topics: TopicRecorder::new(bus)?,
            ticks: BTreeMap::new(),
            ready: [false; 8],
        })
    }

    /// Sleep a recorder's period, then take everything.
    fn wait_and_drain(&mut self, timeout: Duration) -> Result<()> {
        self.topics.wait(timeout);
        let (ticks, ready) = (&mut self.ticks, &mut self.ready);
        self.topics.drain(&mut |s| match s {
            Sample::Truth(v) => ticks.entry(v.header.tick).or_default().truth = Some(v),
            Sample::Sensors(v) => ticks.entry(v.header.tick).or_default().sensors = Some(v),
            Sample::Estimate(v) => ticks.entry(v.header.tick).or_default().estimate = Some(v),
            Sample::Command(v) => ticks.entry(v.header.tick).or_default().command = Some(v),
            Sample::Control(v) => ticks.entry(v.header.tick).or_default().control = Some(v),
            Sample::Timing(_) => {}
            Sample::Health(h) => {
                if h.state == service::state::READY {
                    ready[usize::from(h.service).min(7)] = true;
                }
            }
        })
    }

    fn complete_up_to(&self, n: u64) -> bool {
        (0..n).all(|t| {
            self.ticks.get(&t).is_some_and(|p| {
                p.truth.is_some()
                    && p.sensors.is_some()
                    && p.estimate.is_some()
                    && p.command.is_some()
                    && p.control.is_some()
            })
        })
    }

    fn records(&self, n: u64, rate_hz: f64) -> Result<Vec<TickRecord>> {
        (0..n)
            .map(|t| {
                let p = self
                    .ticks
                    .get(&t)
                    .with_context(|| format!("tick {t}: nothing recorded"))?;
                let missing = |what: &str| format!("tick {t}: no {what} sample recorded");
                Ok(TickRecord::new(
                    t as f64 / rate_hz,
                    p.truth.as_ref().with_context(|| missing("truth"))?,
                    p.sensors.as_ref().with_context(|| missing("sensors"))?,
                    p.estimate.as_ref().with_context(|| missing("estimate"))?,
                    p.command.as_ref().with_context(|| missing("command"))?,
                    p.control.as_ref().with_context(|| missing("control"))?,
                ))
            })
            .collect()
    }
}

/// Timing of a run, from io's report.
fn timing_from_report(path: &Path, simulated_s: f64) -> Result<TimingSummary> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text)?;
    let f = |p: &str| {
        v.pointer(p)
            .and_then(serde_json::Value::as_f64)
            .unwrap_or(f64::NAN)
    };
    let u = |p: &str| {
        v.pointer(p)
            .and_then(serde_json::Value::as_u64)
            .unwrap_or(0)
    };
    let wall_s = f("/wall_s");
    let can = v.pointer("/can_errors").and_then(|c| c.as_object());
    Ok(TimingSummary {
        realtime: v
            .pointer("/realtime")
            .and_then(serde_json::Value::as_bool)
            .unwrap_or(false),
        deadline_misses: u("/deadline_misses"),
        latency_us: LatencyUs {
            p50: f("/latency_us/p50"),
            p99: f("/latency_us/p99"),
            p999: f("/latency_us/p999"),
            max: f("/latency_us/max"),
        },
        missing_commands: u("/missing_commands"),
        incomplete_cycles: u("/incomplete_cycles"),
        can_errors: can.map_or(0, |m| {
            m.values().filter_map(serde_json::Value::as_u64).sum()
        }),
        speedup: simulated_s / wall_s,
        wall_s,
    })
}

/// Before any run: termination signals set the returned flag, iceoryx2 uses
/// the shipped config, and what dead processes left is cleaned.
pub fn prepare(dir: &chair_config::ConfigDir) -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))?;
    }
    let iox = dir.0.join("iceoryx2.toml");
    if iox.exists() {
        bus::use_iceoryx2_config(&iox)?;
    }
    let dead = bus::cleanup_dead_nodes();
    if dead > 0 {
        tracing::info!(dead, "cleaned up iceoryx2 resources of dead processes");
    }
    Ok(stop)
}

/// Open the stock Rerun viewer on the live telemetry, if it is installed.
fn open_stock_viewer(rc: &RunConfig) {
    let v = &rc.chair.viewer;
    let url = format!("rerun+http://{}:{}/proxy", v.address, v.port);
    match Command::new("rerun").arg("--connect").arg(&url).spawn() {
        Ok(_) => tracing::info!(%url, "stock Rerun viewer started"),
        Err(e) => tracing::warn!(
            %url,
            error = %e,
            "the stock viewer is not installed (pip install rerun-sdk==0.36.3); connect one with rerun --connect"
        ),
    }
}

/// Every mode of the scenario through the process set, then the same outputs as `chair sim`.
pub fn run_scenario(rc: &RunConfig, opts: &RunOptions) -> Result<model::metrics::Summary> {
    std::fs::create_dir_all(opts.out)?;
    if opts.view {
        open_stock_viewer(rc);
    }
    let mut runs = Vec::new();
    let mut timing = None;
    let mut lost = None;
    for (i, mode) in rc.scenario.modes.iter().enumerate() {
        let o = run_mode(rc, *mode, opts)
            .with_context(|| format!("scenario {}, mode {}", rc.scenario.name, mode.name()))?;
        if i == 0 {
            timing = Some(o.timing);
            lost = o.recording_lost_at;
        }
        runs.push(o.run);
    }
    let mut summary = crate::output::write_outputs(rc, opts.out, &runs, timing)?;
    if opts.record {
        summary.recording = Some(recording_name(rc, rc.scenario.modes[0]));
        summary.recording_incomplete_from_tick = lost;
        crate::output::write_summary(opts.out, &summary)?;
    }
    Ok(summary)
}

/// Run one control mode of the scenario through the process set.
pub fn run_mode(rc: &RunConfig, mode: ControlModeParam, opts: &RunOptions) -> Result<ModeOutcome> {
    let prefix = format!("chair-run-{}-{}", std::process::id(), mode.name());
    let bus_cfg = BusConfig {
        prefix: prefix.clone(),
        lockstep: !opts.realtime,
    };
    let bus = Bus::open(&format!("{prefix}/chair"), &bus_cfg)?;
    let mut rec = Recorder::new(&bus)?;
    let ticks = ticks_of(&rc.chair, &rc.scenario);

    let mut args: Vec<String> = vec![
        "--config".into(),
        opts.config_dir.display().to_string(),
        "--scenario".into(),
        rc.scenario_path.display().to_string(),
        "--prefix".into(),
        prefix.clone(),
    ];
    if opts.realtime {
        args.push("--realtime".into());
    }
    for o in opts.overrides {
        args.push("--set".into());
        args.push(format!("{}={}", o.key, o.value));
    }
    args.push("--set".into());
    args.push(format!("control.mode=\"{}\"", mode.name()));

    let mut procs = Vec::new();
    let mut logger_lost_at = None;
    let result = (|| -> Result<(SimRun, TimingSummary)> {
        for name in ["plant", "estimator", "controller"] {
            procs.push(spawn(name, &args)?);
        }
        let mut need = vec![
            service::ServiceId::Plant,
            service::ServiceId::Estimator,
            service::ServiceId::Controller,
        ];
        if opts.view {
            procs.push(spawn("viewer", &args)?);
            need.push(service::ServiceId::Viewer);
        }
        if opts.record {
            let mut logger_args = args.clone();
            let file = opts.out.join(recording_name(rc, mode));
            logger_args.extend(["--recording".into(), file.display().to_string()]);
            procs.push(spawn("logger", &logger_args)?);
            need.push(service::ServiceId::Logger);
        }
        let ready_by = Instant::now() + Duration::from_secs(30);
        while !need.iter().all(|s| rec.ready[*s as usize]) {
            check_children(&mut procs, &opts.stop, 0, &mut logger_lost_at)?;
            if Instant::now() > ready_by {
                bail!("services not ready within 30 s");
            }
            rec.wait_and_drain(Duration::from_millis(50))?;
        }
        tracing::info!(mode = mode.name(), ticks, "services ready; starting io");
        let report = opts.out.join(format!("io-{}.json", mode.name()));
        let mut io_args = args.clone();
        io_args.extend([
            "--ticks".into(),
            ticks.to_string(),
            "--report".into(),
            report.display().to_string(),
        ]);
        procs.push(spawn("io", &io_args)?);
        loop {
            rec.wait_and_drain(Duration::from_millis(50))?;
            if opts.stop.load(Ordering::Relaxed) {
                bail!("interrupted");
            }
            let io = procs
                .iter_mut()
                .find(|p| p.name == "io")
                .context("io is gone")?;
            if let Some(status) = io.child.try_wait()? {
                if !status.success() {
                    bail!("chair-io failed ({status})");
                }
                break;
            }
            let now = rec.ticks.keys().next_back().copied().unwrap_or(0);
            check_children(&mut procs, &opts.stop, now, &mut logger_lost_at)?;
        }
        // io is done: collect what is still in flight.
        let settle_by = Instant::now() + Duration::from_secs(5);
        while !rec.complete_up_to(ticks) && Instant::now() < settle_by {
            rec.wait_and_drain(Duration::from_millis(20))?;
        }
        let records = rec.records(ticks, rc.chair.rate_hz)?;
        let timing = timing_from_report(&report, ticks as f64 / rc.chair.rate_hz)?;
        Ok((SimRun::from_records(mode, records), timing))
    })();
    stop_all(&mut procs);
    drop(rec);
    drop(bus);
    let dead = bus::cleanup_dead_nodes();
    if dead > 0 {
        tracing::debug!(dead, "removed resources of dead nodes");
    }
    let (run, timing) = result?;
    Ok(ModeOutcome {
        run,
        timing,
        recording_lost_at: logger_lost_at,
    })
}

/// One mode's run through the process set.
pub struct ModeOutcome {
    pub run: SimRun,
    pub timing: TimingSummary,
    /// The tick at which the logger died, if it did: the recording stops there.
    pub recording_lost_at: Option<u64>,
}

/// The recording of a mode's run: `recording.rrd` for the primary mode,
/// `recording-MODE.rrd` for the others (like `ticks.csv`).
pub fn recording_name(rc: &RunConfig, mode: ControlModeParam) -> String {
    if rc.scenario.modes.first() == Some(&mode) {
        "recording.rrd".into()
    } else {
        format!("recording-{}.rrd", mode.name())
    }
}

/// Fail fast when a control-path service died or the user asked to stop. The
/// logger is not on the control path: when it dies the run carries on, and the
/// tick it was lost at is noted in `logger_lost_at`.
fn check_children(
    procs: &mut Vec<Proc>,
    stop: &AtomicBool,
    now_tick: u64,
    logger_lost_at: &mut Option<u64>,
) -> Result<()> {
    if stop.load(Ordering::Relaxed) {
        bail!("interrupted");
    }
    let mut i = 0;
    while i < procs.len() {
        let p = &mut procs[i];
        if let Some(status) = p.child.try_wait()? {
            if p.name == "logger" {
                tracing::warn!(tick = now_tick, %status, "the logger died; the run carries on without a complete recording");
                logger_lost_at.get_or_insert(now_tick);
                procs.remove(i);
                // Its subscriptions would hold lockstep publishers back forever: remove them.
                bus::cleanup_dead_nodes();
                continue;
            }
            if p.name != "io" || !status.success() {
                bail!("chair-{} exited unexpectedly ({status})", p.name);
            }
        }
        i += 1;
    }
    Ok(())
}

/// On the chair: estimator, controller and io on the real CAN bus, in real
/// time, until SIGTERM; no plant, no evaluation. A service that exits ends the
/// run with an error, so systemd restarts the whole set.
pub fn run_hardware(config_dir: &Path, overrides: &[Override], stop: &AtomicBool) -> Result<()> {
    let prefix = "chair";
    let mut args: Vec<String> = vec![
        "--config".into(),
        config_dir.display().to_string(),
        "--prefix".into(),
        prefix.into(),
        "--realtime".into(),
        "--set".into(),
        "can.transport=\"socketcan\"".into(),
    ];
    for o in overrides {
        args.push("--set".into());
        args.push(format!("{}={}", o.key, o.value));
    }
    let bus = Bus::open(
        &format!("{prefix}/chair"),
        &BusConfig {
            prefix: prefix.into(),
            lockstep: false,
        },
    )?;
    let mut rec = Recorder::new(&bus)?;
    let mut procs = Vec::new();
    let result = (|| -> Result<()> {
        for name in ["estimator", "controller"] {
            procs.push(spawn(name, &args)?);
        }
        // Rotating recordings of every drive (chair.toml [recording]).
        let dir = chair_config::load_chair(&config_dir.join("chair.toml"), overrides)?
            .recording
            .directory;
        let mut logger_args = args.clone();
        logger_args.extend(["--rotate-dir".into(), dir]);
        procs.push(spawn("logger", &logger_args)?);
        let ready_by = Instant::now() + Duration::from_secs(30);
        let need = [
            service::ServiceId::Estimator,
            service::ServiceId::Controller,
            service::ServiceId::Logger,
        ];
        while !need.iter().all(|s| rec.ready[*s as usize]) {
            check_children(&mut procs, stop, 0, &mut None)?;
            if Instant::now() > ready_by {
                bail!("services not ready within 30 s");
            }
            rec.wait_and_drain(Duration::from_millis(50))?;
        }
        procs.push(spawn("io", &args)?);
        tracing::info!("chair running on the CAN bus");
        loop {
            // Drain so the recorder's buffers never hold the publishers back.
            rec.wait_and_drain(Duration::from_millis(200))?;
            rec.ticks.clear();
            if stop.load(Ordering::Relaxed) {
                tracing::info!("stop requested");
                return Ok(());
            }
            check_children(&mut procs, stop, 0, &mut None)?;
        }
    })();
    stop_all(&mut procs);
    drop(rec);
    drop(bus);
    bus::cleanup_dead_nodes();
    result
}
