//! From messages to a cycle's frames and back.

use crate::{Codec, ErrorCounters, Signal};
use msgs::{CanFrame, Header, Message, MotorCommand, SensorSample, SensorStatus};

/// The six sensor frames of one cycle, as the devices send them. A value the
/// table cannot carry is not sent (and counted), as a device would drop it.
pub fn sensor_frames(
    codec: &Codec,
    s: &SensorSample,
    errors: &mut ErrorCounters,
) -> [Option<CanFrame>; 6] {
    let signals = [
        Signal::TorqueLeft {
            nm: s.tau_h_left_nm,
        },
        Signal::TorqueRight {
            nm: s.tau_h_right_nm,
        },
        Signal::EncoderLeft {
            counts: s.encoder_left_counts,
        },
        Signal::EncoderRight {
            counts: s.encoder_right_counts,
        },
        Signal::Incl1 { rad: s.incl1_rad },
        Signal::Incl2 { rad: s.incl2_rad },
    ];
    signals.map(|sig| match codec.encode(&sig) {
        Ok(f) => Some(f),
        Err(_) => {
            errors.unencodable += 1;
            None
        }
    })
}

/// Collects a cycle's sensor frames into one [`SensorSample`]. A reading that
/// did not arrive keeps its last value and has its status bit cleared.
#[derive(Debug, Clone, Copy, Default)]
pub struct SensorAssembler {
    s: SensorSample,
}

impl SensorAssembler {
    /// Start the cycle `tick`, acquired at `stamp_ns`.
    pub fn begin(&mut self, tick: u64, stamp_ns: u64) {
        self.s.header = Header::new(SensorSample::VERSION, tick, stamp_ns);
        self.s.status = SensorStatus::EMPTY;
    }

    /// Take a decoded frame; false if it is not a sensor frame.
    pub fn accept(&mut self, sig: &Signal) -> bool {
        let s = &mut self.s;
        let bit = match *sig {
            Signal::TorqueLeft { nm } => {
                s.tau_h_left_nm = nm;
                SensorStatus::TORQUE_LEFT
            }
            Signal::TorqueRight { nm } => {
                s.tau_h_right_nm = nm;
                SensorStatus::TORQUE_RIGHT
            }
            Signal::EncoderLeft { counts } => {
                s.encoder_left_counts = counts;
                SensorStatus::ENCODER_LEFT
            }
            Signal::EncoderRight { counts } => {
                s.encoder_right_counts = counts;
                SensorStatus::ENCODER_RIGHT
            }
            Signal::Incl1 { rad } => {
                s.incl1_rad = rad;
                SensorStatus::INCL1
            }
            Signal::Incl2 { rad } => {
                s.incl2_rad = rad;
                SensorStatus::INCL2
            }
            _ => return false,
        };
        s.status.insert(bit);
        true
    }

    pub fn is_complete(&self) -> bool {
        self.s.status.contains(SensorStatus::ALL)
    }

    pub fn sample(&self) -> SensorSample {
        self.s
    }
}

/// The motor driver's view of one command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriveCommand {
    pub tau_nm: [f64; 2],
    pub brake: bool,
    /// Low 16 bits of the tick the command was computed for.
    pub tick: u16,
}

/// The three command frames of a tick. A torque the table cannot carry (not
/// finite, out of range) becomes the safe command: zero torque, brake on.
pub fn command_frames(
    codec: &Codec,
    c: &MotorCommand,
    errors: &mut ErrorCounters,
) -> [CanFrame; 3] {
    let tick = c.header.tick as u16;
    let frames = (
        codec.encode(&Signal::MotorLeft {
            nm: c.tau_m_left_nm,
            tick,
        }),
        codec.encode(&Signal::MotorRight {
            nm: c.tau_m_right_nm,
            tick,
        }),
        codec.encode(&Signal::Brake {
            engaged: c.brake_engaged(),
            tick,
        }),
    );
    match frames {
        (Ok(l), Ok(r), Ok(b)) => [l, r, b],
        _ => {
            errors.unencodable += 1;
            safe_command_frames(codec, tick)
        }
    }
}

/// Zero torque, brake on: what io sends when it has no valid command.
pub fn safe_command_frames(codec: &Codec, tick: u16) -> [CanFrame; 3] {
    fallback_command_frames(codec, tick, true)
}

