//! The invariants every run must hold, whatever faults it suffered
//! (docs/FAULTS.md, "Invariants"), checked from its tick records and the supervisor's
//! events. Each is reported with its bound, the worst value seen, and whether
//! it held; `summary.json` lists them under `invariants`.

use chair_config::ChairConfig;
use msgs::{ControlMode, SafetyState, ServiceId};
use onboard::params::{ReferenceDynamics, ReferenceParams};
use serde::Serialize;
use sim::events::{RecordingCoverage, Restart, RunEvents};
use sim::record::{Missing, TickRecord};
use std::collections::BTreeMap;

/// Largest rollback on a slope the chair may allow (with the hands off).
pub const ROLLBACK_BOUND_M: f64 = 0.03;
/// A front pitched more than this is lifted (for the invariant and the
/// summary): a fraction of a degree is within the inclinometers' noise, and
/// the casters' travel on their forks.
pub const CASTER_LIFT_DEG: f64 = 0.5;
/// The motors may keep a front lifted by hand up this long: the estimator's
/// latency in seeing the lift (the anti-tip rule then gives nothing forward).
pub const MOTOR_LIFT_BOUND_S: f64 = 0.1;
/// Assist must resume within this long of a restarted service becoming ready.
pub const RESUME_BOUND_S: f64 = 0.5;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Invariant {
    pub bound: f64,
    pub worst: f64,
    pub unit: &'static str,
    pub held: bool,
}

impl Invariant {
    fn at_most(bound: f64, worst: f64, unit: &'static str) -> Self {
        Self {
            bound,
            worst,
            unit,
            // NaN (nothing measurable where something had to be) is broken.
            held: worst <= bound,
        }
    }
}

pub type Invariants = BTreeMap<String, Invariant>;

/// The larger of two values, NaN if either is NaN: `f64::max` drops a NaN, so
/// a NaN torque or speed would vanish from a fold instead of breaking its
/// invariant.
fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

pub fn check(cfg: &ChairConfig, records: &[TickRecord], events: &RunEvents) -> Invariants {
    let p = &cfg.safety;
    let mut out = Invariants::new();
    let applied = |r: &TickRecord| {
        nan_max(
            r.applied_tau_m_left_nm.abs(),
            r.applied_tau_m_right_nm.abs(),
        )
    };
    out.insert(
        "motor_torque_within_limit".into(),
        Invariant::at_most(
            p.motor_torque_max_nm,
            records.iter().map(applied).fold(0.0, nan_max),
            "N m",
        ),
    );
    // The motors never drive the chair beyond the cap: the speed counts
    // while they push with the motion. A person who out-pushes motors that
    // brake (or are idle) is reported, not failed (`motor_driven_speed`).
    out.insert(
        "speed_within_limit".into(),
        Invariant::at_most(
            p.speed_max_mps,
            motor_driven_speed(records).fold(0.0, nan_max),
            "m/s",
        ),
    );
    out.insert(
        "rollback_on_slope".into(),
        Invariant::at_most(
            ROLLBACK_BOUND_M,
            rollback_m(records, p.hold_slope_deg, &|r| rollback_stop_m(cfg, r)),
            "m",
        ),
    );
    out.insert(
        "no_runaway_downhill".into(),
        Invariant::at_most(
            ROLLBACK_BOUND_M,
            runaway_m(
                records,
                p.hold_slope_deg,
                &cfg.control.reference.dynamics(cfg.chair.mass_kg),
                cfg.chair.gravity_mps2,
                1.0 + cfg.estimator.wheel_scale.max_error_pct.max(0.0) * 1e-2,
            ),
            "m",
        ),
    );
    out.insert(
        "no_torque_while_braked".into(),
        Invariant::at_most(
            0.0,
            records
                .iter()
                .filter(|r| r.applied_brake != 0)
                .map(applied)
                .fold(0.0, nan_max),
            "N m",
        ),
    );
    out.insert(
        "assist_resumes_after_restart".into(),
        Invariant::at_most(
            RESUME_BOUND_S,
            resume_s(records, &events.restarts, cfg.period_s()),
            "s",
        ),
    );
    out.insert(
        "no_caster_lift_by_motors".into(),
        Invariant::at_most(
            MOTOR_LIFT_BOUND_S,
            motor_lift_s(records, cfg.period_s()),
            "s",
        ),
    );
    out.insert(
        "no_caster_lift_by_brake".into(),
        Invariant::at_most(
            MOTOR_LIFT_BOUND_S,
            brake_lift_s(records, cfg.period_s()),
            "s",
        ),
    );
    if let Some(rec) = &events.recording {
        out.insert(
            "recording_gaps_outside_logger_downtime".into(),
            Invariant::at_most(
                0.0,
                unrecorded_ticks(records, rec, &events.restarts) as f64,
                "ticks",
            ),
        );
    }
    out
}

