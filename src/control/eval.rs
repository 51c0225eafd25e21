//! Evaluation of a policy on fresh test states from p_initial: roll out with
//! exactly the trained dynamics and compare the final states with p_target.

use super::diffusion::{sample_initial, sample_target, Region, Samples};
use super::network::Mlp;
use super::policy::Policy;
use super::problem::{bandwidth_for, divergence, samples_tensor, scalar, select_dims};
use super::rollout::Rollout;
use super::system;
use crate::config::train::TrainConfig;
use crate::error::{Error, Result};
use crate::geom::obstacles::ObstacleField;
use burn::tensor::Device;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The numbers of an evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// Number of test states.
    pub samples: usize,
    /// Seed of the test states.
    pub seed: u64,
    /// Divergence (the config's cost kind) of the final states to fresh p_target samples.
    pub final_divergence: f64,
    /// The same divergence between two independent p_target sample sets: the
    /// estimator's floor at this sample size.
    pub target_floor_divergence: f64,
    /// The same divergence for the test states at t = 0 (p_initial): where
    /// an untrained policy leaves them. 0 in files written before it existed.
    #[serde(default)]
    pub initial_divergence: f64,
    /// Mean of the final states per coordinate.
    pub final_mean: Vec<f64>,
    /// Standard deviation of the final states per coordinate.
    pub final_std: Vec<f64>,
    /// Mean planar distance of the final (x, y) to the target mean.
    pub mean_xy_distance: f64,
    /// Median planar distance of the final (x, y) to the target mean.
    pub median_xy_distance: f64,
    /// Largest |u_i| commanded over all test trajectories, per control.
    pub max_abs_control: Vec<f64>,
    /// Test trajectories that were ever inside an obstacle or outside the domain.
    pub trajectories_leaving_free_space: usize,
    /// Test trajectories the policy steered into an obstacle at least once (the
    /// step was blocked): a robot under this policy would have hit it.
    #[serde(default)]
    pub trajectories_hitting_obstacles: usize,
}

impl EvalSummary {
    /// How far the policy took the test states from p_initial towards
    /// p_target, on a log scale of the divergence: 0 where an untrained
    /// policy leaves them, 1 at the estimator's floor, clamped to [0, 1].
    /// `None` where the initial divergence is not above the floor (nothing
    /// to learn) or was not recorded.
    pub fn learned_fraction(&self) -> Option<f64> {
        let (d0, d, floor) = (
            self.initial_divergence,
            self.final_divergence,
            self.target_floor_divergence,
        );
        // The estimators can dip below zero near their floor; compare with
        // a small positive stand-in.
        if ![d0, d, floor].iter().all(|v| v.is_finite()) {
            return None;
        }
        let tiny = 1e-9;
        let (d0, d, floor) = (d0.max(tiny), d.max(tiny), floor.max(tiny));
        if d0 <= floor * 1.5 {
            return None;
        }
        Some(((d0 / d).ln() / (d0 / floor).ln()).clamp(0.0, 1.0))
    }
}

/// Below this [`EvalSummary::learned_fraction`], `husky-sim train` refuses to
/// ship the policy: it left the test states nearer p_initial than p_target
/// on the divergence's log scale. The Husky recipe stuck on its plateau
/// (wrapped heading input, seeds 2 and 3) ends at 0.11–0.18; the shipped
/// policies end at 0.52–0.96.
pub const MIN_LEARNED_FRACTION: f64 = 0.35;

/// An evaluation with its sample clouds (for plots).
pub struct EvalReport {
    /// The numbers.
    pub summary: EvalSummary,
    /// The test states at t = 0.
    pub initial: Samples,
    /// The test states at t = T.
    pub final_states: Samples,
    /// Fresh p_target samples.
    pub target: Samples,
}

/// The test states and p_target samples of one evaluation, drawn in a fixed
/// order from one seed: the same seed gives the same draw everywhere.
#[derive(Debug, Clone)]
pub struct TestDraw {
    /// Test states from p_initial.
    pub initial: Samples,
    /// p_target samples the final states are compared with.
    pub target: Samples,
    /// A second, independent p_target draw: the estimator's floor.
    pub target_b: Samples,
}

impl TestDraw {
    /// `samples` of each, from `seed`.
    pub fn new(config: &TrainConfig, samples: usize, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let initial = sample_initial(config, &mut rng, samples);
        let target = sample_target(config, &mut rng, samples);
        let target_b = sample_target(config, &mut rng, samples);
        Self {
            initial,
            target,
            target_b,
        }
    }

