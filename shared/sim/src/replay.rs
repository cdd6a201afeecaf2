//! Replay: a drive's recorded sensor samples fed through the estimator and
//! the controller of this build, open loop (the recorded chair does not react
//! to the new commands), and what changed against what was recorded.
//!
//! The controller is paired with the estimate as it was on the drive: the
//! recorded telemetry says how old the estimate each command used was
//! (`ControllerTelemetry::estimate_age_ticks`), and the replay hands the new
//! estimator's estimate of that same tick. With the same build and
//! configuration the replayed command stream is the recorded one, bit for bit.

use crate::record::{CommandHasher, TickRecord};
use chair_config::ChairConfig;
use msgs::{ControllerTelemetry, Estimate, Message, MotorCommand, PlantTruth};
use onboard::control::Controller;
use onboard::estimator::Estimator;
use onboard::lti::LtiError;
use std::collections::BTreeMap;

pub use drive_log::{RecordedTick, by_tick};

/// What this build's estimator and controller made of one recorded tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayedTick {
    pub tick: u64,
    pub estimate: Estimate,
    pub command: MotorCommand,
    pub control: ControllerTelemetry,
}

/// Feed every recorded sensor sample, in tick order, through a new estimator
/// and controller of `cfg`; ticks without a sensor sample (io down, the
/// logger behind) are skipped, as the chain skipped them.
pub fn replay(cfg: &ChairConfig, recorded: &[RecordedTick]) -> Result<Vec<ReplayedTick>, LtiError> {
    let mut estimator = Estimator::new(cfg.onboard())?;
    let mut controller = Controller::new(cfg.onboard());
    let mut estimates: BTreeMap<u64, Estimate> = BTreeMap::new();
    let mut out = Vec::with_capacity(recorded.len());
    for r in recorded {
        let Some(s) = r.sensors else { continue };
        let estimate = estimator.step(&s);
        estimates.insert(s.header.tick, estimate);
        // Pair as the drive did; without telemetry, with this tick's estimate.
        let age = r.control.map_or(0, |c| c.estimate_age_ticks);
        let (command, control) = match age {
            0 => controller.step(&s, &estimate),
            255 => controller.step_with_estimate_age(&s, &Estimate::default(), u64::MAX),
            k => {
                let used = s
                    .header
                    .tick
                    .checked_sub(u64::from(k))
                    .and_then(|t| estimates.get(&t));
                match used {
                    Some(e) => controller.step_with_estimate_age(&s, e, u64::from(k)),
                    None => controller.step_with_estimate_age(&s, &Estimate::default(), u64::MAX),
                }
            }
        };
        // Only what a reused estimate could still be needs keeping.
        while estimates.len() > 256 {
            estimates.pop_first();
        }
        out.push(ReplayedTick {
            tick: s.header.tick,
            estimate,
            command,
            control,
        });
    }
    Ok(out)
}

/// A truth of NaN where none was recorded (the chair's own drives).
fn no_truth(tick: u64) -> PlantTruth {
    PlantTruth {
        header: msgs::Header::new(PlantTruth::VERSION, tick, 0),
        x_m: f64::NAN,
        v_mps: f64::NAN,
        a_mps2: f64::NAN,
        slope_rad: f64::NAN,
        yaw_rad: f64::NAN,
        yaw_rate_radps: f64::NAN,
        world_x_m: f64::NAN,
        world_y_m: f64::NAN,
        tau_h_left_nm: f64::NAN,
        tau_h_right_nm: f64::NAN,
        tau_m_left_nm: f64::NAN,
        tau_m_right_nm: f64::NAN,
        caster_load_n: f64::NAN,
        caster_load_without_motors_n: f64::NAN,
        ..PlantTruth::default()
    }
}

/// The recorded ticks `ticks` as records (a truth of NaN where none was recorded).
pub fn recorded_records(
    cfg: &ChairConfig,
    recorded: &[RecordedTick],
    ticks: &[u64],
) -> Vec<TickRecord> {
    let by: BTreeMap<u64, &RecordedTick> = recorded.iter().map(|r| (r.tick, r)).collect();
    ticks
        .iter()
        .filter_map(|t| by.get(t))
        .map(|r| {
            let truth = r.truth.unwrap_or_else(|| no_truth(r.tick));
            TickRecord::partial(
                // As the launcher's recorder dates ticks (bit for bit the same).
                r.tick as f64 / cfg.rate_hz,
                &truth,
                r.sensors.as_ref(),
                r.estimate.as_ref(),
                r.command.as_ref(),
                r.control.as_ref(),
            )
        })
        .collect()
}

/// The records of the drive as recorded, and as replayed (the recorded
/// truth with the new estimate, command and telemetry), one per sensor tick.
pub fn records(
    cfg: &ChairConfig,
    recorded: &[RecordedTick],
    replayed: &[ReplayedTick],
) -> (Vec<TickRecord>, Vec<TickRecord>) {
    let ticks: Vec<u64> = replayed.iter().map(|r| r.tick).collect();
    let was = recorded_records(cfg, recorded, &ticks);
    let by: BTreeMap<u64, &RecordedTick> = recorded.iter().map(|r| (r.tick, r)).collect();
    let now = replayed
        .iter()
        .map(|n| {
            let r = by[&n.tick];
            let truth = r.truth.unwrap_or_else(|| no_truth(n.tick));
            TickRecord::new(
                n.tick as f64 / cfg.rate_hz,
                &truth,
                r.sensors.as_ref().expect("replayed ticks have sensors"),
                &n.estimate,
                &n.command,
                &n.control,
            )
        })
        .collect();
    (was, now)
}