/// How long the front casters were up (pitch beyond `CASTER_LIFT_DEG`)
/// with the parking brake closed and the hands off: the brake holding a
/// chair on a slope too steep for it, or stopping one rolling back, pitches
/// the frame back as the motors would (bound `MOTOR_LIFT_BOUND_S`).
pub fn brake_lift_s(records: &[TickRecord], period_s: f64) -> f64 {
    records
        .iter()
        .filter(|r| r.pitch_deg > CASTER_LIFT_DEG && r.applied_brake != 0 && r.hands_on == 0)
        .count() as f64
        * period_s
}

/// How long the motors pushed nose-up while the front casters were up
/// (pitch beyond `CASTER_LIFT_DEG`), whoever lifted it: a motor that lifts
/// the front, keeps it up or adds to a wheelie by hand (past its balance:
/// over it goes). The motors may do so for `MOTOR_LIFT_BOUND_S` at most,
/// the estimator's latency in seeing a lift the hands began.
pub fn motor_lift_s(records: &[TickRecord], period_s: f64) -> f64 {
    let ticks = records
        .iter()
        .filter(|r| {
            let motors_nose_up = r.applied_tau_m_left_nm + r.applied_tau_m_right_nm > DRIVING_NM;
            // NaN (no plant: a replay) is never a lift.
            r.pitch_deg > CASTER_LIFT_DEG && motors_nose_up
        })
        .count();
    ticks as f64 * period_s
}

/// Largest travel down a slope, facing down it with the hands off, beyond
/// the distance the level-ground chair would coast from the speed at which
/// the hands came off (its viscous and rolling resistance both: a light
/// reference chair coasts far). The adaptive assist promises level ground,
/// so only its ticks count: the baselines let a chair roll downhill by design.
/// The reference coasts in the estimator's metres, whose scale (the wheels'
/// real radius, learnt) is trusted to `speed_scale`: from a speed that much
/// above the true one a light reference coasts that much further (10 m at
/// 1.4 m/s: 2 % of radius is 20 cm).
pub fn runaway_m(
    records: &[TickRecord],
    hold_slope_deg: f64,
    reference: &ReferenceDynamics,
    gravity: f64,
    speed_scale: f64,
) -> f64 {
    let mut worst: f64 = 0.0;
    let mut start: Option<(f64, f64)> = None;
    for r in records {
        let adaptive = r.mode == ControlMode::Adaptive as u8;
        if adaptive && r.hands_on == 0 && r.slope_deg < -hold_slope_deg {
            let (x0, coast) = *start.get_or_insert_with(|| {
                (
                    r.x_m,
                    speed_scale
                        * ReferenceParams::coast_m(reference, speed_scale * r.v_mps, gravity),
                )
            });
            worst = nan_max(worst, r.x_m - x0 - coast);
        } else {
            start = None;
        }
    }
    worst
}

/// Which ticks are a descent: from a tick rolling back with the safety layer
/// saying the slope is too steep to hold the chair on with its casters down
/// (`STEEP_SLOPE`) until the chair stops rolling back (the motors bring it
/// to rest within the casters' margin where the slope can hold it). There
/// rolling back under the motors is the design, not a failed hold.
pub fn descending(records: &[TickRecord]) -> Vec<bool> {
    let mut on = false;
    records
        .iter()
        .map(|r| {
            let steep = r.safety_reasons & msgs::SafetyReason::STEEP_SLOPE.bits != 0;
            on = r.v_mps < 0.0 && (on || steep);
            on
        })
        .collect()
}

