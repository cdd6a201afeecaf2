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
    if let UserParams::Csv { path: csv, profile } = &mut scenario.user {
        let csv_path = file.path.parent().unwrap_or(Path::new(".")).join(&*csv);
        *profile = load_profile(&csv_path)?;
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
        let profile = match &scenario.user {
            UserParams::Csv { profile, .. } => Some(profile.clone()),
            _ => None,
        };
        scenario = typed(&origin, table)?;
        if let (UserParams::Csv { profile: p, .. }, Some(loaded)) = (&mut scenario.user, profile) {
            *p = loaded;
        }
    }
    validate_scenario(&scenario)?;
    Ok(scenario)
}

/// Read a push-rim torque profile: header row, then `time_s,left_nm,right_nm`.
pub fn load_profile(path: &Path) -> Result<TorqueProfile, ConfigError> {
    let bad = |reason: String| ConfigError::Profile {
        path: path.to_path_buf(),
        reason,
    };
    let mut reader = csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
    let mut p = TorqueProfile::default();
    for (i, row) in reader.deserialize::<(f64, f64, f64)>().enumerate() {
        let (t, l, r) = row.map_err(|e| bad(format!("row {}: {e}", i + 2)))?;
        if ![t, l, r].iter().all(|v| v.is_finite()) {
            return Err(bad(format!("row {}: values must be finite", i + 2)));
        }
        if p.time_s.last().is_some_and(|last| t <= *last) {
            return Err(bad(format!("row {}: time must increase", i + 2)));
        }
        p.time_s.push(t);
        p.left_nm.push(l);
        p.right_nm.push(r);
    }
    if p.time_s.is_empty() {
        return Err(bad("no rows".into()));
    }
    Ok(p)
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
    Ok(RunConfig {
        chair,
        scenario,
        scenario_path: file.path,
    })
}

#[cfg(test)]
mod tests;
