//! `husky-sim bench`.

use crate::cli::{BenchArgs, BenchTarget};

/// Execute `husky-sim bench`.
pub fn execute(args: &BenchArgs) -> crate::Result<()> {
    if args.reps == 0 {
        return Err(crate::Error::arg("--reps", 0, "at least 1 repetition"));
    }
    match args.what {
        BenchTarget::Train => crate::bench::train::bench_train_epoch(args.reps).map(|_| ()),
        BenchTarget::Physics => crate::bench::physics::bench_physics(args.reps).map(|_| ()),
        BenchTarget::Run => crate::bench::physics::bench_run(args.reps).map(|_| ()),
    }
}