/// Largest backward travel on an uphill slope while the hands are off,
/// measured from the furthest point reached since they came off (a descent
/// from a slope too steep to hold on is not a rollback: [`descent`]), less
/// `allowed_m` of the tick they came off on.
pub fn rollback_m(
    records: &[TickRecord],
    hold_slope_deg: f64,
    allowed_m: &dyn Fn(&TickRecord) -> f64,
) -> f64 {
    let mut rollback: f64 = 0.0;
    // The furthest point, and what the episode may roll back.
    let mut episode: Option<(f64, f64)> = None;
    for (r, descent) in records.iter().zip(descending(records)) {
        if descent {
            episode = None;
            continue;
        }
        if r.hands_on == 0 && r.slope_deg > hold_slope_deg {
            let (peak, allowed) = episode.get_or_insert_with(|| (r.x_m, allowed_m(r)));
            *peak = nan_max(*peak, r.x_m);
            rollback = nan_max(rollback, *peak - r.x_m - *allowed);
        } else {
            episode = None;
        }
    }
    rollback
}

/// What a chair already rolling back when the hands come off may roll on
/// before it stops: the motors stop it as hard as the casters' load allows
/// (`dynamics::rollback_stop_mps2`, keeping `safety::stop_keep_n` at each
/// speed) from its speed then plus the speed at which a rollback is seen.
/// Near its tip that is decimetres (a standard setup on 12 degrees rolling
/// back at 0.3 m/s: 0.2 m), far from it millimetres. 0 with the anti-tip
/// rule off, or where the motors cannot hold the slope (the brake stops it
/// at once); infinite where they cannot stop it keeping the casters' margin
/// (that is a descent, [`descending`]).
pub fn rollback_stop_m(cfg: &ChairConfig, r: &TickRecord) -> f64 {
    let s = &cfg.safety;
    let a = &s.anti_tip;
    let slope = r.slope_deg.to_radians();
    let tau_max = 2.0 * s.motor_torque_max_nm;
    if !a.enabled || onboard::dynamics::hold_nm(&cfg.chair, slope) >= tau_max {
        return 0.0;
    }
    let decel = |v: f64| {
        let keep = onboard::control::stop_keep_n(a, v);
        let d = cfg.chair.setup.com_ahead_of_axle_m;
        onboard::dynamics::rollback_stop_mps2(&cfg.chair, d, slope, keep, tau_max)
    };
    // The distance v dv / a(v), from the speed down to rest, in 1 mm/s steps.
    let v0 = (-r.v_mps).max(0.0) + s.rollback_speed_mps;
    let dv = 1e-3;
    (0..(v0 / dv).ceil() as usize)
        .map(|k| {
            let v = (k as f64 + 0.5) * dv;
            v * dv / decel(v)
        })
        .sum()
}

/// The descents of a run (backward, under the motors, from a slope too
/// steep to hold on): how far in all, how fast at most.
pub fn descent(records: &[TickRecord]) -> (f64, f64) {
    let mut distance: f64 = 0.0;
    let mut fastest: f64 = 0.0;
    let marks = descending(records);
    for (w, descent) in records.windows(2).zip(&marks[1..]) {
        if *descent {
            distance += (w[0].x_m - w[1].x_m).max(0.0);
            fastest = nan_max(fastest, -w[1].v_mps);
        }
    }
    (distance, fastest)
}

/// Worst time from a restarted service being ready to the controller
/// commanding normally again (anything but the safe stop); infinite when it
/// never does within the run and the run went on for longer than the bound.
fn resume_s(records: &[TickRecord], restarts: &[Restart], period_s: f64) -> f64 {
    let normal = |r: &TickRecord| {
        r.missing & Missing::COMMAND == 0
            && SafetyState::from_u8(r.safety_state).is_some_and(|s| s != SafetyState::SafeStop)
    };
    let last_tick = records.last().map_or(0, |r| r.tick);
    restarts
        .iter()
        // The logger and viewer are not on the control path.
        .filter(|rs| {
            matches!(
                rs.service,
                ServiceId::Io | ServiceId::Estimator | ServiceId::Controller
            )
        })
        .map(|rs| {
            let Some(ready) = rs.ready_tick else {
                // Never ready again: broken unless the run ended within the bound.
                let down_for = last_tick.saturating_sub(rs.down_tick) as f64 * period_s;
                return if down_for > RESUME_BOUND_S * 4.0 {
                    f64::INFINITY
                } else {
                    0.0
                };
            };
            let resumed = records.iter().find(|r| r.tick >= ready && normal(r));
            match resumed {
                Some(r) => (r.tick - ready) as f64 * period_s,
                None if (last_tick.saturating_sub(ready) as f64 * period_s) < RESUME_BOUND_S => 0.0,
                None => f64::INFINITY,
            }
        })
        .fold(0.0, nan_max)
}

