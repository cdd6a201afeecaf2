//! Evaluation of a run from its tick records: estimation errors, parameter
//! errors, tracking, effort per push stroke, hands-free hold, turning, safety.
//! Every figure of `summary.json` is computed here.

use crate::effort;
use chair_config::ChairConfig;
use msgs::SafetyReason;
use onboard::params::ControlModeParam;
use serde::Serialize;
use sim::record::TickRecord;
use sim::run::SimRun;
use sim::scenario::Scenario;
use std::collections::BTreeMap;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SlopeMetrics {
    pub rmse_deg: f64,
    pub rmse_raw_deg: f64,
    pub rmse_kalman_deg: f64,
    /// Second inclinometer, compensated the same way as the first.
    pub rmse_check_deg: f64,
    /// From the chair being fully on the last slope until the estimate enters
    /// the band and stays in it for [`SETTLE_HOLD_S`].
    pub settle_s: Option<f64>,
    /// When the chair was fully on the last slope.
    pub fully_on_slope_s: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AccelMetrics {
    pub rmse_mps2: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
#[allow(non_snake_case)]
pub struct ParamMetrics {
    pub M_kg: f64,
    pub K_nspm: f64,
    pub mu_M_kg: f64,
    pub M_err_pct: f64,
    pub K_err_pct: f64,
    pub mu_M_err_pct: f64,
    /// What the controller reported identified at the end ("M", "K", "mu_M").
    /// mu M forwards only is not: it is lumped with M times the inclinometer
    /// offset (`onboard::control::Identifier`).
    pub identified: Vec<&'static str>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackingMetrics {
    pub rms_m: f64,
    pub max_abs_m: f64,
}

/// Effort: sigma_RMS of the human torque over the contact phase of each
/// stroke, by the paper's per-stroke method ([`crate::effort`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EffortMetrics {
    /// Mean sigma_RMS over every stroke of the run but the skipped first.
    pub rms_nm: Option<f64>,
    pub strokes: usize,
    /// Mean and sample SD over the kept strokes of the level window.
    pub level_rms_nm: Option<f64>,
    pub level_sd_nm: Option<f64>,
    /// Mean and sample SD over the kept strokes of the uphill window.
    pub uphill_rms_nm: Option<f64>,
    pub uphill_sd_nm: Option<f64>,
    pub ratio_uphill_level: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HandsFreeMetrics {
    /// Largest distance from where the chair came to rest, over the rest of the
    /// hands-free interval (none if it never came to rest).
    pub drift_m: Option<f64>,
    /// Speed at the end of the hands-free interval.
    pub final_speed_mps: f64,
    pub rest_at_s: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TurnMetrics {
    pub heading_change_deg: f64,
    /// Heading change of the level-ground reference for the same pushes.
    pub reference_heading_change_deg: f64,
    pub heading_err_pct: f64,
    /// True when the chair turned the way the reference (the user) steered.
    pub same_direction: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SafetyMetrics {
    pub max_abs_tau_m_nm: f64,
    pub max_speed_mps: f64,
    /// Time beyond the speed cap with the motors braking or idle: the person
    /// out-pushed them (the invariant `speed_within_limit` judges the motors).
    pub over_cap_by_person_s: f64,
    /// The frame's largest pitch off the road (front up) and how long the
    /// casters were off the ground (pitch beyond `CASTER_LIFT_DEG`); 0
    /// without a tip model.
    pub max_pitch_deg: f64,
    pub caster_lift_s: f64,
    /// The anti-tip rule's cost to the user: how long it cut the motors'
    /// torque, the torque it gave up over the run and at most.
    pub tip_limited_s: f64,
    pub tip_given_up_nm_s: f64,
    pub max_tip_given_up_nm: f64,
    /// Largest backward travel on an uphill slope while the hands were off.
    pub rollback_m: f64,
    /// Descents from slopes too steep to hold the chair on (`STEEP_SLOPE`):
    /// the distance rolled back in them and the fastest backward speed.
    pub descent_m: f64,
    pub descent_max_speed_mps: f64,
    /// How long the assist was withheld or the chair descended for a slope
    /// too steep to hold on.
    pub steep_slope_s: f64,
    /// The longest the assist was lost with the hands on going up a slope:
    /// too steep to hold on (`STEEP_SLOPE`) or the front seen up
    /// (`CASTER_LIFT`), in one stretch.
    pub assist_lost_s: f64,
    /// Where the chair believes the centre of mass sits against the axle:
    /// as measured (`chair.setup`), at the end, and the lowest the lifts
    /// it saw taught it (NaN without the anti-tip rule's telemetry).
    pub setup_com_ahead_m: SetupBelief,
    pub safe_state_entries: u32,
    /// Ticks with motor torque commanded while the brake was commanded.
    pub torque_with_brake_ticks: usize,
}

/// What the chair believed of its setup over a run (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SetupBelief {
    pub measured: f64,
    #[serde(rename = "final")]
    pub last: f64,
    pub lowest: f64,
}

impl SetupBelief {
    fn of(cfg: &ChairConfig, records: &[TickRecord]) -> Self {
        let believed: Vec<f64> = records
            .iter()
            .map(|r| r.tip_com_ahead_m)
            .filter(|d| d.is_finite())
            .collect();
        Self {
            measured: cfg.chair.setup.com_ahead_of_axle_m,
            last: believed.last().copied().unwrap_or(f64::NAN),
            lowest: believed
                .iter()
                .copied()
                .reduce(f64::min)
                .unwrap_or(f64::NAN),
        }
    }
}

/// The longest stretch of ticks (s) with the hands on going up a slope in
/// which the assist was lost (`SafetyMetrics::assist_lost_s`).
fn assist_lost_s(cfg: &ChairConfig, records: &[TickRecord]) -> f64 {
    let lost = |r: &TickRecord| {
        let steep = r.safety_reasons & SafetyReason::STEEP_SLOPE.bits != 0;
        let lifted = r.estimate_flags & msgs::EstimateFlags::CASTER_LIFT.bits != 0;
        r.hands_on != 0 && r.slope_deg > cfg.safety.hold_slope_deg && (steep || lifted)
    };
    let (mut longest, mut run) = (0usize, 0usize);
    for r in records {
        run = if lost(r) { run + 1 } else { 0 };
        longest = longest.max(run);
    }
    longest as f64 * cfg.period_s()
}

/// The evaluation of one control mode's run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModeSummary {
    pub mode: String,
    pub slope: SlopeMetrics,
    pub accel: AccelMetrics,
    /// Adaptive mode only (the baselines identify nothing).
    pub params: Option<ParamMetrics>,
    /// Adaptive mode only (the baselines track no reference).
    pub tracking: Option<TrackingMetrics>,
    pub effort: EffortMetrics,
    pub handsfree: Option<HandsFreeMetrics>,
    pub turn: Option<TurnMetrics>,
    pub safety: SafetyMetrics,
    /// What every run must hold, whatever faults it suffered.
    pub invariants: crate::invariants::Invariants,
    /// Services the supervisor restarted during the run.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub restarts: Vec<sim::events::Restart>,
    pub ticks: u64,
    pub command_stream_sha256: String,
}

/// Percentiles of one latency distribution (microseconds).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct LatencyUs {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

/// How the process set kept time (primary mode's run).
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct TimingSummary {
    pub realtime: bool,
    /// Cycles measured, over every io that ran (a restarted one included).
    pub cycles: u64,
    pub deadline_misses: u64,
    /// From SYNC sent to motor frames sent, per cycle.
    pub latency_us: LatencyUs,
    /// Cycles whose command did not arrive in time (safe frames sent instead).
    pub missing_commands: u64,
    pub incomplete_cycles: u64,
    /// Rejected CAN frames seen by io, all kinds.
    pub can_errors: u64,
    /// Simulated time over wall time of the run.
    pub speedup: f64,
    pub wall_s: f64,
}

/// `summary.json`: the primary mode's figures at top level, every mode's in `by_mode`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub estimator_mode: String,
    pub seed: u64,
    pub duration_s: f64,
    /// The control modes run, primary first.
    pub modes: Vec<String>,
    /// Timing of the process set (`chair run` only; what a real run measured).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub timing: Option<TimingSummary>,
    /// The Rerun recording of the primary mode, in the run's folder (`chair run` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<String>,
    /// Set when the logger died during the run: the recording holds the ticks
    /// before this one (within the logger's flush bound), none after.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording_incomplete_from_tick: Option<u64>,
    /// The recording's files, in order: more than one when the logger was restarted.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub recording_parts: Vec<String>,
    /// Samples the logger never saw because it fell behind (real time only:
    /// publishers overwrite a slow reader's oldest samples instead of waiting).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording_dropped_samples: Option<u64>,
    #[serde(flatten)]
    pub primary: ModeSummary,
    pub by_mode: BTreeMap<String, ModeSummary>,
}

impl Summary {
    /// The figures of every mode that are not finite numbers, by name
    /// (`MODE: FIGURE`): the chair's safety figures and every invariant's
    /// worst value, which every run has. A run with any is an error: a NaN
    /// compares as neither held nor broken.
    pub fn not_finite(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (mode, m) in &self.by_mode {
            let s = &m.safety;
            for (name, v) in [
                ("safety.max_abs_tau_m_nm", s.max_abs_tau_m_nm),
                ("safety.max_speed_mps", s.max_speed_mps),
                ("safety.rollback_m", s.rollback_m),
            ] {
                if !v.is_finite() {
                    out.push(format!("{mode}: {name} = {v}"));
                }
            }
            for (name, i) in &m.invariants {
                if !i.worst.is_finite() {
                    out.push(format!("{mode}: invariant {name}: worst {}", i.worst));
                }
            }
        }
        out
    }
}

/// The estimate counts as settled once it stays in the band this long.
pub const SETTLE_HOLD_S: f64 = 1.0;

fn dt(records: &[TickRecord]) -> f64 {
    match records {
        [a, b, ..] => b.t_s - a.t_s,
        _ => 1.0,
    }
}

fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        (sum / n as f64).sqrt()
    }
}

