//! A run's timing, for `summary.json`: latency from io's per-cycle samples
//! of every io instance that ran (a killed io writes no report), counters
//! summed over the reports of the instances that exited.

use crate::process_set::intake::CycleStats;
use anyhow::{Result, bail};
use evaluation::metrics::{LatencyUs, TimingSummary};
use service::files::{IoReport, read_json};
use std::path::PathBuf;

/// Deadline misses and missing commands are at least what the per-cycle
/// samples counted (a recorder behind in real time may have lost some).
pub fn timing_of(
    cycles: &CycleStats,
    reports: &[PathBuf],
    simulated_s: f64,
) -> Result<TimingSummary> {
    let mut sum = TimingSummary {
        realtime: false,
        cycles: 0,
        deadline_misses: 0,
        latency_us: LatencyUs {
            p50: f64::NAN,
            p99: f64::NAN,
            p999: f64::NAN,
            max: f64::NAN,
        },
        missing_commands: 0,
        incomplete_cycles: 0,
        can_errors: 0,
        speedup: f64::NAN,
        wall_s: 0.0,
    };
    let mut any = false;
    for path in reports.iter().filter(|p| p.exists()) {
        let r: IoReport = read_json(path)?;
        any = true;
        sum.realtime |= r.realtime;
        sum.deadline_misses += r.deadline_misses;
        sum.missing_commands += r.missing_commands;
        sum.incomplete_cycles += r.incomplete_cycles;
        sum.can_errors += r.can_errors.total();
        sum.wall_s += r.wall_s;
    }
    if !any {
        bail!("io wrote no report ({})", reports[0].display());
    }
    let h = &cycles.latency_us;
    if !h.is_empty() {
        sum.latency_us = LatencyUs {
            p50: h.value_at_quantile(0.5) as f64,
            p99: h.value_at_quantile(0.99) as f64,
            p999: h.value_at_quantile(0.999) as f64,
            max: h.max() as f64,
        };
    }
    sum.cycles = h.len();
    sum.deadline_misses = sum.deadline_misses.max(cycles.deadline_misses);
    sum.missing_commands = sum.missing_commands.max(cycles.missing_commands);
    sum.speedup = simulated_s / sum.wall_s;
    Ok(sum)
}
