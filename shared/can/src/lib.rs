//! The chair's CAN protocol: the frame table from config (id, DLC, scaling,
//! range, rate), one strict codec, and the assembly of a cycle's frames into a
//! [`SensorSample`] (gateway side) and of command frames into a drive input
//! (motor-driver side). Pure: no sockets here except the optional `socketcan`
//! transport; the simulated bus over iceoryx2 lives in `shared/bus`.
//!
//! Layouts (little-endian):
//!
//! | frame | DLC | bytes |
//! |---|---|---|
//! | sync | 4 | u32 tick |
//! | torque_left/right | 2 | i16 torque / scale (N m) |
//! | encoder_left/right | 4 | i32 counts |
//! | incl1/2 | 2 | i16 angle / scale (degrees) |
//! | motor_left/right | 4 | i16 torque / scale (N m), u16 tick |
//! | brake | 3 | u8 engaged, u16 tick |
//! | motor_status | 4 | u8 flags, u8 error count, u16 tick |

#[cfg(feature = "socketcan")]
pub mod socket;

mod assemble;
pub use assemble::{
    CommandAssembler, DriveCommand, Gateway, SensorAssembler, command_frames,
    fallback_command_frames, safe_command_frames, sensor_frames,
};

use msgs::CanFrame;
use serde::{Deserialize, Serialize};

/// How frames reach the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TransportKind {
    /// Frames carried over iceoryx2 between io and the simulated plant.
    #[default]
    Sim,
    /// The kernel's socketcan (a real bus or vcan).
    Socketcan,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanParams {
    pub transport: TransportKind,
    /// socketcan interface name (for example `can0` or `vcan0`).
    pub interface: String,
    /// Real time: the share of the period after SYNC io waits for the
    /// sensor frames; the rest is the estimator's and controller's. A device
    /// that stays silent must not eat their time.
    #[serde(default = "half")]
    pub sensor_window_fraction: f64,
    pub frames: FrameTable,
}

fn half() -> f64 {
    0.5
}

/// One frame of the table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameSpec {
    pub id: u32,
    pub dlc: u8,
    /// Physical units per least significant bit (N m or degrees); 1 for counts.
    #[serde(default = "one")]
    pub scale: f64,
    /// Largest magnitude accepted (physical units); beyond it the frame is rejected.
    #[serde(default = "unbounded")]
    pub range: f64,
    /// Nominal rate, for documentation and bus-load checks.
    pub rate_hz: f64,
}