fn pct_err(estimate: f64, truth: f64) -> f64 {
    100.0 * (estimate - truth).abs() / truth.abs()
}

/// The paper's per-stroke method ([`crate::effort`]) on the simulated rim
/// torque (both wheels), with the phases of the simulated hand contact: in
/// each window the strokes that lie wholly inside it, the first dropped, the
/// next four kept (`evaluation.strokes`).
fn effort(records: &[TickRecord], scenario: &Scenario) -> EffortMetrics {
    let tau_h: Vec<f64> = records
        .iter()
        .map(|r| r.tau_h_left_nm + r.tau_h_right_nm)
        .collect();
    let phases = effort::contact_phases(records.iter().map(|r| r.hands_on != 0));
    // (start s, end s, sigma_RMS) of every stroke; the torque's zero is its own.
    let per_stroke: Vec<(f64, f64, f64)> = phases
        .iter()
        .map(|&p| {
            let rms = effort::sigma_rms(&tau_h, p, 0.0);
            (records[p.first].t_s, records[p.last].t_s, rms)
        })
        .collect();
    let selection = scenario.evaluation.strokes;
    let in_window = |w: Option<[f64; 2]>| -> Option<effort::Condition> {
        let [lo, hi] = w?;
        let all: Vec<f64> = per_stroke
            .iter()
            .filter(|(a, b, _)| *a >= lo && *b <= hi)
            .map(|(_, _, r)| *r)
            .collect();
        effort::Condition::of(&all, &selection)
    };
    let level = in_window(scenario.evaluation.level_window_s);
    let uphill = in_window(scenario.evaluation.uphill_window_s);
    let all: Vec<f64> = per_stroke.iter().map(|(_, _, r)| *r).collect();
    let every_but_skipped = effort::Selection {
        skip: selection.skip,
        keep: usize::MAX,
    };
    EffortMetrics {
        rms_nm: effort::Condition::of(&all, &every_but_skipped).map(|c| c.mean),
        strokes: phases.len(),
        ratio_uphill_level: match (&level, &uphill) {
            (Some(l), Some(u)) if l.mean > 0.0 => Some(u.mean / l.mean),
            _ => None,
        },
        level_rms_nm: level.as_ref().map(|c| c.mean),
        level_sd_nm: level.as_ref().map(|c| c.sd),
        uphill_rms_nm: uphill.as_ref().map(|c| c.mean),
        uphill_sd_nm: uphill.as_ref().map(|c| c.sd),
    }
}

