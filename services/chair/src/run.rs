//! `chair run`: the process set. Starts plant, estimator and controller, waits
//! until each reports ready, starts io (the clock master), records every
//! topic of every tick, supervises (restarts by policy, process faults of the
//! scenario or of `chair fault`), stops everything, and evaluates the run
//! exactly as `chair sim` does, with the invariants. No child outlives the
//! launcher (each dies with it by `PR_SET_PDEATHSIG`), and what dead processes
//! leave in iceoryx2 is cleaned before a run starts and when one dies.

use anyhow::{Context, Result, bail};
use bus::{Bus, BusConfig};
use chair_config::Override;
use msgs::{ControllerTelemetry, Estimate, FaultRequest, MotorCommand, PlantTruth, SensorSample};
use onboard::params::ControlModeParam;
use service::recorder::{Sample, TopicRecorder};
use sim::faults::{FaultKind, FaultSpec, FaultTarget};
use sim::invariants::RecordingCoverage;
use sim::load::RunConfig;
use sim::metrics::{LatencyUs, TimingSummary};
use sim::{Missing, SimRun, TickRecord, ticks_of};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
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
    /// io, plant, estimator and controller write `cycles-SERVICE-MODE.csv`
    /// (each cycle's event instants) and its `.proc.json` into `out`.
    pub cycle_logs: bool,
}

use crate::supervisor::{Action, Supervisor, part_path};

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
    /// Services whose new instance reported ready (first heartbeat), since last taken.
    started: Vec<u8>,
    /// Last parameter estimates the controller published.
    last_phi: Option<[f64; 3]>,
    /// Newest tick of any sample, and when it was seen.
    newest: Option<(u64, Instant)>,
    /// The newest tick over the last second, by wall time.
    history: std::collections::VecDeque<(Instant, u64)>,
    /// When each service (by id) was last heard on `health`.
    heard: [Option<Instant>; 8],
    /// io's per-cycle timing, over every io that ran (a killed one never
    /// writes its report).
    cycles: CycleStats,
}

/// io's per-cycle timing samples, summed up.
struct CycleStats {
    latency_us: hdrhistogram::Histogram<u64>,
    deadline_misses: u64,
    missing_commands: u64,
}

impl CycleStats {
    fn new() -> Result<Self> {
        Ok(Self {
            latency_us: hdrhistogram::Histogram::new_with_bounds(1, 60_000_000, 3)
                .context("histogram")?,
            deadline_misses: 0,
            missing_commands: 0,
        })
    }

    fn add(&mut self, t: &msgs::CycleTiming) {
        self.latency_us
            .saturating_record(t.latency_us.max(0.0).round() as u64);
        self.deadline_misses += u64::from(t.deadline_missed != 0);
        self.missing_commands += u64::from(t.command_missing != 0);
    }
}

impl Recorder {
    fn new(bus: &Bus) -> Result<Self> {
        Ok(Self {
            topics: TopicRecorder::new(bus)?,
            ticks: BTreeMap::new(),
            ready: [false; 8],
            started: Vec::new(),
            last_phi: None,
            newest: None,
            history: Default::default(),
            cycles: CycleStats::new()?,
            heard: [None; 8],
        })
    }

    fn newest_tick(&self) -> u64 {
        self.newest.map_or(0, |(t, _)| t)
    }

    /// What a (re)started service carries on from: io from the tick wall time
    /// has reached (the ticks that passed while it was down pass for the chair
    /// too), a restarted controller from the last published phi_hat.
    fn resume_args(&self, name: &str, generation: u32, period_s: f64) -> Vec<String> {
        match name {
            "io" => {
                let first = self.newest.map_or(0, |(t, at)| {
                    t + 1 + (at.elapsed().as_secs_f64() / period_s) as u64
                });
                vec!["--first-tick".into(), first.to_string()]
            }
            "controller" if generation > 1 => self
                .last_phi
                .map(|[m, k, mu]| vec!["--resume-phi".into(), format!("{m},{k},{mu}")])
                .unwrap_or_default(),
            _ => Vec::new(),
        }
    }

