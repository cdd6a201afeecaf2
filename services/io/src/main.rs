//! `chair-io`: the clock master and CAN gateway. Each cycle it sends SYNC,
//! gathers the cycle's sensor frames, publishes one sensor sample, waits for
//! the controller's command of that tick and sends it as motor frames (or the
//! safe command: zero torque, brake, when none came in time).
//!
//! Lockstep: the next SYNC goes out as soon as the command has gone out, so a
//! run is deterministic and much faster than real time. Real time: SYNC on
//! absolute deadlines of CLOCK_MONOTONIC; a cycle that overruns its deadline
//! is counted.
//!
//! The cycle's rules are `io_cycle::IoCycle` (pure, tested on fake time, run
//! by `chair sim` too): this service is its loop on the monotonic clock, the
//! CAN transport and the bus. Without a command in time io sends zero torque
//! itself, braking when the chair is slow or on a slope (by its own encoders
//! and raw inclinometer, `onboard::control::fallback_brake`). When io itself
//! was not running (a stall, a restart) it does not replay the lost cycles: it
//! skips to the tick wall time has reached, and the simulated chair advances
//! through them.

use anyhow::{Context as _, Result};
use can::{Codec, Gateway, Transport, TransportKind};
use drive_log::RecordedTick;
use hdrhistogram::Histogram;
use io_cycle::{Chain, CycleError, IoCycle, IoParams};
use ipc::{CanSide, topics};
use msgs::{CycleTiming, Header, Message, MotorCommand, PlantTruth, SensorSample};
use service::args::IoArgs;
use service::cycle_log::{CycleLog, monotonic_ns};
use service::episode::{Edge, Episode};
use service::files::{IoReport, Percentiles};
use service::{Context, Flow, Monotonic, ServiceId, Task, state};
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn main() -> std::process::ExitCode {
    service::task::main::<IoTask>()
}

/// io is either the CAN cycle or a recorded drive replayed.
enum IoTask {
    Cycle(Box<CanCycle>),
    Replay(Box<Replay>),
}

/// The CAN cycle: SYNC, the devices' frames, the sensor sample, the command.
struct CanCycle {
    io: IoCycle,
    clock: Monotonic,
    can: PolledCan,
    chain: BusChain,
    timing: ipc::Publisher<CycleTiming>,
    latency_us: Histogram<u64>,
    jitter_us: Histogram<u64>,
    cycle_log: CycleLog,
    report: Option<PathBuf>,
    started: Instant,
    /// Cycles without the controller's command in time (io's fallback).
    no_command: Episode,
    /// Cycles with a sensor frame missing.
    frames_missing: Episode,
    /// Ticks to hold after (lockstep), the next last.
    hold_after: Vec<u64>,
}

/// A recorded drive through the chain: per tick, the recorded truth (a
/// truth of NaN for a drive on the chair) and sensor sample published, then
/// the controller's command awaited, as in lockstep. The drive log's own
/// checks apply: a damaged log replays up to the damage.
struct Replay {
    ticks: std::vec::IntoIter<RecordedTick>,
    chain: BusChain,
    truth: ipc::Publisher<PlantTruth>,
    budget: Duration,
    report: Option<PathBuf>,
    started: Instant,
    sent: u64,
    missing_commands: u64,
}

/// The chain of sensor samples out and commands in; only the controller's
/// node may drive the motors.
fn bus_chain(ctx: &Context) -> Result<BusChain> {
    let controller_node = format!("{}/{}", ctx.args.prefix, ServiceId::Controller.name());
    Ok(BusChain {
        sensors: ctx.bus.publisher::<SensorSample>(&topics::SENSORS)?,
        commands: ctx
            .bus
            .subscriber::<MotorCommand>(&topics::COMMAND)?
            .only_from_node(&controller_node),
        waiter: ctx.waiter(),
    })
}

impl Task for IoTask {
    const ID: ServiceId = ServiceId::Io;
    const ABOUT: &'static str = "Clock master and CAN gateway";
    type Args = IoArgs;

    fn start(ctx: &mut Context, args: IoArgs) -> Result<Self> {
        Ok(match &args.replay {
            Some(log) => Self::Replay(Box::new(Replay::start(ctx, &args, log)?)),
            None => Self::Cycle(Box::new(CanCycle::start(ctx, &args)?)),
        })
    }

    fn describe(&self) -> String {
        match self {
            Self::Cycle(c) => format!(
                "SYNC at {} Hz, {}, {}",
                1e9 / c.io.params().period_ns as f64,
                if c.io.params().realtime {
                    "real time"
                } else {
                    "lockstep"
                },
                match c.io.params().ticks {
                    Some(n) => format!("{n} ticks"),
                    None => "until stopped".into(),
                }
            ),
            Self::Replay(r) => format!("replaying {} ticks of a drive log", r.ticks.len()),
        }
    }

