//! A scenario file as the chair's side reads it: the chair overrides of its
//! `[set]` table, its duration, and the rest as an untyped table for the
//! simulated world to type (`sim::load`).

use crate::{
    ChairConfig, ConfigDir, ConfigError, Override, load_chair, parse_table, read, validate,
};
use std::path::PathBuf;

#[derive(Debug, Clone)]
pub struct ScenarioFile {
    pub path: PathBuf,
    /// Everything but `[set]`, untyped.
    pub table: toml::Table,
    /// The `[set]` table as overrides of chair.toml, in file order.
    pub chair_overrides: Vec<Override>,
}

/// Read a scenario by name (from `scenarios/`) or by path.
pub fn read_scenario(dir: &ConfigDir, name_or_path: &str) -> Result<ScenarioFile, ConfigError> {
    let path = dir.scenario_file(name_or_path);
    if !path.exists() {
        return Err(ConfigError::NoScenario {
            name: name_or_path.to_string(),
            path,
            available: dir.scenario_names().join(", "),
        });
    }
    let mut table = parse_table(&path, &read(&path)?)?;
    let chair_overrides = match table.remove("set") {
        None => Vec::new(),
        Some(toml::Value::Table(t)) => Override::from_table(&t, ""),
        Some(other) => {
            return Err(ConfigError::Schema {
                origin: path.display().to_string(),
                key: "set".into(),
                message: format!(
                    "expected a table of chair.toml keys, found {}",
                    other.type_str()
                ),
            });
        }
    };
    validate::finite_numbers(&table, "")?;
    Ok(ScenarioFile {
        path,
        table,
        chair_overrides,
    })
}

/// Overrides whose key starts with `scenario.` change the scenario
/// (`scenario.seed=7`); all others change chair.toml. The first are returned
/// with the prefix removed.
pub fn split_overrides(overrides: &[Override]) -> (Vec<Override>, Vec<Override>) {
    let mut scenario = Vec::new();
    let mut chair = Vec::new();
    for o in overrides {
        match o.key.strip_prefix("scenario.") {
            Some(inner) => scenario.push(Override {
                key: inner.to_string(),
                value: o.value.clone(),
            }),
            None => chair.push(o.clone()),
        }
    }
    (scenario, chair)
}

/// Ticks of a run of `duration_s` at `rate_hz` (the one rule for every process).
pub fn ticks_of_duration(duration_s: f64, rate_hz: f64) -> u64 {
    (duration_s * rate_hz).round().max(0.0) as u64
}

impl ScenarioFile {
    /// chair.toml of `dir` with this scenario's `[set]`, then the chair
    /// overrides among `overrides` (the `scenario.*` ones are the scenario's).
    pub fn chair(
        &self,
        dir: &ConfigDir,
        overrides: &[Override],
    ) -> Result<ChairConfig, ConfigError> {
        let (_, chair_overrides) = split_overrides(overrides);
        let all: Vec<Override> = self
            .chair_overrides
            .iter()
            .cloned()
            .chain(chair_overrides)
            .collect();
        load_chair(&dir.chair_file(), &all)
    }

    /// The scenario's `duration_s`, with `scenario.duration_s` of `overrides` applied.
    pub fn duration_s(&self, overrides: &[Override]) -> Result<f64, ConfigError> {
        let (scenario, _) = split_overrides(overrides);
        let key = "duration_s";
        let value = scenario
            .iter()
            .rev()
            .find(|o| o.key == key)
            .map(|o| &o.value)
            .or_else(|| self.table.get(key));
        match value {
            Some(toml::Value::Float(v)) => Ok(*v),
            Some(toml::Value::Integer(v)) => Ok(*v as f64),
            _ => Err(ConfigError::Schema {
                origin: self.path.display().to_string(),
                key: key.into(),
                message: "a scenario needs a number of seconds".into(),
            }),
        }
    }
}
