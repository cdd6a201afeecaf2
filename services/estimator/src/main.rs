//! `chair-estimator`: wakes on each sensor sample (its one wake-up a cycle;
//! time-triggered, `[ipc] wait`, it polls from shortly before the sample is
//! due), runs the estimator of the physics core, publishes the estimate.
//! Reports silence on its input.

use anyhow::Result;
use ipc::topics;
use msgs::{Estimate, EstimateFlags, SensorSample};
use onboard::estimator::Estimator;
use service::cycle_log::CycleLog;
use service::episode::{Edge, Episode};
use service::{Context, Flow, ServiceId, Silence, Task, state};
use std::time::Duration;

fn main() -> std::process::ExitCode {
    service::task::main::<EstimatorTask>()
}

struct EstimatorTask {
    estimator: Estimator,
    sensors: ipc::Subscriber<SensorSample>,
    estimates: ipc::Publisher<Estimate>,
    /// Silence longer than a few periods is reported (once per episode).
    silence: Duration,
    waiter: ipc::Waiter,
    next_tick: Option<u64>,
    silence_of: Silence,
    cycle_log: CycleLog,
    /// Per estimate flag: its episodes, told in the log.
    flags: Vec<(&'static str, EstimateFlags, Episode)>,
}

impl Task for EstimatorTask {
    const ID: ServiceId = ServiceId::Estimator;
    const ABOUT: &'static str = "Slope, speed and acceleration estimation";
    type Args = service::task::NoArgs;

    fn start(ctx: &mut Context, _args: service::task::NoArgs) -> Result<Self> {
        let period = Duration::from_secs_f64(ctx.cfg.period_s());
        Ok(Self {
            estimator: Estimator::new(ctx.cfg.onboard())?,
            sensors: ctx.bus.subscriber::<SensorSample>(&topics::SENSORS)?,
            estimates: ctx.bus.publisher::<Estimate>(&topics::ESTIMATE)?,
            silence: (period * 5).max(Duration::from_millis(100)),
            // Woken by each sample (time-triggered: polled from shortly
            // before it is due); the deadline tells when the samples stop.
            waiter: ctx.waiter(),
            next_tick: None,
            silence_of: Silence::default(),
            cycle_log: ctx.cycle_log(&["sensors_received", "estimate_published"]),
            // Warming up is every start's, not news.
            flags: EstimateFlags::NAMED
                .iter()
                .filter(|(_, f)| *f != EstimateFlags::WARMING_UP)
                .map(|(name, f)| (*name, *f, Episode::new(ctx.cfg.rate_hz.round() as u64)))
                .collect(),
        })
    }

    fn describe(&self) -> String {
        format!("estimator {}", self.estimator.mode().name())
    }

    fn cycle(&mut self, ctx: &mut Context) -> Result<Flow> {
        let deadline = ipc::monotonic_ns() + self.silence.as_nanos() as u64;
        if !self
            .sensors
            .wait_until(&self.waiter, self.next_tick, deadline)?
            && ipc::monotonic_ns() >= deadline
        {
            self.silence_of.missed(ctx, "sensor sample");
        }
        while let Some(s) = self.sensors.try_recv()? {
            let k = s.header.tick;
            let at = ipc::monotonic_ns();
            self.waiter.arrived(k, at);
            self.next_tick = Some(k + 1);
            self.cycle_log.mark_at(k, 0, at);
            self.silence_of.heard(k, "sensor sample");
            let estimate = self.estimator.step(&s);
            for (name, flag, episode) in &mut self.flags {
                match episode.observe(estimate.flags.contains(*flag), k) {
                    Some(Edge::Began) => tracing::warn!(tick = k, flag = *name, "estimate flagged"),
                    Some(Edge::Ended { ticks }) => {
                        tracing::info!(tick = k, flag = *name, ticks, "estimate flag cleared")
                    }
                    None => {}
                }
            }
            // Marked as handed to the bus: a receiver on the other core may
            // run before this process gets to a mark after the send.
            self.cycle_log.mark(k, 1);
            self.estimates.send(estimate)?;
            // A heartbeat once a second of wall time (ticks may skip after an outage).
            ctx.beat(state::READY, k);
        }
        Ok(Flow::Continue)
    }

    fn stop(self, _ctx: &mut Context) -> Result<u64> {
        self.cycle_log.finish()?;
        Ok(self.silence_of.last_tick)
    }
}
