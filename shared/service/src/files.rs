//! Files one process writes and another reads, as typed structs: a field
//! renamed on one side is a compile error on the other, not a silent zero.
//!
//! - [`IoReport`]: io's timing and error counters at exit (`io-MODE.json`,
//!   `io-MODE.N.json` after the N-th restart), read by the launcher.
//! - [`LoggerProgress`]: what a recording holds for certain
//!   (`FILE.progress.json`, replaced after every flush), read by the launcher.

use anyhow::{Context as _, Result};
use serde::{Deserialize, Serialize, de::DeserializeOwned};
use std::path::{Path, PathBuf};

/// Percentiles of a latency, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    pub p50: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
}

/// io's report of one instance's run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct IoReport {
    /// The tick after the last one sent.
    pub ticks: u64,
    pub wall_s: f64,
    pub realtime: bool,
    pub deadline_misses: u64,
    pub missing_commands: u64,
    pub stale_commands: u64,
    /// Sensor frames that answered an earlier SYNC too late (dropped).
    pub late_frames: u64,
    pub incomplete_cycles: u64,
    pub skipped_ticks: u64,
    /// Commands from a node other than the controller's.
    pub rejected_commands: u64,
    /// SYNC sent to motor frames sent.
    pub latency_us: Percentiles,
    /// SYNC period error (real time only).
    pub sync_jitter_us: Percentiles,
    pub can_errors: can::ErrorCounters,
}

/// A recording file's progress: the ticks it holds for certain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LoggerProgress {
    pub first_tick: u64,
    pub flushed_tick: u64,
    /// Samples the logger never saw (real time: it fell behind and the
    /// publishers overwrote them rather than wait).
    pub dropped_ticks: u64,
}

impl LoggerProgress {
    /// `FILE.progress.json` beside the recording `FILE`.
    pub fn path_of(recording: &Path) -> PathBuf {
        let mut name = recording.file_name().unwrap_or_default().to_os_string();
        name.push(".progress.json");
        recording.with_file_name(name)
    }
}

/// Write `value` as pretty JSON to a temporary file and rename it over
/// `path`, so a reader (or a kill) never meets half a file.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let tmp = path.with_extension("tmp");
    let text = serde_json::to_string_pretty(value)? + "\n";
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, path))
        .with_context(|| format!("writing {}", path.display()))
}

/// Read a file written by [`write_json`].
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = bounded::read_text(path, bounded::TEXT_MAX_BYTES)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("{} is not what it should be", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_and_a_progress_file_read_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let report = IoReport {
            ticks: 12,
            wall_s: 0.5,
            deadline_misses: 3,
            can_errors: can::ErrorCounters {
                wrong_dlc: 2,
                ..Default::default()
            },
            ..Default::default()
        };
        let p = dir.path().join("io.json");
        write_json(&p, &report).unwrap();
        assert_eq!(read_json::<IoReport>(&p).unwrap(), report);
        let rec = dir.path().join("recording.rrd");
        let progress = LoggerProgress {
            first_tick: 4,
            flushed_tick: 90,
            dropped_ticks: 1,
        };
        write_json(&LoggerProgress::path_of(&rec), &progress).unwrap();
        assert!(dir.path().join("recording.rrd.progress.json").exists());
        assert_eq!(
            read_json::<LoggerProgress>(&LoggerProgress::path_of(&rec)).unwrap(),
            progress
        );
        std::fs::write(&p, "{\"ticks\": \"many\"}").unwrap();
        let e = read_json::<IoReport>(&p).unwrap_err();
        assert!(format!("{e:#}").contains("io.json"), "{e:#}");
    }
}
