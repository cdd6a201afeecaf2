//! From messages to a cycle's frames and back.

use crate::{Codec, ErrorCounters, Signal, sync_counter};
use msgs::{CanFrame, Header, Message, MotorCommand, SensorSample, SensorStatus};

/// What a drive reports beside its position: its CiA 402 statusword and
/// the torque it applies (N m).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriveStatus {
    pub statusword: u16,
    pub torque_nm: f64,
}

/// The six sensor PDOs of one cycle, as the devices send them (rim torques,
/// drives with their encoders, inclinometers). A value the bus cannot carry
/// is not sent (and counted), as a device would drop it.
pub fn sensor_frames(
    codec: &Codec,
    s: &SensorSample,
    drives: [DriveStatus; 2],
    errors: &mut ErrorCounters,
) -> [Option<CanFrame>; 6] {
    let signals = [
        Signal::TorqueLeft {
            nm: s.tau_h_left_nm,
        },
        Signal::TorqueRight {
            nm: s.tau_h_right_nm,
        },
        Signal::DriveLeft {
            statusword: drives[0].statusword,
            torque_nm: drives[0].torque_nm,
            counts: s.encoder_left_counts,
        },
        Signal::DriveRight {
            statusword: drives[1].statusword,
            torque_nm: drives[1].torque_nm,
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
            Signal::DriveLeft { counts, .. } => {
                s.encoder_left_counts = counts;
                SensorStatus::ENCODER_LEFT
            }
            Signal::DriveRight { counts, .. } => {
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
}

/// The drives' controlword in operation: Enable operation (the boot has
/// taken them there).
const ENABLE_OPERATION: u16 = canopen::cia402::controlword::ENABLE_OPERATION;

/// The three command PDOs of a tick (each drive's, the brake's). A torque
/// the bus cannot carry (not finite, beyond the drive's max torque) becomes
/// the safe command: zero torque, brake on.
pub fn command_frames(
    codec: &Codec,
    c: &MotorCommand,
    errors: &mut ErrorCounters,
) -> [CanFrame; 3] {
    let frames = (
        codec.encode(&Signal::CommandLeft {
            controlword: ENABLE_OPERATION,
            nm: c.tau_m_left_nm,
        }),
        codec.encode(&Signal::CommandRight {
            controlword: ENABLE_OPERATION,
            nm: c.tau_m_right_nm,
        }),
        codec.encode(&Signal::Brake {
            engaged: c.brake_engaged(),
        }),
    );
    match frames {
        (Ok(l), Ok(r), Ok(b)) => [l, r, b],
        _ => {
            errors.unencodable += 1;
            safe_command_frames(codec)
        }
    }
}

/// Zero torque, brake on: what io sends when it has no valid command.
pub fn safe_command_frames(codec: &Codec) -> [CanFrame; 3] {
    fallback_command_frames(codec, true)
}

/// Zero torque, brake as given: io's fallback when no command came in time
/// (the brake decided by `onboard::control::fallback_brake`).
pub fn fallback_command_frames(codec: &Codec, brake: bool) -> [CanFrame; 3] {
    let f = |s| {
        codec
            .encode(&s)
            .expect("zero torque and a brake flag always encode")
    };
    [
        f(Signal::CommandLeft {
            controlword: ENABLE_OPERATION,
            nm: 0.0,
        }),
        f(Signal::CommandRight {
            controlword: ENABLE_OPERATION,
            nm: 0.0,
        }),
        f(Signal::Brake { engaged: brake }),
    ]
}

/// Collects the command PDOs of one period on the devices' side: a command
/// is whole when both drives' and the brake's have come since the last SYNC.
#[derive(Debug, Clone, Copy, Default)]
pub struct CommandAssembler {
    left: Option<f64>,
    right: Option<f64>,
    brake: Option<bool>,
}

impl CommandAssembler {
    /// Take a decoded frame; false if it is not a command frame.
    pub fn accept(&mut self, sig: &Signal) -> bool {
        match *sig {
            Signal::CommandLeft { nm, .. } => self.left = Some(nm),
            Signal::CommandRight { nm, .. } => self.right = Some(nm),
            Signal::Brake { engaged } => self.brake = Some(engaged),
            _ => return false,
        }
        true
    }

    /// A SYNC: what came of the last period's command and did not make a
    /// whole one is dropped.
    pub fn on_sync(&mut self) {
        *self = Self::default();
    }

    /// A whole command, if one is complete.
    pub fn take(&mut self) -> Option<DriveCommand> {
        match (self.left, self.right, self.brake) {
            (Some(l), Some(r), Some(brake)) => {
                *self = Self::default();
                Some(DriveCommand {
                    tau_nm: [l, r],
                    brake,
                })
            }
            _ => None,
        }
    }
}

/// The gateway's CAN logic (io side): SYNC out (with TIME after a gap), a
/// cycle's frames in, one sensor sample out, the controller's command out as
/// PDOs. Counts every rejected frame by kind.
#[derive(Debug, Clone)]
pub struct Gateway {
    codec: Codec,
    sensors: SensorAssembler,
    errors: ErrorCounters,
    last_tick: Option<u64>,
}

impl Gateway {
    pub fn new(codec: Codec) -> Self {
        Self {
            codec,
            sensors: SensorAssembler::default(),
            errors: ErrorCounters::default(),
            last_tick: None,
        }
    }

    /// Begin cycle `tick` (acquired at `stamp_ns`): the frames to send, a
    /// TIME before the SYNC where the ticks do not follow on (io's first
    /// cycle, a restart, skipped ticks), so the devices know the gap.
    pub fn sync(&mut self, tick: u64, stamp_ns: u64) -> [Option<CanFrame>; 2] {
        self.sensors.begin(tick, stamp_ns);
        let gap = self.last_tick.is_none_or(|t| t + 1 != tick);
        self.last_tick = Some(tick);
        let time = gap.then(|| {
            self.codec
                .encode(&Signal::Time { tick })
                .expect("a tick always encodes")
        });
        let sync = self
            .codec
            .encode(&Signal::Sync {
                counter: sync_counter(tick),
            })
            .expect("a counter always encodes");
        [time, Some(sync)]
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
    /// cycle it answered (PDOs carry no tick, so it must not be taken for
    /// the next one). Decoded for the error counters; true if it was a
    /// sensor frame.
    pub fn on_late_frame(&mut self, f: &CanFrame) -> bool {
        match self.codec.decode(f) {
            Ok(sig) => matches!(
                sig,
                Signal::TorqueLeft { .. }
                    | Signal::TorqueRight { .. }
                    | Signal::DriveLeft { .. }
                    | Signal::DriveRight { .. }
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
    pub fn command_frames(&mut self, cmd: Option<&MotorCommand>) -> [CanFrame; 3] {
        match cmd {
            Some(c) => command_frames(&self.codec, c, &mut self.errors),
            None => safe_command_frames(&self.codec),
        }
    }

    /// Zero torque with the brake as given, for a tick without a command.
    pub fn fallback_frames(&self, brake: bool) -> [CanFrame; 3] {
        fallback_command_frames(&self.codec, brake)
    }

    pub fn errors(&self) -> ErrorCounters {
        self.errors
    }
}
