//! chair.toml as a whole: the chair's own parameters (`onboard::params`), the
//! CAN table, and the deployment settings of the services (ipc, real time,
//! supervision, recording, viewer, logging, fault injection), which no
//! algorithm reads.

use msgs::ServiceId;
use onboard::params::*;
use serde::{Deserialize, Serialize};

/// The whole chair configuration (one file, `config/chair.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChairConfig {
    /// Control rate (SYNC rate of the CAN bus).
    pub rate_hz: f64,
    pub chair: ChairParams,
    pub sensors: SensorParams,
    pub estimator: EstimatorParams,
    pub control: ControlParams,
    pub safety: SafetyParams,
    pub driver: DriverParams,
    pub can: can::CanParams,
    pub logging: LoggingParams,
    pub viewer: ViewerParams,
    pub recording: RecordingParams,
    pub supervision: SupervisionParams,
    pub faults: FaultParams,
    pub ipc: IpcParams,
    pub realtime: RealtimeParams,
}

/// How samples travel between the processes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IpcParams {
    pub transport: IpcTransport,
    /// How each service waits for its input in real time.
    pub wait: IpcWait,
    /// Lockstep: poll this long for the next input before the event wait
    /// (0: the event wait alone).
    pub lockstep_poll_us: f64,
    /// Time-triggered: wake this long before the input is due (the timer's
    /// own lateness must fit in it).
    pub poll_lead_us: f64,
    /// Time-triggered: poll until this long after the input is due, then
    /// wait for its notification.
    pub poll_window_us: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IpcWait {
    /// Sleep until the publisher's notification wakes the process.
    Event,
    /// Sleep until shortly before the input is due, poll the shared memory
    /// for a bounded window, then fall back to the notification.
    TimeTriggered,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IpcTransport {
    /// iceoryx2 shared memory (the chair's).
    Iceoryx2,
    /// Unix stream sockets: the baseline `chair-bench chain` measures against.
    Unix,
}

/// Real-time settings per service, applied in real-time mode only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeParams {
    pub io: RealtimeSettings,
    pub estimator: RealtimeSettings,
    pub controller: RealtimeSettings,
    pub plant: RealtimeSettings,
}

impl RealtimeParams {
    pub fn of(&self, service: ServiceId) -> Option<&RealtimeSettings> {
        Some(match service {
            ServiceId::Io => &self.io,
            ServiceId::Estimator => &self.estimator,
            ServiceId::Controller => &self.controller,
            ServiceId::Plant => &self.plant,
            _ => return None,
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeSettings {
    /// SCHED_FIFO at this priority (1-99); 0 keeps the normal scheduler.
    pub fifo_priority: u8,
    /// Pin the process to this CPU; -1 lets it run on any.
    pub cpu: i32,
    /// Lock all memory (mlockall), so no page fault stalls a cycle.
    pub lock_memory: bool,
}

impl Default for RealtimeSettings {
    /// The normal scheduler, any CPU, memory not locked.
    fn default() -> Self {
        Self {
            fifo_priority: 0,
            cpu: -1,
            lock_memory: false,
        }
    }
}

impl RealtimeSettings {
    pub fn is_default(&self) -> bool {
        self.fifo_priority == 0 && self.cpu < 0 && !self.lock_memory
    }
}

/// How `chair` watches and restarts the services, and how long services wait
/// for each other.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupervisionParams {
    /// Lockstep only: how long io waits for its inputs (and the controller for
    /// an estimate) before treating them as lost. After one loss they wait at
    /// most one period until the input is back, so an outage lasts as long in
    /// simulated time as in wall time. Long by default (a lockstep run on a
    /// busy machine stays deterministic); fault scenarios shorten it.
    pub lockstep_budget_ms: f64,
    /// A service whose heartbeat is older than this is reported as silent.
    pub heartbeat_timeout_s: f64,
    pub io: RestartPolicy,
    pub estimator: RestartPolicy,
    pub controller: RestartPolicy,
    pub logger: RestartPolicy,
    pub viewer: RestartPolicy,
}

impl SupervisionParams {
    pub fn policy(&self, service: ServiceId) -> Option<&RestartPolicy> {
        Some(match service {
            ServiceId::Io => &self.io,
            ServiceId::Estimator => &self.estimator,
            ServiceId::Controller => &self.controller,
            ServiceId::Logger => &self.logger,
            ServiceId::Viewer => &self.viewer,
            _ => return None,
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    /// A service that exits stays down (the run fails if it was needed).
    Never,
    /// Restarted when it dies or exits with an error.
    OnFailure,
    /// Restarted whenever it exits, also cleanly.
    Always,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestartPolicy {
    pub restart: Restart,
    /// At most this many restarts within `window_s`; one more and it stays down.
    pub max_restarts: u32,
    pub window_s: f64,
    /// Wait before a restart, doubled for each restart within the window.
    pub backoff_ms: f64,
}

/// Fault injection into a running set (`chair fault`); scenario faults do not need it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultParams {
    /// Off by default: a chair in use must not accept injected faults.
    pub enabled: bool,
}

/// Recordings on the chair (`chair run --hardware`): rotated by size, oldest deleted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordingParams {
    pub directory: String,
    /// A file is closed and a new one begun beyond this size.
    pub max_file_mib: f64,
    /// At most this many files are kept; the oldest are deleted.
    pub keep_files: u32,
}

/// Live telemetry served to Rerun viewers over gRPC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewerParams {
    /// Address to listen on; 127.0.0.1 exposes nothing beyond the chair.
    pub address: String,
    pub port: u16,
    /// Ticks per second sent to viewers (decimated from the control rate).
    pub rate_hz: f64,
    /// Most telemetry the server keeps for late viewers, e.g. "64MiB".
    pub memory_limit: String,
}

/// Log level of every service when `RUST_LOG` is not set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoggingParams {
    /// error, warn, info, debug or trace (nothing is logged per tick at info).
    pub level: String,
}

impl ChairConfig {
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }
}

impl ChairConfig {
    /// What the chair's algorithms read of this file.
    pub fn onboard(&self) -> OnboardParams<'_> {
        OnboardParams {
            rate_hz: self.rate_hz,
            chair: &self.chair,
            sensors: &self.sensors,
            estimator: &self.estimator,
            control: &self.control,
            safety: &self.safety,
            driver: &self.driver,
        }
    }
}
