//! The machine's floor under the chain (`chair-bench floor`, run by `chain`
//! beside the same load): one lone process that does nothing but wake at the
//! chain's ticks, as io does (clock_nanosleep to absolute CLOCK_MONOTONIC
//! instants), at io's scheduler and priority, memory locked where io's is.
//! How late it wakes is what the kernel and the hypervisor cost any process
//! on this machine; a deadline the lone timer would miss, no chain can keep.

use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use std::process::{Command, Stdio};

/// Wake-up lateness of a lone timer at one (rate, load, scheduler) of the chain.
pub struct Floor {
    pub rate_hz: u32,
    pub load: u32,
    /// The bench's own FIFO priorities (as [`super::Case::rt`]).
    pub rt: bool,
    /// The priority the timer ran at (io's; 0: the normal scheduler).
    pub fifo_priority: i64,
    pub lateness_ns: Histogram<u64>,
    /// Time the hypervisor ran other guests while this machine's vCPUs
    /// wanted to run, over the timer's runs (ms, /proc/stat's steal).
    pub steal_ms: f64,
}

/// All CPUs' steal time so far (ms): /proc/stat's `cpu` line, 8th value,
/// in USER_HZ (100 per second on Linux); 0 where it cannot be read.
pub fn steal_ms() -> f64 {
    std::fs::read_to_string("/proc/stat")
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("cpu "))?;
            line.split_whitespace().nth(8)?.parse::<f64>().ok()
        })
        .map_or(0.0, |ticks| ticks * 10.0)
}

impl Floor {
    pub fn new(rate_hz: u32, load: u32, rt: bool, fifo_priority: i64) -> Self {
        Self {
            rate_hz,
            load,
            rt,
            fifo_priority,
            lateness_ns: Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid bounds"),
            steal_ms: 0.0,
        }
    }

    /// Wakes that came more than `late_ns` after their tick.
    pub fn later_than(&self, late_ns: u64) -> u64 {
        self.lateness_ns
            .iter_recorded()
            .filter(|v| v.value_iterated_to() > late_ns)
            .map(|v| v.count_at_value())
            .sum()
    }

    /// Run the lone timer once (`chair-bench floor`, a process of its own
    /// so its scheduler is its own) and add its wakes.
    pub fn run_once(&mut self, seconds: f64, warmup_s: f64, lock_memory: bool) -> Result<()> {
        let exe = std::env::current_exe().context("locating chair-bench")?;
        let steal_before = steal_ms();
        let out = Command::new(exe)
            .args(["floor", "--rate-hz", &self.rate_hz.to_string()])
            .args(["--seconds", &seconds.to_string()])
            .args(["--warmup-s", &warmup_s.to_string()])
            .args(["--fifo-priority", &self.fifo_priority.to_string()])
            .args(if lock_memory {
                &["--lock-memory"][..]
            } else {
                &[]
            })
            .stderr(Stdio::inherit())
            .output()
            .context("starting chair-bench floor")?;
        self.steal_ms += steal_ms() - steal_before;
        if !out.status.success() {
            anyhow::bail!("chair-bench floor failed ({})", out.status);
        }
        // One lateness in ns per line.
        for line in String::from_utf8_lossy(&out.stdout).lines() {
            let ns: u64 = line.trim().parse().context("chair-bench floor's output")?;
            self.lateness_ns.saturating_record(ns);
        }
        Ok(())
    }
}

/// The `floor` subcommand: wake at `rate_hz` for `seconds` at the given
/// scheduler, print each wake's lateness (ns) after the first `warmup_s`.
pub fn wake(
    rate_hz: u32,
    seconds: f64,
    warmup_s: f64,
    fifo_priority: i32,
    lock_memory: bool,
) -> Result<()> {
    if fifo_priority > 0 {
        let param = libc::sched_param {
            sched_priority: fifo_priority,
        };
        // SAFETY: param is a valid sched_param; 0 is this process.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            anyhow::bail!(
                "SCHED_FIFO {fifo_priority} refused: {}",
                std::io::Error::last_os_error()
            );
        }
    }
    if lock_memory {
        // SAFETY: mlockall takes flags only.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            anyhow::bail!("mlockall refused: {}", std::io::Error::last_os_error());
        }
    }
    ipc::tight_timers();
    let period_ns = (1e9 / f64::from(rate_hz.max(1))).round() as u64;
    let ticks = (seconds * f64::from(rate_hz)) as u64;
    let skip = (warmup_s * f64::from(rate_hz)) as u64;
    let mut late = Vec::with_capacity(ticks as usize);
    let t0 = ipc::monotonic_ns() + period_ns;
    for k in 0..ticks {
        let due = t0 + k * period_ns;
        while !ipc::sleep_until_ns(due) {}
        let woke = ipc::monotonic_ns();
        if k >= skip {
            late.push(woke.saturating_sub(due));
        }
    }
    use std::io::Write;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for ns in late {
        writeln!(out, "{ns}")?;
    }
    out.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_floor_counts_the_wakes_later_than_a_bound() {
        let mut f = Floor::new(1000, 0, false, 80);
        for ns in [10_000, 600_000, 1_200_000, 5_000_000] {
            f.lateness_ns.record(ns).unwrap();
        }
        assert_eq!(f.later_than(500_000), 3);
        assert_eq!(f.later_than(1_000_000), 2);
        assert_eq!(f.later_than(10_000_000), 0);
    }
}