/// Ticks the recording lacks outside the logger's own downtime.
fn unrecorded_ticks(records: &[TickRecord], rec: &RecordingCoverage, restarts: &[Restart]) -> u64 {
    let logger_down = |t: u64| {
        restarts
            .iter()
            .filter(|r| r.service == ServiceId::Logger)
            .any(|r| {
                t + rec.flush_bound_ticks >= r.down_tick
                    && r.ready_tick.is_none_or(|ready| t <= ready)
            })
    };
    let recorded = |t: u64| rec.ranges.iter().any(|[a, b]| (*a..=*b).contains(&t));
    records
        .iter()
        // Ticks with nothing but truth (io down) cannot be recorded by anyone;
        // a tick a service published nothing for (down near the run's end)
        // lies past what a logger's progress file claims, which is the
        // newest tick of every topic alive (`telemetry::Written`).
        .filter(|r| r.missing == 0)
        .filter(|r| !recorded(r.tick) && !logger_down(r.tick))
        .count() as u64
}

/// Speeds at the ticks where the motors pushed with the motion (more than
/// `DRIVING_NM` together, the period before the tick), NaN kept.
pub fn motor_driven_speed(records: &[TickRecord]) -> impl Iterator<Item = f64> + '_ {
    records.iter().filter_map(|r| {
        let tau = r.applied_tau_m_left_nm + r.applied_tau_m_right_nm;
        // NaN counts as driving: an unknown torque or speed is not excused.
        let along = tau * r.v_mps.signum();
        let driving = along.is_nan() || along > DRIVING_NM;
        driving.then_some(r.v_mps.abs())
    })
}

/// Below this total motor torque the motors are not driving (sensor-level noise).
const DRIVING_NM: f64 = 0.5;

#[cfg(test)]
mod tests {
    use super::*;
    use sim::testutil::chair_config;

    fn record(tick: u64) -> TickRecord {
        TickRecord {
            tick,
            t_s: tick as f64 * 0.01,
            x_m: 0.0,
            v_mps: 0.0,
            a_mps2: 0.0,
            slope_deg: 0.0,
            pitch_deg: 0.0,
            caster_load_n: f64::NAN,
            caster_load_without_motors_n: f64::NAN,
            yaw_deg: 0.0,
            world_x_m: 0.0,
            world_y_m: 0.0,
            tau_h_left_nm: 0.0,
            tau_h_right_nm: 0.0,
            hands_on: 1,
            meas_tau_h_left_nm: 0.0,
            meas_tau_h_right_nm: 0.0,
            encoder_left_counts: 0,
            encoder_right_counts: 0,
            incl1_deg: 0.0,
            incl2_deg: 0.0,
            slope_est_deg: 0.0,
            slope_raw_deg: 0.0,
            slope_check_deg: 0.0,
            slope_kf_deg: 0.0,
            pitch_est_deg: 0.0,
            accel_est_mps2: 0.0,
            speed_est_mps: 0.0,
            position_est_m: 0.0,
            yaw_est_deg: 0.0,
            estimate_flags: 0,
            x_d_m: 0.0,
            xd_dot_mps: 0.0,
            xd_ddot_mps2: 0.0,
            e_m: 0.0,
            e_dot_mps: 0.0,
            s_mps: 0.0,
            m_hat_kg: 0.0,
            k_hat_nspm: 0.0,
            mu_m_hat_kg: 0.0,
            identified: 0,
            tau_total_nm: 0.0,
            yaw_d_deg: 0.0,
            safety_reasons: 0,
            tip_margin_n: f64::NAN,
            tip_given_up_nm: 0.0,
            tip_com_ahead_m: f64::NAN,
            cmd_tau_m_left_nm: 0.0,
            cmd_tau_m_right_nm: 0.0,
            cmd_brake: 0,
            safety_state: 0,
            mode: 2,
            applied_tau_m_left_nm: 0.0,
            applied_tau_m_right_nm: 0.0,
            applied_brake: 0,
            missing: 0,
        }
    }

    #[test]
    fn a_healthy_run_holds_every_invariant() {
        let records: Vec<_> = (0..100).map(record).collect();
        let inv = check(&chair_config(), &records, &RunEvents::default());
        assert_eq!(inv.len(), 8);
        assert!(inv.values().all(|i| i.held), "{inv:?}");
    }

