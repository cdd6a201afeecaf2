//! Running a scenario's modes and writing `summary.json` and `ticks.csv`.

use anyhow::{Context, Result};
use evaluation::metrics::{ModeSummary, ParamMetrics, Summary, TimingSummary, summarise};
use sim::load::RunConfig;
use sim::{SimRun, TickRecord};
use std::fmt::Write as _;
use std::path::Path;

/// A run's ticks as `path` (CSV) and the same columns as Parquet beside it.
pub fn write_ticks(path: &Path, records: &[TickRecord]) -> Result<()> {
    crate::columnar::write(
        &path.with_extension("parquet"),
        &crate::columnar::ticks_batch(records)?,
    )?;
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    for r in records {
        w.serialize(r)?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Run every mode of the scenario in this process (`chair sim`).
pub fn simulate(rc: &RunConfig, config_dir: &Path, out: &Path) -> Result<Summary> {
    let process_faults = rc
        .scenario
        .faults
        .iter()
        .filter(|f| f.kind.is_process_fault())
        .count();
    if process_faults > 0 {
        tracing::warn!(
            process_faults,
            "chair sim runs in one process: kill and stall faults need the process set (chair run); they are skipped"
        );
    }
    let mut runs = Vec::new();
    for mode in &rc.scenario.modes {
        runs.push(sim::run::run(&rc.chair, &rc.scenario, *mode)?);
    }
    // The run folder says what ran: the resolved configuration of each mode.
    for mode in &rc.scenario.modes {
        let mut chair = rc.chair.clone();
        chair.control.mode = *mode;
        crate::resolved::write(
            &out.join(crate::resolved::folder(rc, *mode)),
            config_dir,
            &chair,
            Some((&rc.scenario, &rc.scenario_path)),
        )?;
    }
    write_outputs(rc, out, &runs, None)
}

/// Write every mode's ticks (the primary mode's to `ticks.csv`, the others'
/// to `ticks-MODE.csv`) and `summary.json`; the same for `chair sim` and `chair run`.
pub fn write_outputs(
    rc: &RunConfig,
    out: &Path,
    runs: &[SimRun],
    timing: Option<TimingSummary>,
) -> Result<Summary> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    for (i, run) in runs.iter().enumerate() {
        let name = if i == 0 {
            "ticks.csv".to_string()
        } else {
            format!("ticks-{}.csv", run.mode.name())
        };
        write_ticks(&out.join(&name), &run.records)?;
        tracing::info!(mode = run.mode.name(), ticks = run.records.len(), file = %out.join(&name).display(), "ticks written");
    }
    let mut summary = summarise(&rc.chair, &rc.scenario, runs).context("scenario has no modes")?;
    summary.timing = timing;
    write_summary(out, &summary)?;
    Ok(summary)
}

/// A run whose figures are not numbers is an error (a non-zero exit), not
/// a table of NaN that reads as a result (issue 35, item 5).
pub fn finite(summary: &Summary) -> Result<()> {
    let bad = summary.not_finite();
    if !bad.is_empty() {
        anyhow::bail!(
            "scenario {}: the run's figures are not finite numbers ({}): the simulation broke down; its folder is kept for a look",
            summary.scenario,
            bad.join("; ")
        );
    }
    Ok(())
}

pub fn write_summary(out: &Path, summary: &Summary) -> Result<()> {
    let path = out.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(summary)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    tracing::info!(file = %path.display(), "summary written");
    Ok(())
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{v:.digits$}"))
}

/// A readable table of the summary, one column per control mode.
pub fn table(s: &Summary) -> String {
    let modes: Vec<_> = s.modes.iter().filter_map(|m| s.by_mode.get(m)).collect();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "scenario {} (estimator {}, seed {}, {} s, {} ticks)",
        s.scenario, s.estimator_mode, s.seed, s.duration_s, s.primary.ticks
    );
    let _ = write!(out, "{:34}", "");
    for m in &modes {
        let _ = write!(out, "{:>14}", m.mode);
    }
    out.push('\n');
    let mut row = |label: &str, f: &dyn Fn(&ModeSummary) -> String| {
        let _ = write!(out, "{label:34}");
        for m in &modes {
            let _ = write!(out, "{:>14}", f(m));
        }
        out.push('\n');
    };
    row("slope.rmse_deg", &|m| format!("{:.3}", m.slope.rmse_deg));
    row("slope.rmse_raw_deg", &|m| {
        format!("{:.3}", m.slope.rmse_raw_deg)
    });
    row("slope.rmse_kalman_deg", &|m| {
        format!("{:.3}", m.slope.rmse_kalman_deg)
    });
    row("slope.settle_s", &|m| opt(m.slope.settle_s, 2));
    row("accel.rmse_mps2", &|m| format!("{:.3}", m.accel.rmse_mps2));
    let params = |m: &ModeSummary, f: &dyn Fn(&ParamMetrics) -> String| {
        m.params.as_ref().map_or_else(|| "-".to_string(), f)
    };
    row("params.M_kg (err %)", &|m| {
        params(m, &|p| format!("{:.1} ({:.1})", p.M_kg, p.M_err_pct))
    });
    row("params.K_nspm (err %)", &|m| {
        params(m, &|p| format!("{:.1} ({:.1})", p.K_nspm, p.K_err_pct))
    });
    row("params.mu_M_kg (err %)", &|m| {
        params(m, &|p| format!("{:.2} ({:.0})", p.mu_M_kg, p.mu_M_err_pct))
    });
    row("tracking.rms_m", &|m| {
        opt(m.tracking.as_ref().map(|t| t.rms_m), 4)
    });
    row("effort.rms_nm", &|m| opt(m.effort.rms_nm, 2));
    row("effort.ratio_uphill_level", &|m| {
        opt(m.effort.ratio_uphill_level, 3)
    });
    row("handsfree.drift_m", &|m| {
        opt(m.handsfree.as_ref().and_then(|h| h.drift_m), 4)
    });
    row("handsfree.final_speed_mps", &|m| {
        opt(m.handsfree.as_ref().map(|h| h.final_speed_mps), 4)
    });
    row("turn.heading_err_pct", &|m| {
        opt(m.turn.as_ref().map(|t| t.heading_err_pct), 1)
    });
    row("safety.max_abs_tau_m_nm", &|m| {
        format!("{:.2}", m.safety.max_abs_tau_m_nm)
    });
    row("safety.max_speed_mps", &|m| {
        format!("{:.3}", m.safety.max_speed_mps)
    });
    row("safety.rollback_m", &|m| {
        format!("{:.4}", m.safety.rollback_m)
    });
    row("safety.safe_state_entries", &|m| {
        m.safety.safe_state_entries.to_string()
    });
    row("invariants held", &|m| {
        let held = m.invariants.values().filter(|i| i.held).count();
        format!("{held}/{}", m.invariants.len())
    });
    row("restarts", &|m| m.restarts.len().to_string());
    row("command_stream_sha256", &|m| {
        m.command_stream_sha256[..12].to_string()
    });
    for m in &modes {
        for (name, i) in m.invariants.iter().filter(|(_, i)| !i.held) {
            let _ = writeln!(
                out,
                "BROKEN ({}): {name}: worst {} {} beyond {}",
                m.mode, i.worst, i.unit, i.bound
            );
        }
    }
    if let Some(t) = &s.timing {
        let _ = writeln!(
            out,
            "timing (primary mode): {} deadline misses, SYNC->motor frames p50 {} us, p99 {} us, max {} us, {:.0}x real time",
            t.deadline_misses, t.latency_us.p50, t.latency_us.p99, t.latency_us.max, t.speedup
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_whose_figures_are_not_numbers_is_an_error() {
        let dir = chair_config::ConfigDir(std::path::PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config"
        )));
        let set: Vec<chair_config::Override> = ["scenario.duration_s=0.3"]
            .iter()
            .map(|s| s.parse().unwrap())
            .collect();
        let rc = sim::load::load_run(&dir, "paper-estimation", &set).unwrap();
        let runs: Vec<SimRun> = rc
            .scenario
            .modes
            .iter()
            .map(|m| sim::run::run(&rc.chair, &rc.scenario, *m).unwrap())
            .collect();
        let mut summary = summarise(&rc.chair, &rc.scenario, &runs).unwrap();
        finite(&summary).unwrap();
        let mode = summary.by_mode.keys().next().unwrap().clone();
        summary.by_mode.get_mut(&mode).unwrap().safety.max_speed_mps = f64::NAN;
        let e = finite(&summary).unwrap_err().to_string();
        assert!(
            e.contains(&format!("{mode}: safety.max_speed_mps = NaN")),
            "{e}"
        );
    }
}
