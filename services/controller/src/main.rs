//! `chair-controller`: wakes on each sensor sample from io, waits (briefly)
//! for the estimate of the same tick, runs the controller and safety layer of
//! the physics core, publishes the motor command (the only publisher
//! `chair/command` admits), its telemetry, and each change of the safety state
//! on `mode`. Without this tick's estimate it reuses the last one for up to
//! `safety.estimate_max_age_ticks` (degraded), then commands the safe stop:
//! io always gets a command while the controller lives (the pairing's rules
//! are `onboard::control::Pairing`, tested on fake time, run by `chair sim`).

use anyhow::{Context as _, Result};
use bus::topics;
use clap::Parser;
use msgs::{
    ControllerTelemetry, Estimate, Header, Message, ModeChange, MotorCommand, SensorSample,
};
use onboard::control::{Controller, EstimateSource, Paired, Pairing, step_paired};
use onboard::time::Clock;
use service::{CommonArgs, Context, InputBudget, ServiceId, Silence, state};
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
    /// Parameter estimates M,K,muM to start from (a restarted controller
    /// carries on from what the previous one last published)
    #[arg(long, value_name = "M,K,MU_M", value_parser = parse_phi)]
    resume_phi: Option<[f64; 3]>,
}

fn parse_phi(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [m, k, mu] if v.iter().all(|x| x.is_finite()) => Ok([m, k, mu]),
        _ => Err(format!("expected three finite numbers M,K,muM, got {s:?}")),
    }
}

fn main() -> std::process::ExitCode {
    service::exit_code("chair-controller", run(Args::parse()))
}

fn run(args: Args) -> Result<()> {
    let mut ctx = Context::start(ServiceId::Controller, &args.common)?;
    let mut controller = Controller::new(ctx.cfg.onboard());
    if let Some(phi) = args.resume_phi {
        controller.resume(phi);
        tracing::info!(?phi, "resuming from the last published parameter estimates");
    }
    // The command publisher first: a second controller fails here, before anything else.
    let commands = ctx.bus.publisher::<MotorCommand>(&topics::COMMAND)?;
    let telemetry = ctx.bus.publisher::<ControllerTelemetry>(&topics::CONTROL)?;
    let modes = ctx.bus.publisher::<ModeChange>(&topics::MODE)?;
    let sensors = ctx.bus.subscriber::<SensorSample>(&topics::SENSORS)?;
    let estimates = ctx.bus.subscriber::<Estimate>(&topics::ESTIMATE)?;
    let period = Duration::from_secs_f64(ctx.cfg.period_s());
    let silence = (period * 5).max(Duration::from_millis(100));
    // Half of io's wait, so the safe command still reaches io in time.
    let mut budget = InputBudget::new(&ctx, period / 2, 0.5);
    ctx.health(state::READY, 0);
    tracing::info!(mode = controller.mode().name(), "controller ready");
    // Woken by each sensor sample; the deadline wakes us when they stop.
    let ws = ctx.bus.waitset()?;
    let guard = sensors.attach_deadline(&ws, silence)?;
    let mut silence_of = Silence::default();
    let mut pairing = Pairing::default();
    let mut source = BusEstimates(estimates);
    let mut last_state = None;
    let mut cycle_log =
        ctx.cycle_log(&["sensors_received", "estimate_received", "command_published"]);
    while !ctx.stop_requested() {
        if bus::wait_or_deadline(&ws, &guard)? {
            silence_of.missed(&mut ctx, "sensor sample");
        }
        // Only the newest sample matters: io has moved on from older ones.
        let mut newest = None;
        while let Some(s) = sensors.try_recv()? {
            if newest.is_some() {
                ctx.stale_inputs += 1;
            }
            newest = Some(s);
        }
        let Some(s) = newest else { continue };
        let k = s.header.tick;
        cycle_log.mark(k, 0);
        silence_of.heard(k, "sensor sample");
        let paired = pairing.pair(k, budget.wait(), &mut source, &Monotonic)?;
        let current = matches!(paired, Paired::Current(_));
        if current {
            cycle_log.mark(k, 1);
        }
        budget.arrived(current);
        let (command, tel) = step_paired(&mut controller, &s, paired);
        // Marked as handed to the bus (io may run before a mark after the send).
        cycle_log.mark(k, 2);
        commands.send(command)?;
        telemetry.send(tel)?;
        if last_state != Some(command.safety) {
            let change = ModeChange {
                header: Header::new(ModeChange::VERSION, k, s.header.stamp_ns),
                reasons: tel.reasons,
                estimate_flags: pairing
                    .last()
                    .map_or(msgs::EstimateFlags::EMPTY, |e| e.flags),
                from: last_state.unwrap_or(command.safety),
                to: command.safety,
                mode: command.mode,
                _reserved: [0; 5],
            };
            modes.send(change).context("publishing the mode change")?;
            tracing::info!(
                tick = k,
                state = msgs::SafetyState::from_u8(command.safety).map_or("?", |s| s.name()),
                reasons = %tel.reasons.names(),
                "safety state changed"
            );
            last_state = Some(command.safety);
        }
        // A heartbeat once a second of wall time (ticks may skip after an outage).
        ctx.beat(state::READY, k);
    }
    let last_tick = silence_of.last_tick;
    cycle_log.finish()?;
    tracing::info!(last_tick, "controller stopping");
    ctx.health(state::STOPPING, last_tick);
    Ok(())
}

/// The estimate topic as the pairing's source.
struct BusEstimates(bus::Subscriber<Estimate>);

impl EstimateSource for BusEstimates {
    type Error = bus::BusError;
    fn try_recv(&mut self) -> Result<Option<Estimate>, bus::BusError> {
        self.0.try_recv()
    }
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<Estimate>, bus::BusError> {
        self.0.recv_timeout(timeout)
    }
}

/// CLOCK_MONOTONIC.
struct Monotonic;

impl Clock for Monotonic {
    fn now_ns(&self) -> u64 {
        service::cycle_log::monotonic_ns()
    }
    fn sleep_until_ns(&self, _t_ns: u64) {}
}
