//! The chair's CAN protocol on CANopen: the cyclic frames follow from the
//! devices' descriptions (`config/canopen/`, `canopen::bus`): a SYNC with
//! its counter, each device's synchronous PDOs as their EDS maps them, the
//! TIME object after a gap; one strict codec over them, and the assembly
//! of a cycle's frames into a [`SensorSample`] (io's side) and of command
//! PDOs into a drive input (the devices' side). Pure: no sockets here except
//! the optional `socketcan` transport; the simulated bus over iceoryx2 lives
//! in `shared/ipc`.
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

mod params;
mod transport;
pub use params::{CanParams, TransportKind};
pub use transport::{Transport, TransportError};

#[cfg(test)]
mod tests;