    /// The newest tick as it was `ago` (wall time) before now.
    fn tick_ago(&self, ago: Duration) -> u64 {
        let then = Instant::now() - ago;
        self.history
            .iter()
            .rev()
            .find(|(at, _)| *at <= then)
            .or(self.history.front())
            .map_or(0, |(_, t)| *t)
    }

    /// Sleep a recorder's period, then take everything.
    fn wait_and_drain(&mut self, timeout: Duration) -> Result<()> {
        self.topics.wait(timeout);
        if let Some((t, at)) = self.newest {
            self.history.push_back((at, t));
            while self
                .history
                .front()
                .is_some_and(|(at, _)| at.elapsed() > Duration::from_secs(1))
            {
                self.history.pop_front();
            }
        }
        let (ticks, ready, started) = (&mut self.ticks, &mut self.ready, &mut self.started);
        let heard = &mut self.heard;
        let (last_phi, newest) = (&mut self.last_phi, &mut self.newest);
        let cycles = &mut self.cycles;
        self.topics.drain(&mut |s| {
            if let Sample::Truth(v) = &s
                && newest.is_none_or(|(t, _)| v.header.tick > t)
            {
                *newest = Some((v.header.tick, Instant::now()));
            }
            match s {
                Sample::Truth(v) => ticks.entry(v.header.tick).or_default().truth = Some(v),
                Sample::Sensors(v) => ticks.entry(v.header.tick).or_default().sensors = Some(v),
                Sample::Estimate(v) => ticks.entry(v.header.tick).or_default().estimate = Some(v),
                Sample::Command(v) => ticks.entry(v.header.tick).or_default().command = Some(v),
                Sample::Control(v) => {
                    *last_phi = Some(v.phi_hat);
                    ticks.entry(v.header.tick).or_default().control = Some(v);
                }
                Sample::Timing(t) => cycles.add(&t),
                Sample::Health(h) => {
                    heard[usize::from(h.service).min(7)] = Some(Instant::now());
                    if h.state == service::state::READY {
                        ready[usize::from(h.service).min(7)] = true;
                        if h.heartbeat == 1 {
                            started.push(h.service);
                        }
                    }
                }
            }
        })
    }

    /// Kill whoever has gone silent: io, the logger and the viewer beat by
    /// themselves; estimator and controller only while io's ticks flow. Real
    /// time only: in lockstep a stopped consumer holds its publishers back (by
    /// design nothing is dropped), so one silence spreads to its neighbours.
    fn watch_heartbeats(&self, sup: &mut Supervisor, timeout: Duration) {
        use service::ServiceId as S;
        let fresh = |id: S| self.heard[id as usize].is_some_and(|t| t.elapsed() <= timeout);
        for id in [S::Io, S::Estimator, S::Controller, S::Logger, S::Viewer] {
            if matches!(id, S::Estimator | S::Controller) && !fresh(S::Io) {
                continue;
            }
            sup.kill_if_silent(id.name(), self.heard[id as usize], timeout);
        }
    }

