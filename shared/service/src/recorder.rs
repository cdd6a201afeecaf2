//! Subscribes to every topic of a run, for the processes that record it (the
//! launcher's evaluation, the logger). Every subscription is quiet (never
//! notified, 1024-sample buffers) and drained on the recorder's own period:
//! a recorder is never woken by the control path, so it never competes with
//! io, estimator or controller for a core at the moment they run. 1024 samples
//! hold a second at 1 kHz; a poll period of [`POLL`] leaves a wide margin.

use anyhow::Result;
use ipc::{Bus, Subscriber, topics};
use msgs::{
    ControllerTelemetry, CycleTiming, Estimate, Health, MotorCommand, PlantTruth, SensorSample,
};
use std::time::{Duration, Instant};

/// How often a recorder drains its buffers.
pub const POLL: Duration = Duration::from_millis(10);

/// The longest one drain takes (a heartbeat is due every second, and
/// missed for 3 s the service is killed as hung).
pub const DRAIN_BUDGET: Duration = Duration::from_millis(200);

/// How long a recorder's stop may drain what waits
/// ([`TopicRecorder::drain_within`]): below the supervisor's `STOP_WITHIN`,
/// after which it kills.
pub const STOP_DRAIN: Duration = Duration::from_secs(2);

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

impl Sample {
    /// The tick the sample belongs to.
    pub fn tick(&self) -> u64 {
        match self {
            Self::Truth(v) => v.header.tick,
            Self::Sensors(v) => v.header.tick,
            Self::Estimate(v) => v.header.tick,
            Self::Command(v) => v.header.tick,
            Self::Control(v) => v.header.tick,
            Self::Timing(v) => v.header.tick,
            Self::Health(v) => v.header.tick,
        }
    }
}

/// Where a recorder (the logger, the viewer) runs in real time, by the
/// configuration's `[realtime]`: on the normal scheduler when the chain
/// (io, estimator, controller) runs SCHED_FIFO, which preempts it anyway;
/// only when a core would otherwise idle (SCHED_IDLE) when the chain is on
/// the normal scheduler too, so the chain still wins a core the moment it
/// wakes. Below other normal work a recorder starves as soon as anything
/// else wants the cores: with a busy process per core, a SCHED_IDLE logger
/// took 8 s to start and was killed as hung 3 s later, its recording lost
/// (tests/tests/under_load.rs, issue 40). Call before starting threads:
/// they inherit the policy.
pub fn yield_to_the_control_path(rt: &chair_config::RealtimeParams) {
    let chain_fifo = [&rt.io, &rt.estimator, &rt.controller]
        .iter()
        .all(|s| s.fifo_priority > 0);
    if chain_fifo {
        tracing::info!("the chain runs SCHED_FIFO: recording on the normal scheduler");
        return;
    }
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain syscall on the calling thread with a valid parameter.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } != 0 {
        tracing::warn!(error = %std::io::Error::last_os_error(), "SCHED_IDLE refused; running at normal priority");
    }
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
            command: bus.quiet_subscriber(&topics::COMMAND)?,
            control: bus.quiet_subscriber(&topics::CONTROL)?,
            timing: bus.quiet_subscriber(&topics::TIMING)?,
            health: bus.quiet_subscriber(&topics::HEALTH)?,
        })
    }

    /// Hand the waiting samples of every topic to `f`, a sample of each in
    /// turn, for at most [`DRAIN_BUDGET`]: a recorder slower than its topics
    /// fill (an overloaded board) still returns to beat and flush; what its
    /// buffers cannot hold meanwhile is lost and counted as dropped, never
    /// anyone's time.
    pub fn drain(&self, f: &mut dyn FnMut(Sample)) -> Result<()> {
        self.drain_within(f, DRAIN_BUDGET).map(|_| ())
    }

    /// [`Self::drain`] for at most `budget`: whether every waiting sample
    /// was taken. At the stop the set's producers have stopped, so the
    /// buffers only empty, and a recorder a loaded machine left a second
    /// behind needs more than one [`DRAIN_BUDGET`] (the logger's recording
    /// lost the run's last 0.65 s under a fresh-clone CI).
    pub fn drain_within(&self, f: &mut dyn FnMut(Sample), budget: Duration) -> Result<bool> {
        fn one<T: ipc::Sample>(
            sub: &Subscriber<T>,
            f: &mut dyn FnMut(Sample),
            wrap: fn(T) -> Sample,
        ) -> Result<bool> {
            Ok(match sub.try_recv()? {
                Some(v) => {
                    f(wrap(v));
                    true
                }
                None => false,
            })
        }
        let until = Instant::now() + budget;
        loop {
            let mut any = one(&self.truth, f, Sample::Truth)?;
            any |= one(&self.sensors, f, Sample::Sensors)?;
            any |= one(&self.estimate, f, Sample::Estimate)?;
            any |= one(&self.command, f, Sample::Command)?;
            any |= one(&self.control, f, Sample::Control)?;
            any |= one(&self.timing, f, Sample::Timing)?;
            any |= one(&self.health, f, Sample::Health)?;
            if !any {
                return Ok(true);
            }
            if Instant::now() >= until {
                return Ok(false);
            }
        }
    }

    /// Sleep for `period`, at most [`POLL`], so the buffers never fill.
    pub fn wait(&self, period: Duration) {
        std::thread::sleep(period.min(POLL));
    }
}
