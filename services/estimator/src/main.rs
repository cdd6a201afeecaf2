//! `chair-estimator`: wakes on each sensor sample (its one wake-up a cycle;
//! time-triggered, `[ipc] wait`, it polls from shortly before the sample is
//! due), runs the estimator of the physics core, publishes the estimate.
//! Reports silence on its input.

use anyhow::Result;
use bus::topics;
use clap::Parser;
use msgs::{Estimate, SensorSample};
use onboard::estimator::Estimator;
use service::{CommonArgs, Context, ServiceId, Silence, state};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "chair-estimator",
    version,
    about = "Slope, speed and acceleration estimation"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    service::exit_code("chair-estimator", run(Args::parse()))
}

fn run(args: Args) -> Result<()> {
    let mut ctx = Context::start(ServiceId::Estimator, &args.common)?;
    let mut estimator = Estimator::new(ctx.cfg.onboard())?;
    let sensors = ctx.bus.subscriber::<SensorSample>(&topics::SENSORS)?;
    let estimates = ctx.bus.publisher::<Estimate>(&topics::ESTIMATE)?;
    let period = Duration::from_secs_f64(ctx.cfg.period_s());
    // Silence longer than a few periods is reported (once per episode).
    let silence = (period * 5).max(Duration::from_millis(100));
    ctx.health(state::READY, 0);
    tracing::info!(mode = estimator.mode().name(), "estimator ready");
    // Woken by each sample (time-triggered: polled from shortly before it is
    // due); the deadline tells when the samples stop.
    let mut waiter = ctx.waiter();
    let mut next_tick = None;
    let mut silence_of = Silence::default();
    let mut cycle_log = ctx.cycle_log(&["sensors_received", "estimate_published"]);
    while !ctx.stop_requested() {
        let deadline = bus::monotonic_ns() + silence.as_nanos() as u64;
        if !sensors.wait_until(&waiter, next_tick, deadline)? && bus::monotonic_ns() >= deadline {
            silence_of.missed(&mut ctx, "sensor sample");
        }
        while let Some(s) = sensors.try_recv()? {
            let k = s.header.tick;
            let at = bus::monotonic_ns();
            waiter.arrived(k, at);
            next_tick = Some(k + 1);
            cycle_log.mark_at(k, 0, at);
            silence_of.heard(k, "sensor sample");
            let estimate = estimator.step(&s);
            // Marked as handed to the bus: a receiver on the other core may
            // run before this process gets to a mark after the send.
            cycle_log.mark(k, 1);
            estimates.send(estimate)?;
            // A heartbeat once a second of wall time (ticks may skip after an outage).
            ctx.beat(state::READY, s.header.tick);
        }
    }
    let last_tick = silence_of.last_tick;
    cycle_log.finish()?;
    tracing::info!(last_tick, "estimator stopping");
    ctx.health(state::STOPPING, last_tick);
    Ok(())
}