/// The command stream's hash over `records` (as `SimRun` computes it).
pub fn command_hash(records: &[TickRecord]) -> String {
    let mut h = CommandHasher::default();
    for r in records {
        h.add(
            r.tick,
            [r.cmd_tau_m_left_nm, r.cmd_tau_m_right_nm],
            r.cmd_brake,
            r.mode,
            r.safety_state,
        );
    }
    h.hex()
}

/// The recorded and replayed command streams over the ticks where both have
/// a command: a drive log cut short (power lost, the logger killed) or a
/// logger behind has sensor samples whose command was not recorded; those
/// ticks are counted, not compared.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CommandComparison {
    pub compared_ticks: usize,
    /// Replayed ticks whose command the recording lacks.
    pub not_recorded_ticks: usize,
    /// Over the compared ticks.
    pub recorded_sha256: String,
    pub replayed_sha256: String,
    /// Every compared command equal, bit for bit.
    pub identical: bool,
}

pub fn compare_commands(was: &[TickRecord], now: &[TickRecord]) -> CommandComparison {
    let recorded = |r: &&TickRecord| r.missing & crate::record::Missing::COMMAND == 0;
    let (a, b): (Vec<TickRecord>, Vec<TickRecord>) = was
        .iter()
        .zip(now)
        .filter(|(a, _)| recorded(a))
        .map(|(a, b)| (*a, *b))
        .unzip();
    let (recorded_sha256, replayed_sha256) = (command_hash(&a), command_hash(&b));
    CommandComparison {
        compared_ticks: a.len(),
        not_recorded_ticks: now.len() - a.len(),
        identical: recorded_sha256 == replayed_sha256,
        recorded_sha256,
        replayed_sha256,
    }
}

/// How one signal changed between the recording and the replay.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SignalChange {
    pub signal: &'static str,
    pub unit: &'static str,
    /// Over the ticks where both have a value.
    pub compared_ticks: usize,
    pub rms_diff: f64,
    pub max_abs_diff: f64,
    /// First tick where the two differ in any bit (none: identical).
    pub first_diverging_tick: Option<u64>,
}

/// A compared signal: its name (a ticks.csv column), unit, and how to read it.
pub type Compared = (&'static str, &'static str, fn(&TickRecord) -> f64);

/// The estimate and command signals compared, with their units.
pub const SIGNALS: [Compared; 12] = [
    ("slope_est_deg", "deg", |r| r.slope_est_deg),
    ("accel_est_mps2", "m/s^2", |r| r.accel_est_mps2),
    ("speed_est_mps", "m/s", |r| r.speed_est_mps),
    ("position_est_m", "m", |r| r.position_est_m),
    ("m_hat_kg", "kg", |r| r.m_hat_kg),
    ("k_hat_nspm", "N s/m", |r| r.k_hat_nspm),
    ("mu_m_hat_kg", "kg", |r| r.mu_m_hat_kg),
    ("cmd_tau_m_left_nm", "N m", |r| r.cmd_tau_m_left_nm),
    ("cmd_tau_m_right_nm", "N m", |r| r.cmd_tau_m_right_nm),
    ("cmd_brake", "", |r| f64::from(r.cmd_brake)),
    ("safety_state", "", |r| f64::from(r.safety_state)),
    ("estimate_flags", "bits", |r| f64::from(r.estimate_flags)),
];

pub fn compare(was: &[TickRecord], now: &[TickRecord]) -> Vec<SignalChange> {
    SIGNALS
        .iter()
        .map(|&(signal, unit, get)| {
            let mut n = 0usize;
            let mut sum_sq = 0.0;
            let mut max = 0.0f64;
            let mut first = None;
            for (a, b) in was.iter().zip(now) {
                let (x, y) = (get(a), get(b));
                if x.to_bits() != y.to_bits() && first.is_none() {
                    first = Some(b.tick);
                }
                if x.is_finite() && y.is_finite() {
                    n += 1;
                    sum_sq += (y - x) * (y - x);
                    max = max.max((y - x).abs());
                }
            }
            SignalChange {
                signal,
                unit,
                compared_ticks: n,
                rms_diff: if n > 0 {
                    (sum_sq / n as f64).sqrt()
                } else {
                    f64::NAN
                },
                max_abs_diff: if n > 0 { max } else { f64::NAN },
                first_diverging_tick: first,
            }
        })
        .collect()
}

/// Ticks where the new command differs from the recorded one by more than
/// `tolerance_nm` on a wheel, or in brake or safety state: from the first of
/// them on, the recorded chair is no longer what the new controller would
/// have driven (open loop).
pub fn open_loop_breaks(was: &[TickRecord], now: &[TickRecord], tolerance_nm: f64) -> Vec<u64> {
    was.iter()
        .zip(now)
        // A tick whose command was not recorded (the logger behind) says nothing.
        .filter(|(a, _)| a.missing & crate::record::Missing::COMMAND == 0)
        .filter(|(a, b)| {
            let torque = (a.cmd_tau_m_left_nm - b.cmd_tau_m_left_nm)
                .abs()
                .max((a.cmd_tau_m_right_nm - b.cmd_tau_m_right_nm).abs());
            torque.is_nan()
                || torque > tolerance_nm
                || a.cmd_brake != b.cmd_brake
                || a.safety_state != b.safety_state
        })
        .map(|(_, b)| b.tick)
        .collect()
}
