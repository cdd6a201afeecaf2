//! The devices' side of the faults: what a faulty sensor or CAN node does to
//! the frames the simulated chair sends, on simulated time.

use super::{FaultKind, FaultSpec, FaultTarget};
use crate::sensors::SensorReading;
use msgs::{CanFrame, SensorSample};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The device faults of a run, applied by the simulated chair each cycle.
pub struct DeviceFaults {
    faults: Vec<Active>,
    rng: ChaCha8Rng,
    /// Frames held back one cycle by `can-delay`.
    delayed: Vec<CanFrame>,
    babble_id: u32,
}

struct Active {
    spec: FaultSpec,
    /// Value held by `sensor-stuck` / `torque-stuck`, taken when it began.
    held: Option<f64>,
    /// An instantaneous fault (`node-reset`) carried out.
    fired: bool,
}

impl DeviceFaults {
    /// The device faults among `specs` (process faults are the supervisor's).
    pub fn new(specs: &[FaultSpec], seed: u64) -> Self {
        Self {
            faults: specs
                .iter()
                .filter(|s| !s.kind.is_process_fault())
                .map(|&spec| Active {
                    spec,
                    held: None,
                    fired: false,
                })
                .collect(),
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0xFA17_5EED),
            delayed: Vec::new(),
            // The highest-priority 11-bit id no device uses: a babbling node wins arbitration.
            babble_id: 0x001,
        }
    }

    /// Add a fault while running (`chair fault`).
    pub fn inject(&mut self, spec: FaultSpec) {
        if !spec.kind.is_process_fault() {
            self.faults.push(Active {
                spec,
                held: None,
                fired: false,
            });
        }
    }

    pub fn is_empty(&self) -> bool {
        self.faults.is_empty() && self.delayed.is_empty()
    }

    /// Whether `target`'s CANopen device is silent at `t_s` (`node-silent`).
    pub fn node_silent(&self, t_s: f64, target: FaultTarget) -> bool {
        self.faults.iter().any(|a| {
            a.spec.kind == FaultKind::NodeSilent && a.spec.target == target && a.spec.active_at(t_s)
        })
    }

    /// Whether io's controller is off the bus at `t_s` (`bus-off`).
    pub fn bus_off(&self, t_s: f64) -> bool {
        self.faults
            .iter()
            .any(|a| a.spec.kind == FaultKind::BusOff && a.spec.active_at(t_s))
    }

    /// The devices whose `node-reset` is due at `t_s` (each once).
    pub fn resets_due(&mut self, t_s: f64) -> Vec<FaultTarget> {
        let mut due = Vec::new();
        for a in &mut self.faults {
            if a.spec.kind == FaultKind::NodeReset && !a.fired && t_s >= a.spec.at_s {
                a.fired = true;
                due.push(a.spec.target);
            }
        }
        due
    }

    /// The emergency code of a drive fault whose cause lasts at `t_s`, if one does.
    pub fn drive_fault(&self, t_s: f64, target: FaultTarget) -> Option<u16> {
        self.faults
            .iter()
            .filter(|a| a.spec.target == target && a.spec.active_at(t_s))
            .find_map(|a| a.spec.kind.emergency_code())
    }

    /// Change the readings of a cycle, before they are encoded.
    pub fn on_readings(&mut self, t_s: f64, s: &mut SensorSample) {
        for a in &mut self.faults {
            let spec = a.spec;
            if !spec.active_at(t_s) {
                a.held = None;
                continue;
            }
            let Some(reading) = spec.target.reading() else {
                continue;
            };
            let value = reading.get(s);
            // Degrees in scenarios for inclinometers, N m for torque sensors.
            let unit = if reading.is_inclinometer() {
                1f64.to_radians()
            } else {
                1.0
            };
            let new = match spec.kind {
                FaultKind::SensorStuck => *a.held.get_or_insert(value),
                FaultKind::TorqueStuck => *a.held.get_or_insert(if spec.magnitude != 0.0 {
                    spec.magnitude
                } else {
                    value
                }),
                FaultKind::SensorBias => value + spec.magnitude * unit,
                FaultKind::NoiseBurst => {
                    let sd = (spec.magnitude * unit).abs();
                    value
                        + Normal::new(0.0, sd)
                            .map(|n| n.sample(&mut self.rng))
                            .unwrap_or(0.0)
                }
                _ => continue,
            };
            reading.set(s, new);
        }
    }

    /// Change the frames of a cycle on their way to the bus: drop, corrupt,
    /// delay, and add a babbling node's frames. `frames` is replaced by what
    /// goes out.
    pub fn on_frames(
        &mut self,
        t_s: f64,
        frames: &mut Vec<CanFrame>,
        id_of: &dyn Fn(SensorReading) -> u32,
    ) {
        let mut out: Vec<CanFrame> = std::mem::take(&mut self.delayed);
        for f in frames.drain(..) {
            let mut f = Some(f);
            for a in &self.faults {
                let spec = a.spec;
                let Some(frame) = f.as_mut() else { break };
                if !spec.active_at(t_s) {
                    continue;
                }
                let hits = spec.target.reading().is_some_and(|r| id_of(r) == frame.id);
                if !hits {
                    continue;
                }
                match spec.kind {
                    FaultKind::CanDrop | FaultKind::InclDisconnect => f = None,
                    FaultKind::CanCorrupt => {
                        let bits = u32::from(frame.dlc.max(1)) * 8;
                        let bit = self.rng.random_range(0..bits + 1);
                        if bit == bits {
                            // A length error instead of a payload bit.
                            frame.dlc = (frame.dlc + 1) % 9;
                        } else {
                            frame.data[(bit / 8) as usize] ^= 1 << (bit % 8);
                        }
                    }
                    FaultKind::CanDelay => {
                        self.delayed.push(*frame);
                        f = None;
                    }
                    _ => {}
                }
            }
            out.extend(f);
        }
        for a in &self.faults {
            if a.spec.kind == FaultKind::CanBabble && a.spec.active_at(t_s) {
                for _ in 0..a.spec.magnitude as usize {
                    let mut junk = [0u8; 8];
                    self.rng.fill(&mut junk);
                    out.push(CanFrame::new(self.babble_id, &junk));
                }
            }
        }
        *frames = out;
    }
}
