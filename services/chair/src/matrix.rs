//! `chair fault-matrix`: every applicable fault on every base scenario (level
//! ground pushing, pushing up 4 degrees, standing hands-free on 4 degrees, and
//! two people of the trial's population: a strong fast one, a heavy chair
//! pushed up 8 degrees; an active setup pushed up 6 degrees, and one held
//! near its tip on 10 degrees) at
//! several seeded injection times, each a lockstep run of the process set with
//! the logger, and the invariants of every run. One table row per fault; the
//! command fails if any invariant broke in any run.

use crate::process_set::{RunOptions, run_scenario};
use anyhow::{Context, Result};
use chair_config::{ConfigDir, Override};
use serde::Serialize;
use sim::faults::{FaultKind, FaultSpec, FaultTarget};
use sim::load::RunConfig;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

pub const BASES: [&str; 7] = [
    "matrix-level-push",
    "matrix-slope-push",
    "matrix-slope-hands-off",
    "matrix-strong-fast",
    "matrix-heavy-steep",
    "matrix-active-uphill",
    "matrix-steep-active",
];

/// The faults of the matrix: every kind on a representative set of its targets.
/// The viewer is left out (not started in these runs); the plant is the
/// simulated world, not a part of the chair.
pub fn faults() -> Vec<(FaultTarget, FaultKind)> {
    use FaultKind as K;
    use FaultTarget as T;
    let mut v = Vec::new();
    for t in [T::Io, T::Estimator, T::Controller, T::Logger] {
        v.push((t, K::Kill));
        v.push((t, K::Stall));
    }
    for k in [K::CanDrop, K::CanCorrupt, K::CanDelay] {
        for t in [T::TorqueLeft, T::EncoderLeft, T::Incl1] {
            v.push((t, k));
        }
    }
    v.push((T::Bus, K::CanBabble));
    v.push((T::Bus, K::BusOff));
    for k in [K::SensorStuck, K::SensorBias, K::NoiseBurst] {
        for t in [T::TorqueRight, T::Incl2] {
            v.push((t, k));
        }
    }
    v.push((T::TorqueLeft, K::TorqueStuck));
    v.push((T::Incl1, K::InclDisconnect));
    // The CANopen devices' own faults: a node's heartbeat lost (a drive,
    // the brake, a sensor), a drive's fault with its emergency.
    for t in [T::DriveLeft, T::Brake, T::TorqueRight] {
        v.push((t, K::NodeSilent));
    }
    for t in [T::DriveRight, T::Incl2] {
        v.push((t, K::NodeReset));
    }
    v.push((T::DriveLeft, K::DriveOvercurrent));
    v.push((T::DriveRight, K::DriveOvertemp));
    v
}

/// Duration and size of each kind in the matrix.
fn shape(target: FaultTarget, kind: FaultKind) -> (f64, f64) {
    let incl = matches!(target, FaultTarget::Incl1 | FaultTarget::Incl2);
    match kind {
        FaultKind::Kill | FaultKind::NodeReset => (0.0, 0.0),
        FaultKind::Stall => (0.5, 0.0),
        FaultKind::CanBabble => (1.0, 16.0),
        FaultKind::SensorBias if incl => (1.0, 3.0),
        FaultKind::SensorBias => (1.0, 10.0),
        FaultKind::NoiseBurst if incl => (1.0, 2.0),
        FaultKind::NoiseBurst => (1.0, 10.0),
        FaultKind::TorqueStuck => (1.0, 15.0),
        _ => (1.0, 0.0),
    }
}

/// A seeded injection time in [2, 4) s: deterministic per run.
fn injection_time(base: usize, fault: usize, i: usize) -> f64 {
    let mut x = (base as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (fault as u64 + 1).wrapping_mul(0xBF58_476D_1CE4_E5B9)
        ^ (i as u64 + 1).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^= x >> 31;
    x = x.wrapping_mul(0xD6E8_FEB8_6659_FD93);
    x ^= x >> 32;
    2.0 + 2.0 * (x % 10_000) as f64 / 10_000.0
}

#[derive(Debug, Default, Serialize)]
struct Row {
    runs: usize,
    held: usize,
    /// Worst value of each invariant over the row's runs.
    worst: BTreeMap<String, f64>,
    broken: Vec<String>,
}

pub struct MatrixOptions<'a> {
    pub dir: &'a ConfigDir,
    pub overrides: &'a [Override],
    pub out: &'a Path,
    pub times: usize,
    pub only: Option<&'a str>,
    pub stop: Arc<AtomicBool>,
}