    fn cycle(&mut self, ctx: &mut Context) -> Result<Flow> {
        match self {
            Self::Cycle(c) => c.cycle(ctx),
            Self::Replay(r) => r.cycle(ctx),
        }
    }

    fn stop(self, _ctx: &mut Context) -> Result<u64> {
        match self {
            Self::Cycle(c) => c.stop(),
            Self::Replay(r) => r.stop(),
        }
    }
}

impl CanCycle {
    fn start(ctx: &mut Context, args: &IoArgs) -> Result<Self> {
        let realtime = ctx.args.realtime;
        let ticks = match args.ticks {
            Some(n) => Some(n),
            None => ctx.run_ticks()?,
        };
        let can = PolledCan {
            inner: match ctx.cfg.can.transport {
                TransportKind::Sim => Box::new(ctx.bus.sim_can(CanSide::Gateway)?),
                TransportKind::Socketcan => {
                    Box::new(can::socket::SocketTransport::open(&ctx.cfg.can.interface)?)
                }
            },
            waiter: ctx.waiter(),
        };
        let chain = bus_chain(ctx)?;
        // Read by recorders only: published without waking anyone.
        let timing = ctx.bus.publisher::<CycleTiming>(&topics::TIMING)?;
        let cfg = &ctx.cfg;
        let params = IoParams::of(cfg, realtime, args.first_tick.unwrap_or(0), ticks);
        // Time-triggered: io wakes this long before its SYNC is due and polls
        // the clock until it is (the timer's lateness never delays the SYNC).
        let clock = Monotonic {
            lead_ns: match service::wait_strategy(&ctx.cfg) {
                ipc::WaitStrategy::TimeTriggered { lead, .. } => lead.as_nanos() as u64,
                ipc::WaitStrategy::Event => 0,
            },
        };
        // The bus io is the master of, as its configuration folder describes it.
        let bus_path = ctx.args.config.join(&cfg.can.bus);
        let bus = canopen::bus::Bus::load(&bus_path).map_err(|e| anyhow::anyhow!(e))?;
        let codec = Codec::before_boot(&bus, &cfg.can, cfg.rate_hz, cfg.safety.motor_torque_max_nm)
            .map_err(|e| anyhow::anyhow!("{}: {e}", bus_path.display()))?;
        if let Err(e) = codec.fits() {
            tracing::warn!(bus = %bus_path.display(), "by the devices' files, {e}: the drives are asked at boot");
        }
        // The devices booted before the first cycle's deadline is set.
        let mut can = can;
        let started = Instant::now();
        let mut gateway = Gateway::new(codec);
        let mut bus = bus;
        for r in io_cycle::boot(&clock, &mut can, &mut bus, &mut gateway)? {
            if let Ok(s) = r.outcome {
                tracing::debug!(device = %r.name, node = r.node.get(), boot_s = s, "device booted");
            }
            // A device whose scale is not its file's is computed with as it
            // says; told, since its file is then wrong.
            let file = bus.node(&r.name).map(|n| &n.device);
            for (object, v) in &r.read {
                let default = file.and_then(|d| d.entry(*object)).and_then(|e| e.default);
                if default != Some(*v) {
                    tracing::info!(device = %r.name, %object, read = v, file_default = ?default, "device scaling differs from its description; using the device's");
                }
            }
        }
        tracing::info!(
            devices = bus.nodes.len(),
            boot_s = started.elapsed().as_secs_f64(),
            "CANopen bus booted"
        );
        let io = IoCycle::new(params, gateway, &clock);
        let histogram = || Histogram::<u64>::new_with_bounds(1, 60_000_000, 3).context("histogram");
        Ok(Self {
            io,
            clock,
            can,
            chain,
            timing,
            latency_us: histogram()?,
            jitter_us: histogram()?,
            cycle_log: ctx.cycle_log(&io_cycle::MARKS),
            report: args.report.clone(),
            started: Instant::now(),
            // An episode ends after a second without it.
            no_command: Episode::new(ctx.cfg.rate_hz.round() as u64),
            frames_missing: Episode::new(ctx.cfg.rate_hz.round() as u64),
            // A restarted io holds only for faults still to come.
            hold_after: if realtime {
                Vec::new()
            } else {
                let mut t: Vec<u64> = args
                    .hold_after
                    .iter()
                    .copied()
                    .filter(|t| *t >= args.first_tick.unwrap_or(0))
                    .collect();
                t.sort_unstable();
                t.reverse();
                t
            },
        })
    }

