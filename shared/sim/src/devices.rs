//! The simulated devices on the chair's CAN bus: the chair (plant), its user,
//! its sensors and the motor driver with its own command watchdog. They speak
//! only CANopen frames, as the shipped descriptions (`can::shipped_bus`) map
//! them: on each SYNC they advance exactly one period with the last command
//! and answer with the cycle's sensor PDOs. The plant service is a
//! thin loop around [`SimulatedChair`]; `chair sim` wires it to a gateway in
//! one process, so both see the same quantised values.

use crate::faults::{DeviceFaults, FaultSpec};
use crate::nodes::SimNodes;
use crate::plant::RoadError;
use crate::plant::{DriveInput, Human, Plant, Rig, Road};
use crate::scenario::Scenario;
use crate::sensors::{SensorReading, Sensors};
use crate::user;
use can::{
    Codec, CommandAssembler, DriveCommand, DriveStatus, ErrorCounters, Signal, sensor_frames,
};
use chair_config::ChairConfig;
use msgs::{CanFrame, PlantTruth};
use onboard::lti::LtiError;
use onboard::params::DriverParams;

/// The motor driver: applies the last complete command, clamped to its own
/// limit; no command for `watchdog_s` means zero torque and brake, whatever the
/// software does.
#[derive(Debug, Clone, Copy)]
pub struct MotorDriver {
    torque_max_nm: f64,
    watchdog_periods: u32,
    last: DriveCommand,
    fresh: bool,
    missed: u32,
}

impl MotorDriver {
    pub fn new(p: &DriverParams, period_s: f64) -> Self {
        Self {
            torque_max_nm: p.torque_max_nm,
            watchdog_periods: (p.watchdog_s / period_s).round().max(1.0) as u32,
            // Until the first command arrives the chair is braked.
            last: DriveCommand {
                tau_nm: [0.0; 2],
                brake: true,
            },
            fresh: false,
            missed: 0,
        }
    }

    pub fn command(&mut self, c: DriveCommand) {
        self.last = c;
        self.fresh = true;
    }

    /// True while the watchdog holds the chair.
    pub fn tripped(&self) -> bool {
        self.missed >= self.watchdog_periods
    }

    /// The input for the period that starts at this SYNC.
    pub fn on_sync(&mut self) -> DriveInput {
        if self.fresh {
            self.missed = 0;
        } else {
            self.missed = self.missed.saturating_add(1);
        }
        self.fresh = false;
        if self.tripped() {
            return DriveInput {
                tau_m_nm: [0.0; 2],
                brake: true,
            };
        }
        let m = self.torque_max_nm;
        DriveInput {
            tau_m_nm: self.last.tau_nm.map(|t| t.clamp(-m, m)),
            brake: self.last.brake,
        }
    }
}

/// Most periods one SYNC may advance the chair through (an io outage).
const MAX_CATCH_UP_TICKS: u64 = 100_000;

