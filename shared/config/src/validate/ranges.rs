//! The ranges of a configuration's numbers, as data (`ranges.toml`, beside
//! this file): `validate_chair` checks them in the file's order and `chair
//! check --ranges` prints them for docs/INPUTS.md (a test keeps the two
//! equal, another that every key names a number of the shipped
//! configuration). What a range cannot say (a transfer function's poles, a
//! name among others, a pair of sensors) is checked in `validate`.

use super::{R, non_negative, positive, within};
use crate::ConfigError;
use serde::Deserialize;
use std::sync::OnceLock;

/// One end of a range: a number, or another key's value times or over one.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Bound {
    Number(f64),
    /// `KEY`, `NUMBER * KEY` or `NUMBER / KEY`.
    Of(String),
}

/// One key's range: `above` exclusive, `min` and `max` inclusive.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Range {
    pub key: String,
    pub above: Option<Bound>,
    pub min: Option<Bound>,
    pub max: Option<Bound>,
}

/// The ranges of the whole configuration, of a setup, of an inclinometer.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ranges {
    pub chair: Vec<Range>,
    pub setup: Vec<Range>,
    pub inclinometer: Vec<Range>,
}

/// The shipped ranges (read once; the file is part of the build).
pub fn ranges() -> &'static Ranges {
    static RANGES: OnceLock<Ranges> = OnceLock::new();
    RANGES.get_or_init(|| {
        toml::from_str(include_str!("ranges.toml")).expect("ranges.toml is a table of ranges")
    })
}

/// The number at a dotted `key` of `t` (integers as numbers too).
fn number_at(t: &toml::Value, key: &str) -> Option<f64> {
    let v = key.split('.').try_fold(t, |v, part| v.get(part))?;
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

impl Bound {
    fn value(&self, whole: &toml::Value) -> Result<f64, String> {
        let text = match self {
            Self::Number(v) => return Ok(*v),
            Self::Of(text) => text.as_str(),
        };
        let at = |key: &str| {
            number_at(whole, key.trim()).ok_or_else(|| format!("a bound names {key:?}, no number"))
        };
        let factor = |n: &str| {
            n.trim()
                .parse::<f64>()
                .map_err(|e| format!("a bound's factor {n:?}: {e}"))
        };
        if let Some((n, key)) = text.split_once('*') {
            Ok(factor(n)? * at(key)?)
        } else if let Some((n, key)) = text.split_once('/') {
            Ok(factor(n)? / at(key)?)
        } else {
            at(text)
        }
    }

    fn text(&self) -> String {
        match self {
            Self::Number(v) => format!("{v}"),
            Self::Of(text) => text.clone(),
        }
    }
}

impl Range {
    /// The value of `key` (under `prefix`) in `t` within its range; `whole`
    /// is what bounds naming other keys read.
    fn check(&self, prefix: &str, t: &toml::Value, whole: &toml::Value) -> R {
        let key = if prefix.is_empty() {
            self.key.clone()
        } else {
            format!("{prefix}.{}", self.key)
        };
        // A range of a key the configuration lacks is this file's error.
        let broken = |why: String| ConfigError::invalid(&key, "(no value)", why);
        let v = number_at(t, &self.key).ok_or_else(|| broken("ranges.toml names it".into()))?;
        let end = |b: &Option<Bound>| b.as_ref().map(|b| b.value(whole)).transpose();
        let (above, min, max) = (
            end(&self.above).map_err(broken)?,
            end(&self.min).map_err(broken)?,
            end(&self.max).map_err(broken)?,
        );
        match (above, min, max) {
            (Some(a), _, max) => {
                if a == 0.0 {
                    positive(&key, v)?;
                } else if v <= a {
                    return Err(ConfigError::invalid(
                        &key,
                        v,
                        format!("must be greater than {a}"),
                    ));
                }
                max.map_or(Ok(()), |hi| within(&key, v, a, hi))
            }
            (None, Some(lo), Some(hi)) => within(&key, v, lo, hi),
            (None, Some(0.0), None) => non_negative(&key, v),
            (None, Some(lo), None) => within(&key, v, lo, f64::INFINITY),
            (None, None, Some(hi)) => within(&key, v, f64::NEG_INFINITY, hi),
            (None, None, None) => Ok(()),
        }
    }

    /// The range as the docs tell it.
    fn text(&self) -> String {
        let t = |b: &Option<Bound>| b.as_ref().map(Bound::text);
        match (t(&self.above), t(&self.min), t(&self.max)) {
            (Some(a), _, Some(hi)) => format!("({a}, {hi}]"),
            (Some(a), _, None) => format!("> {a}"),
            (None, Some(lo), Some(hi)) => format!("[{lo}, {hi}]"),
            (None, Some(lo), None) => format!(">= {lo}"),
            (None, None, Some(hi)) => format!("<= {hi}"),
            (None, None, None) => "any".into(),
        }
    }
}

/// Every range of `ranges` in `t` (a part of the configuration under
/// `prefix`, serialised), the first one broken refused.
pub fn check<T: serde::Serialize>(prefix: &str, ranges: &[Range], t: &T) -> R {
    let value = toml::Value::try_from(t).map_err(|e| {
        ConfigError::invalid(
            if prefix.is_empty() {
                "(the configuration)"
            } else {
                prefix
            },
            "(not serialisable)",
            e.to_string(),
        )
    })?;
    ranges
        .iter()
        .try_for_each(|r| r.check(prefix, &value, &value))
}

/// The ranges as a markdown table, for docs/INPUTS.md.
pub fn markdown() -> String {
    let r = ranges();
    let mut out = String::from("| key | range |\n|---|---|\n");
    let mut row = |key: String, text: String| out.push_str(&format!("| `{key}` | {text} |\n"));
    for x in &r.chair {
        row(x.key.clone(), x.text());
    }
    for x in &r.setup {
        row(format!("chair.setup.{}", x.key), x.text());
    }
    for x in &r.inclinometer {
        row(format!("sensors.incl1/incl2.{}", x.key), x.text());
    }
    out
}
