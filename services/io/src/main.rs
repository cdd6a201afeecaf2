//! `chair-io`: the clock master and CAN gateway. Each cycle it sends SYNC,
//! gathers the cycle's sensor frames, publishes one sensor sample, waits for
//! the controller's command of that tick and sends it as motor frames (or the
//! safe command: zero torque, brake, when none came in time).
//!
//! Lockstep: the next SYNC goes out as soon as the command has gone out, so a
//! run is deterministic and much faster than real time. Real time: SYNC on
//! absolute deadlines of CLOCK_MONOTONIC; a cycle that overruns its deadline
//! is counted.

use anyhow::{Context as _, Result};
use bus::{CanSide, topics};
use can::{Codec, Gateway, Transport, TransportKind};
use clap::Parser;
use hdrhistogram::Histogram;
use msgs::{CycleTiming, Header, Message, MotorCommand, SensorSample};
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
}

fn main() -> std::process::ExitCode {
    service::exit_code("chair-io", run(Args::parse()))
}

fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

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
}

fn run(args: Args) -> Result<()> {
    let mut ctx = Context::start(ServiceId::Io, &args.common)?;
    let realtime = ctx.args.realtime;
    let period_ns = (ctx.cfg.period_s() * 1e9).round() as u64;
    let period = Duration::from_nanos(period_ns);
    let ticks = match (args.ticks, &ctx.scenario) {
        (Some(n), _) => Some(n),
        (None, Some(s)) => Some(model::sim::ticks_of(&ctx.cfg, s)),
        (None, None) => None,
    };
    let mut can: Box<dyn Transport> = match ctx.cfg.can.transport {
        TransportKind::Sim => Box::new(ctx.bus.sim_can(CanSide::Gateway)?),
        TransportKind::Socketcan => {
            Box::new(can::socket::SocketTransport::open(&ctx.cfg.can.interface)?)
        }
    };
    let mut gateway = Gateway::new(Codec::new(&ctx.cfg.can.frames));
    let sensors = ctx.bus.publisher::<SensorSample>(&topics::SENSORS)?;
    let commands = ctx.bus.subscriber::<MotorCommand>(&topics::COMMAND)?;
    // Read by recorders only: published without waking anyone.
    let timing = ctx.bus.publisher::<CycleTiming>(&topics::TIMING)?;
    // Lockstep never gives up on a healthy set; the bound only stops a hang.
    let wait_budget = if realtime {
        period
    } else {
        Duration::from_secs(2)
    };
    let heartbeat_ticks = ctx.cfg.rate_hz.round().max(1.0) as u64;
    let mut latency_us =
        Histogram::<u64>::new_with_bounds(1, 60_000_000, 3).context("histogram")?;
    let mut jitter_us = Histogram::<u64>::new_with_bounds(1, 60_000_000, 3).context("histogram")?;
    let mut n = Counters::default();
    ctx.health(state::READY, 0);
    tracing::info!(
        ?ticks,
        realtime,
        rate_hz = ctx.cfg.rate_hz,
        "io ready, starting SYNC"
    );

    let t0 = monotonic_ns();
    let started = Instant::now();
    let mut last_sync_ns = None;
    let mut tick = 0u64;
    while ticks.is_none_or(|n| tick < n) && !ctx.stop_requested() {
        let sync_ns = monotonic_ns();
        if let Some(prev) = last_sync_ns
            && realtime
        {
            let dt = sync_ns.saturating_sub(prev) as i64 - period_ns as i64;
            jitter_us.saturating_record(dt.unsigned_abs() / 1000);
        }
        last_sync_ns = Some(sync_ns);
        let stamp_ns = if realtime { sync_ns } else { tick * period_ns };
        let cycle_start = Instant::now();
        can.send(&gateway.sync(tick, stamp_ns))?;
        can.flush()?;

        // The cycle's sensor frames, until all are in or the budget is spent.
        let mut complete = false;
        while !complete {
            let left = wait_budget.saturating_sub(cycle_start.elapsed());
            match can.recv_timeout(left)? {
                Some(f) => complete = gateway.on_frame(&f),
                None => break,
            }
        }
        if !complete {
            n.incomplete_cycles += 1;
            tracing::debug!(tick, "sensor frames missing this cycle");
        }
        sensors.send(gateway.sample())?;

        // The controller's command for this tick; an older one is stale.
        let command = loop {
            let left = wait_budget.saturating_sub(cycle_start.elapsed());
            match commands.recv_timeout(left)? {
                Some(c) if c.header.tick == tick => break Some(c),
                Some(_) => n.stale_commands += 1,
                None => break None,
            }
        };
        if command.is_none() {
            n.missing_commands += 1;
            tracing::debug!(tick, "no command in time: safe motor frames");
        }
        for f in gateway.command_frames(command.as_ref(), tick) {
            can.send(&f)?;
        }
        can.flush()?;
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

        if tick.is_multiple_of(heartbeat_ticks) {
            ctx.health(state::READY, tick);
        }
        tick += 1;
        if realtime {
            let next = t0 + tick * period_ns;
            if monotonic_ns() > next {
                ctx.deadline_misses += 1;
            } else {
                sleep_until(next);
            }
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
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
        let report = serde_json::json!({
            "ticks": tick,
            "wall_s": wall_s,
            "realtime": realtime,
            "deadline_misses": ctx.deadline_misses,
            "missing_commands": n.missing_commands,
            "stale_commands": n.stale_commands,
            "incomplete_cycles": n.incomplete_cycles,
            "latency_us": {
                "p50": pct(&latency_us, 0.5), "p99": pct(&latency_us, 0.99),
                "p999": pct(&latency_us, 0.999), "max": latency_us.max(),
            },
            "sync_jitter_us": {
                "p50": pct(&jitter_us, 0.5), "p99": pct(&jitter_us, 0.99), "max": jitter_us.max(),
            },
            "can_errors": {
                "unknown_id": e.unknown_id, "wrong_dlc": e.wrong_dlc,
                "out_of_range": e.out_of_range, "unencodable": e.unencodable,
            },
        });
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    ctx.health(state::DONE, tick);
    Ok(())
}
