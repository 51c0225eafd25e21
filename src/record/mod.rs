//! rerun `.rrd` recordings of runs and trainings.
//!
//! - [`run::RunRecorder`] (via [`open_run_recorder`]) records `husky-sim run`:
//!   the static scene, per-tick robot poses, trajectories, commands and
//!   events, with a blueprint (a 3-D view of the field and a close-up of the
//!   target, the event log, time-series plots). Its module docs list the
//!   entity paths.
//! - [`train::TrainRecorder`] records `husky-sim train --rrd PATH`: cost and
//!   per-instance KL per epoch, and the forward / reverse sample clouds.
//!
//! Files are written to a temporary name and renamed when complete. The viewer
//! must be rerun 0.36 (`pip install "rerun-sdk==0.36.*"`).

use std::path::PathBuf;

mod blueprint;
pub mod run;
mod shapes;
mod stream;
pub mod train;

pub use run::{open_run_recorder, RunRecorder};
pub use train::TrainRecorder;

/// Where a recording goes.
#[derive(Debug, Clone, PartialEq)]
pub enum RecordTarget {
    /// Do not record.
    Off,
    /// Write an `.rrd` file (via a temporary name, renamed when complete).
    File(PathBuf),
    /// Spawn a viewer and stream to it.
    Spawn,
    /// Stream to a running viewer; `None` uses rerun's default URL.
    Connect(Option<String>),
}
