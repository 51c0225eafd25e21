//! `husky-sim bench`.

use crate::cli::{BenchArgs, BenchTarget};

/// Execute `husky-sim bench`.
pub fn execute(args: &BenchArgs) -> crate::Result<()> {
    match args.what {
        BenchTarget::Train => Err(crate::Error::Runtime(
            "`bench train` is not implemented yet".into(),
        )),
        BenchTarget::Physics => crate::sim::bench::bench_physics(args.reps).map(|_| ()),
        BenchTarget::Run => crate::sim::bench::bench_run(args.reps).map(|_| ()),
    }
}
