//! Joining the run lists of a sharded sweep (`husky-sim sweep --merge`).

use super::{SweepRun, SweepRuns, TargetShape};
use crate::config::scenario::WheelModel;
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// Join the run lists of the shards of one sweep. They must describe the same
/// sweep (scenario, axes, seeds) and together hold each run at most once. The
/// result is complete when every run is present.
pub fn merge(parts: Vec<(PathBuf, SweepRuns)>) -> Result<SweepRuns> {
    let mut iter = parts.into_iter();
    let (first_path, mut merged) = iter
        .next()
        .ok_or_else(|| Error::arg("--merge", "", "at least one runs*.json file"))?;
    let total = merged.total_runs;
    let mut seen: Vec<Option<PathBuf>> = vec![None; total];
    // What each variant's runs must share, and the shard it was first seen
    // in: shards run before and after the default wheel model changed, or
    // of a scenario whose target was edited in between, must not mix (the
    // tables judge every run of a variant by its first run's target).
    let mut shared: std::collections::BTreeMap<usize, (VariantSettings, PathBuf)> =
        Default::default();
    let mut note = |path: &Path, runs: &[SweepRun]| -> Result<()> {
        for r in runs {
            let settings = VariantSettings::of(r);
            let (first, first_path) = shared
                .entry(r.variant)
                .or_insert_with(|| (settings, path.to_path_buf()));
            if let Some((field, held, found)) = first.differs_from(&settings) {
                return Err(Error::invalid(
                    path,
                    format!("runs.{field}"),
                    format!(
                        "the {field} of variant {} in {} ({held}), found {found}",
                        r.variant,
                        first_path.display(),
                    ),
                ));
            }
            let slot = seen.get_mut(r.index).ok_or_else(|| {
                Error::invalid(
                    path,
                    "runs.index",
                    format!("an index below total_runs ({total}), found {}", r.index),
                )
            })?;
            if let Some(other) = slot.replace(path.to_path_buf()) {
                return Err(Error::invalid(
                    path,
                    "runs.index",
                    format!(
                        "each run in one shard only; run {} is also in {}",
                        r.index,
                        other.display()
                    ),
                ));
            }
        }
        Ok(())
    };
    note(&first_path, &merged.runs)?;
    for (path, p) in iter {
        for (field, same) in [
            ("scenario", p.scenario == merged.scenario),
            ("axes", p.axes == merged.axes),
            ("seeds", p.seeds == merged.seeds),
            ("total_runs", p.total_runs == merged.total_runs),
        ] {
            if !same {
                return Err(Error::invalid(
                    &path,
                    field,
                    format!(
                        "the same sweep as {} (its `{field}` differs)",
                        first_path.display()
                    ),
                ));
            }
        }
        note(&path, &p.runs)?;
        merged.runs.extend(p.runs);
    }
    merged.runs.sort_by_key(|r| r.index);
    merged.complete = merged.runs.len() == merged.total_runs;
    Ok(merged)
}

/// What every run of one variant shares whichever shard ran it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct VariantSettings {
    wheel_model: Option<WheelModel>,
    success_radius_m: f64,
    target: Option<TargetShape>,
}

impl VariantSettings {
    fn of(run: &SweepRun) -> Self {
        Self {
            wheel_model: run.wheel_model,
            success_radius_m: run.success_radius_m,
            target: run.target,
        }
    }

    /// The first setting `other` differs in: (field, this value, other's).
    fn differs_from(&self, other: &Self) -> Option<(&'static str, String, String)> {
        if self.wheel_model != other.wheel_model {
            Some((
                "wheel_model",
                format!("{:?}", self.wheel_model),
                format!("{:?}", other.wheel_model),
            ))
        } else if self.success_radius_m != other.success_radius_m {
            Some((
                "success_radius_m",
                format!("{} m", self.success_radius_m),
                format!("{} m", other.success_radius_m),
            ))
        } else if self.target != other.target {
            Some((
                "target",
                format!("{:?}", self.target),
                format!("{:?}", other.target),
            ))
        } else {
            None
        }
    }
}
