//! `husky-sim train`.

use crate::cli::TrainArgs;

/// Execute `husky-sim train`.
pub fn execute(_args: &TrainArgs) -> crate::Result<()> {
    Err(crate::Error::Runtime(
        "`train` is not implemented yet".into(),
    ))
}
