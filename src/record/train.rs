//! [`TrainRecorder`]: the `.rrd` of `husky-sim train --rrd PATH`.
//!
//! # Entity paths
//!
//! On the `epoch` sequence:
//!
//! | entity | archetype | what |
//! | --- | --- | --- |
//! | `train/cost` | Scalars | the training cost of the epoch |
//! | `train/kl` | Scalars (one per instance) | per-instance kernel KL, series `t_1` … `t_N` |
//! | `clouds/instance_<i>/forward` | Points3D | forward-process samples at instance `i` (blue) |
//! | `clouds/instance_<i>/reverse` | Points3D | controlled (reverse) samples compared with them (orange) |
//!
//! Static: `clouds` ViewCoordinates (Z up), `clouds/instance_<i>` TextDocument
//! naming the instance's time, `train/kl` series names. States with three or
//! more dimensions are drawn from their first three coordinates (for the
//! unicycle, x, y, θ); 2-D states get z = 0; 1-D states y = z = 0.
//!
//! The file is written to a temporary name and renamed by
//! [`TrainRecorder::finish`]; dropped without `finish`, the partial file is
//! removed.

use super::blueprint::{self, Node};
use super::stream::{rec_err, Sink};
use super::RecordTarget;
use crate::error::{Error, Result};
use rerun::components::{Color, Radius};
use rerun::{Points3D, Scalars, SeriesLines, TextDocument, ViewCoordinates};
use std::collections::BTreeSet;
use std::path::Path;

/// The rerun application id of training recordings.
pub const TRAIN_APP_ID: &str = "husky-sim-train";

/// Records a training run (see the module docs).
pub struct TrainRecorder {
    sink: Option<Sink>,
    kl_names_logged: bool,
    instances_seen: BTreeSet<usize>,
}

impl TrainRecorder {
    /// Record to the `.rrd` file `path` (via a temporary name).
    pub fn open(path: &Path) -> Result<TrainRecorder> {
        match Self::open_target(&RecordTarget::File(path.to_path_buf()))? {
            Some(r) => Ok(r),
            None => Err(Error::Runtime("recording: no target".into())),
        }
    }

    /// Record to any target; `None` for [`RecordTarget::Off`].
    pub fn open_target(target: &RecordTarget) -> Result<Option<TrainRecorder>> {
        let Some(sink) = Sink::open(TRAIN_APP_ID, "training", target)? else {
            return Ok(None);
        };
        let e = |x| rec_err(sink.label(), x);
        sink.rec
            .log_static("clouds", &ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(e)?;
        sink.rec
            .log_static(
                "train/cost",
                &SeriesLines::new()
                    .with_names(["cost"])
                    .with_colors([Color::from_rgb(20, 20, 20)]),
            )
            .map_err(e)?;
        let root = Node::horizontal(
            vec![
                Node::view("3D", "sample clouds", "clouds"),
                Node::vertical(
                    vec![
                        Node::view("TimeSeries", "cost", "train")
                            .with_contents(&["+ $origin/cost"]),
                        Node::view("TimeSeries", "KL per instance", "train")
                            .with_contents(&["+ $origin/kl"]),
                    ],
                    Vec::new(),
                ),
            ],
            vec![3.0, 2.0],
        );
        blueprint::send(&sink.rec, TRAIN_APP_ID, &root, "epoch").map_err(e)?;
        Ok(Some(TrainRecorder {
            sink: Some(sink),
            kl_names_logged: false,
            instances_seen: BTreeSet::new(),
        }))
    }

    fn sink(&self) -> Result<&Sink> {
        self.sink
            .as_ref()
            .ok_or_else(|| Error::Runtime("recording: used after finish".into()))
    }

    /// The cost and the per-instance KL of one epoch.
    pub fn log_epoch(&mut self, epoch: usize, cost: f64, per_instance_kl: &[f64]) -> Result<()> {
        let name_series = !self.kl_names_logged && !per_instance_kl.is_empty();
        if name_series {
            self.kl_names_logged = true;
        }
        let sink = self.sink()?;
        let rec = &sink.rec;
        let e = |x| rec_err(sink.label(), x);
        if name_series {
            let names: Vec<String> = (1..=per_instance_kl.len())
                .map(|i| format!("t_{i}"))
                .collect();
            rec.log_static("train/kl", &SeriesLines::new().with_names(names))
                .map_err(e)?;
        }
        rec.set_time_sequence("epoch", epoch as i64);
        let mut res = rec.log("train/cost", &Scalars::single(cost));
        if res.is_ok() && !per_instance_kl.is_empty() {
            res = rec.log("train/kl", &Scalars::new(per_instance_kl.iter().copied()));
        }
        rec.reset_time();
        res.map_err(e)
    }

    /// The forward and reverse sample clouds at measurement instance
    /// `instance_index` (time `t_s`), each `dim` values per sample.
    pub fn log_clouds(
        &mut self,
        epoch: usize,
        instance_index: usize,
        t_s: f64,
        forward: &[f32],
        reverse: &[f32],
        dim: usize,
    ) -> Result<()> {
        if dim == 0 {
            return Err(Error::Runtime("recording: sample dimension 0".into()));
        }
        for (what, v) in [("forward", forward), ("reverse", reverse)] {
            if v.len() % dim != 0 {
                return Err(Error::Runtime(format!(
                    "recording: {what} cloud has {} values, not a multiple of the dimension {dim}",
                    v.len()
                )));
            }
        }
        let first = self.instances_seen.insert(instance_index);
        let sink = self.sink()?;
        let rec = &sink.rec;
        let e = |x| rec_err(sink.label(), x);
        let base = format!("clouds/instance_{instance_index:02}");
        if first {
            rec.log_static(
                base.as_str(),
                &TextDocument::new(format!(
                    "measurement instance {instance_index}, t = {t_s:.4} s"
                )),
            )
            .map_err(e)?;
        }
        let pts = |v: &[f32]| -> Vec<[f32; 3]> {
            v.chunks_exact(dim)
                .map(|c| match c {
                    [x] => [*x, 0.0, 0.0],
                    [x, y] => [*x, *y, 0.0],
                    [x, y, z, ..] => [*x, *y, *z],
                    [] => [0.0; 3],
                })
                .collect()
        };
        rec.set_time_sequence("epoch", epoch as i64);
        let res = rec
            .log(
                format!("{base}/forward"),
                &Points3D::new(pts(forward))
                    .with_colors([Color::from_rgb(31, 119, 180)])
                    .with_radii([Radius::new_ui_points(2.0)]),
            )
            .and_then(|()| {
                rec.log(
                    format!("{base}/reverse"),
                    &Points3D::new(pts(reverse))
                        .with_colors([Color::from_rgb(255, 127, 14)])
                        .with_radii([Radius::new_ui_points(2.0)]),
                )
            });
        rec.reset_time();
        res.map_err(e)
    }

    /// Flush, finalise and rename the file to its final name.
    pub fn finish(mut self) -> Result<()> {
        match self.sink.take() {
            Some(sink) => sink.finish(),
            None => Ok(()),
        }
    }
}

impl Drop for TrainRecorder {
    fn drop(&mut self) {
        if let Some(sink) = self.sink.take() {
            let temp = sink.temp_file().map(|p| p.to_path_buf());
            drop(sink);
            if let Some(t) = temp {
                let _ = std::fs::remove_file(t);
            }
        }
    }
}
