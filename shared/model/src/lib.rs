//! The chair's physics and algorithms as pure code: no I/O, no clocks, no
//! allocation per control step. Every service runs this code unchanged.
//!
//! - [`plant`]: eq. (2) of the paper with a yaw degree of freedom, the road, stiction, brake.
//! - [`lti`]: continuous transfer functions, Tustin and exact discretisation.
//! - [`sensors`]: torque sensors, encoders, inclinometer noise and quantisation.
//! - [`estimator`]: slope by eq. (5) / eqs. (5)+(6) / raw / Kalman; speed; redundancy.
//! - [`control`]: level-ground reference, eqs. (7)-(8), baselines, safety layer.
//! - [`faults`]: scheduled faults and what faulty sensors and CAN nodes do.
//! - [`user`]: simulated push strokes or a recorded torque profile.
//! - [`sim`], [`metrics`]: the in-process simulation and its evaluation.
//! - [`invariants`]: what every run must hold, whatever faults it suffered.

pub mod control;
pub mod devices;
pub mod effort;
pub mod estimator;
pub mod faults;
pub mod invariants;
pub mod lti;
pub mod metrics;
pub mod params;
pub mod plant;
pub mod prbs;
pub mod scenario;
pub mod sensors;
pub mod sim;
pub mod user;

#[cfg(test)]
pub(crate) mod testutil;

pub use plant::RoadError;