    /// The divergence of `samples` to this draw's p_target samples, with
    /// the evaluation's kernel.
    pub fn divergence_of(&self, config: &TrainConfig, samples: &Samples) -> f64 {
        let device = Device::flex();
        let dims = config.cost_dims();
        let a = select_dims(samples_tensor(samples, &device), &dims);
        let b = select_dims(samples_tensor(&self.target, &device), &dims);
        let h = config
            .cost
            .eval_bandwidth
            .unwrap_or_else(|| bandwidth_for(config, &self.target));
        scalar(&divergence(config, a, b, h, 1.0))
    }

    /// The estimator's floor: the divergence between the two p_target draws.
    pub fn floor(&self, config: &TrainConfig) -> f64 {
        self.divergence_of(config, &self.target_b)
    }
}

/// What rolling a policy out needs, owned, so that [`EvalModel::rollout`]
/// can lend it.
struct EvalModel {
    system: Box<dyn system::ControlAffine>,
    net: Mlp,
    obstacles: ObstacleField,
    device: Device,
}

impl EvalModel {
    fn new(policy: &Policy, config: &TrainConfig) -> Result<Self> {
        let device = Device::flex();
        let system = system::by_name(&policy.meta.system)
            .ok_or_else(|| Error::Runtime(format!("unknown system {:?}", policy.meta.system)))?;
        Ok(Self {
            system,
            net: Mlp::from_weights(policy.network(), &device),
            obstacles: ObstacleField::new(&config.obstacles),
            device,
        })
    }

    fn rollout<'a>(&'a self, policy: &'a Policy, config: &TrainConfig) -> Rollout<'a> {
        Rollout {
            system: self.system.as_ref(),
            meta: &policy.meta,
            obstacles: &self.obstacles,
            // The intrusion cost is not reported, so no second projection onto
            // the clearance-grown obstacles.
            clearance: None,
            contact: config.cost.obstacle_contact,
            // Nor the running cost on the controls.
            drive: None,
            steps: config.steps(),
            dt_s: config.forward.dt_s,
        }
    }
}

/// A `[M, d]` state tensor as samples.
fn samples_of(t: &burn::tensor::Tensor<2>, dim: usize) -> Samples {
    Samples {
        dim,
        data: t
            .clone()
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32 states")
            .into_iter()
            .map(f64::from)
            .collect(),
    }
}

/// `s` with its angle coordinates wrapped to (−π, π].
fn wrap_angles(mut s: Samples, angle_dims: &[usize]) -> Samples {
    for row in s.data.chunks_exact_mut(s.dim) {
        for &a in angle_dims {
            row[a] = crate::geom::wrap_angle(row[a]);
        }
    }
    s
}

/// Evaluate `policy` (whose training config is `config`) on `samples` fresh
/// test states drawn with `seed`.
pub fn evaluate(
    policy: &Policy,
    config: &TrainConfig,
    samples: usize,
    seed: u64,
) -> Result<EvalReport> {
    if samples < 2 {
        return Err(Error::Runtime("eval needs at least 2 samples".into()));
    }
    let model = EvalModel::new(policy, config)?;
    let rollout = model.rollout(policy, config);
    let (net, device) = (&model.net, &model.device);
    let draw = TestDraw::new(config, samples, seed);
    let keep: Vec<usize> = (0..=config.steps()).collect();
    let run = rollout.run_full(net, samples_tensor(&draw.initial, device), &keep);
    let states = run.states;
    let d = draw.initial.dim;
    // Every state along every trajectory must be in the free space; the
    // controls are recomputed per step for the bound check.
    let region = Region::new(config);
    let mut leaving = vec![false; samples];
    let mut max_abs_control = vec![0.0f64; policy.control_dim()];
    for (k, x) in states.iter().enumerate() {
        let s = samples_of(x, d);
        for (i, flag) in leaving.iter_mut().enumerate() {
            // Angles are confined by wrapping, so only the box and obstacles count.
            *flag |= !region.admits(s.row(i));
        }
        if k < config.steps() {
            let u = rollout.controls(net, x.clone(), k as f64 * config.forward.dt_s, device);
            let u = u.into_data().try_into_vec::<f32>().expect("f32 controls");
            for (j, v) in u.iter().enumerate() {
                let c = j % policy.control_dim();
                max_abs_control[c] = max_abs_control[c].max(v.abs() as f64);
            }
        }
    }
    let final_states = wrap_angles(
        samples_of(states.last().expect("final state"), d),
        &policy.meta.angle_dims,
    );
    let final_divergence = draw.divergence_of(config, &final_states);
    let target_floor_divergence = draw.floor(config);
    let initial_divergence = draw.divergence_of(config, &draw.initial);
    let (final_mean, final_std) = mean_std(&final_states);
    let mut distances: Vec<f64> = (0..samples)
        .map(|i| {
            let r = final_states.row(i);
            (r[0] - config.target.mean[0]).hypot(r[1] - config.target.mean[1])
        })
        .collect();
    let mean_xy_distance = distances.iter().sum::<f64>() / samples as f64;
    distances.sort_by(|a, b| a.total_cmp(b));
    let median_xy_distance = distances[samples / 2];
    Ok(EvalReport {
        summary: EvalSummary {
            samples,
            seed,
            final_divergence,
            target_floor_divergence,
            initial_divergence,
            final_mean,
            final_std,
            mean_xy_distance,
            median_xy_distance,
            max_abs_control,
            trajectories_leaving_free_space: leaving.iter().filter(|&&b| b).count(),
            trajectories_hitting_obstacles: run.blocked.iter().filter(|&&b| b).count(),
        },
        initial: draw.initial,
        final_states,
        target: draw.target,
    })
}

