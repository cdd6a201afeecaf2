//! A CiA 301 master subset, sans-I/O (issue 26): what io needs to boot and
//! watch the chair's CANopen devices, each piece a value that takes frames
//! and time in and gives frames and events out, testable frame by frame
//! without a socket (python-canopen's and CANopenNode's shape).
//!
//! - [`nmt`]: the network management commands (start, stop, pre-operational,
//!   reset node, reset communication) and the node states heartbeats report.
//! - [`heartbeat`]: a heartbeat consumer per node: boot-up, state, timeout.
//! - [`sdo`]: an expedited SDO client: upload and download of up to 4 bytes,
//!   the server's aborts and a timeout of its own.
//! - [`emcy`]: emergency messages: error code, error register, vendor bytes.
//! - [`cia402`]: a drive's state machine: the statusword read, the
//!   controlword that enables it, quick-stops it or resets its fault.
//! - [`eds`]: the device description (EDS/DCF, CiA 306) a vendor ships: the
//!   identity, the objects, their types, and the PDO mappings.
//!
//! Why not a crate: `canopen-rs` 0.6 (the one Rust CANopen stack on
//! crates.io with a master side) is one author's, marked early development,
//! and leaves SDO and heartbeat timeouts to the caller; the subset here is
//! small, and every frame of it is tested (docs/CANOPEN.md).

pub mod bus;
pub mod cia402;
pub mod eds;
pub mod emcy;
pub mod heartbeat;
pub mod master;
pub mod nmt;
pub mod pdo;
pub mod sdo;
pub mod slave;

pub use msgs::CanFrame;

mod id;
pub use id::{NodeId, cob};
