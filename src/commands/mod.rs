//! One file per subcommand: read inputs, call the library, write outputs.

pub mod bench;
pub mod eval;
pub mod figures;
pub mod run;
pub mod sweep;
pub mod train;
