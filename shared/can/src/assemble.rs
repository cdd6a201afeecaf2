//! From messages to a cycle's frames and back.

use crate::{BusEvent, BusMonitor, Codec, ErrorCounters, Signal};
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
            Signal::DriveLeft {
                counts, torque_nm, ..
            } => {
                s.encoder_left_counts = counts;
                s.tau_m_left_nm = torque_nm;
                SensorStatus::ENCODER_LEFT
            }
            Signal::DriveRight {
                counts, torque_nm, ..
            } => {
                s.encoder_right_counts = counts;
                s.tau_m_right_nm = torque_nm;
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

/// The three command PDOs of a tick (each drive's, with its controlword,
/// and the brake's). A torque the bus cannot carry (not finite, beyond the
/// drive's max torque) becomes the safe command: zero torque, brake on.
pub fn command_frames(
    codec: &Codec,
    c: &MotorCommand,
    controlwords: [u16; 2],
    errors: &mut ErrorCounters,
) -> [CanFrame; 3] {
    let frames = (
        codec.encode(&Signal::CommandLeft {
            controlword: controlwords[0],
            nm: c.tau_m_left_nm,
        }),
        codec.encode(&Signal::CommandRight {
            controlword: controlwords[1],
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
            fallback_command_frames(codec, true, controlwords)
        }
    }
}

/// Zero torque, the drives quick stopped, brake on: the safe command.
pub fn safe_command_frames(codec: &Codec) -> [CanFrame; 3] {
    fallback_command_frames(codec, true, [canopen::cia402::controlword::QUICK_STOP; 2])
}

/// Zero torque with the controlwords and the brake as given: io's command
/// when the controller's cannot drive (none came in time, or an actuator
/// cannot act; the brake decided by `onboard::control::fallback_brake`).
pub fn fallback_command_frames(
    codec: &Codec,
    brake: bool,
    controlwords: [u16; 2],
) -> [CanFrame; 3] {
    let f = |s| {
        codec
            .encode(&s)
            .expect("zero torque and a brake flag always encode")
    };
    [
        f(Signal::CommandLeft {
            controlword: controlwords[0],
            nm: 0.0,
        }),
        f(Signal::CommandRight {
            controlword: controlwords[1],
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
/// PDOs; the bus's devices watched in operation ([`BusMonitor`]): the
/// drives' controlwords, and the motors driven only while every actuator
/// can act. Counts every rejected frame by kind.
#[derive(Debug, Clone)]
pub struct Gateway {
    codec: Codec,
    sensors: SensorAssembler,
    /// The master in operation (`canopen::master::Master`, booting a
    /// restarted device again, asking a lost one) and the chair's drives.
    monitor: BusMonitor,
    /// The master's frames (NMT, SDO requests), sent with the next SYNC.
    service_out: Vec<CanFrame>,
    now_s: f64,
    errors: ErrorCounters,
    last_tick: Option<u64>,
}

impl Gateway {
    pub fn new(codec: Codec) -> Self {
        Self {
            monitor: codec.monitor(),
            service_out: Vec::new(),
            now_s: 0.0,
            codec,
            sensors: SensorAssembler::default(),
            errors: ErrorCounters::default(),
            last_tick: None,
        }
    }

    /// Compute with what the devices of `bus` said at boot (their scaling
    /// objects): the codec made again from it.
    pub fn rescale(&mut self, bus: &canopen::bus::Bus) -> Result<(), String> {
        self.codec = self.codec.rescaled(bus)?;
        Ok(())
    }

    /// Begin cycle `tick` (acquired at `stamp_ns`): the frames to send, a
    /// TIME before the SYNC where the ticks do not follow on (io's first
    /// cycle, a restart, skipped ticks), so the devices know the gap.
    pub fn sync(&mut self, tick: u64, stamp_ns: u64) -> [Option<CanFrame>; 2] {
        self.sensors.begin(tick, stamp_ns);
        let now_s = stamp_ns as f64 * 1e-9;
        self.now_s = now_s;
        self.monitor.begin(now_s);
        self.service_out.extend(self.monitor.take_frames());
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
                counter: self.codec.sync_counter(tick),
            })
            .expect("a counter always encodes");
        [time, Some(sync)]
    }

    /// Service frames to send after this cycle's SYNC (a restarted
    /// device's boot, an ask of a lost one).
    pub fn take_service_frames(&mut self) -> Vec<CanFrame> {
        std::mem::take(&mut self.service_out)
    }

    fn on_service(&mut self, f: &CanFrame) {
        self.monitor.on_frame(f);
        self.service_out.extend(self.monitor.take_frames());
    }

    /// An error frame of io's controller: the monitor's, counted.
    fn on_error_frame(&mut self, f: &CanFrame) {
        use crate::error_frame::{ControllerEvent, controller_event};
        if let Some(event) = controller_event(f) {
            match event {
                ControllerEvent::BusOff => self.errors.bus_off += 1,
                ControllerEvent::ErrorPassive => self.errors.error_passive += 1,
                _ => {}
            }
            self.monitor.on_controller(event);
        }
    }

    /// A frame from the devices; true once every sensor frame of the cycle is in.
    pub fn on_frame(&mut self, f: &CanFrame) -> bool {
        if crate::error_frame::is_error_frame(f) {
            self.on_error_frame(f);
            return self.sensors.is_complete();
        }
        match self.codec.decode(f) {
            Ok(Signal::Service { .. }) => self.on_service(f),
            Ok(sig) => {
                match sig {
                    Signal::DriveLeft { statusword, .. } => {
                        self.monitor.on_statusword(0, statusword)
                    }
                    Signal::DriveRight { statusword, .. } => {
                        self.monitor.on_statusword(1, statusword)
                    }
                    _ => {}
                }
                self.sensors.accept(&sig);
            }
            Err(e) => self.errors.count(&e),
        }
        self.sensors.is_complete()
    }

    /// The cycle's frames are in: the sample, with which actuators can act
    /// (a device silent too long is lost now).
    pub fn sample(&mut self) -> SensorSample {
        self.monitor.end_of_intake();
        let mut s = self.sensors.sample();
        let [left, right, brake] = self.monitor.ready();
        s.status.set(SensorStatus::DRIVE_LEFT, left);
        s.status.set(SensorStatus::DRIVE_RIGHT, right);
        s.status.set(SensorStatus::BRAKE, brake);
        s
    }

    /// A frame still queued when the next cycle begins: too late for the
    /// cycle it answered (PDOs carry no tick, so it must not be taken for
    /// the next one). Decoded for the error counters; true if it was a
    /// sensor frame.
    pub fn on_late_frame(&mut self, f: &CanFrame) -> bool {
        if crate::error_frame::is_error_frame(f) {
            self.on_error_frame(f);
            return false;
        }
        match self.codec.decode(f) {
            // Heartbeats and emergencies come when they come.
            Ok(Signal::Service { .. }) => {
                self.on_service(f);
                false
            }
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

    /// The frames of this tick: the controller's command, where there is
    /// one and every actuator can act; else zero torque and `fallback_brake`
    /// (or the command's brake, if it closes it). Each drive's controlword
    /// from its state (`at_rest`: the chair is still, so a drive in Fault
    /// may be reset).
    pub fn command_frames(
        &mut self,
        cmd: Option<&MotorCommand>,
        fallback_brake: bool,
        at_rest: bool,
    ) -> [CanFrame; 3] {
        let words = self.monitor.controlwords(at_rest);
        match cmd {
            Some(c) if self.monitor.may_drive() => {
                command_frames(&self.codec, c, words, &mut self.errors)
            }
            Some(c) => {
                fallback_command_frames(&self.codec, fallback_brake || c.brake_engaged(), words)
            }
            None => fallback_command_frames(&self.codec, fallback_brake, words),
        }
    }

    /// What the bus monitor saw since the last call (for io's log).
    pub fn take_events(&mut self) -> Vec<BusEvent> {
        self.monitor.take_events()
    }

    /// Whether the motors may drive (every actuator can act).
    pub fn may_drive(&self) -> bool {
        self.monitor.may_drive()
    }

    pub fn errors(&self) -> ErrorCounters {
        self.errors
    }
}