fn hands_free(
    records: &[TickRecord],
    scenario: &Scenario,
    still_mps: f64,
) -> Option<HandsFreeMetrics> {
    let [from, to] = scenario
        .user
        .hands_free()
        .iter()
        .copied()
        .max_by(|a, b| (a[1] - a[0]).total_cmp(&(b[1] - b[0])))?;
    let window: Vec<&TickRecord> = records
        .iter()
        .filter(|r| r.t_s >= from && r.t_s < to)
        .collect();
    let last = window.last()?;
    let rest = window.iter().position(|r| r.v_mps.abs() < still_mps);
    let drift = rest.map(|i| {
        let x0 = window[i].x_m;
        window[i..]
            .iter()
            .map(|r| (r.x_m - x0).abs())
            .fold(0.0, f64::max)
    });
    Some(HandsFreeMetrics {
        drift_m: drift,
        final_speed_mps: last.v_mps.abs(),
        rest_at_s: rest.map(|i| window[i].t_s),
    })
}

fn turn(records: &[TickRecord], scenario: &Scenario) -> Option<TurnMetrics> {
    if scenario.user.steer_bias() == 0.0 {
        return None;
    }
    let (first, last) = (records.first()?, records.last()?);
    let actual = last.yaw_deg - first.yaw_deg;
    let reference = last.yaw_d_deg - first.yaw_d_deg;
    (reference.abs() > 1.0).then(|| TurnMetrics {
        heading_change_deg: actual,
        reference_heading_change_deg: reference,
        heading_err_pct: pct_err(actual, reference),
        same_direction: actual.signum() == reference.signum(),
    })
}

