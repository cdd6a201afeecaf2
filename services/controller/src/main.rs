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
use ipc::topics;
use msgs::{
    ControllerTelemetry, Estimate, Header, Message, ModeChange, MotorCommand, SensorSample,
};
use onboard::control::{Controller, EstimateSource, Paired, Pairing, step_paired};
use service::args::ControllerArgs;
use service::cycle_log::CycleLog;
use service::deadline::NoSensors;
use service::{Context, ControllerDeadlines, Flow, Monotonic, ServiceId, Silence, Task, state};
use std::time::Duration;

fn main() -> std::process::ExitCode {
    service::task::main::<ControllerTask>()
}

struct ControllerTask {
    controller: Controller,
    commands: ipc::Publisher<MotorCommand>,
    telemetry: ipc::Publisher<ControllerTelemetry>,
    modes: ipc::Publisher<ModeChange>,
    sensors: ipc::Subscriber<SensorSample>,
    source: BusEstimates,
    deadlines: ControllerDeadlines,
    waiter: ipc::Waiter,
    silence_of: Silence,
    pairing: Pairing,
    last_state: Option<u8>,
    cycle_log: CycleLog,
    clock: Monotonic,
}

impl Task for ControllerTask {
    const ID: ServiceId = ServiceId::Controller;
    const ABOUT: &'static str = "Adaptive assist, baselines and safety layer";
    type Args = ControllerArgs;

    fn start(ctx: &mut Context, args: ControllerArgs) -> Result<Self> {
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
        let period = Duration::from_secs_f64(ctx.cfg.period_s());
        // Half of io's wait, so the safe command still reaches io in time.
        let budget = ctx.input_budget(period / 2, 0.5);
        let clock = ctx.clock();
        Ok(Self {
            controller,
            commands,
            telemetry,
            modes,
            sensors,
            source: BusEstimates(estimates),
            deadlines: ControllerDeadlines::new(
                ctx.args.realtime,
                period,
                budget,
                ipc::monotonic_ns(),
            ),
            waiter: ctx.waiter(),
            silence_of: Silence::default(),
            pairing: Pairing::default(),
            last_state: None,
            cycle_log: ctx.cycle_log(&[
                "sensors_received",
                "estimate_received",
                "command_published",
            ]),
            clock,
        })
    }

    fn describe(&self) -> String {
        format!("control {}", self.controller.mode().name())
    }

    fn cycle(&mut self, ctx: &mut Context) -> Result<Flow> {
        let deadline = self.deadlines.deadline_ns(ipc::monotonic_ns());
        let next_tick = self.deadlines.next_tick();
        let estimate_ready = self
            .source
            .0
            .wait_until(&self.waiter, next_tick, deadline)?;
        let woke = ipc::monotonic_ns();
        let mut newest = newest_of(&self.sensors, &mut ctx.stale_inputs)?;
        if newest.is_none() && estimate_ready {
            // Kept as the last estimate, so the wait is not woken again by it.
            self.pairing.absorb(&mut self.source)?;
            if self
                .pairing
                .last()
                .is_some_and(|e| self.deadlines.sample_on_its_way(e.header.tick))
            {
                let sensors = &self.sensors;
                self.waiter
                    .spin(deadline, || sensors.has_sample().unwrap_or(true));
                newest = newest_of(&self.sensors, &mut ctx.stale_inputs)?;
            }
        }
        let Some(s) = newest else {
            // No sensor sample (the estimate, if one came, was of a tick
            // already answered): at the deadline, io is late or silent.
            if self.deadlines.no_sensors(woke, deadline) == NoSensors::Silent {
                self.silence_of.missed(ctx, "sensor sample");
            }
            return Ok(Flow::Continue);
        };
        let k = s.header.tick;
        let wait = self.deadlines.sensors(k, s.header.stamp_ns, woke);
        self.cycle_log.mark_at(k, 0, woke);
        self.silence_of.heard(k, "sensor sample");
        let paired = self.pairing.pair(k, wait, &mut self.source, &self.clock)?;
        let current = matches!(paired, Paired::Current(_));
        if current {
            let at = if estimate_ready {
                woke
            } else {
                ipc::monotonic_ns()
            };
            self.waiter.arrived(k, at);
            self.cycle_log.mark_at(k, 1, at);
        }
        self.deadlines.paired(current);
        let (command, tel) = step_paired(&mut self.controller, &s, paired);
        // Marked as handed to the bus (io may run before a mark after the send).
        self.cycle_log.mark(k, 2);
        self.commands.send(command)?;
        self.telemetry.send(tel)?;
        if self.last_state != Some(command.safety) {
            let change = ModeChange {
                header: Header::new(ModeChange::VERSION, k, s.header.stamp_ns),
                reasons: tel.reasons,
                estimate_flags: self
                    .pairing
                    .last()
                    .map_or(msgs::EstimateFlags::EMPTY, |e| e.flags),
                from: self.last_state.unwrap_or(command.safety),
                to: command.safety,
                mode: command.mode,
                _reserved: [0; 5],
            };
            self.modes
                .send(change)
                .context("publishing the mode change")?;
            tracing::info!(
                tick = k,
                state = msgs::SafetyState::from_u8(command.safety).map_or("?", |s| s.name()),
                reasons = %tel.reasons.names(),
                "safety state changed"
            );
            self.last_state = Some(command.safety);
        }
        // A heartbeat once a second of wall time (ticks may skip after an outage).
        ctx.beat(state::READY, k);
        Ok(Flow::Continue)
    }

    fn stop(self, _ctx: &mut Context) -> Result<u64> {
        self.cycle_log.finish()?;
        Ok(self.silence_of.last_tick)
    }
}

/// The newest sensor sample waiting (io has moved on from older ones:
/// each one skipped counts as a stale input).
fn newest_of(
    sensors: &ipc::Subscriber<SensorSample>,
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
struct BusEstimates(ipc::Subscriber<Estimate>);

impl EstimateSource for BusEstimates {
    type Error = ipc::BusError;
    fn try_recv(&mut self) -> Result<Option<Estimate>, ipc::BusError> {
        self.0.try_recv()
    }
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<Estimate>, ipc::BusError> {
        self.0.recv_timeout(timeout)
    }
}
