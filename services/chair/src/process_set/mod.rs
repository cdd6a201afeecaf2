//! `chair run`: the process set. Each control mode of the scenario runs on
//! its own set (plant, estimator, controller, then io; the logger and viewer
//! if asked), started from the run's resolved configuration, recorded,
//! supervised (restarts by policy, process faults of the scenario or of
//! `chair fault`), stopped, and evaluated exactly as `chair sim` does, with
//! the invariants. The launch and supervision are the chair's own
//! (`supervision`, what `chair-supervisor` runs on the chair), with the lab's
//! roles: io and the plant essential, io finishing at the scenario's end.
//! No child outlives the launcher (each dies with it by `PR_SET_PDEATHSIG`),
//! and what dead processes leave in iceoryx2 is cleaned before a run starts
//! and when one dies.

pub mod intake;
pub mod recording;
mod timing;

use crate::resolved;
use anyhow::{Context, Result};
use chair_config::ConfigDir;
use evaluation::metrics::{Summary, TimingSummary};
use intake::Recorder;
use ipc::{Bus, BusConfig};
use msgs::{FaultRequest, ServiceId};
use onboard::params::ControlModeParam;
use service::Monotonic;
use service::args::{CommonArgs, IoArgs, LoggerArgs};
use sim::faults::{FaultKind, FaultSpec};
use sim::load::RunConfig;
use sim::{Missing, SimRun, ticks_of};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};
use supervision::launch::interrupted;
use supervision::{
    Binaries, Launch, ProcessFault, ProcessFaultKind, RestartRecord, Roles, Supervisor, part_path,
};

pub struct RunOptions<'a> {
    pub config_dir: &'a Path,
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
    /// A replay (`chair replay --process-set`): io publishes this drive log's
    /// sensor samples (and truth) instead of running the CAN cycle; no plant.
    pub replay: Option<&'a Path>,
    /// The services' log into `services.log` in `out` (many runs: the fault
    /// matrix) instead of the launcher's stderr.
    pub services_log: bool,
    /// The devices on the bus are not the lab's plant (real ones, or
    /// python-canopen's): no plant is started and no truth is known.
    pub external_devices: bool,
}

/// Before any run: termination signals set the returned flag, iceoryx2 uses
/// the shipped config, and what dead processes left is cleaned.
pub fn prepare(dir: &ConfigDir) -> Result<Arc<AtomicBool>> {
    service::prepare_launcher(&dir.0)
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
pub fn run_scenario(rc: &RunConfig, opts: &RunOptions) -> Result<Summary> {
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
        summary.recording = Some(recording::recording_name(rc, rc.scenario.modes[0]));
        let names = |p: &PathBuf| p.file_name().map(|n| n.to_string_lossy().into_owned());
        summary.recording_parts = parts.iter().filter_map(names).collect();
        summary.recording_dropped_samples = Some(recording::dropped_samples(&parts));
        summary.recording_incomplete_from_tick = runs[0]
            .events
            .recording
            .as_ref()
            .and_then(|c| recording::first_unrecorded(c, runs[0].records.len() as u64));
        crate::output::write_summary(opts.out, &summary)?;
    }
    Ok(summary)
}

/// A run against devices that are not the lab's plant (`chair run
/// --external-devices`): what the chair did, per mode, without the ground
/// truth an evaluation needs.
#[derive(serde::Serialize)]
pub struct DevicesSummary {
    pub scenario: String,
    pub external_devices: bool,
    pub by_mode: Vec<DevicesRun>,
}

#[derive(serde::Serialize)]
pub struct DevicesRun {
    pub mode: String,
    pub ticks: usize,
    /// Ticks whose command the controller sent in time (the rest io's own
    /// zero torque).
    pub ticks_with_command: usize,
    pub command_stream_sha256: String,
    pub safe_state_entries: u32,
    /// io's report of the mode's run (its first io's).
    pub io: service::files::IoReport,
}