fn slope(records: &[TickRecord], scenario: &Scenario) -> SlopeMetrics {
    let from = scenario.evaluation.from_s;
    let eval: Vec<&TickRecord> = records.iter().filter(|r| r.t_s >= from).collect();
    let err = |f: fn(&TickRecord) -> f64| rms(eval.iter().map(|r| f(r) - r.slope_deg));
    // Fully on the last slope: from here to the end the true slope no longer changes.
    let final_slope = records.last().map_or(0.0, |r| r.slope_deg);
    let changed = records
        .iter()
        .any(|r| (r.slope_deg - final_slope).abs() > 0.5);
    let fully_on = changed
        .then(|| {
            records
                .iter()
                .rposition(|r| (r.slope_deg - final_slope).abs() > 0.01)
                .map(|i| (i + 1).min(records.len() - 1))
        })
        .flatten();
    let band = scenario.evaluation.settle_band_deg;
    let hold = (SETTLE_HOLD_S / dt(records)).round() as usize;
    let settle = fully_on.and_then(|i0| {
        let mut inside = 0usize;
        for (j, r) in records[i0..].iter().enumerate() {
            if (r.slope_est_deg - r.slope_deg).abs() <= band {
                inside += 1;
                if inside >= hold || i0 + j + 1 == records.len() {
                    return Some((j + 1 - inside) as f64 * dt(records));
                }
            } else {
                inside = 0;
            }
        }
        None
    });
    SlopeMetrics {
        rmse_deg: err(|r| r.slope_est_deg),
        rmse_raw_deg: err(|r| r.slope_raw_deg),
        rmse_kalman_deg: err(|r| r.slope_kf_deg),
        rmse_check_deg: err(|r| r.slope_check_deg),
        settle_s: settle,
        fully_on_slope_s: fully_on.map(|i| records[i].t_s),
    }
}

fn safety(cfg: &ChairConfig, records: &[TickRecord], run: &SimRun) -> SafetyMetrics {
    let rollback = crate::invariants::rollback_m(records, cfg.safety.hold_slope_deg, &|_| 0.0);
    let descent = crate::invariants::descent(records);
    SafetyMetrics {
        max_abs_tau_m_nm: records
            .iter()
            .map(|r| r.cmd_tau_m_left_nm.abs().max(r.cmd_tau_m_right_nm.abs()))
            .fold(0.0, f64::max),
        max_speed_mps: records.iter().map(|r| r.v_mps.abs()).fold(0.0, f64::max),
        max_pitch_deg: records.iter().map(|r| r.pitch_deg).fold(0.0, f64::max),
        caster_lift_s: records
            .iter()
            .filter(|r| r.pitch_deg > crate::invariants::CASTER_LIFT_DEG)
            .count() as f64
            * cfg.period_s(),
        tip_limited_s: records
            .iter()
            .filter(|r| r.safety_reasons & SafetyReason::TIP_LIMIT.bits != 0)
            .count() as f64
            * cfg.period_s(),
        tip_given_up_nm_s: records
            .iter()
            .map(|r| r.tip_given_up_nm)
            .filter(|t| t.is_finite())
            .sum::<f64>()
            * cfg.period_s(),
        max_tip_given_up_nm: records
            .iter()
            .map(|r| r.tip_given_up_nm)
            .filter(|t| t.is_finite())
            .fold(0.0, f64::max),
        over_cap_by_person_s: {
            let over = records
                .iter()
                .filter(|r| r.v_mps.abs() > cfg.safety.speed_max_mps)
                .count();
            let by_motors = crate::invariants::motor_driven_speed(records)
                .filter(|v| *v > cfg.safety.speed_max_mps)
                .count();
            (over - by_motors) as f64 * cfg.period_s()
        },
        rollback_m: rollback,
        descent_m: descent.0,
        descent_max_speed_mps: descent.1,
        steep_slope_s: records
            .iter()
            .filter(|r| r.safety_reasons & SafetyReason::STEEP_SLOPE.bits != 0)
            .count() as f64
            * cfg.period_s(),
        assist_lost_s: assist_lost_s(cfg, records),
        setup_com_ahead_m: SetupBelief::of(cfg, records),
        safe_state_entries: run.safe_state_entries,
        torque_with_brake_ticks: records
            .iter()
            .filter(|r| {
                r.cmd_brake != 0 && (r.cmd_tau_m_left_nm != 0.0 || r.cmd_tau_m_right_nm != 0.0)
            })
            .count(),
    }
}

