//! What the codec rejects and refuses, and the counters of it.

use serde::{Deserialize, Serialize};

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
    /// A service frame is the CANopen stack's, not the codec's.
    NotCyclic,
    NonFinite,
    OutOfRange {
        value: f64,
        range: f64,
    },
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
    /// io's CAN controller went bus-off / error passive (socketcan's error
    /// frames; not rejected frames, so not in [`Self::total`]).
    #[serde(default)]
    pub bus_off: u64,
    #[serde(default)]
    pub error_passive: u64,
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
