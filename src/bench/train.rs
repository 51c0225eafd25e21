//! `husky-sim bench train`: the wall time of one training epoch (reverse
//! rollout, kernel KL at every instance, backward pass, Adam step) for the
//! issue's reference set-up: unicycle, 100 steps of dt = 0.05, N = 10
//! instances, MLP 4 → 100 → 50 → 2, M = 500 and M = 2000; each without
//! obstacles and with the paper's disc (slide contact, intrusion cost, as
//! `scenarios/train_notebook_obstacle.toml`).

use crate::config::train::TrainConfig;
use crate::control::fused::FusedEngine;
use crate::control::network::Mlp;
use crate::control::problem::Problem;
use crate::error::Result;
use crate::geom::obstacles::ObstacleSpec;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::Device;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::time::Instant;

/// The benchmark config for `m` samples (the paper's notebook set-up with
/// the relative kernel of `scenarios/notebook.toml`).
pub fn bench_config(m: usize) -> TrainConfig {
    let mut c = TrainConfig::notebook_unicycle("bench", m, &[100, 50], 1);
    c.seed = 1;
    c.cost.bandwidth = 0.2333;
    c.cost.relative_bandwidth = true;
    c.optim.learning_rate = 0.005;
    c.checked(Path::new("<bench>")).expect("valid bench config")
}

/// The benchmark config with the paper's obstacle, a disc of radius 0.5 at
/// (−1.5, −1.5), and the intrusion cost of `train_notebook_obstacle.toml`.
pub fn bench_obstacle_config(m: usize) -> TrainConfig {
    let mut c = bench_config(m);
    c.obstacles.push(ObstacleSpec::Ball {
        center: [-1.5, -1.5],
        radius: 0.5,
    });
    c.cost.obstacle_weight = 100.0;
    c.cost.obstacle_clearance = 0.15;
    c.checked(Path::new("<bench>")).expect("valid bench config")
}

/// One benchmark figure: median seconds per epoch of each engine at M samples.
#[derive(Debug, Clone, Copy)]
pub struct EpochTimes {
    /// Samples M.
    pub m: usize,
    /// With the paper's obstacle.
    pub obstacle: bool,
    /// burn autodiff (s/epoch).
    pub burn: f64,
    /// The fused epoch (s/epoch).
    pub fused: f64,
}

/// Median seconds per epoch over `reps` epochs (after one warm-up epoch) of
/// both engines, per M. Each epoch is the whole training step: rollout, KL
/// at every instance, gradient, burn's Adam update.
pub fn bench_train_epoch(reps: usize) -> Result<Vec<EpochTimes>> {
    let mut results = Vec::new();
    for m in [500, 2000] {
        for obstacle in [false, true] {
            let config = if obstacle {
                bench_obstacle_config(m)
            } else {
                bench_config(m)
            };
            let problem = Problem::new(&config)?;
            let burn = time_epochs(&problem, reps, false);
            let fused = time_epochs(&problem, reps, true);
            crate::outln!(
                "train epoch: unicycle, M = {m}, 100 steps, N = 10, MLP 4-100-50-2, kernel KL{}: burn {burn:.3} s/epoch, fused {fused:.4} s/epoch ({:.1}x; median of {})",
                if obstacle { ", the paper's disc" } else { "" },
                burn / fused,
                reps.max(1)
            );
            results.push(EpochTimes {
                m,
                obstacle,
                burn,
                fused,
            });
        }
    }
    Ok(results)
}

/// Median wall time of `reps` training epochs after a warm-up.
fn time_epochs(problem: &Problem, reps: usize, fused: bool) -> f64 {
    let device = Device::flex().autodiff();
    let grad_device = device.clone().inner();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut net = Mlp::init(&[4, 100, 50, 2], &mut rng, &device);
    let mut optim = AdamConfig::new().init();
    let (start, forward) = problem.forward_tensors(&device);
    let mut engine = FusedEngine::new();
    let mut times = Vec::new();
    for rep in 0..=reps.max(1) {
        let t0 = Instant::now();
        let grads = if fused {
            let epoch = engine.epoch(problem, &net.to_weights(), false);
            net.gradients_from(&epoch.grads, &grad_device)
        } else {
            let (cost, _, _) = problem.cost(&net, start.clone(), &forward);
            let _ = crate::control::problem::scalar(&cost);
            GradientsParams::from_grads(cost.backward(), &net)
        };
        net = optim.step(0.005, net, grads);
        // Force the update to finish before stopping the clock.
        let _ = net.to_weights();
        if rep > 0 {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    times.sort_by(|a, b| a.total_cmp(b));
    times[times.len() / 2]
}
