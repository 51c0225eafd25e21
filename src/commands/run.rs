//! `husky-sim run`.

use crate::cli::RunArgs;

/// Execute `husky-sim run`.
pub fn execute(_args: &RunArgs) -> crate::Result<()> {
    Err(crate::Error::Runtime("`run` is not implemented yet".into()))
}
