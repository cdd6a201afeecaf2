//! What `chair-bench chain` measures inside the services: the instants of a
//! cycle's events per tick (CLOCK_MONOTONIC, shared by every process), and
//! the process's own CPU time, memory and context switches from /proc.
//! Enabled by `--cycle-log FILE`; off, it costs nothing.
//!
//! A sender marks a sample just before handing it to the bus: the receiver,
//! on the other core, may have it before the sender gets to run again.
//! Marks go into a buffer allocated at start (no allocation per cycle); the
//! file is written when the service stops: `FILE` (CSV, one row per tick:
//! `tick` and one column per event, ns) and `FILE.proc.json` (/proc figures
//! between the first mark and the end).

use anyhow::{Context as _, Result};
use std::path::{Path, PathBuf};

/// CLOCK_MONOTONIC in ns (the SYNC stamps' clock).
pub use ipc::monotonic_ns;

/// Memory of the process (/proc/self/status), KiB.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Memory {
    pub rss_kib: u64,
    /// Of the RSS: private memory, and shared memory (iceoryx2's segments,
    /// mapped by every process that uses them).
    pub rss_anon_kib: u64,
    pub rss_shmem_kib: u64,
    pub hwm_kib: u64,
}

/// /proc/self figures at one instant.
#[derive(Debug, Clone, Copy, Default)]
struct ProcStat {
    cpu_s: f64,
    memory: Memory,
    voluntary_switches: u64,
    involuntary_switches: u64,
}

impl ProcStat {
    /// Read /proc/self/stat (utime + stime) and /proc/self/status.
    fn now() -> Result<Self> {
        let stat = std::fs::read_to_string("/proc/self/stat").context("/proc stat")?;
        // Fields after the command name (which may hold spaces) in parentheses.
        let rest = stat
            .rsplit_once(')')
            .map(|(_, r)| r)
            .context("/proc stat format")?;
        let f: Vec<&str> = rest.split_whitespace().collect();
        // utime and stime are fields 14 and 15 of stat, 12 and 13 after the name.
        let ticks: u64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(0)
            + f.get(12).and_then(|v| v.parse().ok()).unwrap_or(0);
        // SAFETY: sysconf takes a constant.
        let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
        let status = std::fs::read_to_string("/proc/self/status").context("/proc status")?;
        let field = |name: &str| -> u64 {
            status
                .lines()
                .find_map(|l| l.strip_prefix(name))
                .and_then(|v| v.split_whitespace().next())
                .and_then(|v| v.parse().ok())
                .unwrap_or(0)
        };
        Ok(Self {
            cpu_s: ticks as f64 / hz,
            memory: Memory {
                rss_kib: field("VmRSS:"),
                rss_anon_kib: field("RssAnon:"),
                rss_shmem_kib: field("RssShmem:"),
                hwm_kib: field("VmHWM:"),
            },
            voluntary_switches: field("voluntary_ctxt_switches:"),
            involuntary_switches: field("nonvoluntary_ctxt_switches:"),
        })
    }
}

/// The figures of a service over a measured interval: CPU and context
/// switches since the first mark, memory at the end.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct ProcReport {
    pub wall_s: f64,
    pub cpu_s: f64,
    /// CPU time over wall time, in % of one core.
    pub cpu_pct_of_one_core: f64,
    #[serde(flatten)]
    pub memory: Memory,
    pub voluntary_switches: u64,
    pub involuntary_switches: u64,
}

/// A service's cycle log; off (every call a no-op) unless `--cycle-log` asked for one.
pub struct CycleLog {
    /// None: off.
    path: Option<PathBuf>,
    events: &'static [&'static str],
    /// One row per tick from the start's tick: the event instants (0: not seen).
    rows: Vec<u64>,
    start: Option<Start>,
}

/// The first mark: its tick, when it was made, and /proc then.
#[derive(Clone, Copy)]
struct Start {
    tick: u64,
    at_ns: u64,
    proc: ProcStat,
}

