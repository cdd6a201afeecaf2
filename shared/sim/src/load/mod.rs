//! Scenario files typed and checked, and a run's whole configuration: the
//! chair (chair.toml with the scenario's `[set]` and the command line's
//! overrides, in that order) and the scenario (with the `scenario.*`
//! overrides). Every error names the file, the key and the value at fault.

mod validate;

pub use validate::validate_scenario;

use crate::scenario::{Scenario, TorqueProfile, UserParams};
use chair_config::{
    ChairConfig, ConfigDir, ConfigError, Override, ScenarioFile, read_scenario, split_overrides,
    typed,
};
use std::path::{Path, PathBuf};

/// A scenario with the chair overrides of its `[set]` table.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    pub scenario: Scenario,
    pub path: PathBuf,
    pub chair_overrides: Vec<Override>,
}

/// Load a scenario by name (from `scenarios/`) or by path.
pub fn load_scenario(dir: &ConfigDir, name_or_path: &str) -> Result<LoadedScenario, ConfigError> {
    let file = read_scenario(dir, name_or_path)?;
    let scenario = scenario_of(&file, &[])?;
    Ok(LoadedScenario {
        scenario,
        path: file.path,
        chair_overrides: file.chair_overrides,
    })
}

/// Type and check a scenario file, with `overrides` (keys without the
/// `scenario.` prefix) applied to it. Keys the file leaves to their defaults
/// can be overridden too: they are applied to the typed scenario.
pub fn scenario_of(file: &ScenarioFile, overrides: &[Override]) -> Result<Scenario, ConfigError> {
    let origin = file.path.display().to_string();
    let mut scenario: Scenario = typed(&origin, file.table.clone())?;
    let base = file.path.parent().unwrap_or(Path::new("."));
    if let Some(loaded) = load_recorded(base, &scenario.user)? {
        scenario.user.set_profile(loaded);
    }
    if !overrides.is_empty() {
        let mut table = toml::Table::try_from(&scenario).map_err(|e| ConfigError::Schema {
            origin: origin.clone(),
            key: String::new(),
            message: e.to_string(),
        })?;
        for o in overrides {
            o.apply(&mut table, &origin)?;
        }
        chair_config::validate::finite_numbers(&table, "scenario")?;
        let before = scenario.user.clone();
        scenario = typed(&origin, table)?;
        // Loaded once; loaded again only if an override chose another file or start.
        match (before.recorded(), scenario.user.recorded()) {
            (Some(a), Some(b)) if a.0 == b.0 && before == scenario.user => {
                let kept = a.1.clone();
                scenario.user.set_profile(kept);
            }
            _ => {
                if let Some(loaded) = load_recorded(base, &scenario.user)? {
                    scenario.user.set_profile(loaded);
                }
            }
        }
    }
    validate_scenario(&scenario)?;
    Ok(scenario)
}

/// The torque profile a recorded user pushes with, read from its file
/// (relative to `base`, the scenario's folder): a `csv` profile, or a
/// SmartWheel recording's Mz on both hands from `from_s` on.
fn load_recorded(base: &Path, user: &UserParams) -> Result<Option<TorqueProfile>, ConfigError> {
    Ok(match user {
        UserParams::Csv { path, .. } => Some(load_profile(&base.join(path))?),
        UserParams::Smartwheel { path, from_s, .. } => {
            let file = base.join(path);
            let bad = |reason: String| ConfigError::Profile {
                path: file.clone(),
                reason,
            };
            let text = bounded::read_text(&file, bounded::TEXT_MAX_BYTES).map_err(&bad)?;
            let rec = crate::pushrim::Recording::parse_smartwheel(&text).map_err(bad)?;
            if !(from_s.is_finite() && *from_s >= 0.0 && *from_s < rec.duration_s()) {
                return Err(bad(format!(
                    "from_s = {from_s} is not within the recording's {:.1} s",
                    rec.duration_s()
                )));
            }
            Some(rec.both_hands(*from_s))
        }
        _ => None,
    })
}

/// Read a push-rim torque profile: header row, then `time_s,left_nm,right_nm`.
pub fn load_profile(path: &Path) -> Result<TorqueProfile, ConfigError> {
    let bad = |reason: String| ConfigError::Profile {
        path: path.to_path_buf(),
        reason,
    };
    let bytes = bounded::read(path, bounded::TEXT_MAX_BYTES).map_err(&bad)?;
    parse_profile(&bytes).map_err(bad)
}

/// A torque profile's CSV (see [`load_profile`]); an error names the row.
pub fn parse_profile(bytes: &[u8]) -> Result<TorqueProfile, String> {
    let mut reader = csv::Reader::from_reader(bytes);
    let mut p = TorqueProfile::default();
    for (i, row) in reader.deserialize::<(f64, f64, f64)>().enumerate() {
        let (t, l, r) = row.map_err(|e| format!("row {}: {e}", i + 2))?;
        if ![t, l, r].iter().all(|v| v.is_finite()) {
            return Err(format!("row {}: values must be finite", i + 2));
        }
        if p.time_s.last().is_some_and(|last| t <= *last) {
            return Err(format!("row {}: time must increase", i + 2));
        }
        p.time_s.push(t);
        p.left_nm.push(l);
        p.right_nm.push(r);
    }
    if p.time_s.is_empty() {
        return Err("no rows".into());
    }
    Ok(p)
}

/// The most ticks a run may have: every tick of every mode is held in
/// memory (about 0.5 KB each), so 20 minutes at 1 kHz is about 0.6 GB a
/// mode. `duration_s = 86400` was accepted and ran out of memory.
pub const MAX_TICKS: u64 = 1_200_000;

/// A run no longer than [`MAX_TICKS`].
pub fn held_in_memory(chair: &ChairConfig, scenario: &Scenario) -> Result<(), ConfigError> {
    let ticks = crate::run::ticks_of(chair, scenario);
    if ticks > MAX_TICKS {
        return Err(ConfigError::invalid(
            "duration_s",
            scenario.duration_s,
            format!(
                "is {ticks} ticks at rate_hz = {}; a run holds its ticks in memory and has at most {MAX_TICKS} ({} s at this rate)",
                chair.rate_hz,
                MAX_TICKS as f64 / chair.rate_hz
            ),
        ));
    }
    Ok(())
}

/// A run's whole configuration.
#[derive(Debug, Clone)]
pub struct RunConfig {
    pub chair: ChairConfig,
    pub scenario: Scenario,
    pub scenario_path: PathBuf,
}

/// Load chair and scenario. Overrides whose key starts with `scenario.` change
/// the scenario (`scenario.seed=7`); all others change `chair.toml`.
pub fn load_run(
    dir: &ConfigDir,
    scenario: &str,
    overrides: &[Override],
) -> Result<RunConfig, ConfigError> {
    let file = read_scenario(dir, scenario)?;
    let (scenario_overrides, _) = split_overrides(overrides);
    let scenario = scenario_of(&file, &scenario_overrides)?;
    let chair = file.chair(dir, overrides)?;
    if let Some(t) = &scenario.tip {
        chair_config::validate::tip_setup("tip", &t.real(&chair.chair.setup))?;
    }
    held_in_memory(&chair, &scenario)?;
    Ok(RunConfig {
        chair,
        scenario,
        scenario_path: file.path,
    })
}

#[cfg(test)]
mod tests;