/// Plant, user, sensors and motor driver behind one CAN interface.
pub struct SimulatedChair {
    plant: Plant,
    sensors: Sensors,
    driver: MotorDriver,
    human: Box<dyn Human>,
    codec: Codec,
    commands: CommandAssembler,
    errors: ErrorCounters,
    faults: DeviceFaults,
    period_ns: u64,
    t_s: f64,
    /// Tick and counter of the last SYNC; `None` before the first.
    last_tick: Option<(u64, u8)>,
    /// The tick a TIME object gave for the next SYNC.
    time_tick: Option<u64>,
    /// The torque each drive applies this period (its torque actual).
    applied_nm: [f64; 2],
    last_counts: Option<[i32; 2]>,
    /// The devices' CANopen side: io boots them; only operational ones
    /// send, only enabled drives apply torque.
    nodes: SimNodes,
    frames: Vec<CanFrame>,
    /// io's controller off the bus (`bus-off`).
    bus_off: bool,
}
impl SimulatedChair {
    pub fn new(cfg: &ChairConfig, scenario: &Scenario) -> Result<Self, SimError> {
        let t_s = cfg.period_s();
        // The chair as built: its wheels may roll on another radius than the
        // nominal one the software computes with.
        let mut chair = cfg.chair.clone();
        chair.wheel_radius_m *= 1.0 + scenario.wheel_radius_error_pct / 100.0;
        let mut plant = Plant::new(
            &chair,
            [&cfg.sensors.incl1, &cfg.sensors.incl2],
            Road::new(&scenario.road)?,
            t_s,
        )?;
        if let Some(tip) = &scenario.tip {
            plant = plant.with_tip(&tip.real(&cfg.chair.setup));
        }
        if let Some(rig) = &scenario.rig {
            plant = plant.with_rig(Rig::new(rig).map_err(SimError::Rig)?);
        }
        let mut human = user::from_params(&scenario.user);
        plant.start(human.as_mut());
        Ok(Self {
            plant,
            sensors: Sensors::new(
                &cfg.sensors,
                chair.wheel_radius_m,
                chair.track_width_m,
                scenario.seed,
            ),
            driver: MotorDriver::new(&cfg.driver, t_s),
            human,
            codec: Codec::new(
                can::shipped_bus(),
                &cfg.can,
                cfg.rate_hz,
                cfg.safety.motor_torque_max_nm,
            )
            .map_err(SimError::Bus)?,
            commands: CommandAssembler::default(),
            errors: ErrorCounters::default(),
            faults: DeviceFaults::new(&scenario.faults, scenario.seed),
            period_ns: (t_s * 1e9).round() as u64,
            t_s,
            last_tick: None,
            time_tick: None,
            applied_nm: [0.0; 2],
            last_counts: None,
            nodes: SimNodes::new(can::shipped_bus()).map_err(SimError::Bus)?,
            frames: Vec::with_capacity(80),
            bus_off: false,
        })
    }

    /// A device fault from now on (`chair fault`), timed from the current tick.
    pub fn inject(&mut self, mut spec: FaultSpec) {
        spec.at_s = self.last_tick.map_or(0, |(t, _)| t) as f64 * self.t_s;
        self.faults.inject(spec);
    }

    /// A frame from the bus. A SYNC advances the chair one period (after the
    /// first), sends the cycle's frames through `reply` and the truth through
    /// `truth`. A SYNC that skips ticks (io restarted after an outage) first
    /// advances the chair through the skipped periods, with no command
    /// arriving, and reports their truth too: physics does not stop when io does.
    pub fn on_frame(
        &mut self,
        f: &CanFrame,
        reply: &mut dyn FnMut(CanFrame),
        truth: &mut dyn FnMut(PlantTruth),
    ) {
        if self.bus_off && !matches!(self.codec.decode(f), Ok(Signal::Sync { .. })) {
            // io's controller is off the bus: what it sends reaches no device
            // (its SYNC still clocks the simulated world).
            return;
        }
        if can::is_service(f.id) {
            // NMT and SDO: the devices' CANopen side, at the plant's time.
            let now_s = self.last_tick.map_or(0, |(t, _)| t) as f64 * self.t_s;
            self.nodes.on_service(f, now_s, reply);
            return;
        }
        let sig = match self.codec.decode(f) {
            Ok(sig) => sig,
            Err(e) => {
                self.errors.count(&e);
                return;
            }
        };
        match sig {
            Signal::Time { tick } => self.time_tick = Some(tick),
            Signal::Sync { counter } => self.on_sync(counter, reply, truth),
            other => self.on_command(other, reply),
        }
    }

