//! What happened around a run's records besides its ticks: the services
//! the supervisor restarted, and what the recording holds.

use msgs::ServiceId;
use serde::Serialize;

/// A service the supervisor restarted: it went down at `down_tick` and the new
/// one reported ready at `ready_tick` (`None`: never, within the run).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Restart {
    pub service: ServiceId,
    pub down_tick: u64,
    pub ready_tick: Option<u64>,
}

/// What the recording holds, as the logger reported it: the tick ranges it
/// wrote, inclusive.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct RecordingCoverage {
    pub ranges: Vec<[u64; 2]>,
    /// The logger flushes at least this often (in ticks): a killed logger's
    /// file lacks at most this many ticks before its death.
    pub flush_bound_ticks: u64,
}

/// What happened around the records: restarts, and the recording if any.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunEvents {
    pub restarts: Vec<Restart>,
    pub recording: Option<RecordingCoverage>,
}
