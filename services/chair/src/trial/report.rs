//! A trial's report: the spread of every figure per mode, the worst runs,
//! the counts of events (all runs, and the holdable uphill ones), and the
//! table printed and written into docs.

use super::set_args;
use chair_config::Override;
use evaluation::trial::{RunFigures, Sampled, Spread, TrialSpec};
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

/// The assist lost longer than this in one stretch counts (issue 33).
const ASSIST_LOST_BOUND_S: f64 = 2.0;
/// The setup learnt lower than the measured one by more than this counts
/// where the front never came up (issue 33).
const SETUP_LOWERED_BOUND_M: f64 = 0.01;

impl Counts {
    /// Count run `f`'s mode `m` (`unassisted`: the mode `none`'s place).
    fn add(&mut self, f: &[RunFigures], m: usize, unassisted: Option<usize>) {
        use evaluation::invariants::{MOTOR_LIFT_BOUND_S, ROLLBACK_BOUND_M};
        let r = &f[m];
        let up = r.front_up_s > 0.0;
        self.runs += 1;
        self.front_up += usize::from(up);
        self.front_up_not_unassisted +=
            usize::from(up && unassisted.is_some_and(|u| f[u].front_up_s <= 0.0));
        self.tipped += usize::from(r.tipped > 0.0);
        self.motors_lift += usize::from(r.motor_lift_s > MOTOR_LIFT_BOUND_S);
        self.brake_lift += usize::from(r.brake_lift_s > MOTOR_LIFT_BOUND_S);
        self.rollback += usize::from(r.rollback_m > ROLLBACK_BOUND_M);
        self.hold_failed += usize::from(r.rollback_past_stop_m > ROLLBACK_BOUND_M);
        self.descent += usize::from(r.descent_m > 0.0);
        self.assist_lost += usize::from(r.assist_lost_s > ASSIST_LOST_BOUND_S);
        self.setup_unlearnt +=
            usize::from(r.setup_lowered_m > SETUP_LOWERED_BOUND_M && r.front_up_s <= 0.0);
        self.invariants_broken += usize::from(r.invariants_broken > 0.0);
    }
}

/// The adaptive assist's figures whose worst run is listed, and of them
/// the events, listed only where they happened.
const WORST_OF: [&str; 9] = [
    "invariants_broken",
    "m_err_pct",
    "k_err_pct",
    "drift_m",
    "slope_rmse_deg",
    "tipped",
    "motor_lift_s",
    "brake_lift_s",
    "descent_max_speed_mps",
];
const EVENTS: [&str; 5] = [
    "invariants_broken",
    "tipped",
    "motor_lift_s",
    "brake_lift_s",
    "descent_max_speed_mps",
];

/// Per figure of `WORST_OF` (in `RunFigures::NAMES`' order): its place,
/// its name, and the worst run so far with its value (the last of equals,
/// as `max_by` picks).
type WorstSoFar = (usize, &'static str, Option<(usize, f64)>);

/// What a trial's report counts, run by run as the rows go by (nothing
/// of a run kept but the worst): the events per mode, over all runs and
/// the holdable uphill ones, and the adaptive assist's worst runs.
pub(super) struct Tally {
    modes: Vec<String>,
    unassisted: Option<usize>,
    adaptive: Option<usize>,
    runs: usize,
    counts: Vec<Counts>,
    counts_holdable_uphill: Vec<Counts>,
    worst: Vec<WorstSoFar>,
}

impl Tally {
    pub(super) fn new(spec: &TrialSpec) -> Self {
        use onboard::params::ControlModeParam;
        let n = spec.modes.len();
        Self {
            modes: spec.modes.iter().map(|m| m.name().to_string()).collect(),
            unassisted: spec.modes.iter().position(|m| *m == ControlModeParam::None),
            adaptive: spec
                .modes
                .iter()
                .position(|m| *m == ControlModeParam::Adaptive),
            runs: 0,
            counts: (0..n).map(|_| Counts::default()).collect(),
            counts_holdable_uphill: (0..n).map(|_| Counts::default()).collect(),
            worst: RunFigures::NAMES
                .iter()
                .enumerate()
                .filter(|(_, name)| WORST_OF.contains(name))
                .map(|(k, name)| (k, *name, None))
                .collect(),
        }
    }

    pub(super) fn add(&mut self, s: &Sampled, f: &[RunFigures]) {
        self.runs += 1;
        // `holdable_uphill` is the run's (the first mode's says it).
        let holdable = f.first().is_some_and(|f| f.holdable_uphill > 0.0);
        for m in 0..self.modes.len() {
            self.counts[m].add(f, m, self.unassisted);
            if holdable {
                self.counts_holdable_uphill[m].add(f, m, self.unassisted);
            }
        }
        let Some(m) = self.adaptive else { return };
        let values = f[m].values();
        for (k, name, worst) in &mut self.worst {
            let v = values[*k];
            let listed = v.is_finite() && (!EVENTS.contains(name) || v > 0.0);
            if listed && worst.is_none_or(|(_, w)| v.total_cmp(&w).is_ge()) {
                *worst = Some((s.index, v));
            }
        }
    }
}

/// Where a report's spreads come from: each mode's figure as a column
/// read in passes (`evaluation::trial::spread_in_passes`).
pub(super) type SpreadOf<'a> = dyn FnMut(&str) -> anyhow::Result<Option<Spread>> + 'a;

pub(super) fn report<'a>(
    spec: &'a TrialSpec,
    tally: Tally,
    spread_of: &mut SpreadOf,
    trial_file: &Path,
    runs: Option<usize>,
    set: &[Override],
    out: &Path,
) -> anyhow::Result<TrialReport<'a>> {
    let mut by_mode = BTreeMap::new();
    for mode in &spec.modes {
        let mut figures = BTreeMap::new();
        for name in RunFigures::NAMES {
            if let Some(s) = spread_of(&format!("{}_{name}", mode.name()))? {
                figures.insert(name, s);
            }
        }
        by_mode.insert(mode.name().to_string(), figures);
    }
    let worst = tally
        .worst
        .iter()
        .filter_map(|(_, name, w)| w.map(|(run, value)| (name, run, value)))
        .map(|(name, run, value)| Worst {
            run,
            mode: "adaptive".into(),
            figure: name,
            value,
            command: format!(
                "target/release/chair trial {}{}{} --run {run} --out {}",
                trial_file.display(),
                // A run past the file's own runs exists only with them.
                runs.map_or(String::new(), |n| format!(" --runs {n}")),
                set_args(set),
                out.join(format!("run-{run}")).display()
            ),
        })
        .collect();
    let by_name = |counts: Vec<Counts>| -> BTreeMap<String, Counts> {
        tally.modes.iter().cloned().zip(counts).collect()
    };
    Ok(TrialReport {
        trial: &spec.name,
        runs: tally.runs,
        seed: spec.seed,
        set: set
            .iter()
            .map(|o| format!("{}={}", o.key, o.value))
            .collect(),
        spread: by_mode,
        counts: by_name(tally.counts),
        counts_holdable_uphill: by_name(tally.counts_holdable_uphill),
        worst,
    })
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