fn one() -> f64 {
    1.0
}
fn unbounded() -> f64 {
    f64::MAX
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameTable {
    pub sync: FrameSpec,
    pub torque_left: FrameSpec,
    pub torque_right: FrameSpec,
    pub encoder_left: FrameSpec,
    pub encoder_right: FrameSpec,
    pub incl1: FrameSpec,
    pub incl2: FrameSpec,
    pub motor_left: FrameSpec,
    pub motor_right: FrameSpec,
    pub brake: FrameSpec,
    pub motor_status: FrameSpec,
}

impl FrameTable {
    fn all(&self) -> [(&'static str, &FrameSpec, u8); 11] {
        [
            ("sync", &self.sync, 4),
            ("torque_left", &self.torque_left, 2),
            ("torque_right", &self.torque_right, 2),
            ("encoder_left", &self.encoder_left, 4),
            ("encoder_right", &self.encoder_right, 4),
            ("incl1", &self.incl1, 2),
            ("incl2", &self.incl2, 2),
            ("motor_left", &self.motor_left, 4),
            ("motor_right", &self.motor_right, 4),
            ("brake", &self.brake, 3),
            ("motor_status", &self.motor_status, 4),
        ]
    }

    /// Check the table; the error names the frame (`can.frames.NAME.KEY`) at fault.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let all = self.all();
        for (i, (name, f, dlc)) in all.iter().enumerate() {
            let key = |k: &str| format!("can.frames.{name}.{k}");
            if f.id > 0x7FF {
                return Err((
                    key("id"),
                    format!("{:#x} is not an 11-bit identifier", f.id),
                ));
            }
            if let Some((other, _, _)) = all[..i].iter().find(|(_, g, _)| g.id == f.id) {
                return Err((
                    key("id"),
                    format!("{:#x} is already used by can.frames.{other}", f.id),
                ));
            }
            if f.dlc != *dlc {
                return Err((
                    key("dlc"),
                    format!("{} but this frame's layout has {dlc} bytes", f.dlc),
                ));
            }
            if !(f.scale.is_finite() && f.scale > 0.0) {
                return Err((key("scale"), format!("{} must be positive", f.scale)));
            }
            if f.range.is_nan() || f.range <= 0.0 {
                return Err((key("range"), format!("{} must be positive", f.range)));
            }
            if !(f.rate_hz.is_finite() && f.rate_hz >= 0.0) {
                return Err((
                    key("rate_hz"),
                    format!("{} must not be negative", f.rate_hz),
                ));
            }
            if *dlc == 2 || *name == "motor_left" || *name == "motor_right" {
                let max = f64::from(i16::MAX) * f.scale;
                if f.range > max {
                    return Err((
                        key("range"),
                        format!("{} exceeds what i16 x scale holds ({max})", f.range),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// A decoded frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Signal {
    Sync { tick: u32 },
    TorqueLeft { nm: f64 },
    TorqueRight { nm: f64 },
    EncoderLeft { counts: i32 },
    EncoderRight { counts: i32 },
    Incl1 { rad: f64 },
    Incl2 { rad: f64 },
    MotorLeft { nm: f64, tick: u16 },
    MotorRight { nm: f64, tick: u16 },
    Brake { engaged: bool, tick: u16 },
    MotorStatus { flags: u8, errors: u8, tick: u16 },
}

/// Why a frame was rejected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DecodeError {
    UnknownId { id: u32 },
    WrongDlc { id: u32, expected: u8, got: u8 },
    OutOfRange { id: u32, value: f64 },
}

/// Why a value could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EncodeError {
    NonFinite,
    OutOfRange { value: f64, range: f64 },
}

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnknownId { id } => write!(f, "unknown id {id:#x}"),
            Self::WrongDlc { id, expected, got } => {
                write!(f, "id {id:#x}: DLC {got}, expected {expected}")
            }
            Self::OutOfRange { id, value } => write!(f, "id {id:#x}: value {value} out of range"),
        }
    }
}

/// Rejected frames, counted by kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ErrorCounters {
    pub unknown_id: u64,
    pub wrong_dlc: u64,
    pub out_of_range: u64,
    /// Values that could not be encoded (not finite or beyond the range).
    pub unencodable: u64,
}

impl ErrorCounters {
    pub fn count(&mut self, e: &DecodeError) {
        match e {
            DecodeError::UnknownId { .. } => self.unknown_id += 1,
            DecodeError::WrongDlc { .. } => self.wrong_dlc += 1,
            DecodeError::OutOfRange { .. } => self.out_of_range += 1,
        }
    }
    pub fn total(&self) -> u64 {
        self.unknown_id + self.wrong_dlc + self.out_of_range + self.unencodable
    }
}

/// Encodes and decodes every frame of the table.
#[derive(Debug, Clone, Copy)]
pub struct Codec {
    t: FrameTable,
}

fn scaled_i16(value: f64, spec: &FrameSpec) -> Result<i16, EncodeError> {
    if !value.is_finite() {
        return Err(EncodeError::NonFinite);
    }
    if value.abs() > spec.range {
        return Err(EncodeError::OutOfRange {
            value,
            range: spec.range,
        });
    }
    let raw = (value / spec.scale).round();
    if raw < f64::from(i16::MIN) || raw > f64::from(i16::MAX) {
        return Err(EncodeError::OutOfRange {
            value,
            range: spec.range,
        });
    }
    Ok(raw as i16)
}

fn le_i16(d: &[u8]) -> i16 {
    i16::from_le_bytes([d[0], d[1]])
}
fn le_u16(d: &[u8]) -> u16 {
    u16::from_le_bytes([d[0], d[1]])
}
fn le_u32(d: &[u8]) -> u32 {
    u32::from_le_bytes([d[0], d[1], d[2], d[3]])
}

impl Codec {
    /// The table must have passed [`FrameTable::validate`].
    pub fn new(table: &FrameTable) -> Self {
        Self { t: *table }
    }

    pub fn table(&self) -> &FrameTable {
        &self.t
    }

    pub fn encode(&self, s: &Signal) -> Result<CanFrame, EncodeError> {
        let t = &self.t;
        let torque =
            |spec: &FrameSpec, nm: f64, tick: Option<u16>| -> Result<CanFrame, EncodeError> {
                let raw = scaled_i16(nm, spec)?.to_le_bytes();
                Ok(match tick {
                    Some(tick) => {
                        let k = tick.to_le_bytes();
                        CanFrame::new(spec.id, &[raw[0], raw[1], k[0], k[1]])
                    }
                    None => CanFrame::new(spec.id, &raw),
                })
            };
        let angle = |spec: &FrameSpec, rad: f64| -> Result<CanFrame, EncodeError> {
            Ok(CanFrame::new(
                spec.id,
                &scaled_i16(rad.to_degrees(), spec)?.to_le_bytes(),
            ))
        };
        match *s {
            Signal::Sync { tick } => Ok(CanFrame::new(t.sync.id, &tick.to_le_bytes())),
            Signal::TorqueLeft { nm } => torque(&t.torque_left, nm, None),
            Signal::TorqueRight { nm } => torque(&t.torque_right, nm, None),
            Signal::EncoderLeft { counts } => {
                Ok(CanFrame::new(t.encoder_left.id, &counts.to_le_bytes()))
            }
            Signal::EncoderRight { counts } => {
                Ok(CanFrame::new(t.encoder_right.id, &counts.to_le_bytes()))
            }
            Signal::Incl1 { rad } => angle(&t.incl1, rad),
            Signal::Incl2 { rad } => angle(&t.incl2, rad),
            Signal::MotorLeft { nm, tick } => torque(&t.motor_left, nm, Some(tick)),
            Signal::MotorRight { nm, tick } => torque(&t.motor_right, nm, Some(tick)),
            Signal::Brake { engaged, tick } => {
                let k = tick.to_le_bytes();
                Ok(CanFrame::new(t.brake.id, &[u8::from(engaged), k[0], k[1]]))
            }
            Signal::MotorStatus {
                flags,
                errors,
                tick,
            } => {
                let k = tick.to_le_bytes();
                Ok(CanFrame::new(
                    t.motor_status.id,
                    &[flags, errors, k[0], k[1]],
                ))
            }
        }
    }

    /// Decode one frame; anything that is not exactly a frame of the table is rejected.
    pub fn decode(&self, f: &CanFrame) -> Result<Signal, DecodeError> {
        let t = &self.t;
        let spec = t
            .all()
            .into_iter()
            .find(|(_, s, _)| s.id == f.id)
            .ok_or(DecodeError::UnknownId { id: f.id })?;
        let (name, spec, dlc) = spec;
        if f.dlc != dlc {
            return Err(DecodeError::WrongDlc {
                id: f.id,
                expected: dlc,
                got: f.dlc,
            });
        }
        let d = f.payload();
        let ranged = |value: f64| {
            if value.abs() > spec.range {
                Err(DecodeError::OutOfRange { id: f.id, value })
            } else {
                Ok(value)
            }
        };
        let scaled = |raw: i16| ranged(f64::from(raw) * spec.scale);
        Ok(match name {
            "sync" => Signal::Sync { tick: le_u32(d) },
            "torque_left" => Signal::TorqueLeft {
                nm: scaled(le_i16(d))?,
            },
            "torque_right" => Signal::TorqueRight {
                nm: scaled(le_i16(d))?,
            },
            "encoder_left" => Signal::EncoderLeft {
                counts: le_u32(d) as i32,
            },
            "encoder_right" => Signal::EncoderRight {
                counts: le_u32(d) as i32,
            },
            "incl1" => Signal::Incl1 {
                rad: scaled(le_i16(d))?.to_radians(),
            },
            "incl2" => Signal::Incl2 {
                rad: scaled(le_i16(d))?.to_radians(),
            },
            "motor_left" => Signal::MotorLeft {
                nm: scaled(le_i16(d))?,
                tick: le_u16(&d[2..]),
            },
            "motor_right" => Signal::MotorRight {
                nm: scaled(le_i16(d))?,
                tick: le_u16(&d[2..]),
            },
            "brake" => match d[0] {
                0 | 1 => Signal::Brake {
                    engaged: d[0] == 1,
                    tick: le_u16(&d[1..]),
                },
                other => {
                    return Err(DecodeError::OutOfRange {
                        id: f.id,
                        value: f64::from(other),
                    });
                }
            },
            _ => Signal::MotorStatus {
                flags: d[0],
                errors: d[1],
                tick: le_u16(&d[2..]),
            },
        })
    }
}

/// Moves frames to and from a bus; `recv_timeout` blocks (no polling) until a
/// frame arrives or the timeout passes.
pub trait Transport {
    fn send(&mut self, frame: &CanFrame) -> Result<(), TransportError>;
    /// Deliver what was sent: the end of a burst (a bus that batches
    /// wake-ups wakes the other side here).
    fn flush(&mut self) -> Result<(), TransportError> {
        Ok(())
    }
    /// Deliver what was sent without waking the other side, which takes it
    /// when the next burst wakes it (io's motor frames: the devices apply
    /// them at the next SYNC). A real bus cannot tell: a plain flush.
    fn flush_unannounced(&mut self) -> Result<(), TransportError> {
        self.flush()
    }
    fn recv_timeout(
        &mut self,
        timeout: std::time::Duration,
    ) -> Result<Option<CanFrame>, TransportError>;
    /// Whether a frame is waiting, if the transport can tell without a
    /// system call (shared memory); None: only `recv_timeout` can tell.
    fn ready(&mut self) -> Option<bool> {
        None
    }
    /// Whether the frame just received was the last of its sender's burst.
    /// Only a simulated bus can know; a real one never does (false), and the
    /// receiver waits for its deadline instead.
    fn burst_ended(&self) -> bool {
        false
    }
    /// Whether this transport marks the ends of bursts ([`Self::burst_ended`]).
    fn marks_bursts(&self) -> bool {
        false
    }
}

#[derive(Debug)]
pub struct TransportError(pub String);

impl std::fmt::Display for TransportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CAN transport: {}", self.0)
    }
}
impl std::error::Error for TransportError {}

#[cfg(test)]
mod tests;
