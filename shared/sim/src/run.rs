//! The in-process simulation: plant, sensors, estimator and controller in
//! lockstep, one control period per tick, recording every signal of every
//! tick. Pure: no files, no clocks; the same inputs give the same bits.

use crate::devices::{SimError, SimulatedChair};
use crate::record::{CommandHasher, Missing, TickRecord};
use crate::scenario::Scenario;
use can::{Codec, Gateway};
use chair_config::ChairConfig;
use msgs::{CanFrame, SafetyState};
use onboard::control::Controller;
use onboard::estimator::Estimator;
use onboard::params::ControlModeParam;

/// A finished run of one control mode: its records, and what follows from them.
pub struct SimRun {
    pub mode: ControlModeParam,
    pub records: Vec<TickRecord>,
    pub command_stream_sha256: String,
    pub final_phi_hat: [f64; 3],
    pub safe_state_entries: u32,
    /// Restarts and recording coverage, from the supervisor (none in `chair sim`).
    pub events: crate::invariants::RunEvents,
}

impl SimRun {
    /// Everything is derived from the records, so a run of the process set and
    /// an in-process run that recorded the same ticks summarise identically.
    pub fn from_records(mode: ControlModeParam, records: Vec<TickRecord>) -> Self {
        let mut hasher = CommandHasher::default();
        let mut entries = 0;
        let mut previous = SafetyState::Assist as u8;
        for r in &records {
            hasher.add(
                r.tick,
                [r.cmd_tau_m_left_nm, r.cmd_tau_m_right_nm],
                r.cmd_brake,
                r.mode,
                r.safety_state,
            );
            let stop = SafetyState::SafeStop as u8;
            if r.safety_state == stop && previous != stop {
                entries += 1;
            }
            previous = r.safety_state;
        }
        let final_phi_hat = records
            .iter()
            .rev()
            .find(|r| r.missing & Missing::CONTROL == 0)
            .map_or([f64::NAN; 3], |r| [r.m_hat_kg, r.k_hat_nspm, r.mu_m_hat_kg]);
        Self {
            mode,
            records,
            command_stream_sha256: hasher.hex(),
            final_phi_hat,
            safe_state_entries: entries,
            events: Default::default(),
        }
    }
}

/// Run `scenario` with `cfg` and the control `mode`, in lockstep, every value
/// passing through the same CAN encode and decode as in the process set.
pub fn run(
    cfg: &ChairConfig,
    scenario: &Scenario,
    mode: ControlModeParam,
) -> Result<SimRun, SimError> {
    let mut cfg = cfg.clone();
    cfg.control.mode = mode;
    let t_s = cfg.period_s();
    let period_ns = (t_s * 1e9).round() as u64;
    let mut chair = SimulatedChair::new(&cfg, scenario)?;
    let mut gateway = Gateway::new(Codec::new(&cfg.can.frames));
    let mut estimator = Estimator::new(cfg.onboard())?;
    let mut controller = Controller::new(cfg.onboard());

    let ticks = ticks_of(&cfg, scenario);
    let mut records = Vec::with_capacity(ticks as usize);
    let mut bus: Vec<CanFrame> = Vec::with_capacity(16);
    for tick in 0..ticks {
        let sync = gateway.sync(tick, tick * period_ns);
        bus.clear();
        let mut truth = None;
        chair.on_frame(&sync, &mut |f| bus.push(f), &mut |t| truth = Some(t));
        let truth = truth.expect("a SYNC frame always yields the plant's truth");
        for f in &bus {
            gateway.on_frame(f);
        }
        let sample = gateway.sample();
        let estimate = estimator.step(&sample);
        let (command, telemetry) = controller.step(&sample, &estimate);
        for f in gateway.command_frames(Some(&command), tick) {
            chair.on_frame(&f, &mut |_| {}, &mut |_| {});
        }
        records.push(TickRecord::new(
            tick as f64 / cfg.rate_hz,
            &truth,
            &sample,
            &estimate,
            &command,
            &telemetry,
        ));
    }
    Ok(SimRun::from_records(mode, records))
}

/// Number of ticks a scenario lasts at the configured rate.
pub fn ticks_of(cfg: &ChairConfig, scenario: &Scenario) -> u64 {
    chair_config::ticks_of_duration(scenario.duration_s, cfg.rate_hz)
}