/// Every mode of the scenario through the process set without a plant, on
/// the devices already on the bus: each mode's ticks (`ticks.csv`, truth
/// unknown) and the summary of what the chair did (`summary.json`).
pub fn run_against_devices(rc: &RunConfig, opts: &RunOptions) -> Result<DevicesSummary> {
    anyhow::ensure!(
        opts.external_devices,
        "run_against_devices without external devices"
    );
    std::fs::create_dir_all(opts.out)?;
    if let Some(f) = rc
        .scenario
        .faults
        .iter()
        .find(|f| !f.kind.is_process_fault())
    {
        anyhow::bail!(
            "scenario {}: its {} fault on {} is the plant's, and external devices have no plant",
            rc.scenario.name,
            f.kind.name(),
            f.target.name()
        );
    }
    let mut by_mode = Vec::new();
    for (i, mode) in rc.scenario.modes.iter().enumerate() {
        let o = run_mode(rc, *mode, opts)
            .with_context(|| format!("scenario {}, mode {}", rc.scenario.name, mode.name()))?;
        let name = if i == 0 {
            "ticks.csv".to_string()
        } else {
            format!("ticks-{}.csv", mode.name())
        };
        crate::output::write_ticks(&opts.out.join(name), &o.run.records)?;
        let report = part_path(&opts.out.join(format!("io-{}.json", mode.name())), 1);
        by_mode.push(DevicesRun {
            mode: mode.name().into(),
            ticks: o.run.records.len(),
            ticks_with_command: o
                .run
                .records
                .iter()
                .filter(|r| r.missing & Missing::COMMAND == 0)
                .count(),
            command_stream_sha256: o.run.command_stream_sha256.clone(),
            safe_state_entries: o.run.safe_state_entries,
            io: service::files::read_json(&report)?,
        });
    }
    let summary = DevicesSummary {
        scenario: rc.scenario.name.clone(),
        external_devices: true,
        by_mode,
    };
    let path = opts.out.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    tracing::info!(file = %path.display(), "summary written");
    Ok(summary)
}

/// One mode's run through the process set.
pub struct ModeOutcome {
    pub run: SimRun,
    pub timing: TimingSummary,
    /// The recording's files: one, or more when the logger was restarted.
    pub recording_parts: Vec<PathBuf>,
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
    let fault_requests = if rc.chair.faults.enabled {
        Some(bus.quiet_subscriber::<FaultRequest>(&ipc::topics::FAULTS)?)
    } else {
        None
    };
    let ticks = ticks_of(&rc.chair, &rc.scenario);
    let period_s = rc.chair.period_s();

    // The services start from the resolved configuration of this mode.
    let mut chair = rc.chair.clone();
    chair.control.mode = mode;
    let config = opts.out.join(resolved::folder(rc, mode));
    let scenario_file = resolved::write(
        &config,
        opts.config_dir,
        &chair,
        Some((&rc.scenario, &rc.scenario_path)),
    )?
    .context("the scenario's resolved file")?;
    let common = CommonArgs {
        config,
        scenario: Some(scenario_file.display().to_string()),
        prefix,
        realtime: opts.realtime,
        ..CommonArgs::default()
    }
    .to_args();
    let args = ServiceArgs {
        ticks,
        recording: opts.out.join(recording::recording_name(rc, mode)),
        report: opts.out.join(format!("io-{}.json", mode.name())),
        replay: opts.replay.map(Path::to_path_buf),
        hold_after: process_fault_ticks(rc, ticks, opts),
        cycle_logs: opts.cycle_logs.then(|| (opts.out.to_path_buf(), mode)),
    };
    let heartbeat_timeout = opts
        .realtime
        .then(|| Duration::from_secs_f64(rc.chair.supervision.heartbeat_timeout_s));
    let roles = Roles {
        essential: if opts.external_devices || opts.replay.is_some() {
            vec![ServiceId::Io]
        } else {
            vec![ServiceId::Io, ServiceId::Plant]
        },
        finishes: Some(ServiceId::Io),
    };
    let mut binaries = Binaries::beside_this_one()?;
    if opts.services_log {
        binaries = binaries.logging_to(opts.out.join("services.log"));
    }
    let sup = Supervisor::new(&rc.chair.supervision, roles, binaries, Monotonic::default());
    let (recording, report) = (args.recording.clone(), args.report.clone());
    let io_holds = !args.hold_after.is_empty();
    let mut launch = Launch::new(
        sup,
        &bus,
        common,
        Box::new(move |id, generation| args.of(id, generation)),
        period_s,
        heartbeat_timeout,
    )?;
    let mut drive = ModeDrive {
        rc,
        mode,
        opts,
        ticks,
        io_holds,
        report,
        rec: Recorder::new(!opts.external_devices)?,
        scheduled: rc
            .scenario
            .faults
            .iter()
            .filter(|f| f.kind.is_process_fault())
            .copied()
            .collect(),
        fault_requests: fault_requests.as_ref(),
    };
    let result = drive.drive(&mut launch);
    launch.sup.stop_all();
    let starts = |id| launch.sup.starts(id);
    let parts: Vec<PathBuf> = (1..=starts(ServiceId::Logger))
        .map(|g| part_path(&recording, g))
        .collect();
    drop(launch);
    drop(fault_requests);
    drop(bus);
    let dead = ipc::cleanup_dead_nodes();
    if dead > 0 {
        tracing::debug!(dead, "removed resources of dead nodes");
    }
    let (mut run, timing) = result?;
    if opts.record {
        recording::date_logger_deaths(&mut run.events.restarts, &parts);
        run.events.recording = Some(recording::coverage(&parts));
    }
    Ok(ModeOutcome {
        run,
        timing,
        recording_parts: parts,
    })
}

