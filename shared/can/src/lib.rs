//! The chair's CAN protocol on CANopen: the cyclic frames follow from the
//! devices' descriptions (`config/canopen/`, `canopen::bus`): a SYNC with
//! its counter, each device's synchronous PDOs as their EDS maps them, the
//! TIME object after a gap; one strict codec over them, and the assembly
//! of a cycle's frames into a [`SensorSample`] (io's side) and of command
//! PDOs into a drive input (the devices' side). Pure: no sockets here except
//! the optional `socketcan` transport; the simulated bus over iceoryx2 lives
//! in `shared/bus`.
//!
//! | frame | from | carries |
//! |---|---|---|
//! | SYNC 0x080 | io | counter 1..=240 (tick mod 240 + 1) |
//! | TIME 0x100 | io, before a SYNC after a gap | the tick's time since the run's start (ms, days) |
//! | torque sensor TPDO 1 | CiA 404 | AI input PV 0x7130 sub 1, 10^-d N m |
//! | drive TPDO 1 | CiA 402 | statusword 0x6041, torque actual 0x6077 (per mille of 0x6076), position actual 0x6064 (encoder counts) |
//! | drive TPDO 2 | CiA 402, every 10th SYNC | velocity actual 0x606C (counts/s) |
//! | inclinometer TPDO 1 | CiA 410 | slope long16 0x6010 at resolution 0x6000 (0.001 deg) |
//! | drive RPDO 1 | io | controlword 0x6040, target torque 0x6071 (per mille) |
//! | brake RPDO 1 | io | CiA 401 output 0x6200 sub 1: bit 0 releases |

#[cfg(feature = "socketcan")]
pub mod socket;

mod assemble;
pub use assemble::{
    CommandAssembler, DriveCommand, DriveStatus, Gateway, SensorAssembler, command_frames,
    fallback_command_frames, safe_command_frames, sensor_frames,
};

mod codec;
pub mod error_frame;
pub mod monitor;
pub use monitor::{BusEvent, BusMonitor};
mod shipped;
pub use codec::{
    Codec, DecodeError, EncodeError, ErrorCounters, SYNC_COB_ID, Signal, TIME_COB_ID, is_service,
    sync_counter,
};
pub use shipped::shipped_bus;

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
    /// The bus description io boots (relative to the configuration folder):
    /// its devices, their EDS files beside it.
    #[serde(default = "default_bus")]
    pub bus: String,
    /// Largest rim torque accepted (N m); a reading beyond is rejected.
    pub torque_range_nm: f64,
    /// Largest slope accepted from an inclinometer (degrees).
    pub incl_range_deg: f64,
}

fn half() -> f64 {
    0.5
}

fn default_bus() -> String {
    "canopen/bus.toml".into()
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
