//! The swept axes (`--set field=v1,v2,…`), their variants, and a scenario
//! with a variant applied.

use super::describe;
use crate::config::scenario::{Scenario, ScenarioFile};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One `--set path=v1,v2,…`: a dotted scenario field and the values to try.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Axis {
    /// Dotted path into the scenario, e.g. `robot.wheel_friction`.
    pub field: String,
    /// Values, as TOML scalars.
    pub values: Vec<toml::Value>,
}

impl Axis {
    /// Parse `field=v1,v2,…`; values are TOML scalars (numbers, booleans,
    /// quoted strings).
    pub fn parse(spec: &str) -> Result<Self> {
        let bad = |why: &str| Error::arg("--set", spec, format!("field=v1,v2,... ({why})"));
        let (field, values) = spec.split_once('=').ok_or_else(|| bad("no `=`"))?;
        let field = field.trim();
        if field.split('.').any(str::is_empty) {
            return Err(bad("a dotted field name without empty parts"));
        }
        let values = values
            .split(',')
            .map(|v| {
                let v = v.trim();
                toml::from_str::<toml::Table>(&format!("v = {v}"))
                    .ok()
                    .and_then(|mut t| t.remove("v"))
                    .ok_or_else(|| {
                        bad(&format!(
                            "{v:?} is not a TOML scalar: strings need TOML quotes inside the \
                             shell's, e.g. --set '{field}=\"{v}\"'"
                        ))
                    })
            })
            .collect::<Result<Vec<_>>>()?;
        if values.is_empty() {
            return Err(bad("no values"));
        }
        if let Some(v) = values
            .iter()
            .enumerate()
            .find_map(|(i, v)| values[..i].contains(v).then_some(v))
        {
            return Err(bad(&format!("{v} is listed twice")));
        }
        // The seed comes from --seeds / --first-seed, the outputs from --out:
        // a sweep over these would not do what it says.
        if field == "seed" || field == "name" || field == "output" || field.starts_with("output.") {
            return Err(bad(&format!(
                "`{field}` cannot be swept (seeds: --seeds, --first-seed; outputs: --out)"
            )));
        }
        Ok(Self {
            field: field.to_string(),
            values,
        })
    }
}

/// Set a dotted field of a TOML document; the field must already exist or its
/// parent table must (so a typo is refused, not silently added).
fn set_field(doc: &mut toml::Table, field: &str, value: toml::Value, path: &Path) -> Result<()> {
    let mut parts: Vec<&str> = field.split('.').collect();
    let last = parts.pop().expect("split yields one part");
    let mut table = doc;
    for p in &parts {
        table = table
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| Error::invalid(path, field, format!("`{p}` to be a table")))?;
    }
    if let Some(old) = table.get(last) {
        if std::mem::discriminant(old) != std::mem::discriminant(&value)
            && !(old.is_float() && value.is_integer())
        {
            return Err(Error::invalid(
                path,
                field,
                format!("a value of the same type as {old} (got {value})"),
            ));
        }
    }
    let value = match (table.get(last), value) {
        (Some(old), toml::Value::Integer(i)) if old.is_float() => toml::Value::Float(i as f64),
        (_, v) => v,
    };
    table.insert(last.to_string(), value);
    Ok(())
}

/// Most runs of one sweep (variants × seeds, and of a run list read back):
/// the run list is held in memory and every combination of the axes is
/// built before the first run, so the count is checked first (10 values on
/// each of 9 axes, 1e9 variants, hung a `--merge`).
pub const MAX_RUNS: usize = 1_000_000;

/// The number of runs (variants × `seeds`) of a sweep over `axes`, counted
/// without building them; `None` beyond [`MAX_RUNS`].
pub fn run_count(axes: &[Axis], seeds: usize) -> Option<usize> {
    axes.iter()
        .try_fold(seeds, |n, a| n.checked_mul(a.values.len()))
        .filter(|&n| n <= MAX_RUNS)
}

/// One variant: a value per axis.
pub type Assignment = Vec<(String, toml::Value)>;

/// Every combination of the axes' values (one empty assignment without axes).
pub fn variants(axes: &[Axis]) -> Vec<Assignment> {
    let mut out: Vec<Assignment> = vec![Vec::new()];
    for axis in axes {
        out = out
            .into_iter()
            .flat_map(|a| {
                axis.values.iter().map(move |v| {
                    let mut b = a.clone();
                    b.push((axis.field.clone(), v.clone()));
                    b
                })
            })
            .collect();
    }
    out
}

/// A scenario with an assignment applied (validated like a file).
pub fn scenario_with(path: &Path, assignment: &Assignment) -> Result<Scenario> {
    let text = crate::io::read_to_string(path)?;
    let mut doc = crate::config::parse_toml(&text, path)?;
    for (field, value) in assignment {
        set_field(&mut doc, field, value.clone(), path)?;
    }
    crate::config::from_table(doc, path)
        .and_then(|file: ScenarioFile| Scenario::from_file(file, path))
        .map_err(|e| with_assignment(e, assignment))
}

/// " (with --set …)" naming a variant's assignment, or nothing for none.
pub(super) fn set_suffix(assignment: &Assignment) -> String {
    if assignment.is_empty() {
        String::new()
    } else {
        format!(" (with --set {})", describe(assignment))
    }
}

/// Say which `--set` made a scenario bad (the file alone may be fine): an
/// out-of-range value, an unknown or mistyped field that only a --set
/// brought in, or a policy that does not fit the variant (its robot's
/// limits, its scales) though it fits the file.
pub(super) fn with_assignment(e: Error, assignment: &Assignment) -> Error {
    let suffix = set_suffix(assignment);
    match e {
        Error::Invalid {
            path,
            field,
            expected,
        } => Error::Invalid {
            path,
            field,
            expected: expected + &suffix,
        },
        Error::Parse { path, message } => Error::Parse {
            path,
            message: message + &suffix,
        },
        Error::Policy { path, message } => Error::Policy {
            path,
            message: message + &suffix,
        },
        e => e,
    }
}
