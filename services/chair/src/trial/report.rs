//! A trial's report: the spread of every figure per mode, the worst runs,
//! the counts of events (all runs, and the holdable uphill ones), and the
//! table printed and written into docs.

use super::set_args;
use chair_config::Override;
use evaluation::trial::{RunFigures, Sampled, Spread, TrialSpec, spread};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Serialize)]
struct Worst {
    run: usize,
    mode: String,
    figure: &'static str,
    value: f64,
    command: String,
}

#[derive(Serialize)]
pub(super) struct TrialReport<'a> {
    trial: &'a str,
    runs: usize,
    seed: u64,
    /// The overrides of chair.toml every run had.
    set: Vec<String>,
    /// mode -> figure -> spread over the population.
    spread: BTreeMap<String, BTreeMap<&'static str, Spread>>,
    /// mode -> how many runs each event happened in: all, and those on a
    /// holdable uphill ramp (`RunFigures::holdable_uphill`).
    counts: BTreeMap<String, Counts>,
    counts_holdable_uphill: BTreeMap<String, Counts>,
    worst: Vec<Worst>,
}

/// How many of a mode's runs a safety event happened in: the anti-tip
/// promise is about runs, not percentiles.
#[derive(Serialize, Debug, Default, PartialEq)]
struct Counts {
    runs: usize,
    /// The front casters off the ground at all (whoever lifted them).
    front_up: usize,
    /// ... where the unassisted chair's run (mode `none`) kept them down.
    front_up_not_unassisted: usize,
    /// Pitched over (the anti-tippers' stop, or past the balance).
    tipped: usize,
    /// The motors or the brake kept the front up beyond the invariants' bound.
    motors_lift: usize,
    brake_lift: usize,
    /// A failed hold (rollback beyond its bound) and a descent from a slope
    /// too steep to hold on.
    rollback: usize,
    /// ... beyond the stop the casters' load affords from the speed the
    /// hands left it at (the invariant `rollback_on_slope`).
    hold_failed: usize,
    descent: usize,
    /// The assist lost going up with the hands on for more than 2 s, and
    /// the setup learnt more than 1 cm below the measured one in a run
    /// whose front never came up (issue 33).
    assist_lost: usize,
    setup_unlearnt: usize,
    invariants_broken: usize,
}

fn counts(spec: &TrialSpec, results: &[(Sampled, Vec<RunFigures>)]) -> BTreeMap<String, Counts> {
    counts_where(spec, results, |_| true)
}

/// The counts over the runs `keep` picks (by their figures, any mode's:
/// `holdable_uphill` is the run's).
fn counts_where(
    spec: &TrialSpec,
    results: &[(Sampled, Vec<RunFigures>)],
    keep: impl Fn(&[RunFigures]) -> bool,
) -> BTreeMap<String, Counts> {
    use evaluation::invariants::{MOTOR_LIFT_BOUND_S, ROLLBACK_BOUND_M};
    let unassisted = spec
        .modes
        .iter()
        .position(|m| *m == onboard::params::ControlModeParam::None);
    let mut out = BTreeMap::new();
    for (m, mode) in spec.modes.iter().enumerate() {
        let mut c = Counts::default();
        for (_, f) in results.iter().filter(|(_, f)| keep(f)) {
            let r = &f[m];
            let up = r.front_up_s > 0.0;
            c.runs += 1;
            c.front_up += usize::from(up);
            c.front_up_not_unassisted +=
                usize::from(up && unassisted.is_some_and(|u| f[u].front_up_s <= 0.0));
            c.tipped += usize::from(r.tipped > 0.0);
            c.motors_lift += usize::from(r.motor_lift_s > MOTOR_LIFT_BOUND_S);
            c.brake_lift += usize::from(r.brake_lift_s > MOTOR_LIFT_BOUND_S);
            c.rollback += usize::from(r.rollback_m > ROLLBACK_BOUND_M);
            c.hold_failed += usize::from(r.rollback_past_stop_m > ROLLBACK_BOUND_M);
            c.descent += usize::from(r.descent_m > 0.0);
            c.assist_lost += usize::from(r.assist_lost_s > ASSIST_LOST_BOUND_S);
            c.setup_unlearnt +=
                usize::from(r.setup_lowered_m > SETUP_LOWERED_BOUND_M && r.front_up_s <= 0.0);
            c.invariants_broken += usize::from(r.invariants_broken > 0.0);
        }
        out.insert(mode.name().to_string(), c);
    }
    out
}

/// The assist lost longer than this in one stretch counts (issue 33).
const ASSIST_LOST_BOUND_S: f64 = 2.0;
/// The setup learnt lower than the measured one by more than this counts
/// where the front never came up (issue 33).
const SETUP_LOWERED_BOUND_M: f64 = 0.01;

