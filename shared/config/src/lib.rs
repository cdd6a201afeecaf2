//! Loading `config/chair.toml`, applying `key=value` overrides (from a
//! scenario's `[set]` table and from `--set` on the command line), and
//! validating the result. Every error names the file, the key and the value
//! at fault; nothing here panics on bad input.
//!
//! A scenario file is read here only as far as the chair's side needs it: its
//! `[set]` table of chair overrides, its duration, the rest untyped. The
//! simulated world types and checks it (`sim::load`).

mod overrides;
mod scenario_file;
mod settings;
pub mod validate;

pub use overrides::Override;
pub use scenario_file::{ScenarioFile, read_scenario, split_overrides, ticks_of_duration};
pub use settings::*;
pub use validate::validate_chair;

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot read {path}: it {reason}")]
    Read { path: PathBuf, reason: String },
    #[error("{path}: not valid TOML: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("{origin}: `{key}`: {message}")]
    Schema {
        origin: String,
        key: String,
        message: String,
    },
    #[error("cannot set `{key}`: {origin} has no such key{hint}")]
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
    pub fn invalid(key: &str, value: impl std::fmt::Display, reason: impl Into<String>) -> Self {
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

/// A configuration or scenario file's text (a regular file of at most
/// [`bounded::TEXT_MAX_BYTES`]).
pub fn read(path: &Path) -> Result<String, ConfigError> {
    bounded::read_text(path, bounded::TEXT_MAX_BYTES).map_err(|reason| ConfigError::Read {
        path: path.to_path_buf(),
        reason,
    })
}

pub fn parse_table(path: &Path, text: &str) -> Result<toml::Table, ConfigError> {
    text.parse::<toml::Table>()
        .map_err(|e| ConfigError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// Deserialise a table, reporting the path of the field at fault.
pub fn typed<T: serde::de::DeserializeOwned>(
    origin: &str,
    table: toml::Table,
) -> Result<T, ConfigError> {
    let value = toml::Value::Table(table);
    serde_path_to_error::deserialize(value).map_err(|e| {
        let key = e.path().to_string();
        let message = e.inner().to_string();
        // toml's own "in `KEY`" repeats the key this error names first.
        let message = match message.rsplit_once("\nin `") {
            Some((first, _)) => first.trim_end().to_string(),
            None => message,
        };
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
    chair_from_table(origin, parse_table(origin, text)?, overrides)
}

fn chair_from_table(
    origin: &Path,
    mut table: toml::Table,
    overrides: &[Override],
) -> Result<ChairConfig, ConfigError> {
    for o in overrides {
        o.apply(&mut table, &origin.display().to_string())?;
    }
    validate::finite_numbers(&table, "")?;
    let cfg: ChairConfig = typed(&origin.display().to_string(), table)?;
    validate_chair(&cfg)?;
    Ok(cfg)
}

/// The key of a chair.toml that is a change of another: `base = "../chair.toml"`.
pub const BASE_KEY: &str = "base";

/// Load `chair.toml` with overrides applied in order, and validate it.
///
/// A file with [`BASE_KEY`] is a change of the chair.toml it names (relative
/// to its own folder): every other key it holds is set in that file as an
/// override would be, so it can change only keys the base has (a typo is
/// refused, never added), and the base names no base of its own. The
/// package's configuration is such a file (`config/deploy/chair.toml`): what
/// the chair as installed changes, and nothing else, over the one chair.toml.
pub fn load_chair(path: &Path, overrides: &[Override]) -> Result<ChairConfig, ConfigError> {
    let mut table = parse_table(path, &read(path)?)?;
    let Some(base) = table.remove(BASE_KEY) else {
        return chair_from_table(path, table, overrides);
    };
    let bad = |reason: &str| ConfigError::Schema {
        origin: path.display().to_string(),
        key: BASE_KEY.into(),
        message: reason.into(),
    };
    let base = base
        .as_str()
        .ok_or_else(|| bad("expected the path of the chair.toml this file changes, as a string"))?;
    let base_path = path.parent().unwrap_or(Path::new(".")).join(base);
    let mut base_table = parse_table(&base_path, &read(&base_path)?)?;
    if base_table.contains_key(BASE_KEY) {
        return Err(bad(&format!(
            "{} names a base of its own; a change is made over one full chair.toml",
            base_path.display()
        )));
    }
    let origin = format!("{} (the base of {})", base_path.display(), path.display());
    for o in Override::from_table(&table, "") {
        o.apply(&mut base_table, &origin)?;
    }
    chair_from_table(path, base_table, overrides)
}

#[cfg(test)]
mod tests;
