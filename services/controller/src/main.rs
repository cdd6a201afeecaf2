//! `chair-controller`: wakes on each estimate, pairs it with the sensor sample
//! of the same tick, runs the controller and safety layer of the physics core,
//! publishes the motor command (the only publisher `chair/command` admits) and
//! its telemetry.

use anyhow::Result;
use bus::topics;
use clap::Parser;
use model::control::Controller;
use msgs::{ControllerTelemetry, Estimate, MotorCommand, SensorSample};
use service::{CommonArgs, Context, ServiceId, Silence, state};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "chair-controller",
    version,
    about = "Adaptive assist, baselines and safety layer"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    service::exit_code("chair-controller", run(Args::parse()))
}

/// Sensor samples waiting for their estimate, by tick.
const PENDING: usize = 16;

fn run(args: Args) -> Result<()> {
    let mut ctx = Context::start(ServiceId::Controller, &args.common)?;
    let mut controller = Controller::new(&ctx.cfg);
    // The command publisher first: a second controller fails here, before anything else.
    let commands = ctx.bus.publisher::<MotorCommand>(&topics::COMMAND)?;
    let telemetry = ctx.bus.publisher::<ControllerTelemetry>(&topics::CONTROL)?;
    let sensors = ctx.bus.subscriber::<SensorSample>(&topics::SENSORS)?;
    let estimates = ctx.bus.subscriber::<Estimate>(&topics::ESTIMATE)?;
    let period = Duration::from_secs_f64(ctx.cfg.period_s());
    let silence = (period * 5).max(Duration::from_millis(100));
    // Never wait on the sensor sample beyond one cycle in real time.
    let pair_wait = if ctx.args.realtime {
        period
    } else {
        Duration::from_secs(1)
    };
    let heartbeat_ticks = ctx.cfg.rate_hz.round().max(1.0) as u64;
    ctx.health(state::READY, 0);
    tracing::info!(mode = controller.mode().name(), "controller ready");
    let mut pending: [Option<SensorSample>; PENDING] = [None; PENDING];
    // Woken by each estimate; the deadline wakes us when the estimates stop.
    let ws = bus::waitset()?;
    let guard = estimates.attach_deadline(&ws, silence)?;
    let mut silence_of = Silence::default();
    while !ctx.stop_requested() {
        if bus::wait_or_deadline(&ws, &guard)? {
            silence_of.missed(&mut ctx, "estimate");
        }
        while let Some(e) = estimates.try_recv()? {
            let k = e.header.tick;
            silence_of.heard(k, "estimate");
            let slot = (k % PENDING as u64) as usize;
            let sample = loop {
                if let Some(s) = pending[slot].filter(|s| s.header.tick == k) {
                    break Some(s);
                }
                match sensors.recv_timeout(pair_wait)? {
                    Some(s) => pending[(s.header.tick % PENDING as u64) as usize] = Some(s),
                    None => break None,
                }
            };
            let Some(s) = sample else {
                ctx.stale_inputs += 1;
                tracing::warn!(
                    tick = k,
                    "estimate without its sensor sample; no command this tick"
                );
                continue;
            };
            let (command, tel) = controller.step(&s, &e);
            commands.send(command)?;
            telemetry.send(tel)?;
            if k.is_multiple_of(heartbeat_ticks) {
                ctx.health(state::READY, k);
            }
        }
    }
    let last_tick = silence_of.last_tick;
    tracing::info!(last_tick, "controller stopping");
    ctx.health(state::STOPPING, last_tick);
    Ok(())
}
