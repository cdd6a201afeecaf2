//! What a run is judged by, apart from the simulated world that makes it
//! (`sim`): pure functions of its tick records and events.
//!
//! - [`metrics`]: a mode's evaluation (`summary.json`): the slope estimate,
//!   the identified parameters, the effort, hands-free drift, safety figures.
//! - [`invariants`]: what every run must hold, whatever faults it suffered.
//! - [`effort`]: a person's strokes: propulsion phases and per-stroke effort.
//! - [`trial`]: the virtual trial: a population's people, chairs and roads
//!   sampled, each run's figures and the spreads.

pub mod effort;
pub mod invariants;
pub mod metrics;
pub mod trial;
