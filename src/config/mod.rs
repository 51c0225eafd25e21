//! Serde schemas for the two input files (training configs and scenarios) and
//! the shared helpers that turn bad values into [`Error::Invalid`] messages.

pub mod scenario;
pub mod train;

use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::Path;

/// Why `path`, named as an input file, cannot be read as one: for the end
/// of a message "an existing file, `path` …".
pub fn why_not_a_file(path: &Path) -> &'static str {
    if path.is_dir() {
        "is a directory"
    } else {
        "was not found"
    }
}

/// Parse a TOML file into `T`. Syntax errors, unknown fields and wrong types
/// come back as [`Error::Parse`] with toml's message (field and line); so do
/// lists with more values than a fixed-size field holds (see [`from_table`]).
pub fn load_toml<T: DeserializeOwned + Serialize>(path: &Path) -> Result<T> {
    let text = crate::io::read_to_string(path)?;
    from_table(parse_toml(&text, path)?, path)
}

/// The longest source line a TOML syntax error quotes: toml echoes the
/// whole line (200 KB for one 100000-deep array).
const MAX_QUOTED_LINE: usize = 160;

/// Parse TOML text (of `path`) into a table; a syntax error is
/// [`Error::Parse`] with toml's message (line, column, what it expected),
/// every quoted line cut to `MAX_QUOTED_LINE` (160) characters.
pub fn parse_toml(text: &str, path: &Path) -> Result<toml::Table> {
    toml::from_str(text).map_err(|e| Error::Parse {
        path: path.to_path_buf(),
        message: shorten_lines(e.to_string().trim_end(), MAX_QUOTED_LINE),
    })
}

/// `message` with every line longer than `max` characters cut to `max`
/// and marked with an ellipsis.
fn shorten_lines(message: &str, max: usize) -> String {
    let lines: Vec<String> = message
        .lines()
        .map(|line| match line.char_indices().nth(max) {
            Some((cut, _)) => format!("{} …", &line[..cut]),
            None => line.to_string(),
        })
        .collect();
    lines.join("\n")
}

