//! What runs on the chair, as pure code: no I/O, no clocks, no allocation per
//! control step. The estimator and controller services are thin loops around
//! it; the simulated world (`sim`) drives the very same code.
//!
//! - [`lti`]: continuous transfer functions, Tustin and exact discretisation.
//! - [`estimator`]: slope by eq. (5) / eqs. (5)+(6) / raw / Kalman; speed; redundancy.
//! - [`control`]: level-ground reference, eqs. (7)-(8), baselines, safety layer.
//! - [`dynamics`]: eq. (2)'s forward step with stiction (reference and plant share it).
//! - [`params`]: the parameters of every block, as read from `chair.toml`.
//! - [`time`]: the clock the cycle rules read (faked in tests).

pub mod control;
pub mod dynamics;
pub mod estimator;
pub mod lti;
pub mod params;
pub mod time;

#[cfg(test)]
pub(crate) mod testutil;
