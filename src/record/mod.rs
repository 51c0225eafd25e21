//! rerun `.rrd` recordings of runs and trainings.

use std::path::PathBuf;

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
