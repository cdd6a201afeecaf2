//! The recording of a run: its file names, and what its files hold for
//! certain by each logger's progress file (written after every flush, so a
//! killed logger's is true too).

use msgs::ServiceId;
use onboard::params::ControlModeParam;
use service::files::{LoggerProgress, read_json};
use sim::events::{RecordingCoverage, Restart};
use sim::load::RunConfig;
use std::path::{Path, PathBuf};

/// The recording of a mode's run: `recording.rrd` for the primary mode,
/// `recording-MODE.rrd` for the others (like `ticks.csv`).
pub fn recording_name(rc: &RunConfig, mode: ControlModeParam) -> String {
    if rc.scenario.modes.first() == Some(&mode) {
        "recording.rrd".into()
    } else {
        format!("recording-{}.rrd", mode.name())
    }
}

fn progress(part: &Path) -> Option<LoggerProgress> {
    read_json(&LoggerProgress::path_of(part)).ok()
}

/// Samples the loggers never saw, over every part.
pub fn dropped_samples(parts: &[PathBuf]) -> u64 {
    parts
        .iter()
        .filter_map(|p| progress(p))
        .map(|p| p.dropped_ticks)
        .sum()
}

/// What the recording's files hold for certain.
pub fn coverage(parts: &[PathBuf]) -> RecordingCoverage {
    let ranges = parts
        .iter()
        .filter_map(|p| progress(p))
        .map(|p| [p.first_tick, p.flushed_tick])
        .collect();
    RecordingCoverage {
        ranges,
        // The supervisor dates a logger's death back by two flush periods of
        // wall time; one more tick for samples straddling a flush.
        flush_bound_ticks: 1,
    }
}

/// A killed logger loses what it had not flushed: the supervisor dates its
/// death back by two flush periods of wall time, but a logger behind the
/// control loop (lockstep on a loaded machine: up to its 1024-sample buffer)
/// had flushed less. Its own progress file says how far it got; the n-th
/// logger death is that of generation n.
pub fn date_logger_deaths(restarts: &mut [Restart], parts: &[PathBuf]) {
    let flushed: Vec<u64> = parts
        .iter()
        .map(|p| progress(p).map_or(0, |p| p.flushed_tick + 1))
        .collect();
    for (death, r) in restarts
        .iter_mut()
        .filter(|r| r.service == ServiceId::Logger)
        .enumerate()
    {
        if let Some(&next) = flushed.get(death) {
            r.down_tick = r.down_tick.min(next);
        }
    }
}

/// The first tick the recording does not hold, if any.
pub fn first_unrecorded(c: &RecordingCoverage, ticks: u64) -> Option<u64> {
    (0..ticks).find(|t| !c.ranges.iter().any(|[a, b]| (*a..=*b).contains(t)))
}