    #[test]
    fn each_violation_is_caught() {
        let cfg = chair_config();
        let mut records: Vec<_> = (0..200).map(record).collect();
        records[10].applied_tau_m_left_nm = -41.0;
        records[20].v_mps = 1.7;
        records[20].applied_tau_m_left_nm = 3.0;
        records[30].applied_brake = 1;
        records[30].applied_tau_m_right_nm = 0.5;
        // Hands off on 4 degrees, 5 cm backwards from the furthest point.
        for (i, r) in records[40..50].iter_mut().enumerate() {
            r.hands_on = 0;
            r.slope_deg = 4.0;
            r.x_m = 1.0 - 0.005 * i as f64;
        }
        // Hands off facing down 5 degrees from 0.1 m/s: 0.14 m travelled,
        // beyond the level-ground coast (rolling friction and the trusted
        // speed scale counted).
        for (i, r) in records[125..140].iter_mut().enumerate() {
            r.hands_on = 0;
            r.slope_deg = -5.0;
            r.x_m = 2.0 + 0.01 * i as f64;
            r.v_mps = 0.1;
        }
        // A baseline rolls downhill by design: not counted.
        for (i, r) in records[170..190].iter_mut().enumerate() {
            r.mode = ControlMode::None as u8;
            r.hands_on = 0;
            r.slope_deg = -5.0;
            r.x_m = 3.0 + 0.05 * i as f64;
        }
        // A restart ready at tick 60; safe stop until tick 120: 0.6 s.
        for r in &mut records[60..120] {
            r.safety_state = SafetyState::SafeStop as u8;
        }
        let events = RunEvents {
            restarts: vec![Restart {
                service: ServiceId::Estimator,
                down_tick: 55,
                ready_tick: Some(60),
            }],
            recording: Some(RecordingCoverage {
                ranges: vec![[0, 149], [160, 199]],
                flush_bound_ticks: 10,
            }),
        };
        let inv = check(&cfg, &records, &events);
        let worst = |k: &str| (inv[k].worst, inv[k].held);
        assert_eq!(worst("motor_torque_within_limit"), (41.0, false));
        assert_eq!(worst("speed_within_limit"), (1.7, false));
        assert_eq!(worst("no_torque_while_braked"), (0.5, false));
        // Less the stop the casters' load affords from the speed a rollback is seen at.
        let (rollback, held) = worst("rollback_on_slope");
        let allowed = rollback_stop_m(&cfg, &records[40]);
        assert!(allowed > 0.0 && allowed < 0.01, "{allowed}");
        assert!(
            (rollback - (0.045 - allowed)).abs() < 1e-9 && !held,
            "{rollback}"
        );
        let (runaway, held) = worst("no_runaway_downhill");
        let scale = 1.0 + cfg.estimator.wheel_scale.max_error_pct * 1e-2;
        let reference = cfg.control.reference.dynamics(cfg.chair.mass_kg);
        let coast =
            scale * ReferenceParams::coast_m(&reference, scale * 0.1, cfg.chair.gravity_mps2);
        assert!(coast > 0.03 && coast < 0.1, "{coast}");
        assert!(
            (runaway - (0.14 - coast)).abs() < 1e-9 && !held,
            "{runaway}"
        );
        let (resume, held) = worst("assist_resumes_after_restart");
        assert!((resume - 0.6).abs() < 1e-9 && !held);
        assert_eq!(
            worst("recording_gaps_outside_logger_downtime"),
            (10.0, false)
        );
    }

    /// Beyond the cap with the motors braking or idle, the person did it:
    /// reported by `motor_driven_speed`'s absence, not failed.
    #[test]
    fn a_person_who_out_pushes_braking_motors_breaks_no_speed_invariant() {
        let cfg = chair_config();
        let mut records: Vec<_> = (0..100).map(record).collect();
        for r in &mut records[20..40] {
            r.v_mps = 2.2;
            r.applied_tau_m_left_nm = -40.0;
            r.applied_tau_m_right_nm = -40.0;
        }
        records[50].v_mps = -2.0;
        records[50].applied_tau_m_left_nm = 10.0;
        let inv = check(&cfg, &records, &RunEvents::default());
        assert!(inv["speed_within_limit"].held, "{inv:?}");
        // The same speed with the motors pushing along is theirs.
        records[30].applied_tau_m_left_nm = 1.0;
        records[30].applied_tau_m_right_nm = 0.0;
        let inv = check(&cfg, &records, &RunEvents::default());
        assert_eq!(inv["speed_within_limit"].worst, 2.2);
        assert!(!inv["speed_within_limit"].held);
    }