pub fn evaluate(cfg: &ChairConfig, scenario: &Scenario, run: &SimRun) -> ModeSummary {
    let records = &run.records;
    let from = scenario.evaluation.from_s;
    let ch = &cfg.chair;
    let [m, k, mu_m] = run.final_phi_hat;
    let true_mu_m = ch.rolling_mu * ch.mass_kg;
    let engaged: Vec<&TickRecord> = records
        .iter()
        .filter(|r| r.t_s >= from && r.safety_state <= 1)
        .collect();
    ModeSummary {
        mode: run.mode.name().to_string(),
        slope: slope(records, scenario),
        accel: AccelMetrics {
            rmse_mps2: rms(records
                .iter()
                .filter(|r| r.t_s >= from)
                .map(|r| r.accel_est_mps2 - r.a_mps2)),
        },
        params: (run.mode == ControlModeParam::Adaptive).then(|| ParamMetrics {
            M_kg: m,
            K_nspm: k,
            mu_M_kg: mu_m,
            M_err_pct: pct_err(m, ch.mass_kg),
            K_err_pct: pct_err(k, ch.viscous_nspm),
            mu_M_err_pct: pct_err(mu_m, true_mu_m),
            identified: [(1u8, "M"), (2, "K"), (4, "mu_M")]
                .into_iter()
                .filter(|(bit, _)| run.final_identified & bit != 0)
                .map(|(_, name)| name)
                .collect(),
        }),
        tracking: (run.mode == ControlModeParam::Adaptive).then(|| TrackingMetrics {
            rms_m: rms(engaged.iter().map(|r| r.e_m)),
            max_abs_m: engaged.iter().map(|r| r.e_m.abs()).fold(0.0, f64::max),
        }),
        effort: effort(records, scenario),
        handsfree: hands_free(records, scenario, cfg.safety.still_speed_mps),
        turn: turn(records, scenario),
        safety: safety(cfg, records, run),
        invariants: crate::invariants::check(cfg, records, &run.events),
        restarts: run.events.restarts.clone(),
        ticks: records.len() as u64,
        command_stream_sha256: run.command_stream_sha256.clone(),
    }
}

/// Evaluate the runs of every mode of a scenario (the first is the primary).
pub fn summarise(cfg: &ChairConfig, scenario: &Scenario, runs: &[SimRun]) -> Option<Summary> {
    let by_mode: BTreeMap<String, ModeSummary> = runs
        .iter()
        .map(|r| (r.mode.name().to_string(), evaluate(cfg, scenario, r)))
        .collect();
    let primary = by_mode.get(runs.first()?.mode.name())?.clone();
    Some(Summary {
        scenario: scenario.name.clone(),
        estimator_mode: cfg.estimator.mode.name().to_string(),
        seed: scenario.seed,
        duration_s: scenario.duration_s,
        modes: runs.iter().map(|r| r.mode.name().to_string()).collect(),
        timing: None,
        recording: None,
        recording_incomplete_from_tick: None,
        recording_parts: Vec::new(),
        recording_dropped_samples: None,
        primary,
        by_mode,
    })
}
