//! Serde schemas for the two input files (training configs and scenarios) and
//! the shared helpers that turn bad values into [`Error::Invalid`] messages.

pub mod scenario;
pub mod train;

use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use std::path::Path;

/// Parse a TOML file into `T`. Syntax errors, unknown fields and wrong types
/// come back as [`Error::Parse`] with toml's message (field and line).
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = crate::io::read_to_string(path)?;
    toml::from_str(&text).map_err(|e| Error::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })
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
            Err(self.fail(field, format!("a finite number, found {value}")))
        }
    }

    /// `value` must be finite and > 0.
    pub fn positive(&self, field: &str, value: f64) -> Result<f64> {
        if value.is_finite() && value > 0.0 {
            Ok(value)
        } else {
            Err(self.fail(field, format!("a finite number > 0, found {value}")))
        }
    }

    /// `value` must be finite and >= 0.
    pub fn non_negative(&self, field: &str, value: f64) -> Result<f64> {
        if value.is_finite() && value >= 0.0 {
            Ok(value)
        } else {
            Err(self.fail(field, format!("a finite number >= 0, found {value}")))
        }
    }

    /// A count must be at least `min`.
    pub fn at_least(&self, field: &str, value: usize, min: usize) -> Result<usize> {
        if value >= min {
            Ok(value)
        } else {
            Err(self.fail(field, format!("an integer >= {min}, found {value}")))
        }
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
