//! `chair fault`: a fault injected into a running set (refused unless
//! `faults.enabled = true`).

use super::parse_override;
use anyhow::Result;
use chair_config::{ConfigDir, Override};

#[derive(clap::Args)]
pub struct Args {
    /// io, estimator, controller, logger, viewer (kill, stall); torque-left,
    /// torque-right, encoder-left, encoder-right, incl1, incl2, bus (the rest)
    pub target: String,
    /// kill, stall, can-drop, can-corrupt, can-delay, can-babble,
    /// sensor-stuck, sensor-bias, noise-burst, torque-stuck, incl-disconnect
    pub kind: String,
    /// How long it lasts (all kinds but kill)
    #[arg(long, default_value_t = 1.0)]
    pub duration_s: f64,
    /// Bias (deg or N m), noise (deg or N m), stuck torque (N m) or babbling frames per cycle
    #[arg(long, default_value_t = 0.0)]
    pub magnitude: f64,
    /// The running set's prefix (`chair` on the chair; `chair-run-PID-MODE` for `chair run`)
    #[arg(long, default_value = "chair")]
    pub prefix: String,
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
    pub set: Vec<Override>,
}

pub fn main(dir: &ConfigDir, a: Args) -> Result<()> {
    let cfg = chair_config::load_chair(&dir.chair_file(), &a.set)?;
    crate::fault_cmd::inject_fault(
        dir,
        &cfg,
        &a.prefix,
        &a.target,
        &a.kind,
        a.duration_s,
        a.magnitude,
    )
}
