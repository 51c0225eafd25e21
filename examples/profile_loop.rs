//! A fleet on a flat ground driven by the shipped Husky policy through the
//! run loop, for a profiler: `perf record cargo run --release --example
//! profile_loop -- [ROBOTS] [SECONDS] [THREADS]` (defaults 1024, 2, 1).

use husky_sim::bench::physics::flat_scenario;
use husky_sim::control::policy::Policy;
use husky_sim::sim::commander::PolicyCommander;
use husky_sim::sim::runner::{self, RunOptions};
use std::time::Instant;

fn main() -> husky_sim::error::Result<()> {
    let arg = |i: usize, d: f64| {
        std::env::args()
            .nth(i)
            .and_then(|s| s.parse().ok())
            .unwrap_or(d)
    };
    let (n, seconds, threads) = (arg(1, 1024.0) as usize, arg(2, 2.0), arg(3, 1.0) as usize);
    let mut sc = flat_scenario(n, seconds)?;
    sc.file.world.robot_collisions = false;
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/policies/husky.json");
    let policy = Policy::load(&path)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool");
    let mut setup = runner::build(&sc, sc.file.seed)?;
    let mut cmd = PolicyCommander::new(policy, path, 1.0, 1.0);
    let start = Instant::now();
    pool.install(|| runner::run_loop(&mut setup, &mut cmd, &mut [], RunOptions::default()))?;
    let wall = start.elapsed().as_secs_f64();
    let steps = sc.ticks as f64 * sc.steps_per_tick as f64 * n as f64;
    println!(
        "{n} robots, {seconds} s simulated on {threads} thread(s): {wall:.2} s wall, {:.0} Husky-steps/s",
        steps / wall
    );
    Ok(())
}