    /// A SYNC: the skipped periods and this one advanced, the devices'
    /// cycle sent.
    fn on_sync(
        &mut self,
        counter: u8,
        reply: &mut dyn FnMut(CanFrame),
        truth: &mut dyn FnMut(PlantTruth),
    ) {
        // The tick: the TIME object's where io sent one (after a
        // gap), else the counter's step from the last SYNC (one
        // step where SYNCs carry no counter).
        let overflow = u64::from(self.codec.sync_overflow());
        let tick = match (self.time_tick.take(), self.last_tick) {
            (Some(t), _) => t,
            (None, Some((last, _))) if overflow == 0 => last + 1,
            (None, Some((last, c))) => {
                last + (u64::from(counter) + overflow - u64::from(c) - 1) % overflow + 1
            }
            (None, None) => u64::from(counter).saturating_sub(1),
        };
        self.commands.on_sync();
        if let Some((last, _)) = self.last_tick {
            // Bounded, so a corrupted TIME cannot stall the bus.
            for skipped in last + 1..tick.min(last + 1 + MAX_CATCH_UP_TICKS) {
                self.advance();
                truth(self.plant.truth_message(skipped, skipped * self.period_ns));
            }
            self.advance();
        }
        self.last_tick = Some((tick, counter));
        let stamp_ns = tick * self.period_ns;
        let t_s = tick as f64 * self.t_s;
        // `bus-off`: io's controller leaves the bus, its error frame
        // first; the devices' frames do not reach it until the
        // controller restarts (its error frame).
        let bus_off = self.faults.bus_off(t_s);
        if bus_off != self.bus_off {
            self.bus_off = bus_off;
            reply(if bus_off {
                can::error_frame::ControllerEvent::BusOff.frame()
            } else {
                can::error_frame::ControllerEvent::Restarted.frame()
            });
        }
        let mut gated = |f: CanFrame| {
            if !bus_off {
                reply(f)
            }
        };
        let reply: &mut dyn FnMut(CanFrame) = &mut gated;
        let mut sample = self.sensors.sample(tick, stamp_ns, &self.plant);
        self.faults.on_readings(t_s, &mut sample);
        // A device's own faults first: a drive's emergency goes
        // out before the status PDO that says Fault.
        self.nodes.apply_faults(&mut self.faults, t_s, reply);
        let drives = [0, 1].map(|i| DriveStatus {
            statusword: self.nodes.statusword(i),
            torque_nm: self.applied_nm[i],
        });
        self.frames.clear();
        // Only operational devices send their process data.
        let sending = {
            let [t, d, n] = [
                self.nodes.torque_operational(),
                self.nodes.drive_operational(),
                self.nodes.incl_operational(),
            ];
            [t[0], t[1], d[0], d[1], n[0], n[1]]
        };
        self.frames.extend(
            sensor_frames(&self.codec, &sample, drives, &mut self.errors)
                .into_iter()
                .zip(sending)
                .filter_map(|(f, on)| f.filter(|_| on)),
        );
        if !self.faults.is_empty() {
            let torque = self.codec.torque_cob_ids();
            let drive = self.codec.drive_status_cob_ids();
            let incl = self.codec.incl_cob_ids();
            let id_of = |r: SensorReading| match r {
                SensorReading::TorqueLeft => torque[0],
                SensorReading::TorqueRight => torque[1],
                SensorReading::EncoderLeft => drive[0],
                SensorReading::EncoderRight => drive[1],
                SensorReading::Incl1 => incl[0],
                SensorReading::Incl2 => incl[1],
            };
            self.faults.on_frames(t_s, &mut self.frames, &id_of);
        }
        for frame in self.frames.drain(..) {
            reply(frame);
        }
        // The drives' velocity, every n-th SYNC (counts/s over the
        // last period, as their encoders saw it).
        let counts = [sample.encoder_left_counts, sample.encoder_right_counts];
        let per_s = |i: usize| {
            let last = self.last_counts.unwrap_or(counts)[i];
            (f64::from(counts[i].wrapping_sub(last)) / self.t_s).round() as i32
        };
        let velocity = [per_s(0), per_s(1)];
        self.last_counts = Some(counts);
        if self.codec.velocity_due(counter) {
            let on = self.nodes.drive_operational();
            for (s, on) in [
                Signal::VelocityLeft {
                    counts_per_s: velocity[0],
                },
                Signal::VelocityRight {
                    counts_per_s: velocity[1],
                },
            ]
            .into_iter()
            .zip(on)
            {
                if let (true, Ok(frame)) = (on, self.codec.encode(&s)) {
                    reply(frame);
                }
            }
        }
        self.nodes.poll(t_s, reply);
        truth(self.plant.truth_message(tick, stamp_ns));
    }

