//! `chair-controller`: wakes on each estimate (its one wake-up a cycle;
//! time-triggered, `[ipc] wait`, it polls from shortly before the estimate
//! is due), takes the sensor sample of the same tick (already there: io
//! published it before the estimator could answer), runs the controller and
//! safety layer of the physics core, publishes the motor command (the only
//! publisher `chair/command` admits), its telemetry, and each change of the
//! safety state on `mode`. A dead estimator wakes nobody: by a deadline on
//! the SYNC schedule (half a period after the SYNC, in real time) the
//! controller looks at the sensors anyway. Without this tick's estimate it
//! reuses the last one for up to `safety.estimate_max_age_ticks` (degraded),
//! then commands the safe stop: io always gets a command while the
//! controller lives (the pairing's rules are `onboard::control::Pairing`,
//! tested on fake time, run by `chair sim`).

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
    // Never woken by the sensors (io publishes them before the estimator can
    // answer, so this tick's are there when its estimate is): the estimate
    // is the controller's one wake-up a cycle.
    let sensors = ctx.bus.quiet_subscriber::<SensorSample>(&topics::SENSORS)?;
    let estimates = ctx.bus.subscriber::<Estimate>(&topics::ESTIMATE)?;
    let realtime = ctx.args.realtime;
    let period = Duration::from_secs_f64(ctx.cfg.period_s());
    let period_ns = period.as_nanos() as u64;
    let silence_ns = (period * 5).max(Duration::from_millis(100)).as_nanos() as u64;
    // Half of io's wait, so the safe command still reaches io in time.
    let mut budget = InputBudget::new(&ctx, period / 2, 0.5);
    ctx.health(state::READY, 0);
    tracing::info!(mode = controller.mode().name(), "controller ready");
    let mut waiter = ctx.waiter();
    // Real time: when each tick's SYNC went out (the sensor samples' stamps).
    let mut sync_due = bus::Due::new(period_ns);
    let mut next_tick: Option<u64> = None;
    let mut last_sensors_ns = bus::monotonic_ns();
    let mut silence_of = Silence::default();
    let mut pairing = Pairing::default();
    let mut source = BusEstimates(estimates);
    let mut last_state = None;
    let mut cycle_log =
        ctx.cycle_log(&["sensors_received", "estimate_received", "command_published"]);
    while !ctx.stop_requested() {
        // A dead estimator must not cost io its command: by this deadline the
        // controller looks at the sensors anyway. Real time: the budget after
        // the next SYNC is due; lockstep: half the budget, then (sensors
        // there) the whole budget again, so an estimator alive is never
        // passed over.
        let now = bus::monotonic_ns();
        let wait_ns = budget.wait().as_nanos() as u64;
        let deadline = match next_tick.and_then(|k| sync_due.of(k)) {
            Some(sync) if realtime => (sync + wait_ns).max(now),
            _ => now + wait_ns / 2,
        };
        let estimate_ready = source.0.wait_until(&waiter, next_tick, deadline)?;
        let woke = bus::monotonic_ns();
        let mut newest = newest_of(&sensors, &mut ctx.stale_inputs)?;
        if newest.is_none() && estimate_ready {
            // Kept as the last estimate, so the wait is not woken again by it.
            pairing.absorb(&mut source)?;
            // An estimate of a tick not answered yet: its sensor sample is on
            // its way (io hands it to the estimator and to us one after the
            // other, and we are not woken by it).
            if pairing
                .last()
                .is_some_and(|e| next_tick.is_none_or(|k| e.header.tick >= k))
            {
                waiter.spin(deadline, || sensors.has_sample().unwrap_or(true));
                newest = newest_of(&sensors, &mut ctx.stale_inputs)?;
            }
        }
        let Some(s) = newest else {
            // No sensor sample (the estimate, if one came, was of a tick
            // already answered): at the deadline, io is late or silent.
            if woke >= deadline {
                next_tick = next_tick.map(|k| k + 1);
                if woke.saturating_sub(last_sensors_ns) >= silence_ns {
                    silence_of.missed(&mut ctx, "sensor sample");
                }
            }
            continue;
        };
        let k = s.header.tick;
        last_sensors_ns = woke;
        next_tick = Some(k + 1);
        if realtime {
            sync_due.arrived(k, s.header.stamp_ns);
        }
        cycle_log.mark_at(k, 0, woke);
        silence_of.heard(k, "sensor sample");
        let wait = if realtime {
            Duration::from_nanos((s.header.stamp_ns + wait_ns).saturating_sub(woke))
        } else {
            budget.wait()
        };
        let paired = pairing.pair(k, wait, &mut source, &Monotonic)?;
        let current = matches!(paired, Paired::Current(_));
        if current {
            let at = if estimate_ready {
                woke
            } else {
                bus::monotonic_ns()
            };
            waiter.arrived(k, at);
            cycle_log.mark_at(k, 1, at);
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

/// The newest sensor sample waiting (io has moved on from older ones:
/// each one skipped counts as a stale input).
fn newest_of(
    sensors: &bus::Subscriber<SensorSample>,
    stale_inputs: &mut u64,
) -> Result<Option<SensorSample>> {
    let mut newest = None;
    while let Some(s) = sensors.try_recv()? {
        if newest.is_some() {
            *stale_inputs += 1;
        }
        newest = Some(s);
    }
    Ok(newest)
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
