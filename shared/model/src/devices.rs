//! The simulated devices on the chair's CAN bus: the chair (plant), its user,
//! its sensors and the motor driver with its own command watchdog. They speak
//! only CAN frames: on each SYNC they advance exactly one period with the last
//! command and answer with the cycle's sensor frames. The plant service is a
//! thin loop around [`SimulatedChair`]; `chair sim` wires it to a gateway in
//! one process, so both see the same quantised values.

use crate::params::{ChairConfig, DriverParams};
use crate::plant::{DriveInput, Human, Plant, Road};
use crate::scenario::Scenario;
use crate::sensors::Sensors;
use crate::sim::{SimError, truth_message};
use crate::user;
use can::{Codec, CommandAssembler, DriveCommand, ErrorCounters, Signal, sensor_frames};
use msgs::{CanFrame, PlantTruth};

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
                tick: 0,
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

/// Plant, user, sensors and motor driver behind one CAN interface.
pub struct SimulatedChair {
    plant: Plant,
    sensors: Sensors,
    driver: MotorDriver,
    human: Box<dyn Human>,
    codec: Codec,
    commands: CommandAssembler,
    errors: ErrorCounters,
    period_ns: u64,
    started: bool,
}

impl SimulatedChair {
    pub fn new(cfg: &ChairConfig, scenario: &Scenario) -> Result<Self, SimError> {
        let t_s = cfg.period_s();
        let mut plant = Plant::new(
            &cfg.chair,
            [&cfg.sensors.incl1, &cfg.sensors.incl2],
            Road::new(&scenario.road)?,
            t_s,
        )?;
        let mut human = user::from_params(&scenario.user);
        plant.start(human.as_mut());
        Ok(Self {
            plant,
            sensors: Sensors::new(
                &cfg.sensors,
                cfg.chair.wheel_radius_m,
                cfg.chair.track_width_m,
                scenario.seed,
            ),
            driver: MotorDriver::new(&cfg.driver, t_s),
            human,
            codec: Codec::new(&cfg.can.frames),
            commands: CommandAssembler::default(),
            errors: ErrorCounters::default(),
            period_ns: (t_s * 1e9).round() as u64,
            started: false,
        })
    }

    /// A frame from the bus. A SYNC advances the chair one period (after the
    /// first), sends the cycle's frames through `reply` and returns the truth.
    pub fn on_frame(
        &mut self,
        f: &CanFrame,
        reply: &mut dyn FnMut(CanFrame),
    ) -> Option<PlantTruth> {
        let sig = match self.codec.decode(f) {
            Ok(sig) => sig,
            Err(e) => {
                self.errors.count(&e);
                return None;
            }
        };
        match sig {
            Signal::Sync { tick } => {
                if self.started {
                    let input = self.driver.on_sync();
                    self.plant.advance(input, self.human.as_mut());
                }
                self.started = true;
                let tick = u64::from(tick);
                let stamp_ns = tick * self.period_ns;
                let sample = self.sensors.sample(tick, stamp_ns, &self.plant);
                for frame in sensor_frames(&self.codec, &sample, &mut self.errors)
                    .into_iter()
                    .flatten()
                {
                    reply(frame);
                }
                let status = Signal::MotorStatus {
                    flags: u8::from(self.plant.state().brake)
                        | (u8::from(self.driver.tripped()) << 1),
                    errors: self.errors.total().min(255) as u8,
                    tick: tick as u16,
                };
                if let Ok(frame) = self.codec.encode(&status) {
                    reply(frame);
                }
                Some(truth_message(&self.plant, tick, stamp_ns))
            }
            other => {
                if self.commands.accept(&other)
                    && let Some(c) = self.commands.take()
                {
                    self.driver.command(c);
                }
                None
            }
        }
    }

    pub fn errors(&self) -> ErrorCounters {
        self.errors
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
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
            tick: 1,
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