    fn cycle(&mut self, ctx: &mut Context) -> Result<Flow> {
        if self.io.finished() {
            return Ok(Flow::Done);
        }
        let c = self.io.cycle(&self.clock, &mut self.can, &mut self.chain)?;
        if self.hold_after.last().is_some_and(|t| *t <= c.tick) {
            while self.hold_after.last().is_some_and(|t| *t <= c.tick) {
                self.hold_after.pop();
            }
            tracing::debug!(tick = c.tick, "stopped for the process fault due now");
            // SAFETY: raise(3) on this process; the supervisor continues it.
            unsafe { libc::raise(libc::SIGSTOP) };
        }
        if c.skipped_before > 0 {
            tracing::warn!(
                tick = c.tick,
                skip = c.skipped_before,
                "io was not running; skipped the lost ticks"
            );
        }
        if !c.complete {
            tracing::debug!(tick = c.tick, "sensor frames missing this cycle");
        }
        match self.frames_missing.observe(!c.complete, c.tick) {
            Some(Edge::Began) => tracing::warn!(tick = c.tick, "sensor frames missing"),
            Some(Edge::Ended { ticks }) => {
                tracing::info!(
                    tick = c.tick,
                    cycles = ticks,
                    "sensor frames complete again"
                )
            }
            None => {}
        }
        for event in self.io.bus_events() {
            if event.is_fault() {
                tracing::warn!(tick = c.tick, "CANopen: {event}");
            } else {
                tracing::info!(tick = c.tick, "CANopen: {event}");
            }
        }
        if c.command_missing {
            tracing::debug!(tick = c.tick, "no command in time: fallback motor frames");
        }
        match self.no_command.observe(c.command_missing, c.tick) {
            Some(Edge::Began) => tracing::warn!(
                tick = c.tick,
                "no command from the controller in time: io sends its safe fallback"
            ),
            Some(Edge::Ended { ticks }) => {
                tracing::info!(
                    tick = c.tick,
                    cycles = ticks,
                    "the controller's commands are back"
                )
            }
            None => {}
        }
        for (event, at) in c.marks.iter().enumerate().filter(|(_, at)| **at > 0) {
            self.cycle_log.mark_at(c.tick, event, *at);
        }
        let cycle_us = c.latency_ns / 1000;
        self.latency_us.saturating_record(cycle_us);
        if let Some(j) = c.jitter_ns {
            self.jitter_us.saturating_record(j / 1000);
        }
        self.timing.send_quietly(CycleTiming {
            header: Header::new(CycleTiming::VERSION, c.tick, c.stamp_ns),
            latency_us: cycle_us as f64,
            deadline_missed: u8::from(c.deadline_missed),
            command_missing: u8::from(c.command_missing),
            _reserved: [0; 6],
        })?;
        // A heartbeat once a second of wall time (ticks may skip after an outage).
        ctx.beat(state::READY, c.tick);
        self.io.pace(&self.clock);
        ctx.deadline_misses = self.io.counters().deadline_misses;
        Ok(if self.io.finished() {
            Flow::Done
        } else {
            Flow::Continue
        })
    }

    fn stop(self) -> Result<u64> {
        let tick = self.io.tick();
        let n = self.io.counters();
        let wall_s = self.started.elapsed().as_secs_f64();
        self.cycle_log.finish()?;
        let e = self.io.can_errors();
        tracing::info!(
            ticks = tick,
            wall_s,
            deadline_misses = n.deadline_misses,
            missing_commands = n.missing_commands,
            incomplete_cycles = n.incomplete_cycles,
            can_errors = e.total(),
            "io cycles ended"
        );
        if let Some(path) = &self.report {
            let pct = |h: &Histogram<u64>, q: f64| {
                if h.is_empty() {
                    0
                } else {
                    h.value_at_quantile(q)
                }
            };
            let percentiles = |h: &Histogram<u64>| Percentiles {
                p50: pct(h, 0.5),
                p99: pct(h, 0.99),
                p999: pct(h, 0.999),
                max: h.max(),
            };
            let report = IoReport {
                ticks: tick,
                wall_s,
                realtime: self.io.params().realtime,
                deadline_misses: n.deadline_misses,
                missing_commands: n.missing_commands,
                stale_commands: n.stale_commands,
                late_frames: n.late_frames,
                incomplete_cycles: n.incomplete_cycles,
                skipped_ticks: n.skipped_ticks,
                rejected_commands: self.chain.commands.rejected(),
                latency_us: percentiles(&self.latency_us),
                sync_jitter_us: percentiles(&self.jitter_us),
                can_errors: e,
            };
            service::files::write_json(path, &report)?;
        }
        Ok(tick)
    }
}

