//! What a trial measures of each run (its figures, from the records) and
//! of the population (the spreads).

use super::Sampled;
use crate::metrics::{ModeSummary, evaluate};
use chair_config::ChairConfig;
use serde::Serialize;
use sim::record::TickRecord;
use sim::run::SimRun;
use sim::scenario::Scenario;

/// The effort windows of a run, from what happened: level ground from
/// [`CRUISE_FROM_S`] (the start from rest behind) until the slope begins, the
/// slope from 3 s after the chair is fully on it until the hands come off.
/// `None` where a window is under 4 s.
pub fn windows(records: &[TickRecord], s: &Sampled) -> (Option<[f64; 2]>, Option<[f64; 2]>) {
    let off_level = records
        .iter()
        .find(|r| r.slope_deg.abs() > 0.05)
        .map(|r| r.t_s);
    let on_slope = records
        .iter()
        .find(|r| (r.slope_deg - s.slope_deg).abs() < 0.05 && s.slope_deg.abs() > 0.05)
        .map(|r| r.t_s);
    let end = records.last().map_or(0.0, |r| r.t_s);
    let hands_off = s.user.hands_free.first().map_or(end, |w| w[0]);
    let window = |a: f64, b: f64| (b - a >= 4.0).then_some([a, b]);
    let level = window(CRUISE_FROM_S, off_level.unwrap_or(hands_off) - 1.0);
    let uphill = on_slope.and_then(|t| window(t + 3.0, hands_off - 0.5));
    (level, uphill)
}

/// Where a person has got over their start from rest and cruises (the
/// recorded person's model reaches its cruise in 8-12 s; the trial's people
/// start harder).
pub const CRUISE_FROM_S: f64 = 20.0;

/// Every stroke of a window but its first: a person regulating towards
/// their speed varies push by push (the paper's four strokes measure that
/// variation more than the slope's).
pub const TRIAL_STROKES: crate::effort::Selection = crate::effort::Selection {
    skip: 1,
    keep: usize::MAX,
};

/// Evaluate a run with the windows found from its records.
pub fn evaluate_run(
    cfg: &ChairConfig,
    scenario: &Scenario,
    s: &Sampled,
    run: &SimRun,
) -> ModeSummary {
    let (level, uphill) = windows(&run.records, s);
    let mut scenario = scenario.clone();
    scenario.evaluation.level_window_s = level;
    scenario.evaluation.uphill_window_s = uphill;
    scenario.evaluation.strokes = TRIAL_STROKES;
    evaluate(cfg, &scenario, run)
}

