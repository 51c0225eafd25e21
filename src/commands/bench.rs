//! `husky-sim bench`.

use crate::cli::BenchArgs;

/// Execute `husky-sim bench`.
pub fn execute(_args: &BenchArgs) -> crate::Result<()> {
    Err(crate::Error::Runtime(
        "`bench` is not implemented yet".into(),
    ))
}