impl Replay {
    fn start(ctx: &mut Context, args: &IoArgs, log: &std::path::Path) -> Result<Self> {
        let bytes = bounded::read(log, bounded::LOG_MAX_BYTES)
            .map_err(|e| anyhow::anyhow!("{}: {e}", log.display()))?;
        let drive =
            drive_log::DriveLog::read(&bytes).with_context(|| format!("{}", log.display()))?;
        let (mut ticks, _) = drive_log::by_tick(&drive.entries);
        ticks.truncate(args.ticks.unwrap_or(u64::MAX).min(usize::MAX as u64) as usize);
        tracing::info!(log = %log.display(), ticks = ticks.len(), "replaying a drive");
        Ok(Self {
            ticks: ticks.into_iter(),
            chain: bus_chain(ctx)?,
            truth: ctx.bus.publisher::<PlantTruth>(&topics::TRUTH)?,
            budget: Duration::from_secs_f64(ctx.cfg.supervision.lockstep_budget_ms * 1e-3),
            report: args.report.clone(),
            started: Instant::now(),
            sent: 0,
            missing_commands: 0,
        })
    }

    fn cycle(&mut self, ctx: &mut Context) -> Result<Flow> {
        let Some(r) = self.ticks.next() else {
            return Ok(Flow::Done);
        };
        let Some(s) = r.sensors else {
            return Ok(Flow::Continue);
        };
        let tick = r.tick;
        let t = r
            .truth
            .unwrap_or_else(|| PlantTruth::unknown(tick, s.header.stamp_ns));
        self.truth.send_quietly(t)?;
        self.chain.publish(s)?;
        if self.chain.recv_command(self.budget)?.is_none() {
            self.missing_commands += 1;
        }
        self.sent += 1;
        ctx.beat(state::READY, tick);
        Ok(Flow::Continue)
    }

    fn stop(self) -> Result<u64> {
        tracing::info!(
            ticks = self.sent,
            missing_commands = self.missing_commands,
            "replay ended"
        );
        if let Some(path) = &self.report {
            let report = IoReport {
                ticks: self.sent,
                wall_s: self.started.elapsed().as_secs_f64(),
                realtime: false,
                missing_commands: self.missing_commands,
                rejected_commands: self.chain.commands.rejected(),
                ..IoReport::default()
            };
            service::files::write_json(path, &report)?;
        }
        Ok(self.sent)
    }
}

/// The chain over the bus: sensor samples out, the controller's commands in.
struct BusChain {
    sensors: ipc::Publisher<SensorSample>,
    commands: ipc::Subscriber<MotorCommand>,
    /// The command is due right after the sensors go out: time-triggered,
    /// io polls for it (no wake-up), then waits for the event.
    waiter: ipc::Waiter,
}

/// The CAN transport with the time-triggered wait in front: the devices'
/// frames are due right after SYNC, so a transport that can look without a
/// system call (the simulated bus's shared memory) is polled first.
struct PolledCan {
    inner: Box<dyn Transport>,
    waiter: ipc::Waiter,
}

impl Transport for PolledCan {
    fn send(&mut self, frame: &msgs::CanFrame) -> Result<(), can::TransportError> {
        self.inner.send(frame)
    }
    fn flush(&mut self) -> Result<(), can::TransportError> {
        self.inner.flush()
    }
    fn flush_unannounced(&mut self) -> Result<(), can::TransportError> {
        self.inner.flush_unannounced()
    }
    fn recv_timeout(
        &mut self,
        timeout: Duration,
    ) -> Result<Option<msgs::CanFrame>, can::TransportError> {
        if !timeout.is_zero() && self.inner.ready() == Some(false) {
            let deadline = monotonic_ns().saturating_add(timeout.as_nanos() as u64);
            let inner = &mut self.inner;
            self.waiter
                .poll(None, deadline, || inner.ready() != Some(false));
            let left = deadline.saturating_sub(monotonic_ns());
            return self.inner.recv_timeout(Duration::from_nanos(left));
        }
        self.inner.recv_timeout(timeout)
    }
    fn ready(&mut self) -> Option<bool> {
        self.inner.ready()
    }
    fn burst_ended(&self) -> bool {
        self.inner.burst_ended()
    }
    fn marks_bursts(&self) -> bool {
        self.inner.marks_bursts()
    }
}

impl Chain for BusChain {
    fn publish(&mut self, sample: SensorSample) -> Result<(), CycleError> {
        self.sensors
            .send(sample)
            .map(|_| ())
            .map_err(|e| CycleError::Chain(e.to_string()))
    }

    fn recv_command(&mut self, timeout: Duration) -> Result<Option<MotorCommand>, CycleError> {
        self.commands
            .recv_within(&self.waiter, timeout)
            .map_err(|e| CycleError::Chain(e.to_string()))
    }
}