/// Declares the run's figures once: the struct, and from its fields
/// `NAMES` (the CSV's columns), `values` and `from_values` (a shard's row
/// read back) in the fields' order.
macro_rules! figures {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$field_meta:meta])* pub $field:ident: f64, )*
        }
    ) => {
        $(#[$meta])*
        pub struct $name {
            $( $(#[$field_meta])* pub $field: f64, )*
        }

        impl $name {
            pub const NAMES: [&str; [$(stringify!($field)),*].len()] = [$(stringify!($field)),*];

            /// The figures from `values()`' order (a shard's row read back).
            pub fn from_values(v: &[f64; Self::NAMES.len()]) -> Self {
                let [$($field),*] = *v;
                Self { $($field),* }
            }

            pub fn values(&self) -> [f64; Self::NAMES.len()] {
                [$(self.$field),*]
            }
        }
    };
}

figures! {
/// The figures of one mode's run that the trial compares.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunFigures {
    pub slope_rmse_deg: f64,
    pub m_err_pct: f64,
    pub k_err_pct: f64,
    /// K's error in N s/m (a light chair's K is small: its per cent is not the measure).
    pub k_err_nspm: f64,
    pub mu_m_err_pct: f64,
    /// 1 when the controller reported mu M identified, 0 when not.
    pub mu_m_identified: f64,
    /// Error of the third estimate against what forward rolling can
    /// identify: mu M - M b, b the inclinometers' offset left after zeroing.
    pub resistance_err_pct: f64,
    pub effort_ratio: f64,
    /// Mean speed on the slope over mean speed on level ground: a person at
    /// their comfort effort pushes the same either way, so for them the
    /// effort ratio is 1 by construction and this ratio tells the assist's
    /// promise instead (1: the slope felt like level ground).
    pub speed_ratio: f64,
    /// Share of the two windows' ticks where a safety limit held the assist
    /// back (torque limit, speed governor, downhill governor, anti-tip
    /// rule): there the chair keeps its limit, not the level-ground feel.
    pub limited_share: f64,
    /// The effort and speed ratios of runs the limits left alone (under 2 %
    /// of the windows limited): the level-ground promise itself.
    pub effort_ratio_free: f64,
    pub speed_ratio_free: f64,
    pub level_speed_mps: f64,
    pub drift_m: f64,
    pub max_speed_mps: f64,
    pub max_abs_tau_m_nm: f64,
    /// The frame's largest pitch, how long the motors held the front up
    /// (the invariant's figure), and the torque the anti-tip rule took off
    /// the law's over the run (N m s).
    pub max_pitch_deg: f64,
    pub motor_lift_s: f64,
    pub tip_given_up_nm_s: f64,
    pub invariants_broken: f64,
    /// How long the front was up at all (whoever lifted it), how long the
    /// parking brake held it up with the hands off (the invariant's figure),
    /// and 1 where the frame went over: pitched to the anti-tippers' stop or
    /// past its balance on level ground (the centre of mass over the axle).
    pub front_up_s: f64,
    pub brake_lift_s: f64,
    pub tipped: f64,
    /// Backward travel with the hands off on an uphill slope (a hold that
    /// failed), and the descents from slopes too steep to hold on: their
    /// distance and fastest backward speed (0 where none).
    pub rollback_m: f64,
    pub descent_m: f64,
    pub descent_max_speed_mps: f64,
    pub steep_slope_s: f64,
    /// Safe stops (faults told): none is injected in a trial, so each is
    /// a false alarm of a health check.
    pub safe_stops: f64,
    /// The longest the assist was lost going up with the hands on (too
    /// steep, or the front seen up), and how far below the measured setup
    /// the lifts it saw taught the chair (m).
    pub assist_lost_s: f64,
    pub setup_lowered_m: f64,
    /// The rollback beyond what stops the chair from the speed its hands
    /// left it at (the invariant `rollback_on_slope`'s figure): a hold
    /// that failed, not a person rolling back between strokes.
    pub rollback_past_stop_m: f64,
    /// 1 where the run's ramp is an uphill one its chair, as set up, can be
    /// held on at rest with the casters keeping the anti-tip margin (the
    /// acceptance's holdable ramps, issue 33), 0 where not.
    pub holdable_uphill: f64,
}
}

impl RunFigures {
    /// NaN where a figure does not apply (parameters of a baseline, a window
    /// too short for the effort ratio, no hands-free episode).
    /// `chair` is the run's own (its sensors' offsets and their zeroing).
    pub fn of(m: &ModeSummary, records: &[TickRecord], s: &Sampled, chair: &ChairConfig) -> Self {
        let nan = f64::NAN;
        let p = m.params.as_ref();
        let (level, uphill) = windows(records, s);
        let mean_speed = |w: Option<[f64; 2]>| {
            w.map_or(nan, |[a, b]| {
                let v: Vec<f64> = records
                    .iter()
                    .filter(|r| r.t_s >= a && r.t_s < b)
                    .map(|r| r.v_mps)
                    .collect();
                v.iter().sum::<f64>() / v.len().max(1) as f64
            })
        };
        let level_speed = mean_speed(level);
        let held_back = msgs::SafetyReason::TORQUE_LIMIT
            | msgs::SafetyReason::SPEED_LIMIT
            | msgs::SafetyReason::DOWNHILL_LIMIT
            | msgs::SafetyReason::TIP_LIMIT;
        let in_windows: Vec<&TickRecord> = records
            .iter()
            .filter(|r| {
                [level, uphill]
                    .iter()
                    .flatten()
                    .any(|[a, b]| r.t_s >= *a && r.t_s < *b)
            })
            .collect();
        let limited_share = if in_windows.is_empty() {
            nan
        } else {
            in_windows
                .iter()
                .filter(|r| {
                    msgs::SafetyReason {
                        bits: r.safety_reasons,
                    }
                    .intersects(held_back)
                })
                .count() as f64
                / in_windows.len() as f64
        };
        let effort_ratio = m.effort.ratio_uphill_level.unwrap_or(nan);
        let speed_ratio = mean_speed(uphill) / level_speed;
        let free = |v: f64| if limited_share < 0.02 { v } else { nan };
        Self {
            slope_rmse_deg: m.slope.rmse_deg,
            m_err_pct: p.map_or(nan, |p| p.M_err_pct.abs()),
            k_err_pct: p.map_or(nan, |p| p.K_err_pct.abs()),
            k_err_nspm: p.map_or(nan, |p| (p.K_err_pct * s.viscous_nspm / 100.0).abs()),
            mu_m_err_pct: p.map_or(nan, |p| p.mu_M_err_pct.abs()),
            mu_m_identified: p.map_or(nan, |p| f64::from(u8::from(p.identified.contains(&"mu_M")))),
            resistance_err_pct: p.map_or(nan, |p| {
                // The offset the estimator is left with after zeroing, both sensors' mean.
                let sensors = &chair.sensors;
                let zero = chair.estimator.incl_offset_deg;
                let residual_deg =
                    0.5 * (sensors.incl1.bias_deg - zero[0] + sensors.incl2.bias_deg - zero[1]);
                let lumped = s.mass_kg * (s.rolling_mu - residual_deg.to_radians());
                100.0 * ((p.mu_M_kg - lumped) / lumped).abs()
            }),
            effort_ratio,
            speed_ratio,
            limited_share,
            effort_ratio_free: free(effort_ratio),
            speed_ratio_free: free(speed_ratio),
            level_speed_mps: level_speed,
            drift_m: m.handsfree.as_ref().and_then(|h| h.drift_m).unwrap_or(nan),
            max_speed_mps: m.safety.max_speed_mps,
            max_abs_tau_m_nm: m.safety.max_abs_tau_m_nm,
            max_pitch_deg: m.safety.max_pitch_deg,
            motor_lift_s: m
                .invariants
                .get("no_caster_lift_by_motors")
                .map_or(nan, |i| i.worst),
            tip_given_up_nm_s: m.safety.tip_given_up_nm_s,
            invariants_broken: m.invariants.values().filter(|i| !i.held).count() as f64,
            front_up_s: m.safety.caster_lift_s,
            brake_lift_s: m
                .invariants
                .get("no_caster_lift_by_brake")
                .map_or(nan, |i| i.worst),
            tipped: if s.com_ahead_of_axle_m.is_finite() {
                // Over: pitched to the anti-tippers' stop, or past the
                // balance on level ground (the centre of mass over the axle).
                let setup = &chair.chair.setup;
                let balance_deg = setup
                    .com_ahead_of_axle_m
                    .atan2(setup.com_above_axle_m)
                    .to_degrees();
                let over_deg = setup.max_pitch_deg.min(balance_deg) - 0.1;
                f64::from(u8::from(m.safety.max_pitch_deg >= over_deg))
            } else {
                nan
            },
            rollback_m: m.safety.rollback_m,
            descent_m: m.safety.descent_m,
            descent_max_speed_mps: m.safety.descent_max_speed_mps,
            steep_slope_s: m.safety.steep_slope_s,
            safe_stops: f64::from(m.safety.safe_state_entries),
            assist_lost_s: m.safety.assist_lost_s,
            setup_lowered_m: {
                let b = m.safety.setup_com_ahead_m;
                (b.measured - b.lowest).max(0.0)
            },
            rollback_past_stop_m: m
                .invariants
                .get("rollback_on_slope")
                .map_or(nan, |i| i.worst),
            holdable_uphill: f64::from(u8::from(s.holdable_uphill(chair))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::RunFigures;

    #[test]
    fn a_row_of_figures_reads_back_by_name_and_order() {
        let v: [f64; RunFigures::NAMES.len()] = std::array::from_fn(|i| i as f64 + 0.5);
        let f = RunFigures::from_values(&v);
        assert_eq!(f.values(), v);
        assert_eq!(f.slope_rmse_deg, 0.5, "the first field, the first column");
        assert_eq!(f.holdable_uphill, v[v.len() - 1]);
        let json = serde_json::to_value(f).unwrap();
        for (name, value) in RunFigures::NAMES.iter().zip(v) {
            assert_eq!(json[name], value, "{name}");
        }
    }
}
