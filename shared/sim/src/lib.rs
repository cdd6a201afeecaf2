//! The simulated world around the chair's own code (`onboard`): nothing
//! here runs on the chair; its evaluation is the `evaluation` crate's. Pure code: no I/O but loading
//! scenario files (`load`), no clocks, no allocation per step.
//!
//! - [`plant`]: eq. (2) of the paper with a yaw degree of freedom, the road, stiction, brake.
//! - [`sensors`]: torque sensors, encoders, inclinometer noise and quantisation.
//! - [`user`]: simulated push strokes or a recorded torque profile.
//! - [`devices`]: the CAN nodes of the simulated chair (the plant service's logic).
//! - [`faults`]: scheduled faults and what faulty sensors and CAN nodes do.
//! - [`scenario`], [`load`]: what a simulated drive is, read from `config/scenarios/`.
//! - [`run`], [`record`], [`events`]: the in-process simulation, what it
//!   records of each tick, and what happened around them.

pub mod calibration;
pub mod devices;
pub mod events;
pub mod faults;
pub mod load;
pub mod nodes;
pub mod plant;
pub mod prbs;
pub mod pushrim;
pub mod record;
pub mod replay;
pub mod run;
pub mod scenario;
pub mod sensors;
pub mod user;

#[cfg(test)]
mod bus_fault_tests;
#[cfg(test)]
mod estimation_tests;
/// The shipped chair for unit tests (here, and `evaluation`'s with the
/// `testutil` feature).
#[cfg(any(test, feature = "testutil"))]
pub mod testutil;

pub use devices::SimError;
pub use plant::RoadError;
pub use record::{CommandHasher, Missing, TickRecord};
pub use run::{SimRun, ticks_of};