    /// A command PDO (or the brake's): each device takes its own.
    fn on_command(&mut self, other: Signal, reply: &mut dyn FnMut(CanFrame)) {
        // Each device takes its own command PDO: a drive's
        // controlword moves its state machine only while it is
        // operational, and what a device that is not operational
        // would have done is decided in `advance` (no torque from
        // a drive that is not enabled, a brake that is not
        // operational holds), so one dead device does not keep the
        // others' commands from being whole (the brake's above all).
        if let Signal::CommandLeft { controlword, .. } | Signal::CommandRight { controlword, .. } =
            other
        {
            let side = usize::from(matches!(other, Signal::CommandRight { .. }));
            if self.nodes.drive_operational()[side] {
                self.nodes.controlword(side, controlword, reply);
            }
        }
        if self.commands.accept(&other)
            && let Some(c) = self.commands.take()
        {
            self.driver.command(c);
        }
    }

    fn advance(&mut self) {
        let mut input = self.driver.on_sync();
        // A drive not enabled gives no torque; a brake not operational
        // holds (its output's error value: off, engaged).
        for (tau, on) in input.tau_m_nm.iter_mut().zip(self.nodes.drive_enabled()) {
            if !on {
                *tau = 0.0;
            }
        }
        if !self.nodes.brake_operational() {
            input.brake = true;
        }
        self.applied_nm = input.tau_m_nm;
        self.plant.advance(input, self.human.as_mut());
    }

    pub fn errors(&self) -> ErrorCounters {
        self.errors
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }
}

/// Why a simulation cannot be built.
#[derive(Debug, Clone, PartialEq)]
pub enum SimError {
    Lti(LtiError),
    Road(RoadError),
    Rig(String),
    /// io's cycle reported a transport or chain error.
    Cycle(String),
    /// Zeroing the inclinometers failed (`calibration`).
    Calibration(String),
    /// The bus's descriptions do not fit the chair.
    Bus(String),
}

impl std::fmt::Display for SimError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Lti(e) => write!(f, "transfer function: {e}"),
            Self::Road(e) => write!(f, "road: {e}"),
            Self::Rig(e) => write!(f, "rig: {e}"),
            Self::Cycle(e) => write!(f, "io cycle: {e}"),
            Self::Calibration(e) => write!(f, "zeroing the inclinometers: {e}"),
            Self::Bus(e) => write!(f, "CAN bus: {e}"),
        }
    }
}
impl std::error::Error for SimError {}
impl From<LtiError> for SimError {
    fn from(e: LtiError) -> Self {
        Self::Lti(e)
    }
}
impl From<RoadError> for SimError {
    fn from(e: RoadError) -> Self {
        Self::Road(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::chair_config;

    #[test]
    fn the_watchdog_brakes_when_commands_stop() {
        let cfg = chair_config();
        let mut d = MotorDriver::new(&cfg.driver, 0.01);
        let cmd = DriveCommand {
            tau_nm: [80.0, -3.0],
            brake: false,
        };
        d.command(cmd);
        // Clamped to the driver's own limit.
        assert_eq!(d.on_sync().tau_m_nm, [50.0, -3.0]);
        // 0.05 s without commands at 100 Hz: braked on the fifth missed period.
        for missed in 1..5 {
            let i = d.on_sync();
            assert!(!i.brake, "missed {missed}");
        }
        let i = d.on_sync();
        assert!(i.brake && i.tau_m_nm == [0.0, 0.0]);
        d.command(cmd);
        assert!(!d.on_sync().brake, "a fresh command releases it");
    }
}
