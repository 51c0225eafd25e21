//! `husky-sim bench`.

use crate::cli::{BenchArgs, BenchTarget};

/// Execute `husky-sim bench`.
pub fn execute(args: &BenchArgs) -> crate::Result<()> {
    // Each repetition takes seconds: a hundred is already a long benchmark.
    const MAX_REPS: usize = 100;
    if !(1..=MAX_REPS).contains(&args.reps) {
        return Err(crate::Error::arg(
            "--reps",
            args.reps,
            format!("1 to {MAX_REPS} repetitions"),
        ));
    }
    match args.what {
        BenchTarget::Train => crate::bench::train::bench_train_epoch(args.reps).map(|_| ()),
        BenchTarget::Physics => crate::bench::physics::bench_physics(args.reps).map(|_| ()),
        BenchTarget::Run => crate::bench::physics::bench_run(args.reps).map(|_| ()),
    }
}
