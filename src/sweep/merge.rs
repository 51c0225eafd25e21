//! Joining the run lists of a sharded sweep (`husky-sim sweep --merge`).

use super::{SweepRun, SweepRuns};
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
    // Each variant's wheel model, and the shard it was first seen in: shards
    // run before and after the default model changed must not mix.
    let mut models: std::collections::BTreeMap<usize, (Option<WheelModel>, PathBuf)> =
        Default::default();
    let mut note = |path: &Path, runs: &[SweepRun]| -> Result<()> {
        for r in runs {
            let (model, first) = models
                .entry(r.variant)
                .or_insert_with(|| (r.wheel_model, path.to_path_buf()));
            if *model != r.wheel_model {
                return Err(Error::invalid(
                    path,
                    "runs.wheel_model",
                    format!(
                        "the wheel model of variant {} in {} ({model:?}), found {:?}",
                        r.variant,
                        first.display(),
                        r.wheel_model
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
