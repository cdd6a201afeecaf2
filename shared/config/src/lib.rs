//! Loading `config/chair.toml` and `config/scenarios/*.toml`, applying
//! `key=value` overrides (from a scenario's `[set]` table and from `--set` on
//! the command line), and validating the result. Every error names the file,
//! the key and the value at fault; nothing here panics on bad input.

mod overrides;
mod validate;

pub use overrides::Override;
pub use validate::{validate_chair, validate_scenario};

use model::params::ChairConfig;
use model::scenario::{Scenario, TorqueProfile, UserParams};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not valid TOML: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("{origin}: `{key}`: {message}")]
    Schema {
        origin: String,
        key: String,
        message: String,
    },
    #[error("unknown key `{key}` in {origin}{hint}")]
    UnknownKey {
        origin: String,
        key: String,
        hint: String,
    },
    #[error("bad override `{text}`: {reason}")]
    BadOverride { text: String, reason: String },
    #[error("`{key}` = {value}: {reason}")]
    Invalid {
        key: String,
        value: String,
        reason: String,
    },
    #[error("no scenario `{name}` (looked for {path}); available: {available}")]
    NoScenario {
        name: String,
        path: PathBuf,
        available: String,
    },
    #[error("{path}: torque profile: {reason}")]
    Profile { path: PathBuf, reason: String },
}

impl ConfigError {
    pub(crate) fn invalid(
        key: &str,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        Self::Invalid {
            key: key.to_string(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// The folder holding `chair.toml` and `scenarios/`.
#[derive(Debug, Clone)]
pub struct ConfigDir(pub PathBuf);

impl ConfigDir {
    pub fn chair_file(&self) -> PathBuf {
        self.0.join("chair.toml")
    }

    pub fn scenario_file(&self, name_or_path: &str) -> PathBuf {
        let p = Path::new(name_or_path);
        if p.extension().is_some_and(|e| e == "toml") || p.components().count() > 1 {
            p.to_path_buf()
        } else {
            self.0
                .join("scenarios")
                .join(format!("{name_or_path}.toml"))
        }
    }

    /// Names of the scenarios in `scenarios/`, sorted.
    pub fn scenario_names(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(self.0.join("scenarios"))
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| {
                let p = e.path();
                (p.extension()? == "toml").then(|| p.file_stem()?.to_str().map(str::to_string))?
            })
            .collect();
        names.sort();
        names
    }
}

fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn parse_table(path: &Path, text: &str) -> Result<toml::Table, ConfigError> {
    text.parse::<toml::Table>()
        .map_err(|e| ConfigError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// Deserialise a table, reporting the path of the field at fault.
fn typed<T: serde::de::DeserializeOwned>(
    origin: &str,
    table: toml::Table,
) -> Result<T, ConfigError> {
    let value = toml::Value::Table(table);
    serde_path_to_error::deserialize(value).map_err(|e| {
        let key = e.path().to_string();
        let message = e.inner().to_string();
        ConfigError::Schema {
            origin: origin.to_string(),
            key,
            message,
        }
    })
}

/// Parse and validate a chair configuration from text, with overrides applied in order.
pub fn chair_from_str(
    origin: &Path,
    text: &str,
    overrides: &[Override],
) -> Result<ChairConfig, ConfigError> {
    let mut table = parse_table(origin, text)?;
    for o in overrides {
        o.apply(&mut table, &origin.display().to_string())?;
    }
    validate::finite_numbers(&table, "")?;
    let cfg: ChairConfig = typed(&origin.display().to_string(), table)?;
    validate_chair(&cfg)?;
    Ok(cfg)
}

/// Load `chair.toml` with overrides applied in order, and validate it.
pub fn load_chair(path: &Path, overrides: &[Override]) -> Result<ChairConfig, ConfigError> {
    chair_from_str(path, &read(path)?, overrides)
}

/// A scenario with the chair overrides of its `[set]` table.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    pub scenario: Scenario,
    pub path: PathBuf,
    pub chair_overrides: Vec<Override>,
}

/// Load a scenario by name (from `scenarios/`) or by path.
pub fn load_scenario(dir: &ConfigDir, name_or_path: &str) -> Result<LoadedScenario, ConfigError> {
    let path = dir.scenario_file(name_or_path);
    if !path.exists() {
        return Err(ConfigError::NoScenario {
            name: name_or_path.to_string(),
            path,
            available: dir.scenario_names().join(", "),
        });
    }
    let mut table = parse_table(&path, &read(&path)?)?;
    let origin = path.display().to_string();
    let chair_overrides = match table.remove("set") {
        None => Vec::new(),
        Some(toml::Value::Table(t)) => Override::from_table(&t, ""),
        Some(other) => {
            return Err(ConfigError::Schema {
                origin,
                key: "set".into(),
                message: format!(
                    "expected a table of chair.toml keys, found {}",
                    other.type_str()
                ),
            });
        }
    };
    validate::finite_numbers(&table, "")?;
    let mut scenario: Scenario = typed(&origin, table)?;
    if let UserParams::Csv { path: csv, profile } = &mut scenario.user {
        let csv_path = path.parent().unwrap_or(Path::new(".")).join(&*csv);
        *profile = load_profile(&csv_path)?;
    }
    validate_scenario(&scenario)?;
    Ok(LoadedScenario {
        scenario,
        path,
        chair_overrides,
    })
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

#[cfg(test)]
mod tests;

/// A run's whole configuration: the chair (with the scenario's `[set]` and the
/// command line's overrides applied, in that order) and the scenario.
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
    let loaded = load_scenario(dir, scenario)?;
    let (scenario_overrides, chair_overrides): (Vec<&Override>, Vec<&Override>) = overrides
        .iter()
        .partition(|o| o.key.starts_with("scenario."));
    let mut scenario = loaded.scenario;
    if !scenario_overrides.is_empty() {
        let origin = loaded.path.display().to_string();
        let mut table = toml::Table::try_from(&scenario).map_err(|e| ConfigError::Schema {
            origin: origin.clone(),
            key: String::new(),
            message: e.to_string(),
        })?;
        for o in scenario_overrides {
            let inner = Override {
                key: o.key["scenario.".len()..].to_string(),
                value: o.value.clone(),
            };
            inner.apply(&mut table, &origin)?;
        }
        validate::finite_numbers(&table, "scenario")?;
        let profile = match &scenario.user {
            UserParams::Csv { profile, .. } => Some(profile.clone()),
            _ => None,
        };
        scenario = typed(&origin, table)?;
        if let (UserParams::Csv { profile: p, .. }, Some(loaded)) = (&mut scenario.user, profile) {
            *p = loaded;
        }
        validate_scenario(&scenario)?;
    }
    let all: Vec<Override> = loaded
        .chair_overrides
        .into_iter()
        .chain(chair_overrides.into_iter().cloned())
        .collect();
    let chair = load_chair(&dir.chair_file(), &all)?;
    Ok(RunConfig {
        chair,
        scenario,
        scenario_path: loaded.path,
    })
}
