//! `husky-sim eval`.

use crate::cli::EvalArgs;

/// Execute `husky-sim eval`.
pub fn execute(_args: &EvalArgs) -> crate::Result<()> {
    Err(crate::Error::Runtime(
        "`eval` is not implemented yet".into(),
    ))
}