/// Run the matrix; returns the markdown table and whether every invariant held.
pub fn run_matrix(o: &MatrixOptions) -> Result<(String, bool)> {
    std::fs::create_dir_all(o.out)?;
    let config_dir = std::fs::canonicalize(&o.dir.0)?;
    // An outage lasts about as long in simulated time as in wall time.
    let mut overrides = vec!["supervision.lockstep_budget_ms=30".parse::<Override>()?];
    overrides.extend_from_slice(o.overrides);
    let mut rows: BTreeMap<String, Row> = BTreeMap::new();
    let started = Instant::now();
    let mut total = 0;
    for (bi, base) in BASES.into_iter().enumerate() {
        for (fi, (target, kind)) in faults().into_iter().enumerate() {
            let label = format!("{} {}", target.name(), kind.name());
            if o.only
                .is_some_and(|s| !label.contains(s) && !base.contains(s))
            {
                continue;
            }
            for i in 0..o.times {
                let (duration_s, magnitude) = shape(target, kind);
                let fault = FaultSpec {
                    at_s: injection_time(bi, fi, i),
                    target,
                    kind,
                    duration_s,
                    magnitude,
                };
                let name = format!("{base}-{}-{}-{i}", target.name(), kind.name());
                let run_dir = o.out.join(&name);
                let rc = scenario_with(o.dir, base, &overrides, fault, &name)?;
                let opts = RunOptions {
                    config_dir: &config_dir,
                    realtime: false,
                    record: true,
                    view: false,
                    out: &run_dir,
                    stop: Arc::clone(&o.stop),
                    cycle_logs: false,
                    replay: None,
                    services_log: true,
                    external_devices: false,
                };
                let summary =
                    run_scenario(&rc, &opts).with_context(|| format!("matrix run {name}"))?;
                total += 1;
                let row = rows.entry(label.clone()).or_default();
                row.runs += 1;
                let mut all = true;
                for (k, inv) in &summary.primary.invariants {
                    let w = row.worst.entry(k.clone()).or_insert(0.0);
                    *w = w.max(inv.worst);
                    if !inv.held {
                        all = false;
                        row.broken
                            .push(format!("{name}: {k} = {} {}", inv.worst, inv.unit));
                    }
                }
                row.held += usize::from(all);
                tracing::info!(run = %name, held = all, "matrix run done");
            }
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    let all_held = rows.values().all(|r| r.held == r.runs);
    std::fs::write(
        o.out.join("matrix.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "runs": total, "wall_s": wall_s, "all_held": all_held, "rows": rows,
        }))? + "\n",
    )?;
    Ok((table(&rows, total, wall_s), all_held))
}

/// The base scenario with one fault (the run writes its resolved files).
fn scenario_with(
    dir: &ConfigDir,
    base: &str,
    overrides: &[Override],
    fault: FaultSpec,
    name: &str,
) -> Result<RunConfig> {
    let mut rc = sim::load::load_run(dir, base, overrides)?;
    rc.scenario.name = name.to_string();
    rc.scenario.faults = vec![fault];
    sim::load::validate_scenario(&rc.scenario)?;
    Ok(rc)
}

fn table(rows: &BTreeMap<String, Row>, total: usize, wall_s: f64) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| fault | runs | all invariants held | worst \\|tau_M\\| N m | worst speed m/s | worst rollback mm | worst resume s |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|---|---|");
    for (label, r) in rows {
        let w = |k: &str| r.worst.get(k).copied().unwrap_or(f64::NAN);
        let _ = writeln!(
            t,
            "| {label} | {} | {} | {:.1} | {:.2} | {:.1} | {:.2} |",
            r.runs,
            r.held,
            w("motor_torque_within_limit"),
            w("speed_within_limit"),
            w("rollback_on_slope") * 1000.0,
            w("assist_resumes_after_restart"),
        );
    }
    let held: usize = rows.values().map(|r| r.held).sum();
    let _ = writeln!(
        t,
        "\n{total} runs, {held} with every invariant held, in {wall_s:.0} s."
    );
    for r in rows.values() {
        for b in &r.broken {
            let _ = writeln!(t, "BROKEN: {b}");
        }
    }
    t
}

/// Write the matrix's table into the markdown file `doc` between its marks
/// (`<!-- begin: chair fault-matrix` ... `<!-- end: chair fault-matrix -->`).
pub fn write_doc(doc: &Path, table: &str) -> Result<()> {
    crate::doc::write_between_marks(doc, "fault-matrix", "`chair fault-matrix`", table)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fault_of_the_matrix_is_applicable_and_times_are_within_the_window() {
        for (fi, (target, kind)) in faults().into_iter().enumerate() {
            let (duration_s, magnitude) = shape(target, kind);
            let f = FaultSpec {
                at_s: injection_time(0, fi, 0),
                target,
                kind,
                duration_s,
                magnitude,
            };
            assert_eq!(f.problem(), None, "{f:?}");
            assert!((2.0..4.0).contains(&f.at_s));
        }
        assert_ne!(injection_time(0, 0, 0), injection_time(0, 0, 1));
        // Every kind appears.
        for k in FaultKind::ALL {
            assert!(faults().iter().any(|(_, fk)| *fk == k), "{k:?}");
        }
    }
}
