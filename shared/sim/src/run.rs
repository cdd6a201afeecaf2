//! The in-process simulation: plant, sensors, estimator and controller in
//! lockstep, one control period per tick, recording every signal of every
//! tick. Pure: no files, no clocks; the same inputs give the same bits.

use crate::devices::{SimError, SimulatedChair};
use crate::record::{CommandHasher, Missing, TickRecord};
use crate::scenario::Scenario;
use can::{Codec, Gateway};
use chair_config::ChairConfig;
use io_cycle::{Chain, Clock, CycleError, IoCycle, IoParams};
use msgs::{
    CanFrame, ControllerTelemetry, Estimate, MotorCommand, PlantTruth, SafetyState, SensorSample,
};
use onboard::control::{Controller, EstimateSource, Pairing, step_paired};
use onboard::estimator::Estimator;
use onboard::params::ControlModeParam;
use std::collections::VecDeque;
use std::time::Duration;

/// A finished run of one control mode: its records, and what follows from them.
pub struct SimRun {
    pub mode: ControlModeParam,
    pub records: Vec<TickRecord>,
    pub command_stream_sha256: String,
    pub final_phi_hat: [f64; 3],
    /// What the controller reported identified at the end (bits as `TickRecord::identified`).
    pub final_identified: u8,
    pub safe_state_entries: u32,
    /// Restarts and recording coverage, from the supervisor (none in `chair sim`).
    pub events: crate::events::RunEvents,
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
        let last_control = records
            .iter()
            .rev()
            .find(|r| r.missing & Missing::CONTROL == 0);
        let final_phi_hat =
            last_control.map_or([f64::NAN; 3], |r| [r.m_hat_kg, r.k_hat_nspm, r.mu_m_hat_kg]);
        let final_identified = last_control.map_or(0, |r| r.identified);
        Self {
            mode,
            records,
            command_stream_sha256: hasher.hex(),
            final_phi_hat,
            final_identified,
            safe_state_entries: entries,
            events: Default::default(),
        }
    }
}

/// The simulated chair on an in-process bus: what io sends reaches the
/// devices at once, and their answer waits in a queue, as on the simulated
/// bus of the process set (which marks the end of each burst).
struct InProcessBus<'a> {
    chair: &'a mut SimulatedChair,
    inbox: VecDeque<CanFrame>,
    truth: Option<PlantTruth>,
}

impl can::Transport for InProcessBus<'_> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), can::TransportError> {
        let Self {
            chair,
            inbox,
            truth,
        } = self;
        chair.on_frame(frame, &mut |f| inbox.push_back(f), &mut |t| {
            *truth = Some(t)
        });
        Ok(())
    }

    fn recv_timeout(
        &mut self,
        _timeout: Duration,
    ) -> Result<Option<CanFrame>, can::TransportError> {
        Ok(self.inbox.pop_front())
    }

    fn burst_ended(&self) -> bool {
        self.inbox.is_empty()
    }

    fn marks_bursts(&self) -> bool {
        true
    }
}

/// Estimator and controller in process, paired by the controller's own
/// rules: the command is ready as soon as the sample is published.
struct InProcessChain {
    estimator: Estimator,
    controller: Controller,
    pairing: Pairing,
    tick: Option<(SensorSample, Estimate, MotorCommand, ControllerTelemetry)>,
    command: Option<MotorCommand>,
}

/// The estimate of this tick, handed over in process.
struct Handover(Option<Estimate>);

impl EstimateSource for Handover {
    type Error = std::convert::Infallible;
    fn try_recv(&mut self) -> Result<Option<Estimate>, Self::Error> {
        Ok(self.0.take())
    }
    fn recv_timeout(&mut self, _timeout: Duration) -> Result<Option<Estimate>, Self::Error> {
        Ok(self.0.take())
    }
}

impl Chain for InProcessChain {
    fn publish(&mut self, sample: SensorSample) -> Result<(), CycleError> {
        let estimate = self.estimator.step(&sample);
        let mut handover = Handover(Some(estimate));
        let Ok(paired) =
            self.pairing
                .pair(sample.header.tick, Duration::ZERO, &mut handover, &Frozen);
        let (command, telemetry) = step_paired(&mut self.controller, &sample, paired);
        self.tick = Some((sample, estimate, command, telemetry));
        self.command = Some(command);
        Ok(())
    }

    fn recv_command(&mut self, _timeout: Duration) -> Result<Option<MotorCommand>, CycleError> {
        Ok(self.command.take())
    }
}

/// Lockstep time that never moves: nothing in process ever waits.
struct Frozen;

impl Clock for Frozen {
    fn now_ns(&self) -> u64 {
        0
    }
    fn sleep_until_ns(&self, _t_ns: u64) {}
}

/// Run `scenario` with `cfg` and the control `mode`, in lockstep, through
/// io's own cycle (`io_cycle`) and the same CAN encode and decode as the
/// process set.
pub fn run(
    cfg: &ChairConfig,
    scenario: &Scenario,
    mode: ControlModeParam,
) -> Result<SimRun, SimError> {
    let mut cfg = cfg.clone();
    cfg.control.mode = mode;
    let ticks = ticks_of(&cfg, scenario);
    let mut chair = SimulatedChair::new(&cfg, scenario)?;
    let mut bus = InProcessBus {
        chair: &mut chair,
        inbox: VecDeque::with_capacity(16),
        truth: None,
    };
    let mut chain = InProcessChain {
        estimator: Estimator::new(cfg.onboard())?,
        controller: Controller::new(cfg.onboard()),
        pairing: Pairing::default(),
        tick: None,
        command: None,
    };
    let params = IoParams::of(&cfg, false, 0, Some(ticks));
    let codec = Codec::new(
        can::shipped_bus(),
        &cfg.can,
        cfg.rate_hz,
        cfg.safety.motor_torque_max_nm,
    )
    .map_err(SimError::Bus)?;
    let mut gateway = Gateway::new(codec);
    io_cycle::boot(
        &Frozen,
        &mut bus,
        &mut can::shipped_bus().clone(),
        &mut gateway,
    )
    .map_err(|e| SimError::Cycle(e.to_string()))?;
    let mut io = IoCycle::new(params, gateway, &Frozen);
    let mut records = Vec::with_capacity(ticks as usize);
    while !io.finished() {
        let c = io
            .cycle(&Frozen, &mut bus, &mut chain)
            .map_err(|e| SimError::Cycle(e.to_string()))?;
        // The bus's events are io's log lines; the records carry their
        // effect (the actuators' status bits, the safety reasons).
        io.bus_events();
        let truth = bus
            .truth
            .take()
            .expect("a SYNC frame always yields the plant's truth");
        let (sample, estimate, command, telemetry) = chain
            .tick
            .take()
            .expect("io publishes a sample every cycle");
        records.push(TickRecord::new(
            c.tick as f64 / cfg.rate_hz,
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