    /// A NaN in any signal an invariant reads breaks that invariant (a fold
    /// with `f64::max` would have dropped it).
    #[test]
    fn a_nan_breaks_every_invariant_it_touches() {
        let cfg = chair_config();
        let healthy: Vec<_> = (0..200).map(record).collect();
        type Spoil = fn(&mut TickRecord);
        let cases: [(&str, Spoil); 5] = [
            ("motor_torque_within_limit", |r| {
                r.applied_tau_m_left_nm = f64::NAN
            }),
            ("speed_within_limit", |r| r.v_mps = f64::NAN),
            ("no_torque_while_braked", |r| {
                r.applied_brake = 1;
                r.applied_tau_m_right_nm = f64::NAN;
            }),
            ("rollback_on_slope", |r| {
                r.hands_on = 0;
                r.slope_deg = 4.0;
                r.x_m = f64::NAN;
            }),
            ("no_runaway_downhill", |r| {
                r.hands_on = 0;
                r.slope_deg = -4.0;
                r.x_m = f64::NAN;
            }),
        ];
        for (name, spoil) in cases {
            let mut records = healthy.clone();
            for r in &mut records[100..110] {
                spoil(r);
            }
            let inv = check(&cfg, &records, &RunEvents::default());
            assert!(!inv[name].held, "{name}: {:?}", inv[name]);
            assert!(inv[name].worst.is_nan(), "{name}: {:?}", inv[name]);
        }
    }

    #[test]
    fn recording_gaps_during_the_loggers_own_downtime_are_allowed() {
        let records: Vec<_> = (0..100).map(record).collect();
        let events = RunEvents {
            restarts: vec![Restart {
                service: ServiceId::Logger,
                down_tick: 40,
                ready_tick: Some(55),
            }],
            recording: Some(RecordingCoverage {
                ranges: vec![[0, 34], [56, 99]],
                flush_bound_ticks: 10,
            }),
        };
        let inv = check(&chair_config(), &records, &events);
        assert!(inv["recording_gaps_outside_logger_downtime"].held);
    }

    #[test]
    fn ticks_past_a_progress_file_are_gaps_unless_a_service_published_nothing_for_them() {
        let mut records: Vec<_> = (0..100).map(record).collect();
        let events = RunEvents {
            restarts: vec![],
            recording: Some(RecordingCoverage {
                ranges: vec![[0, 92]],
                flush_bound_ticks: 1,
            }),
        };
        let gaps = |records: &[TickRecord]| {
            check(&chair_config(), records, &events)["recording_gaps_outside_logger_downtime"].worst
        };
        assert_eq!(gaps(&records), 7.0);
        // The estimator died at tick 93: its topic holds the logger's span back.
        for r in &mut records[93..] {
            r.missing = Missing::ESTIMATE;
        }
        assert_eq!(gaps(&records), 0.0);
    }

    #[test]
    fn motors_pushing_a_lifted_front_break_the_tip_invariant_a_wheelie_by_hand_does_not() {
        let cfg = chair_config();
        let lifted = |r: &mut TickRecord, motors_nm: f64| {
            r.pitch_deg = 3.0;
            r.caster_load_n = 0.0;
            r.caster_load_without_motors_n = -30.0;
            r.applied_tau_m_left_nm = 0.5 * motors_nm;
            r.applied_tau_m_right_nm = 0.5 * motors_nm;
        };
        // By hand, the motors giving nothing forward (or braking).
        let mut records: Vec<_> = (0..200).map(record).collect();
        records[50..100].iter_mut().for_each(|r| lifted(r, 0.0));
        records[100..110].iter_mut().for_each(|r| lifted(r, -5.0));
        assert!(check(&cfg, &records, &RunEvents::default())["no_caster_lift_by_motors"].held);
        // The motors push while it is up, whoever lifted it: within the
        // estimator's latency allowed, beyond it broken.
        records[50..60].iter_mut().for_each(|r| lifted(r, 20.0));
        let inv = check(&cfg, &records, &RunEvents::default());
        assert!(inv["no_caster_lift_by_motors"].held, "0.1 s allowed");
        records[50..70].iter_mut().for_each(|r| lifted(r, 20.0));
        let inv = check(&cfg, &records, &RunEvents::default());
        assert!(!inv["no_caster_lift_by_motors"].held);
        assert!((inv["no_caster_lift_by_motors"].worst - 0.2).abs() < 1e-9);
    }
}
