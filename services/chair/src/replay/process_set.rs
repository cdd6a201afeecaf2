//! `chair replay --process-set`: the recorded drive through the real
//! estimator and controller services over iceoryx2, in lockstep, with the
//! logger: io publishes the drive log's samples (`chair-io --replay`), no
//! plant runs. The controller then pairs every command with its own tick's
//! estimate, as lockstep does; a real-time drive whose controller reused
//! older estimates is replayed bit for bit only in one process.

use crate::process_set::{RunOptions, prepare, run_mode};
use anyhow::{Result, bail};
use chair_config::{ChairConfig, ConfigDir};
use sim::record::TickRecord;
use sim::replay::RecordedTick;
use sim::scenario::Scenario;
use std::path::Path;

pub fn replay(
    dir: &ConfigDir,
    cfg: &ChairConfig,
    recorded: &[RecordedTick],
    scenario: Scenario,
    drive_log: &Path,
    out: &Path,
) -> Result<Vec<TickRecord>> {
    let ticks: Vec<u64> = recorded
        .iter()
        .filter(|r| r.sensors.is_some())
        .map(|r| r.tick)
        .collect();
    let contiguous = ticks.iter().enumerate().all(|(i, t)| *t == i as u64);
    if !contiguous {
        bail!(
            "--process-set replays a drive whose ticks run from 0 without a gap; this one has {} sensor ticks from {} to {}: replay it in one process (without --process-set)",
            ticks.len(),
            ticks.first().copied().unwrap_or(0),
            ticks.last().copied().unwrap_or(0)
        );
    }
    let mut scenario = scenario;
    // The recorded faults are in the recorded samples; none is injected again.
    scenario.faults.clear();
    scenario.modes = vec![cfg.control.mode];
    scenario.duration_s = ticks.len() as f64 / cfg.rate_hz;
    let rc = sim::load::RunConfig {
        chair: cfg.clone(),
        scenario,
        scenario_path: out.join("config/scenario.toml"),
    };
    let stop = prepare(dir)?;
    let opts = RunOptions {
        config_dir: &dir.0,
        realtime: false,
        record: true,
        view: false,
        out,
        stop,
        cycle_logs: false,
        replay: Some(drive_log),
        services_log: true,
        external_devices: false,
    };
    let o = run_mode(&rc, cfg.control.mode, &opts)?;
    Ok(o.run.records)
}
