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
//! Without a command in time io sends zero torque itself, braking when the
//! chair is slow or on a slope (by its own encoders and raw inclinometer,
//! `onboard::control::fallback_brake`). When io itself was not running (a
//! stall, a restart) it does not replay the lost cycles: it skips to the tick
//! wall time has reached, and the simulated chair advances through them.

use anyhow::{Context as _, Result};
use bus::{CanSide, topics};
use can::{Codec, Gateway, Transport, TransportKind};
use clap::Parser;
use hdrhistogram::Histogram;
use msgs::{CycleTiming, Header, Message, MotorCommand, SensorSample};
use service::files::{IoReport, Percentiles};
use service::{CommonArgs, Context, ServiceId, state};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(name = "chair-io", version, about = "Clock master and CAN gateway")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Stop after this many cycles [default: the scenario's duration; forever without a scenario]
    #[arg(long)]
    ticks: Option<u64>,
    /// Write timing and error counters as JSON here on exit
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// First tick to send (a restarted io carries on where the last one stopped)
    #[arg(long, default_value_t = 0)]
    first_tick: u64,
}

fn main() -> std::process::ExitCode {
    service::exit_code("chair-io", run(Args::parse()))
}

use service::cycle_log::monotonic_ns;

/// Sleep until the absolute CLOCK_MONOTONIC time `t_ns` (no drift accumulates).
fn sleep_until(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: valid timespec, null remainder is allowed with TIMER_ABSTIME.
    while unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    } == libc::EINTR
    {}
}

#[derive(Default)]
struct Counters {
    incomplete_cycles: u64,
    missing_commands: u64,
    stale_commands: u64,
    skipped_ticks: u64,
    /// Sensor frames that came after their cycle's window.
    late_frames: u64,
}

/// io's own view of the chair, for its fallback when no command comes:
/// speed from the encoders, slope from the raw inclinometers.
struct Fallback {
    metres_per_count: f64,
    period_s: f64,
    last_counts: Option<[i32; 2]>,
    speed_mps: f64,
}

impl Fallback {
    fn observe(&mut self, s: &SensorSample) {
        use msgs::SensorStatus;
        let counts = [s.encoder_left_counts, s.encoder_right_counts];
        let encoders = SensorStatus::ENCODER_LEFT | SensorStatus::ENCODER_RIGHT;
        if !s.status.contains(encoders) {
            self.speed_mps = f64::NAN;
            self.last_counts = None;
            return;
        }
        if let Some(last) = self.last_counts {
            let d = f64::from(counts[0].wrapping_sub(last[0]))
                + f64::from(counts[1].wrapping_sub(last[1]));
            self.speed_mps = 0.5 * d * self.metres_per_count / self.period_s;
        }
        self.last_counts = Some(counts);
    }

    fn brake(&self, p: &onboard::params::SafetyParams, s: &SensorSample) -> bool {
        use msgs::SensorStatus;
        let slope = if s.status.contains(SensorStatus::INCL1) {
            Some(s.incl1_rad)
        } else if s.status.contains(SensorStatus::INCL2) {
            Some(s.incl2_rad)
        } else {
            None
        };
        onboard::control::fallback_brake(p, self.speed_mps, slope)
    }
}