/// Zero torque, brake as given: io's fallback when no command came in time
/// (the brake decided by `onboard::control::fallback_brake`).
pub fn fallback_command_frames(codec: &Codec, tick: u16, brake: bool) -> [CanFrame; 3] {
    let f = |s| {
        codec
            .encode(&s)
            .expect("zero torque and a brake flag always encode")
    };
    [
        f(Signal::MotorLeft { nm: 0.0, tick }),
        f(Signal::MotorRight { nm: 0.0, tick }),
        f(Signal::Brake {
            engaged: brake,
            tick,
        }),
    ]
}

/// Collects the command frames of one tick on the motor-driver side.
#[derive(Debug, Clone, Copy, Default)]
pub struct CommandAssembler {
    left: Option<(f64, u16)>,
    right: Option<(f64, u16)>,
    brake: Option<(bool, u16)>,
}

impl CommandAssembler {
    /// Take a decoded frame; false if it is not a command frame.
    pub fn accept(&mut self, sig: &Signal) -> bool {
        match *sig {
            Signal::MotorLeft { nm, tick } => self.left = Some((nm, tick)),
            Signal::MotorRight { nm, tick } => self.right = Some((nm, tick)),
            Signal::Brake { engaged, tick } => self.brake = Some((engaged, tick)),
            _ => return false,
        }
        true
    }

    /// A whole command (all three frames of one tick), if one is complete.
    pub fn take(&mut self) -> Option<DriveCommand> {
        match (self.left, self.right, self.brake) {
            (Some((l, a)), Some((r, b)), Some((brake, c))) if a == b && b == c => {
                *self = Self::default();
                Some(DriveCommand {
                    tau_nm: [l, r],
                    brake,
                    tick: a,
                })
            }
            _ => None,
        }
    }
}

/// The gateway's CAN logic (io side): SYNC out, a cycle's frames in, one
/// sensor sample out, the controller's command out as frames. Counts every
/// rejected frame by kind.
#[derive(Debug, Clone, Copy)]
pub struct Gateway {
    codec: Codec,
    sensors: SensorAssembler,
    errors: ErrorCounters,
}

impl Gateway {
    pub fn new(codec: Codec) -> Self {
        Self {
            codec,
            sensors: SensorAssembler::default(),
            errors: ErrorCounters::default(),
        }
    }

    /// Begin cycle `tick` (acquired at `stamp_ns`): the SYNC frame to send.
    pub fn sync(&mut self, tick: u64, stamp_ns: u64) -> CanFrame {
        self.sensors.begin(tick, stamp_ns);
        self.codec
            .encode(&Signal::Sync { tick: tick as u32 })
            .expect("a tick always encodes")
    }

    /// A frame from the devices; true once every sensor frame of the cycle is in.
    pub fn on_frame(&mut self, f: &CanFrame) -> bool {
        match self.codec.decode(f) {
            Ok(sig) => {
                self.sensors.accept(&sig);
            }
            Err(e) => self.errors.count(&e),
        }
        self.sensors.is_complete()
    }

    pub fn sample(&self) -> SensorSample {
        self.sensors.sample()
    }

    /// A frame still queued when the next cycle begins: too late for the
    /// cycle it answered (sensor frames carry no tick, so it must not be taken
    /// for the next one). Decoded for the error counters; true if it was a
    /// sensor frame.
    pub fn on_late_frame(&mut self, f: &CanFrame) -> bool {
        match self.codec.decode(f) {
            Ok(sig) => matches!(
                sig,
                Signal::TorqueLeft { .. }
                    | Signal::TorqueRight { .. }
                    | Signal::EncoderLeft { .. }
                    | Signal::EncoderRight { .. }
                    | Signal::Incl1 { .. }
                    | Signal::Incl2 { .. }
            ),
            Err(e) => {
                self.errors.count(&e);
                false
            }
        }
    }

    /// The frames for the controller's command, or the safe command when there is none.
    pub fn command_frames(&mut self, cmd: Option<&MotorCommand>, tick: u64) -> [CanFrame; 3] {
        match cmd {
            Some(c) => command_frames(&self.codec, c, &mut self.errors),
            None => safe_command_frames(&self.codec, tick as u16),
        }
    }

    /// Zero torque with the brake as given, for a tick without a command.
    pub fn fallback_frames(&self, tick: u64, brake: bool) -> [CanFrame; 3] {
        fallback_command_frames(&self.codec, tick as u16, brake)
    }

    pub fn errors(&self) -> ErrorCounters {
        self.errors
    }
}