pub(super) fn report<'a>(
    spec: &'a TrialSpec,
    results: &[(Sampled, Vec<RunFigures>)],
    trial_file: &Path,
    runs: Option<usize>,
    set: &[Override],
    out: &Path,
) -> TrialReport<'a> {
    let mut by_mode = BTreeMap::new();
    let mut worst = Vec::new();
    for (m, mode) in spec.modes.iter().enumerate() {
        let mut figures = BTreeMap::new();
        for (k, name) in RunFigures::NAMES.iter().enumerate() {
            let values: Vec<f64> = results.iter().map(|(_, f)| f[m].values()[k]).collect();
            if let Some(s) = spread(&values) {
                figures.insert(*name, s);
            }
        }
        by_mode.insert(mode.name().to_string(), figures);
    }
    // The adaptive assist's worst runs by what it promises.
    if let Some(m) = spec
        .modes
        .iter()
        .position(|m| *m == onboard::params::ControlModeParam::Adaptive)
    {
        for (k, name) in RunFigures::NAMES.iter().enumerate() {
            if !matches!(
                *name,
                "invariants_broken"
                    | "m_err_pct"
                    | "k_err_pct"
                    | "drift_m"
                    | "slope_rmse_deg"
                    | "tipped"
                    | "motor_lift_s"
                    | "brake_lift_s"
                    | "descent_max_speed_mps"
            ) {
                continue;
            }
            // The worst run of an event is only worth listing where it happened.
            let event = matches!(
                *name,
                "invariants_broken"
                    | "tipped"
                    | "motor_lift_s"
                    | "brake_lift_s"
                    | "descent_max_speed_mps"
            );
            let listed = |v: f64| v.is_finite() && (!event || v > 0.0);
            let Some((s, f)) = results
                .iter()
                .filter(|(_, f)| listed(f[m].values()[k]))
                .max_by(|a, b| a.1[m].values()[k].total_cmp(&b.1[m].values()[k]))
            else {
                continue;
            };
            worst.push(Worst {
                run: s.index,
                mode: "adaptive".into(),
                figure: name,
                value: f[m].values()[k],
                command: format!(
                    "target/release/chair trial {}{}{} --run {} --out {}",
                    trial_file.display(),
                    // A run past the file's own runs exists only with them.
                    runs.map_or(String::new(), |n| format!(" --runs {n}")),
                    set_args(set),
                    s.index,
                    out.join(format!("run-{}", s.index)).display()
                ),
            });
        }
    }
    TrialReport {
        trial: &spec.name,
        runs: results.len(),
        seed: spec.seed,
        set: set
            .iter()
            .map(|o| format!("{}={}", o.key, o.value))
            .collect(),
        spread: by_mode,
        counts: counts(spec, results),
        counts_holdable_uphill: counts_where(spec, results, |f| {
            f.first().is_some_and(|f| f.holdable_uphill > 0.0)
        }),
        worst,
    }
}

pub(super) fn table(r: &TrialReport, spec: &TrialSpec) -> String {
    use std::fmt::Write as _;
    let mut t = String::new();
    let _ = writeln!(t, "trial {} ({} runs, seed {})\n", r.trial, r.runs, r.seed);
    let _ = writeln!(t, "| figure | mode | n | p5 | p50 | p95 | max |");
    let _ = writeln!(t, "|---|---|---|---|---|---|---|");
    for name in RunFigures::NAMES {
        for mode in &spec.modes {
            if let Some(s) = r.spread.get(mode.name()).and_then(|f| f.get(name)) {
                let _ = writeln!(
                    t,
                    "| {name} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} |",
                    mode.name(),
                    s.n,
                    s.p5,
                    s.p50,
                    s.p95,
                    s.max
                );
            }
        }
    }
    for (title, counts) in [
        ("", &r.counts),
        (
            "On the ramps going up that each chair, as set up, can be held on at rest with the casters keeping the anti-tip margin:\n\n",
            &r.counts_holdable_uphill,
        ),
    ] {
        let _ = writeln!(
            t,
            "\n{title}| mode | runs | front up | front up, not unassisted | tipped over | motors lift > bound | brake lift > bound | rolled back > 3 cm hands off | hold failed | descents | assist lost > 2 s | setup lowered, front never up | invariants broken |"
        );
        let _ = writeln!(t, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        for mode in &spec.modes {
            if let Some(c) = counts.get(mode.name()) {
                let _ = writeln!(
                    t,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    mode.name(),
                    c.runs,
                    c.front_up,
                    c.front_up_not_unassisted,
                    c.tipped,
                    c.motors_lift,
                    c.brake_lift,
                    c.rollback,
                    c.hold_failed,
                    c.descent,
                    c.assist_lost,
                    c.setup_unlearnt,
                    c.invariants_broken
                );
            }
        }
    }
    if !r.worst.is_empty() {
        t.push('\n');
    }
    for w in &r.worst {
        let _ = writeln!(
            t,
            "- worst {} of {}: run {} ({:.3}): `{}`",
            w.figure, w.mode, w.run, w.value, w.command
        );
    }
    t
}