    /// Truth for every tick below `n`: nothing more will come for a faulty run.
    fn truth_up_to(&self, n: u64) -> bool {
        (0..n).all(|t| self.ticks.get(&t).is_some_and(|p| p.truth.is_some()))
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

    /// Every tick's record. A healthy run has every part of every tick; a
    /// faulty one may lack parts (marked in `missing`), never the truth.
    fn records(&self, n: u64, rate_hz: f64, faulty: bool) -> Result<Vec<TickRecord>> {
        (0..n)
            .map(|t| {
                let p = self
                    .ticks
                    .get(&t)
                    .with_context(|| format!("tick {t}: nothing recorded"))?;
                let missing = |what: &str| format!("tick {t}: no {what} sample recorded");
                let truth = p.truth.as_ref().with_context(|| missing("truth"))?;
                if !faulty {
                    p.sensors.as_ref().with_context(|| missing("sensors"))?;
                    p.estimate.as_ref().with_context(|| missing("estimate"))?;
                    p.command.as_ref().with_context(|| missing("command"))?;
                    p.control.as_ref().with_context(|| missing("control"))?;
                }
                Ok(TickRecord::partial(
                    t as f64 / rate_hz,
                    truth,
                    p.sensors.as_ref(),
                    p.estimate.as_ref(),
                    p.command.as_ref(),
                    p.control.as_ref(),
                ))
            })
            .collect()
    }
}

/// Timing of a run: latency from the per-cycle samples of every io that ran;
/// counters summed over the reports of the io instances that exited (a
/// killed io writes none), deadline misses and missing commands at least
/// what the per-cycle samples counted (a recorder behind in real time may
/// have lost some of those).
fn timing_of(cycles: &CycleStats, reports: &[PathBuf], simulated_s: f64) -> Result<TimingSummary> {
    let mut sum = TimingSummary {
        realtime: false,
        cycles: 0,
        deadline_misses: 0,
        latency_us: LatencyUs {
            p50: f64::NAN,
            p99: f64::NAN,
            p999: f64::NAN,
            max: f64::NAN,
        },
        missing_commands: 0,
        incomplete_cycles: 0,
        can_errors: 0,
        speedup: f64::NAN,
        wall_s: 0.0,
    };
    let mut any = false;
    for path in reports.iter().filter(|p| p.exists()) {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{} is not JSON", path.display()))?;
        let u = |p: &str| {
            v.pointer(p)
                .and_then(serde_json::Value::as_u64)
                .unwrap_or(0)
        };
        any = true;
        sum.realtime |= v.pointer("/realtime").and_then(serde_json::Value::as_bool) == Some(true);
        sum.deadline_misses += u("/deadline_misses");
        sum.missing_commands += u("/missing_commands");
        sum.incomplete_cycles += u("/incomplete_cycles");
        sum.can_errors += v
            .pointer("/can_errors")
            .and_then(|c| c.as_object())
            .map_or(0, |m| {
                m.values().filter_map(serde_json::Value::as_u64).sum()
            });
        sum.wall_s += v
            .pointer("/wall_s")
            .and_then(serde_json::Value::as_f64)
            .unwrap_or(0.0);
    }
    if !any {
        bail!("io wrote no report ({})", reports[0].display());
    }
    let h = &cycles.latency_us;
    if !h.is_empty() {
        sum.latency_us = LatencyUs {
            p50: h.value_at_quantile(0.5) as f64,
            p99: h.value_at_quantile(0.99) as f64,
            p999: h.value_at_quantile(0.999) as f64,
            max: h.max() as f64,
        };
    }
    sum.cycles = h.len();
    sum.deadline_misses = sum.deadline_misses.max(cycles.deadline_misses);
    sum.missing_commands = sum.missing_commands.max(cycles.missing_commands);
    sum.speedup = simulated_s / sum.wall_s;
    Ok(sum)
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
pub fn run_scenario(rc: &RunConfig, opts: &RunOptions) -> Result<sim::metrics::Summary> {
    std::fs::create_dir_all(opts.out)?;
    if opts.view {
        open_stock_viewer(rc);
    }
    let mut runs = Vec::new();
    let mut timing = None;
    let mut parts = Vec::new();
    for (i, mode) in rc.scenario.modes.iter().enumerate() {
        let o = run_mode(rc, *mode, opts)
            .with_context(|| format!("scenario {}, mode {}", rc.scenario.name, mode.name()))?;
        if i == 0 {
            timing = Some(o.timing);
            parts = o.recording_parts;
        }
        runs.push(o.run);
    }
    let mut summary = crate::output::write_outputs(rc, opts.out, &runs, timing)?;
    if opts.record {
        summary.recording = Some(recording_name(rc, rc.scenario.modes[0]));
        let names = |p: &PathBuf| p.file_name().map(|n| n.to_string_lossy().into_owned());
        summary.recording_parts = parts.iter().filter_map(names).collect();
        summary.recording_dropped_samples = Some(parts.iter().map(|p| dropped_of(p)).sum());
        summary.recording_incomplete_from_tick = runs[0]
            .events
            .recording
            .as_ref()
            .and_then(|c| first_unrecorded(c, runs[0].records.len() as u64));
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
        transport: service::transport(&rc.chair),
    };
    let bus = Bus::open(&format!("{prefix}/chair"), &bus_cfg)?;
    let mut rec = Recorder::new(&bus)?;
    let fault_requests = if rc.chair.faults.enabled {
        Some(bus.quiet_subscriber::<FaultRequest>(&bus::topics::FAULTS)?)
    } else {
        None
    };
    let ticks = ticks_of(&rc.chair, &rc.scenario);
    let period_s = rc.chair.period_s();
    let heartbeat_timeout = Duration::from_secs_f64(rc.chair.supervision.heartbeat_timeout_s);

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
    let recording = opts.out.join(recording_name(rc, mode));
    let report = opts.out.join(format!("io-{}.json", mode.name()));
    // The arguments of one start of a service (restarts carry on from the last state).
    let start_args = |name: &str, rec: &Recorder, generation: u32| -> Vec<String> {
        let mut a = args.clone();
        match name {
            "logger" => a.extend([
                "--recording".into(),
                part_path(&recording, generation).display().to_string(),
            ]),
            "io" => a.extend([
                "--ticks".into(),
                ticks.to_string(),
                "--report".into(),
                part_path(&report, generation).display().to_string(),
            ]),
            _ => {}
        }
        if opts.cycle_logs && matches!(name, "io" | "plant" | "estimator" | "controller") {
            let file = format!("cycles-{name}-{}.csv", mode.name());
            a.extend([
                "--cycle-log".into(),
                opts.out.join(file).display().to_string(),
            ]);
        }
        a.extend(rec.resume_args(name, generation, period_s));
        a
    };

    let mut sup = Supervisor::new(&rc.chair.supervision);
    let mut scheduled: Vec<FaultSpec> = rc
        .scenario
        .faults
        .iter()
        .filter(|f| f.kind.is_process_fault())
        .copied()
        .collect();
    let faulty = !rc.scenario.faults.is_empty() || rc.chair.faults.enabled;
    let result = (|| -> Result<(SimRun, TimingSummary)> {
        let mut need = vec![
            service::ServiceId::Plant,
            service::ServiceId::Estimator,
            service::ServiceId::Controller,
        ];
        let mut names = vec!["plant", "estimator", "controller"];
        if opts.view {
            names.push("viewer");
            need.push(service::ServiceId::Viewer);
        }
        if opts.record {
            names.push("logger");
            need.push(service::ServiceId::Logger);
        }
        for name in names {
            sup.start(name, &start_args(name, &rec, 1))?;
        }
        let ready_by = Instant::now() + Duration::from_secs(30);
        while !need.iter().all(|s| rec.ready[*s as usize]) {
            interrupted(&opts.stop)?;
            sup.poll(0, 0)?;
            if Instant::now() > ready_by {
                bail!("services not ready within 30 s");
            }
            rec.wait_and_drain(Duration::from_millis(50))?;
        }
        rec.started.clear();
        tracing::info!(mode = mode.name(), ticks, "services ready; starting io");
        sup.start("io", &start_args("io", &rec, 1))?;
        loop {
            rec.wait_and_drain(Duration::from_millis(10))?;
            interrupted(&opts.stop)?;
            let now_tick = rec.newest_tick();
            for id in std::mem::take(&mut rec.started) {
                let name = service_name(id);
                // A restarted io starts where the chair is: its first tick.
                let tick = if name == "io" {
                    rec.newest_tick() + 1
                } else {
                    now_tick
                };
                sup.ready(name, tick);
            }
            // Faults due by simulated time, and any requested by `chair fault`.
            scheduled.retain(|f| {
                let due = now_tick as f64 * period_s >= f.at_s;
                if due {
                    sup.inject(f);
                }
                !due
            });
            if let Some(requests) = &fault_requests {
                while let Some(r) = requests.try_recv()? {
                    if let Some(f) =
                        FaultSpec::from_request(&r).filter(|f| f.kind.is_process_fault())
                    {
                        sup.inject(&f);
                    }
                }
            }
            if opts.realtime {
                rec.watch_heartbeats(&mut sup, heartbeat_timeout);
            }
            // A killed logger's file holds what it flushed: up to two flush
            // periods (wall time) before its death.
            let logger_since = rec.tick_ago(Duration::from_millis(200));
            for action in sup.poll(now_tick, logger_since)? {
                let Action::Restart(name) = action;
                let generation = sup.starts(name) + 1;
                sup.start(name, &start_args(name, &rec, generation))?;
            }
            if sup.exited_cleanly("io") {
                break;
            }
        }
        sup.begin_stop();
        // io is done: collect what is still in flight.
        let settle_by = Instant::now() + Duration::from_secs(5);
        // Parts of ticks may be lost to a fault, or in real time to a cycle
        // that overran its deadline (io skips the ticks it fell behind by).
        let may_lack_parts = faulty || opts.realtime;
        while !rec.complete_up_to(ticks) && Instant::now() < settle_by {
            if may_lack_parts && rec.truth_up_to(ticks) {
                // Parts lost to a fault never come; one more drain for the stragglers.
                std::thread::sleep(Duration::from_millis(50));
                rec.wait_and_drain(Duration::ZERO)?;
                break;
            }
            rec.wait_and_drain(Duration::from_millis(20))?;
        }
        let may_lack_parts = may_lack_parts || !sup.events.is_empty();
        let records = rec.records(ticks, rc.chair.rate_hz, may_lack_parts)?;
        let reports: Vec<PathBuf> = (1..=sup.starts("io").max(1))
            .map(|g| part_path(&report, g))
            .collect();
        let timing = timing_of(&rec.cycles, &reports, ticks as f64 / rc.chair.rate_hz)?;
        let mut run = SimRun::from_records(mode, records);
        run.events.restarts = sup.events.clone();
        // The launcher notices readiness on its own poll, dated by the
        // newest tick it has seen; the service's first output after the
        // restart is the exact evidence of it (a restarted io starts at the
        // tick wall time has reached, `--first-tick`, later than that when
        // the restart itself took long).
        for r in &mut run.events.restarts {
            let output = match r.service.as_str() {
                "io" => Missing::SENSORS,
                "estimator" => Missing::ESTIMATE,
                "controller" => Missing::COMMAND,
                _ => continue,
            };
            let first = run
                .records
                .iter()
                .find(|t| t.tick > r.down_tick && t.missing & output == 0)
                .map(|t| t.tick);
            if first.is_some() {
                r.ready_tick = first;
            }
        }
        Ok((run, timing))
    })();
    sup.stop_all();
    drop(rec);
    drop(fault_requests);
    drop(bus);
    let dead = bus::cleanup_dead_nodes();
    if dead > 0 {
        tracing::debug!(dead, "removed resources of dead nodes");
    }
    let (mut run, timing) = result?;
    let parts: Vec<PathBuf> = (1..=sup.starts("logger"))
        .map(|g| part_path(&recording, g))
        .collect();
    if opts.record {
        let coverage = recording_coverage(&parts);
        // A killed logger loses what it had not flushed: the supervisor dates
        // its death back by two flush periods of wall time, but a logger
        // behind the control loop (lockstep on a loaded machine: up to its
        // 1024-sample buffer) had flushed less. Its own progress file says
        // how far it got; the n-th logger death is that of generation n.
        let flushed: Vec<u64> = parts
            .iter()
            .map(|p| progress_of(p).map_or(0, |[_, last]| last + 1))
            .collect();
        for (death, r) in run
            .events
            .restarts
            .iter_mut()
            .filter(|r| r.service == "logger")
            .enumerate()
        {
            if let Some(&next) = flushed.get(death) {
                r.down_tick = r.down_tick.min(next);
            }
        }
        run.events.recording = Some(coverage);
    }
    Ok(ModeOutcome {
        run,
        timing,
        recording_parts: parts,
    })
}

fn interrupted(stop: &AtomicBool) -> Result<()> {
    if stop.load(Ordering::Relaxed) {
        bail!("interrupted");
    }
    Ok(())
}

fn service_name(id: u8) -> &'static str {
    service::ServiceId::from_u8(id).map_or("?", |s| s.name())
}

/// One recording part's progress file, written by its logger after every flush.
fn progress_json(part: &Path) -> Option<serde_json::Value> {
    let mut name = part.file_name()?.to_os_string();
    name.push(".progress.json");
    let text = std::fs::read_to_string(part.with_file_name(name)).ok()?;
    serde_json::from_str(&text).ok()
}

/// `[first_tick, flushed_tick]` of one recording part.
fn progress_of(part: &Path) -> Option<[u64; 2]> {
    let v = progress_json(part)?;
    Some([v["first_tick"].as_u64()?, v["flushed_tick"].as_u64()?])
}

/// Samples the logger of one part never saw.
fn dropped_of(part: &Path) -> u64 {
    progress_json(part)
        .and_then(|v| v["dropped_ticks"].as_u64())
        .unwrap_or(0)
}

/// What the recording's files hold for certain, from each logger's progress
/// file (written after every flush, so a killed logger's is true too).
fn recording_coverage(parts: &[PathBuf]) -> RecordingCoverage {
    let ranges = parts.iter().filter_map(|p| progress_of(p)).collect();
    RecordingCoverage {
        ranges,
        // The supervisor dates a logger's death back by two flush periods of
        // wall time; one more tick for samples straddling a flush.
        flush_bound_ticks: 1,
    }
}

/// One mode's run through the process set.
pub struct ModeOutcome {
    pub run: SimRun,
    pub timing: TimingSummary,
    /// The recording's files: one, or more when the logger was restarted.
    pub recording_parts: Vec<PathBuf>,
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

/// The first tick the recording does not hold, if any.
fn first_unrecorded(c: &RecordingCoverage, ticks: u64) -> Option<u64> {
    (0..ticks).find(|t| !c.ranges.iter().any(|[a, b]| (*a..=*b).contains(t)))
}

/// On the chair: estimator, controller and io on the real CAN bus, in real
/// time, until SIGTERM; no plant, no evaluation. Services are restarted by
/// their policies; one that may not be restarted again ends the run with an
/// error, so systemd restarts the whole set.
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
    let chair = chair_config::load_chair(&config_dir.join("chair.toml"), overrides)?;
    let bus = Bus::open(
        &format!("{prefix}/chair"),
        &BusConfig {
            prefix: prefix.into(),
            lockstep: false,
            transport: service::transport(&chair),
        },
    )?;
    let mut rec = Recorder::new(&bus)?;
    let period_s = chair.period_s();
    let mut sup = Supervisor::new(&chair.supervision);
    let start_args = |name: &str, rec: &Recorder, generation: u32| -> Vec<String> {
        let mut a = args.clone();
        if name == "logger" {
            // Rotating recordings of every drive (chair.toml [recording]).
            a.extend(["--rotate-dir".into(), chair.recording.directory.clone()]);
        }
        a.extend(rec.resume_args(name, generation, period_s));
        a
    };
    let result = (|| -> Result<()> {
        for name in ["estimator", "controller", "logger"] {
            sup.start(name, &start_args(name, &rec, 1))?;
        }
        let ready_by = Instant::now() + Duration::from_secs(30);
        let need = [
            service::ServiceId::Estimator,
            service::ServiceId::Controller,
            service::ServiceId::Logger,
        ];
        while !need.iter().all(|s| rec.ready[*s as usize]) {
            interrupted(stop)?;
            sup.poll(0, 0)?;
            if Instant::now() > ready_by {
                bail!("services not ready within 30 s");
            }
            rec.wait_and_drain(Duration::from_millis(50))?;
        }
        sup.start("io", &start_args("io", &rec, 1))?;
        tracing::info!("chair running on the CAN bus");
        loop {
            // Drain so the recorder's buffers never hold the publishers back.
            rec.wait_and_drain(Duration::from_millis(10))?;
            // Keep only what a restart needs: the newest tick and phi_hat.
            rec.ticks.clear();
            if stop.load(Ordering::Relaxed) {
                tracing::info!("stop requested");
                return Ok(());
            }
            rec.started.clear();
            rec.watch_heartbeats(
                &mut sup,
                Duration::from_secs_f64(chair.supervision.heartbeat_timeout_s),
            );
            for action in sup.poll(rec.newest_tick(), rec.tick_ago(Duration::from_millis(200)))? {
                let Action::Restart(name) = action;
                let generation = sup
                    .services
                    .iter()
                    .find(|s| s.name == name)
                    .map_or(1, |s| s.generation + 1);
                sup.start(name, &start_args(name, &rec, generation))?;
            }
        }
    })();
    sup.stop_all();
    drop(rec);
    drop(bus);
    bus::cleanup_dead_nodes();
    result
}

/// `chair fault`: one fault request onto a running set's `faults` topic.
pub fn inject_fault(
    dir: &chair_config::ConfigDir,
    cfg: &chair_config::ChairConfig,
    prefix: &str,
    target: &str,
    kind: &str,
    duration_s: f64,
    magnitude: f64,
) -> Result<()> {
    if !cfg.faults.enabled {
        bail!(
            "fault injection is disabled in {} (faults.enabled = false); \
             a chair in use must not accept injected faults",
            dir.chair_file().display()
        );
    }
    let names = |all: &[&str]| all.join(", ");
    let t = FaultTarget::parse(target).with_context(|| {
        format!(
            "unknown target {target:?}; one of {}",
            names(&FaultTarget::ALL.map(|t| t.name()))
        )
    })?;
    let k = FaultKind::parse(kind).with_context(|| {
        format!(
            "unknown kind {kind:?}; one of {}",
            names(&FaultKind::ALL.map(|k| k.name()))
        )
    })?;
    let spec = FaultSpec {
        at_s: 0.0,
        target: t,
        kind: k,
        duration_s: if k.has_duration() { duration_s } else { 0.0 },
        magnitude,
    };
    if let Some(p) = spec.problem() {
        bail!("{p}");
    }
    let iox = dir.0.join("iceoryx2.toml");
    if iox.exists() {
        bus::use_iceoryx2_config(&iox)?;
    }
    // The faults topic is the same in real time and lockstep (always lossy).
    let bus = Bus::open(
        &format!("{prefix}/fault"),
        &BusConfig {
            prefix: prefix.into(),
            lockstep: false,
            transport: service::transport(cfg),
        },
    )?;
    let publisher = bus.publisher::<FaultRequest>(&bus::topics::FAULTS)?;
    let index = |i: Option<usize>| i.map_or(0, |i| i as u8);
    let request = FaultRequest {
        header: msgs::Header::new(<FaultRequest as msgs::Message>::VERSION, 0, 0),
        duration_s: spec.duration_s,
        magnitude,
        target: index(FaultTarget::ALL.iter().position(|x| *x == t)),
        kind: index(FaultKind::ALL.iter().position(|x| *x == k)),
        _reserved: [0; 6],
    };
    // Subscribers connect to a new publisher on their next receive: retry briefly.
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        if publisher.send(request)? > 0 {
            println!("injected {} {} into {prefix}", t.name(), k.name());
            return Ok(());
        }
        if Instant::now() > deadline {
            bail!(
                "nobody in {prefix} listens for faults: is a set running with that prefix \
                 and faults.enabled = true?"
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