/// The ticks process faults come due at (as `launch.step` sees them due):
/// in lockstep io stops after each until the fault is carried out, so it
/// lands at its tick (the whole run may take less time than the
/// supervisor waits to be scheduled). Not in real time, where time flows.
fn process_fault_ticks(rc: &RunConfig, ticks: u64, opts: &RunOptions) -> Vec<u64> {
    let holds = !opts.realtime && opts.replay.is_none();
    let period_s = rc.chair.period_s();
    rc.scenario
        .faults
        .iter()
        .filter(|f| holds && f.kind.is_process_fault())
        .filter_map(|f| (0..ticks).find(|t| *t as f64 * period_s >= f.at_s))
        .collect()
}

/// What each service of a mode's set is started with beyond the common
/// arguments (its generation: the n-th start, restarts writing parts).
struct ServiceArgs {
    ticks: u64,
    recording: PathBuf,
    report: PathBuf,
    replay: Option<PathBuf>,
    hold_after: Vec<u64>,
    /// Where the chain's services write their cycles, and for which mode.
    cycle_logs: Option<(PathBuf, ControlModeParam)>,
}

impl ServiceArgs {
    fn of(&self, id: ServiceId, generation: u32) -> Vec<String> {
        let mut a = match id {
            ServiceId::Logger => LoggerArgs {
                recording: Some(part_path(&self.recording, generation)),
                ..LoggerArgs::default()
            }
            .to_args(),
            ServiceId::Io => IoArgs {
                ticks: Some(self.ticks),
                report: Some(part_path(&self.report, generation)),
                replay: self.replay.clone(),
                hold_after: self.hold_after.clone(),
                first_tick: None,
            }
            .to_args(),
            _ => Vec::new(),
        };
        let chain = [
            ServiceId::Io,
            ServiceId::Plant,
            ServiceId::Estimator,
            ServiceId::Controller,
        ];
        if let Some((out, mode)) = &self.cycle_logs
            && chain.contains(&id)
        {
            let file = format!("cycles-{}-{}.csv", id.name(), mode.name());
            a.extend(CommonArgs::cycle_log_arg(&out.join(file)));
        }
        a
    }
}

/// The launch of a mode's set: its own binaries, the monotonic clock.
type SetLaunch<'a> = Launch<'a, Binaries, Monotonic>;

/// One mode's set from its bring-up to its last tick's records.
struct ModeDrive<'a> {
    rc: &'a RunConfig,
    mode: ControlModeParam,
    opts: &'a RunOptions<'a>,
    ticks: u64,
    /// io stops at each process fault's tick (`process_fault_ticks`).
    io_holds: bool,
    /// io's report (its first part).
    report: PathBuf,
    rec: Recorder,
    /// The scenario's process faults not yet carried out.
    scheduled: Vec<FaultSpec>,
    fault_requests: Option<&'a ipc::Subscriber<FaultRequest>>,
}

