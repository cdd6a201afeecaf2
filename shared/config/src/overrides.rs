//! `key=value` overrides: dotted keys into the TOML tree, values written as TOML
//! (`100`, `"two-sensor"`, `[1, 2, 3]`) or as a bare word taken as a string.

use crate::ConfigError;

#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    pub key: String,
    pub value: toml::Value,
}

impl std::str::FromStr for Override {
    type Err = ConfigError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let bad = |reason: &str| ConfigError::BadOverride {
            text: text.to_string(),
            reason: reason.to_string(),
        };
        let (key, raw) = text
            .split_once('=')
            .ok_or_else(|| bad("expected key=value"))?;
        let key = key.trim();
        let raw = raw.trim();
        if key.is_empty() || key.split('.').any(|part| part.is_empty()) {
            return Err(bad("the key must be a dotted path such as control.k_p"));
        }
        if raw.is_empty() {
            return Err(bad("the value is empty"));
        }
        let value = match format!("v = {raw}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("v").ok_or_else(|| bad("no value"))?,
            // A bare word (`two-sensor`) is a string.
            Err(_) if !raw.contains(['"', '\'', '[', ']', '{', '}', '=']) => {
                toml::Value::String(raw.to_string())
            }
            Err(e) => return Err(bad(&format!("not a TOML value: {}", e.message()))),
        };
        Ok(Self {
            key: key.to_string(),
            value,
        })
    }
}

impl Override {
    /// Flatten a table (a scenario's `[set]`) into overrides with dotted keys.
    pub fn from_table(t: &toml::Table, prefix: &str) -> Vec<Self> {
        let mut out = Vec::new();
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(inner) => out.extend(Self::from_table(inner, &key)),
                other => out.push(Self {
                    key,
                    value: other.clone(),
                }),
            }
        }
        out
    }

    /// Replace an existing key's value; unknown keys are refused (a typo must not be ignored).
    pub fn apply(&self, root: &mut toml::Table, origin: &str) -> Result<(), ConfigError> {
        let parts: Vec<&str> = self.key.split('.').collect();
        let mut table = root;
        for (depth, part) in parts.iter().enumerate() {
            let here = parts[..=depth].join(".");
            let last = depth + 1 == parts.len();
            let known: Vec<String> = table.keys().cloned().collect();
            let Some(entry) = table.get_mut(*part) else {
                return Err(ConfigError::UnknownKey {
                    origin: origin.to_string(),
                    key: here,
                    hint: format!("; known keys here: {}", known.join(", ")),
                });
            };
            if last {
                if entry.is_table() {
                    return Err(ConfigError::BadOverride {
                        text: format!("{}={}", self.key, self.value),
                        reason: format!("`{here}` is a table; set one of its keys instead"),
                    });
                }
                *entry = self.value.clone();
                return Ok(());
            }
            match entry {
                toml::Value::Table(t) => table = t,
                _ => {
                    return Err(ConfigError::UnknownKey {
                        origin: origin.to_string(),
                        key: self.key.clone(),
                        hint: format!("; `{here}` is a value, not a table"),
                    });
                }
            }
        }
        Ok(())
    }
}