/// Deserialize `T` from a parsed TOML table. serde fills a fixed-size array
/// (`[f64; 2]`) from the first values of a longer list and drops the rest
/// without a word, so the result is serialised back and every list compared
/// with the input's: one that lost values is refused, naming its field.
pub fn from_table<T: DeserializeOwned + Serialize>(table: toml::Table, path: &Path) -> Result<T> {
    let raw = toml::Value::Table(table.clone());
    let value: T = table
        .try_into()
        .map_err(|e: toml::de::Error| Error::Parse {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
    if let Ok(kept) = toml::Value::try_from(&value) {
        if let Some((field, given, held)) = dropped_values(&raw, &kept, String::new()) {
            return Err(Error::invalid(
                path,
                field,
                format!("{held} values, found {given}"),
            ));
        }
    }
    Ok(value)
}

/// The first list of `raw` (by dotted path) that is longer in `raw` than in
/// `kept`: (field, values given, values kept).
fn dropped_values(
    raw: &toml::Value,
    kept: &toml::Value,
    field: String,
) -> Option<(String, usize, usize)> {
    let join = |key: &str| {
        if field.is_empty() {
            key.to_string()
        } else {
            format!("{field}.{key}")
        }
    };
    match (raw, kept) {
        (toml::Value::Table(r), toml::Value::Table(k)) => r
            .iter()
            .find_map(|(key, rv)| k.get(key).and_then(|kv| dropped_values(rv, kv, join(key)))),
        (toml::Value::Array(r), toml::Value::Array(k)) => {
            if r.len() > k.len() {
                return Some((field, r.len(), k.len()));
            }
            r.iter()
                .zip(k)
                .enumerate()
                .find_map(|(i, (rv, kv))| dropped_values(rv, kv, format!("{field}[{i}]")))
        }
        _ => None,
    }
}

/// Collects range checks for one file so each failure names its field.
pub struct Validator<'a> {
    path: &'a Path,
}

impl<'a> Validator<'a> {
    /// Checks for values read from `path`.
    pub fn new(path: &'a Path) -> Self {
        Self { path }
    }

    /// An [`Error::Invalid`] for `field`.
    pub fn fail(&self, field: &str, expected: impl Into<String>) -> Error {
        Error::invalid(self.path, field, expected)
    }

    /// `value` must be finite.
    pub fn finite(&self, field: &str, value: f64) -> Result<f64> {
        if value.is_finite() {
            Ok(value)
        } else {
            Err(self.fail(field, format!("a finite number, found {value:?}")))
        }
    }

    /// `value` must be finite and > 0.
    pub fn positive(&self, field: &str, value: f64) -> Result<f64> {
        if value.is_finite() && value > 0.0 {
            Ok(value)
        } else {
            Err(self.fail(field, format!("a finite number > 0, found {value:?}")))
        }
    }

    /// `value` must be finite and >= 0.
    pub fn non_negative(&self, field: &str, value: f64) -> Result<f64> {
        if value.is_finite() && value >= 0.0 {
            Ok(value)
        } else {
            Err(self.fail(field, format!("a finite number >= 0, found {value:?}")))
        }
    }

    /// Check a safety layer's `value` of `field` against `control_rate_hz`
    /// where the layer acts, or where the value is not its `default` (the user
    /// wrote it). A default of a layer that does not act is never used, and
    /// refusing it refused valid scenarios (`control_rate_hz = 8` without robot
    /// collisions failed on `separation.rate_hz`). A default that does not fit
    /// is named as the default, with the value that would.
    pub fn fit_control_rate(
        &self,
        field: &str,
        fit: RateFit,
        layer_active: bool,
        (value, default): (f64, f64),
        control_rate_hz: f64,
    ) -> Result<()> {
        if !layer_active && value == default {
            return Ok(());
        }
        let (fits, expected, fitting) = match fit {
            RateFit::AtLeastOnePeriod => (
                value * control_rate_hz >= 1.0,
                format!(
                    "at least one control period (1 / control_rate_hz = {:.3} s)",
                    1.0 / control_rate_hz
                ),
                1.0 / control_rate_hz,
            ),
            RateFit::AtMostHalfRate => (
                value <= 0.5 * control_rate_hz,
                format!(
                    "at most half the control rate ({} 1/s)",
                    0.5 * control_rate_hz
                ),
                0.5 * control_rate_hz,
            ),
        };
        if fits {
            return Ok(());
        }
        let found = if value == default {
            format!(
                "the default {value}, which does not fit control_rate_hz = {control_rate_hz}: \
                 set {field} (e.g. to {fitting:.3}) or raise control_rate_hz"
            )
        } else {
            format!("{value}")
        };
        Err(self.fail(field, format!("{expected}, found {found}")))
    }

    /// A count must be at least `min`.
    pub fn at_least(&self, field: &str, value: usize, min: usize) -> Result<usize> {
        if value >= min {
            Ok(value)
        } else {
            Err(self.fail(field, format!("an integer >= {min}, found {value}")))
        }
    }

    /// A count must lie in `min ..= max`.
    pub fn in_range(&self, field: &str, value: usize, min: usize, max: usize) -> Result<usize> {
        if (min..=max).contains(&value) {
            Ok(value)
        } else {
            Err(self.fail(field, format!("an integer in {min}..={max}, found {value}")))
        }
    }

    /// `value` must be finite with `|value| <= max_abs`; `why` says where the
    /// bound comes from.
    pub fn bounded(&self, field: &str, value: f64, max_abs: f64, why: &str) -> Result<f64> {
        if value.is_finite() && value.abs() <= max_abs {
            Ok(value)
        } else {
            Err(self.fail(
                field,
                format!("a number with |value| <= {max_abs:e} ({why}), found {value:?}"),
            ))
        }
    }

    /// `value` must be finite, > 0 and at most `max` (`why`: the reason for
    /// the bound, for the message).
    pub fn positive_at_most(&self, field: &str, value: f64, max: f64, why: &str) -> Result<f64> {
        self.positive(field, value)?;
        self.bounded(field, value, max, why)
    }

    /// `value` must be finite with `min <= value <= max` (`why`: the reason
    /// for the bounds, for the message).
    pub fn within(&self, field: &str, value: f64, [min, max]: [f64; 2], why: &str) -> Result<f64> {
        if value.is_finite() && (min..=max).contains(&value) {
            Ok(value)
        } else {
            Err(self.fail(
                field,
                format!("a finite number >= {min:e} and <= {max:e} ({why}), found {value:?}"),
            ))
        }
    }

    /// A `[low, high]` range that values are drawn uniformly from: finite
    /// ends, `low <= high`, and a finite span, since the sampler computes
    /// `high - low` (two finite ends near ±f64::MAX overflow it).
    pub fn range(&self, field: &str, range: [f64; 2]) -> Result<()> {
        self.all_finite(field, &range)?;
        if range[0] > range[1] {
            return Err(self.fail(field, "[low, high] with low <= high"));
        }
        if !(range[1] - range[0]).is_finite() {
            return Err(self.fail(
                field,
                format!("[low, high] whose span high - low is a finite number, found {range:?}"),
            ));
        }
        Ok(())
    }

    /// Every element of a list must be finite.
    pub fn all_finite(&self, field: &str, values: &[f64]) -> Result<()> {
        for (i, v) in values.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), *v)?;
        }
        Ok(())
    }

    /// A list must have exactly `len` elements.
    pub fn len(&self, field: &str, found: usize, len: usize) -> Result<()> {
        if found == len {
            Ok(())
        } else {
            Err(self.fail(field, format!("{len} values, found {found}")))
        }
    }
}

/// How a safety layer's timing must fit the control rate, which enforces it
/// once per tick.
#[derive(Debug, Clone, Copy)]
pub enum RateFit {
    /// A turn's time constant (s): at least one control period, or each
    /// tick would overshoot the heading error and the turn would oscillate.
    AtLeastOnePeriod,
    /// A barrier's rate (1/s): at most half the control rate, or a gap
    /// could close by more than half of itself in one tick.
    AtMostHalfRate,
}