impl ModeDrive<'_> {
    fn drive(&mut self, launch: &mut SetLaunch) -> Result<(SimRun, TimingSummary)> {
        self.bring_up(launch)?;
        loop {
            interrupted(&self.opts.stop)?;
            self.step(launch)?;
            if launch.sup.exited_cleanly(ServiceId::Io) {
                break;
            }
        }
        launch.sup.begin_stop();
        self.collect(launch)
    }

    fn bring_up(&mut self, launch: &mut SetLaunch) -> Result<()> {
        let opts = self.opts;
        // A replay has no simulated world: io publishes the recorded one;
        // external devices are the world.
        let mut first = if opts.replay.is_some() || opts.external_devices {
            vec![ServiceId::Estimator, ServiceId::Controller]
        } else {
            vec![
                ServiceId::Plant,
                ServiceId::Estimator,
                ServiceId::Controller,
            ]
        };
        if opts.view {
            first.push(ServiceId::Viewer);
        }
        if opts.record {
            first.push(ServiceId::Logger);
        }
        let rec = &mut self.rec;
        launch.bring_up(&first, &opts.stop, &mut |s| rec.see(s))?;
        tracing::info!(
            mode = self.mode.name(),
            ticks = self.ticks,
            "services ready; io started"
        );
        Ok(())
    }

    /// One turn of the launcher: samples in, faults due carried out.
    fn step(&mut self, launch: &mut SetLaunch) -> Result<()> {
        let period_s = self.rc.chair.period_s();
        let (scheduled, io_holds, requests) =
            (&mut self.scheduled, self.io_holds, self.fault_requests);
        let rec = &mut self.rec;
        launch.step(&mut |s| rec.see(s), |sup, now_tick| {
            // Faults due by simulated time, and any requested by `chair fault`.
            let due = |f: &FaultSpec| now_tick as f64 * period_s >= f.at_s;
            let due_now: Vec<ProcessFault> = scheduled
                .iter()
                .filter(|f| due(f))
                .filter_map(process_fault)
                .collect();
            scheduled.retain(|f| !due(f));
            // In lockstep io stops itself at the fault's tick: the fault
            // is carried out once it has, and io then goes on (a killed
            // io is gone, a stalled one continues when the stall ends).
            let held = io_holds && !due_now.is_empty();
            if held && !sup.await_stopped(ServiceId::Io, IO_HOLD_WITHIN) {
                tracing::warn!(tick = now_tick, "io did not stop for a process fault due");
            }
            for f in &due_now {
                sup.inject(f);
            }
            if held {
                sup.resume(ServiceId::Io);
            }
            match requests {
                Some(requests) => sup.inject_requested(requests),
                None => Ok(()),
            }
        })?;
        Ok(())
    }

    /// io is done: what is still in flight collected, the run and its timing.
    fn collect(&mut self, launch: &mut SetLaunch) -> Result<(SimRun, TimingSummary)> {
        let (rc, opts, ticks) = (self.rc, self.opts, self.ticks);
        let rec = &mut self.rec;
        let settle_by = Instant::now() + Duration::from_secs(5);
        // Parts of ticks may be lost to a fault, or in real time to a cycle
        // that overran its deadline (io skips the ticks it fell behind by).
        let faulty = !rc.scenario.faults.is_empty() || rc.chair.faults.enabled;
        let may_lack_parts = faulty || opts.realtime;
        while !rec.complete_up_to(ticks) && Instant::now() < settle_by {
            if may_lack_parts && rec.truth_up_to(ticks) {
                // Parts lost to a fault never come; one more drain for the stragglers.
                std::thread::sleep(Duration::from_millis(50));
                launch.drain(Duration::ZERO, &mut |s| rec.see(s))?;
                break;
            }
            launch.drain(Duration::from_millis(20), &mut |s| rec.see(s))?;
        }
        let may_lack_parts = may_lack_parts || !launch.sup.records.is_empty();
        let records = rec.records(ticks, rc.chair.rate_hz, may_lack_parts)?;
        let reports: Vec<PathBuf> = (1..=launch.sup.starts(ServiceId::Io).max(1))
            .map(|g| part_path(&self.report, g))
            .collect();
        let timing = timing::timing_of(&rec.cycles, &reports, ticks as f64 / rc.chair.rate_hz)?;
        let mut run = SimRun::from_records(self.mode, records);
        run.events.restarts = launch.sup.records.iter().map(restart_event).collect();
        date_readiness_by_first_output(&mut run);
        Ok((run, timing))
    }
}

/// The launcher notices readiness on its own poll, dated by the newest tick
/// it has seen; the service's first output after the restart is the exact
/// evidence of it (a restarted io starts at the tick wall time has reached,
/// `--first-tick`, later than that when the restart itself took long).
fn date_readiness_by_first_output(run: &mut SimRun) {
    for r in &mut run.events.restarts {
        let output = match r.service {
            ServiceId::Io => Missing::SENSORS,
            ServiceId::Estimator => Missing::ESTIMATE,
            ServiceId::Controller => Missing::COMMAND,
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
}

/// The supervisor's part of a scenario's fault (kill, stall).
/// How long the supervisor waits for io to stop itself at a fault's tick.
const IO_HOLD_WITHIN: Duration = Duration::from_secs(2);

fn process_fault(f: &FaultSpec) -> Option<ProcessFault> {
    let kind = match f.kind {
        FaultKind::Kill => ProcessFaultKind::Kill,
        FaultKind::Stall => ProcessFaultKind::Stall {
            duration_s: f.duration_s,
        },
        _ => return None,
    };
    Some(ProcessFault {
        service: f.target.service()?,
        kind,
    })
}

/// A restart as the invariants read it.
fn restart_event(r: &RestartRecord) -> sim::events::Restart {
    sim::events::Restart {
        service: r.service,
        down_tick: r.down_tick,
        ready_tick: r.ready_tick,
    }
}