/// The final divergence alone of `policy` from `draw`'s test states (as
/// [`evaluate`] computes it): the validation score of training and the
/// curves of `husky-sim figures`, without the checks of a full evaluation.
pub fn final_divergence(policy: &Policy, config: &TrainConfig, draw: &TestDraw) -> Result<f64> {
    let model = EvalModel::new(policy, config)?;
    let rollout = model.rollout(policy, config);
    let start = samples_tensor(&draw.initial, &model.device);
    let run = rollout.run_full(&model.net, start, &[config.steps()]);
    let last = samples_of(
        run.states.last().expect("the final state"),
        draw.initial.dim,
    );
    let final_states = wrap_angles(last, &policy.meta.angle_dims);
    Ok(draw.divergence_of(config, &final_states))
}

/// Per-coordinate mean and (population) standard deviation.
pub fn mean_std(s: &Samples) -> (Vec<f64>, Vec<f64>) {
    let n = s.len() as f64;
    let mut mean = vec![0.0; s.dim];
    let mut var = vec![0.0; s.dim];
    for i in 0..s.len() {
        for (k, v) in s.row(i).iter().enumerate() {
            mean[k] += v / n;
        }
    }
    for i in 0..s.len() {
        for (k, v) in s.row(i).iter().enumerate() {
            var[k] += (v - mean[k]).powi(2) / n;
        }
    }
    (mean, var.into_iter().map(f64::sqrt).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(initial: f64, last: f64, floor: f64) -> EvalSummary {
        EvalSummary {
            samples: 2000,
            seed: 0,
            final_divergence: last,
            target_floor_divergence: floor,
            initial_divergence: initial,
            final_mean: vec![],
            final_std: vec![],
            mean_xy_distance: 0.0,
            median_xy_distance: 0.0,
            max_abs_control: vec![],
            trajectories_leaving_free_space: 0,
            trajectories_hitting_obstacles: 0,
        }
    }

    #[test]
    fn the_learned_fraction_runs_on_a_log_scale_from_p_initial_to_the_floor() {
        let f = |a, b, c| summary(a, b, c).learned_fraction();
        // husky.json and the stuck seed-2 recipe (their eval figures).
        assert!((f(6256.4, 0.508, 0.0335).unwrap() - 0.776).abs() < 1e-3);
        assert!((f(6256.4, 1695.3, 0.0335).unwrap() - 0.108).abs() < 1e-3);
        // Half way in logs: the geometric mean of the two ends.
        assert!((f(100.0, 1.0, 0.01).unwrap() - 0.5).abs() < 1e-12);
        // Clamped; below zero at the floor; nothing to learn; no record.
        assert_eq!(f(100.0, 200.0, 0.01), Some(0.0));
        assert_eq!(f(100.0, -0.01, 0.01), Some(1.0));
        assert_eq!(f(0.012, 0.011, 0.01), None);
        assert_eq!(f(0.0, 0.5, 0.03), None);
        assert_eq!(f(100.0, f64::NAN, 0.01), None);
    }
}
