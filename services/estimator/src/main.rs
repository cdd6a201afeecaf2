//! `chair-estimator`: wakes on each sensor sample, runs the estimator of the
//! physics core, publishes the estimate. Reports silence on its input.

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
    // Woken by each sample; the deadline wakes us when the samples stop.
    let ws = ctx.bus.waitset()?;
    let guard = sensors.attach_deadline(&ws, silence)?;
    let mut silence_of = Silence::default();
    let mut cycle_log = ctx.cycle_log(&["sensors_received", "estimate_published"]);
    while !ctx.stop_requested() {
        if bus::wait_or_deadline(&ws, &guard)? {
            silence_of.missed(&mut ctx, "sensor sample");
        }
        while let Some(s) = sensors.try_recv()? {
            let k = s.header.tick;
            cycle_log.mark(k, 0);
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
