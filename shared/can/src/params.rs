//! `[can]` of chair.toml: which transport, which interface, what io waits
//! for and accepts.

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