fn run(args: Args) -> Result<()> {
    let mut ctx = Context::start(ServiceId::Io, &args.common)?;
    let realtime = ctx.args.realtime;
    let period_ns = (ctx.cfg.period_s() * 1e9).round() as u64;
    let period = Duration::from_nanos(period_ns);
    let ticks = match args.ticks {
        Some(n) => Some(n),
        None => ctx.run_ticks()?,
    };
    let mut can: Box<dyn Transport> = match ctx.cfg.can.transport {
        TransportKind::Sim => Box::new(ctx.bus.sim_can(CanSide::Gateway)?),
        TransportKind::Socketcan => {
            Box::new(can::socket::SocketTransport::open(&ctx.cfg.can.interface)?)
        }
    };
    let mut gateway = Gateway::new(Codec::new(&ctx.cfg.can.frames));
    let sensors = ctx.bus.publisher::<SensorSample>(&topics::SENSORS)?;
    // Only the controller's node may drive the motors.
    let controller_node = format!("{}/{}", ctx.args.prefix, ServiceId::Controller.name());
    let commands = ctx
        .bus
        .subscriber::<MotorCommand>(&topics::COMMAND)?
        .only_from_node(&controller_node);
    // Read by recorders only: published without waking anyone.
    let timing = ctx.bus.publisher::<CycleTiming>(&topics::TIMING)?;
    // Real time: inputs must be in within the period. Lockstep: see InputBudget.
    let mut budget = service::InputBudget::new(&ctx, period, 1.0);
    let lockstep_gap = Duration::from_secs_f64(ctx.cfg.supervision.lockstep_budget_ms * 1e-3);
    let mut fallback = Fallback {
        metres_per_count: std::f64::consts::TAU * ctx.cfg.chair.wheel_radius_m
            / f64::from(ctx.cfg.sensors.encoder.counts_per_rev.max(1)),
        period_s: ctx.cfg.period_s(),
        last_counts: None,
        speed_mps: f64::NAN,
    };
    let mut latency_us =
        Histogram::<u64>::new_with_bounds(1, 60_000_000, 3).context("histogram")?;
    let mut jitter_us = Histogram::<u64>::new_with_bounds(1, 60_000_000, 3).context("histogram")?;
    let mut n = Counters::default();
    let mut cycle_log = ctx.cycle_log(&[
        "sync",
        "frames_in",
        "sensors_published",
        "command_received",
        "frames_sent",
    ]);
    ctx.health(state::READY, 0);
    tracing::info!(
        ?ticks,
        realtime,
        rate_hz = ctx.cfg.rate_hz,
        "io ready, starting SYNC"
    );

    let mut tick = args.first_tick;
    let last_tick = ticks.map_or(u64::MAX, |n| n.saturating_sub(1));
    // Deadlines follow the tick numbering, also for a restarted io.
    let t0 = monotonic_ns().saturating_sub(tick * period_ns);
    let started = Instant::now();
    let mut last_sync_ns = None;
    // Start and allowed wait of the last cycle.
    let mut last_cycle: Option<(Instant, Duration)> = None;
    while ticks.is_none_or(|n| tick < n) && !ctx.stop_requested() {
        // Lockstep: time io did not run (it was stopped) passes for the chair too.
        if let Some((start, waited)) = last_cycle
            && !realtime
            && start.elapsed() > waited + lockstep_gap
        {
            let skip = ((start.elapsed() - waited).as_nanos() as u64 / period_ns)
                .min(last_tick.saturating_sub(tick));
            tracing::warn!(tick, skip, "io was not running; skipping the lost ticks");
            n.skipped_ticks += skip;
            tick += skip;
        }
        let sync_ns = monotonic_ns();
        if let Some(prev) = last_sync_ns
            && realtime
        {
            let dt = sync_ns.saturating_sub(prev) as i64 - period_ns as i64;
            jitter_us.saturating_record(dt.unsigned_abs() / 1000);
        }
        last_sync_ns = Some(sync_ns);
        let stamp_ns = if realtime { sync_ns } else { tick * period_ns };
        // Whatever is still queued answered an earlier SYNC too late; taken
        // for this cycle it would date every later sample one period wrong.
        while let Some(f) = can.recv_timeout(Duration::ZERO)? {
            if gateway.on_late_frame(&f) {
                n.late_frames += 1;
            }
        }
        let cycle_start = Instant::now();
        cycle_log.mark(tick, 0);
        can.send(&gateway.sync(tick, stamp_ns))?;
        can.flush()?;

        // The cycle's sensor frames: until the devices' burst has ended (the
        // simulated bus marks it), or all are in (a real bus), or the sensor
        // window closes. A silent device must not eat the controller's time.
        let wait_budget = budget.wait();
        let sensor_window = if realtime {
            wait_budget.mul_f64(ctx.cfg.can.sensor_window_fraction)
        } else {
            wait_budget
        };
        // Lockstep waits the budget for the frames and again for the command.
        last_cycle = Some((cycle_start, 2 * wait_budget));
        let mut complete = false;
        let mut heard = false;
        loop {
            let left = sensor_window.saturating_sub(cycle_start.elapsed());
            let Some(f) = can.recv_timeout(left)? else {
                break;
            };
            heard = true;
            complete = gateway.on_frame(&f);
            if can.burst_ended() || (complete && !can.marks_bursts()) {
                break;
            }
        }
        if !complete {
            n.incomplete_cycles += 1;
            tracing::debug!(tick, "sensor frames missing this cycle");
        }
        if complete {
            cycle_log.mark(tick, 1);
        }
        let sample = gateway.sample();
        fallback.observe(&sample);
        // Marked as handed to the bus (a receiver may run before a later mark).
        cycle_log.mark(tick, 2);
        sensors.send(sample)?;

        // The controller's command for this tick, until the period ends (real
        // time) or the budget passes again (lockstep); an older one is stale.
        let (command_start, command_wait) = if realtime {
            (cycle_start, wait_budget)
        } else {
            (Instant::now(), wait_budget)
        };
        let command = loop {
            let left = command_wait.saturating_sub(command_start.elapsed());
            match commands.recv_timeout(left)? {
                Some(c) if c.header.tick == tick => break Some(c),
                Some(_) => n.stale_commands += 1,
                None => break None,
            }
        };
        if command.is_some() {
            cycle_log.mark(tick, 3);
        }
        // Lost is a chain that does not answer; a missing device frame is
        // the estimator's to flag.
        budget.arrived(heard && command.is_some());
        let frames = match &command {
            Some(c) => gateway.command_frames(Some(c), tick),
            None => {
                n.missing_commands += 1;
                tracing::debug!(tick, "no command in time: fallback motor frames");
                gateway.fallback_frames(tick, fallback.brake(&ctx.cfg.safety, &sample))
            }
        };
        for f in frames {
            can.send(&f)?;
        }
        can.flush()?;
        cycle_log.mark(tick, 4);
        let cycle_us = (monotonic_ns() - sync_ns) / 1000;
        latency_us.saturating_record(cycle_us);
        let missed = realtime && monotonic_ns() > t0 + (tick + 1) * period_ns;
        timing.send_quietly(CycleTiming {
            header: Header::new(CycleTiming::VERSION, tick, stamp_ns),
            latency_us: cycle_us as f64,
            deadline_missed: u8::from(missed),
            command_missing: u8::from(command.is_none()),
            _reserved: [0; 6],
        })?;

        // A heartbeat once a second of wall time (ticks may skip after an outage).
        ctx.beat(state::READY, tick);
        tick += 1;
        if realtime {
            let next = t0 + tick * period_ns;
            let now = monotonic_ns();
            if now > next {
                ctx.deadline_misses += 1;
                // More than a whole period late (io was stalled): skip to
                // now, but never past the run's last tick, which always goes
                // out (the evaluation needs the chair's state at the end).
                let behind = ((now - next) / period_ns).min(last_tick.saturating_sub(tick));
                if behind > 0 {
                    n.skipped_ticks += behind;
                    tick += behind;
                }
            } else {
                sleep_until(next);
            }
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    cycle_log.finish()?;
    let e = gateway.errors();
    tracing::info!(
        ticks = tick,
        wall_s,
        deadline_misses = ctx.deadline_misses,
        missing_commands = n.missing_commands,
        incomplete_cycles = n.incomplete_cycles,
        can_errors = e.total(),
        "io done"
    );
    if let Some(path) = &args.report {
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
            realtime,
            deadline_misses: ctx.deadline_misses,
            missing_commands: n.missing_commands,
            stale_commands: n.stale_commands,
            late_frames: n.late_frames,
            incomplete_cycles: n.incomplete_cycles,
            skipped_ticks: n.skipped_ticks,
            rejected_commands: commands.rejected(),
            latency_us: percentiles(&latency_us),
            sync_jitter_us: percentiles(&jitter_us),
            can_errors: e,
        };
        service::files::write_json(path, &report)?;
    }
    ctx.health(state::DONE, tick);
    Ok(())
}
