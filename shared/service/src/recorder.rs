//! Subscribes to every topic of a run, for the processes that record it (the
//! launcher's evaluation, the logger): woken once per tick by the command and
//! by health, the other topics quiet (never notified, 1024-sample buffers) and
//! drained at that moment, so recording costs the control path nothing.

use anyhow::Result;
use bus::{Bus, Subscriber, topics};
use msgs::{
    ControllerTelemetry, CycleTiming, Estimate, Health, MotorCommand, PlantTruth, SensorSample,
};
use std::time::Duration;

/// One sample of any recorded topic.
#[derive(Debug, Clone, Copy)]
pub enum Sample {
    Truth(PlantTruth),
    Sensors(SensorSample),
    Estimate(Estimate),
    Command(MotorCommand),
    Control(ControllerTelemetry),
    Timing(CycleTiming),
    Health(Health),
}

pub struct TopicRecorder {
    truth: Subscriber<PlantTruth>,
    sensors: Subscriber<SensorSample>,
    estimate: Subscriber<Estimate>,
    command: Subscriber<MotorCommand>,
    control: Subscriber<ControllerTelemetry>,
    timing: Subscriber<CycleTiming>,
    health: Subscriber<Health>,
}

impl TopicRecorder {
    pub fn new(bus: &Bus) -> Result<Self> {
        Ok(Self {
            truth: bus.quiet_subscriber(&topics::TRUTH)?,
            sensors: bus.quiet_subscriber(&topics::SENSORS)?,
            estimate: bus.quiet_subscriber(&topics::ESTIMATE)?,
            command: bus.subscriber(&topics::COMMAND)?,
            control: bus.quiet_subscriber(&topics::CONTROL)?,
            timing: bus.quiet_subscriber(&topics::TIMING)?,
            health: bus.subscriber(&topics::HEALTH)?,
        })
    }

    /// Hand every waiting sample of every topic to `f`.
    pub fn drain(&self, f: &mut dyn FnMut(Sample)) -> Result<()> {
        while let Some(v) = self.truth.try_recv()? {
            f(Sample::Truth(v));
        }
        while let Some(v) = self.sensors.try_recv()? {
            f(Sample::Sensors(v));
        }
        while let Some(v) = self.estimate.try_recv()? {
            f(Sample::Estimate(v));
        }
        while let Some(v) = self.command.try_recv()? {
            f(Sample::Command(v));
        }
        while let Some(v) = self.control.try_recv()? {
            f(Sample::Control(v));
        }
        while let Some(v) = self.timing.try_recv()? {
            f(Sample::Timing(v));
        }
        while let Some(v) = self.health.try_recv()? {
            f(Sample::Health(v));
        }
        Ok(())
    }

    /// Sleep until a command or a health sample is announced, or `timeout`.
    pub fn wait(&self, timeout: Duration) -> Result<()> {
        use bus::CallbackProgression;
        let ws = bus::waitset()?;
        let listeners = [self.command.listener(), self.health.listener()];
        let guards: Vec<_> = listeners
            .iter()
            .flatten()
            .map(|l| ws.attach_notification(*l))
            .collect::<Result<_, _>>()
            .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
        ws.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
            .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
        drop(guards);
        Ok(())
    }
}