impl CycleLog {
    /// A log of `events` for up to `ticks` cycles, written to `path` on finish.
    pub fn new(path: &Path, events: &'static [&'static str], ticks: u64) -> Self {
        // Bounded: at most ~10 minutes at 10 kHz are kept.
        let ticks = ticks.min(6_000_000) as usize;
        Self {
            path: Some(path.to_path_buf()),
            events,
            rows: vec![0; ticks * events.len()],
            start: None,
        }
    }

    /// A log that records nothing and writes nothing.
    pub fn off() -> Self {
        Self {
            path: None,
            events: &[],
            rows: Vec::new(),
            start: None,
        }
    }

    /// Event `event` (an index into the events) of `tick` happened now.
    #[inline]
    pub fn mark(&mut self, tick: u64, event: usize) {
        if self.path.is_some() {
            self.mark_at(tick, event, monotonic_ns());
        }
    }

    /// Event `event` of `tick` happened at `t_ns` (CLOCK_MONOTONIC).
    pub fn mark_at(&mut self, tick: u64, event: usize, t_ns: u64) {
        if self.path.is_none() {
            return;
        }
        let start = *self.start.get_or_insert_with(|| Start {
            tick,
            at_ns: monotonic_ns(),
            proc: ProcStat::now().unwrap_or_default(),
        });
        let Some(i) = tick.checked_sub(start.tick) else {
            return;
        };
        let at = i as usize * self.events.len() + event;
        if let Some(slot) = self.rows.get_mut(at) {
            *slot = t_ns;
        }
    }

    /// Write the CSV and the /proc report (nothing when off).
    pub fn finish(&self) -> Result<()> {
        let Some(path) = &self.path else {
            return Ok(());
        };
        let end = ProcStat::now()?;
        let (first, t0, s0) = self
            .start
            .map_or((0, monotonic_ns(), end), |s| (s.tick, s.at_ns, s.proc));
        let wall_s = (monotonic_ns() - t0) as f64 * 1e-9;
        let cpu_s = end.cpu_s - s0.cpu_s;
        let report = ProcReport {
            wall_s,
            cpu_s,
            cpu_pct_of_one_core: if wall_s > 0.0 {
                100.0 * cpu_s / wall_s
            } else {
                0.0
            },
            memory: end.memory,
            voluntary_switches: end.voluntary_switches - s0.voluntary_switches,
            involuntary_switches: end.involuntary_switches - s0.involuntary_switches,
        };
        let mut json = path.clone().into_os_string();
        json.push(".proc.json");
        std::fs::write(&json, serde_json::to_string_pretty(&report)? + "\n")
            .with_context(|| format!("writing {json:?}"))?;
        let mut out = String::with_capacity(self.rows.len() * 12);
        out.push_str("tick");
        for e in self.events {
            out.push(',');
            out.push_str(e);
        }
        out.push('\n');
        for (i, row) in self.rows.chunks(self.events.len()).enumerate() {
            if row.iter().all(|v| *v == 0) {
                continue;
            }
            use std::fmt::Write;
            let _ = write!(out, "{}", first + i as u64);
            for v in row {
                let _ = write!(out, ",{v}");
            }
            out.push('\n');
        }
        std::fs::write(path, out).with_context(|| format!("writing {}", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_off_log_records_and_writes_nothing() {
        let mut log = CycleLog::off();
        log.mark(3, 0);
        log.mark_at(3, 7, 1);
        assert!(log.start.is_none() && log.rows.is_empty());
        log.finish().unwrap();
    }

    #[test]
    fn marks_become_rows_by_tick_and_the_proc_report_is_written() {
        let path = std::env::temp_dir().join(format!("cycle-log-{}.csv", std::process::id()));
        let mut log = CycleLog::new(&path, &["a", "b"], 10);
        log.mark_at(5, 0, 100);
        log.mark_at(5, 1, 250);
        log.mark_at(7, 1, 900);
        // Beyond the buffer: ignored, never a panic.
        log.mark_at(500, 0, 1);
        log.finish().unwrap();
        let csv = std::fs::read_to_string(&path).unwrap();
        assert_eq!(csv, "tick,a,b\n5,100,250\n7,0,900\n");
        let mut json = path.clone().into_os_string();
        json.push(".proc.json");
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert!(v["rss_kib"].as_u64().unwrap() > 0);
        assert!(v["cpu_pct_of_one_core"].as_f64().unwrap() >= 0.0);
        let _ = std::fs::remove_file(&path);
        let _ = std::fs::remove_file(&json);
    }
}
