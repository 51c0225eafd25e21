//! The training problem of Algorithm 1: the forward clouds an epoch compares
//! with (step 1, redrawn with fresh samples when the config asks), the cost
//! of one reverse rollout against them (step 2, on burn autodiff), and the
//! tensor helpers the cost, `eval` and the engines share.

use super::diffusion::{run_forward, sample_target, Samples};
use super::divergence::{kernel_kl, moment_distance};
use super::network::Mlp;
use super::policy::PolicyMeta;
use super::rollout::{DriveCost, Rollout};
use super::system::{self, ControlAffine};
use super::worker::Worker;
use crate::config::train::{CostKind, InputScaling, TrainConfig};
use crate::error::{Error, Result};
use crate::geom::obstacles::ObstacleField;
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::mpsc;

/// Build the policy metadata (without metrics) for a config.
pub fn policy_meta(config: &TrainConfig, system: &dyn ControlAffine) -> Result<PolicyMeta> {
    let d = config.state_dim();
    let dom = &config.domain;
    let mut offset = vec![0.0; d];
    let mut scale = vec![1.0; d];
    let mut time_scale_s = 1.0;
    if config.policy.input_scaling == InputScaling::Domain {
        for i in 0..d {
            offset[i] = 0.5 * (dom.low[i] + dom.high[i]);
            scale[i] = 0.5 * (dom.high[i] - dom.low[i]);
        }
        time_scale_s = config.forward.horizon_s;
    }
    Ok(PolicyMeta {
        system: system.name().into(),
        state_dim: d,
        control_dim: system.control_dim(),
        state_units: system.state_units(),
        control_units: system.control_units(),
        domain_low: dom.low.clone(),
        domain_high: dom.high.clone(),
        angle_dims: dom.angle_dims.clone(),
        horizon_s: config.forward.horizon_s,
        time_scale_s,
        dt_s: config.forward.dt_s,
        state_offset: offset,
        state_scale: scale,
        control_bounds: config.policy.control_bounds.clone(),
        target_mean: config.target.mean.clone(),
        target_std: config.target.std.clone(),
        cost_dims: config.cost_dims(),
        train_config_toml: toml::to_string(config)
            .map_err(|e| Error::Runtime(format!("cannot serialise the training config: {e}")))?,
        metrics: serde_json::Value::Null,
        crate_version: env!("CARGO_PKG_VERSION").into(),
        trained_on: None,
        cos_sin_angles: config.policy.cos_sin_angles,
        target_frame: config.policy.target_frame,
        target_axis_rad: config
            .policy
            .target_frame
            .then(|| target_axis(config))
            .flatten(),
    })
}

/// The major axis of the training target in (x, y), `None` where it is round.
fn target_axis(config: &TrainConfig) -> Option<f64> {
    let t = &config.target;
    let (sx, sy) = (t.std[0], t.std[1]);
    super::features::major_axis(sx * sx, sy * sy, t.correlation_xy * sx * sy)
}

/// Tensor `[M, d]` of samples.
pub fn samples_tensor(s: &Samples, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(s.to_f32(), [s.len(), s.dim]), device)
}

/// Columns `dims` of `x`.
pub fn select_dims(x: Tensor<2>, dims: &[usize]) -> Tensor<2> {
    let [_, d] = x.dims();
    if dims.len() == d && dims.iter().enumerate().all(|(i, &k)| i == k) {
        return x;
    }
    let contiguous = dims.windows(2).all(|w| w[1] == w[0] + 1);
    if contiguous {
        return x.narrow(1, dims[0], dims.len());
    }
    Tensor::cat(dims.iter().map(|&i| x.clone().narrow(1, i, 1)).collect(), 1)
}

/// What the divergence compares of the samples `x` (all coordinates) at an
/// instance of kernel bandwidth `bandwidth`: the cost coordinates, then
/// `(c δ cos θ, c δ sin θ)` for each of [`TrainConfig::compared_angles`]
/// (c = `cost.angle_weight`).
pub fn divergence_features(config: &TrainConfig, x: Tensor<2>, bandwidth: f64) -> Tensor<2> {
    let base = select_dims(x.clone(), &config.cost_dims());
    let angles = config.compared_angles();
    if angles.is_empty() {
        return base;
    }
    let a = config.cost.angle_weight * bandwidth;
    let mut parts = vec![base];
    for &i in &angles {
        let theta = x.clone().narrow(1, i, 1);
        parts.push(theta.clone().cos().mul_scalar(a));
        parts.push(theta.sin().mul_scalar(a));
    }
    Tensor::cat(parts, 1)
}

/// The divergence the config asks for, with kernel bandwidth `bandwidth`
/// and the kernel KL's `self_weight` (`cost.self_weight` in training, 1 in
/// evaluation).
pub fn divergence(
    config: &TrainConfig,
    q: Tensor<2>,
    r: Tensor<2>,
    bandwidth: f64,
    self_weight: f64,
) -> Tensor<1> {
    match config.cost.kind {
        CostKind::Kl => kernel_kl(q, r, bandwidth, self_weight),
        CostKind::Moments => moment_distance(q, r),
    }
}

/// The kernel bandwidth for comparing with the reference cloud `reference`:
/// `cost.bandwidth`, or that fraction of the cloud's mean standard deviation
/// over the cost coordinates with `cost.relative_bandwidth`.
pub fn bandwidth_for(config: &TrainConfig, reference: &Samples) -> f64 {
    if !config.cost.relative_bandwidth {
        return config.cost.bandwidth;
    }
    let (_, std) = super::eval::mean_std(reference);
    let dims = config.cost_dims();
    let spread = dims.iter().map(|&i| std[i]).sum::<f64>() / dims.len() as f64;
    config.cost.bandwidth * spread
}

/// One draw of the forward process (step 1 of Algorithm 1): the fields of
/// [`Problem`] it sets.
pub struct ForwardDraw {
    target: Samples,
    forward_at_instances: Vec<Samples>,
    forward_final: Samples,
    bandwidths: Vec<f64>,
}

impl ForwardDraw {
    /// Draw p_target samples from `rng` and run the forward process from
    /// them, kept at the instances and at T.
    pub fn new(config: &TrainConfig, rng: &mut ChaCha8Rng) -> Self {
        let target = sample_target(config, rng, config.forward.samples);
        let k = config.steps();
        let mut keep: Vec<usize> = config.instance_steps().iter().map(|&s| k - s).collect();
        keep.push(k);
        let mut snaps = run_forward(config, rng, &target, &keep);
        let forward_final = snaps.pop().expect("final snapshot");
        Self {
            bandwidths: snaps.iter().map(|s| bandwidth_for(config, s)).collect(),
            forward_at_instances: snaps,
            forward_final,
            target,
        }
    }
}

/// The forward draws of `optim` epochs, one after another from one
/// generator, made on a thread of their own one draw ahead of training
/// (the same draws in the same order as drawn inline).
pub struct ForwardDraws {
    /// Declared before `worker`, so it closes first when dropped and the
    /// worker's next send ends its loop.
    receiver: mpsc::Receiver<ForwardDraw>,
    worker: Worker<()>,
}

impl ForwardDraws {
    /// Start drawing for `config` from `rng`.
    pub fn spawn(config: &TrainConfig, mut rng: ChaCha8Rng) -> Self {
        let (sender, receiver) = mpsc::sync_channel(1);
        let config = config.clone();
        let worker = Worker::spawn(move || {
            // Ends when the receiver is dropped.
            while sender.send(ForwardDraw::new(&config, &mut rng)).is_ok() {}
        });
        Self { receiver, worker }
    }

    /// The next draw.
    pub fn next_draw(&mut self) -> ForwardDraw {
        match self.receiver.recv() {
            Ok(draw) => draw,
            // The worker stopped: only a panic of its own, which the join
            // raises again, ends it early.
            Err(_) => {
                self.worker.join();
                unreachable!("the forward draws end only when dropped")
            }
        }
    }
}

/// The training problem: forward snapshots and everything an epoch needs.
pub struct Problem<'a> {
    /// The config.
    pub config: &'a TrainConfig,
    /// The system.
    pub system: Box<dyn ControlAffine>,
    /// The policy metadata (mapping used by the rollout).
    pub meta: PolicyMeta,
    /// Obstacles.
    pub obstacles: ObstacleField,
    /// Obstacles grown by `cost.obstacle_clearance`, for the intrusion cost
    /// (`None` for no clearance).
    pub clearance: Option<ObstacleField>,
    /// Reverse step index of each instance.
    pub instance_steps: Vec<usize>,
    /// Normalised instance weights.
    pub weights: Vec<f64>,
    /// Samples of p_target (forward step 0).
    pub target: Samples,
    /// Forward samples at forward time T − t_i, per instance.
    pub forward_at_instances: Vec<Samples>,
    /// Forward samples at T: the reverse starting cloud.
    pub forward_final: Samples,
    /// Kernel bandwidth per instance.
    pub bandwidths: Vec<f64>,
    /// This epoch's factors of the running cost's weights
    /// ([`super::rollout::drive_scale`]).
    pub drive_scale: [f64; 4],
}

impl<'a> Problem<'a> {
    /// Step 1 of Algorithm 1 (forward process), from the config's seed.
    pub fn new(config: &'a TrainConfig) -> Result<Self> {
        Self::with_seed(config, config.seed)
    }

    /// [`Problem::new`] with the forward process drawn from `seed` (a
    /// restart of `optim.restarts`).
    pub fn with_seed(config: &'a TrainConfig, seed: u64) -> Result<Self> {
        let system = system::by_name(&config.system)
            .ok_or_else(|| Error::Runtime(format!("unknown system {:?}", config.system)))?;
        let meta = policy_meta(config, system.as_ref())?;
        let mut problem = Self {
            bandwidths: Vec::new(),
            config,
            system,
            meta,
            obstacles: ObstacleField::new(&config.obstacles),
            clearance: ObstacleField::grown(&config.obstacles, config.cost.obstacle_clearance),
            instance_steps: config.instance_steps(),
            weights: config.instance_weights(),
            target: Samples::default(),
            forward_at_instances: Vec::new(),
            forward_final: Samples::default(),
            drive_scale: [1.0; 4],
        };
        problem.draw_forward(&mut ChaCha8Rng::seed_from_u64(seed));
        Ok(problem)
    }

    /// Draw p_target samples and run the forward process from them.
    pub fn draw_forward(&mut self, rng: &mut ChaCha8Rng) {
        self.set_forward(ForwardDraw::new(self.config, rng));
    }

    /// Take `draw` as the forward process (drawn for this problem's config).
    pub fn set_forward(&mut self, draw: ForwardDraw) {
        self.target = draw.target;
        self.forward_at_instances = draw.forward_at_instances;
        self.forward_final = draw.forward_final;
        self.bandwidths = draw.bandwidths;
    }

    /// The forward clouds as tensors: the reverse start and, per instance,
    /// the cost coordinates of the cloud it is compared with.
    pub fn forward_tensors(&self, device: &Device) -> (Tensor<2>, Vec<Tensor<2>>) {
        let start = samples_tensor(&self.forward_final, device);
        let forward = self
            .forward_at_instances
            .iter()
            .zip(&self.bandwidths)
            .map(|(s, &h)| divergence_features(self.config, samples_tensor(s, device), h))
            .collect();
        (start, forward)
    }

    /// The rollout of this problem.
    pub fn rollout(&self) -> Rollout<'_> {
        Rollout {
            system: self.system.as_ref(),
            meta: &self.meta,
            obstacles: &self.obstacles,
            clearance: self.clearance.as_ref(),
            contact: self.config.cost.obstacle_contact,
            drive: DriveCost::of(self.config, &self.meta, self.drive_scale),
            steps: self.config.steps(),
            dt_s: self.config.forward.dt_s,
        }
    }

    /// The cost and its per-instance terms for one reverse rollout, plus the
    /// reverse states at the instances.
    pub fn cost(
        &self,
        net: &Mlp,
        start: Tensor<2>,
        forward: &[Tensor<2>],
    ) -> (Tensor<1>, Vec<Tensor<1>>, Vec<Tensor<2>>) {
        let run = self.rollout().run_full(net, start, &self.instance_steps);
        let states = run.states;
        let terms: Vec<Tensor<1>> = states
            .iter()
            .zip(forward)
            .zip(&self.bandwidths)
            .map(|((x, f), &h)| {
                divergence(
                    self.config,
                    divergence_features(self.config, x.clone(), h),
                    f.clone(),
                    h,
                    self.config.cost.self_weight,
                )
            })
            .collect();
        let log = self.config.cost.log_divergence;
        let cost = terms
            .iter()
            .zip(&self.weights)
            .map(|(t, &w)| {
                let t = if log {
                    // ln(1 + max(D, −1/2)), as the fused engine's.
                    t.clone().clamp_min(-0.5).add_scalar(1.0).log()
                } else {
                    t.clone()
                };
                t.mul_scalar(w)
            })
            .reduce(|a, b| a + b)
            .expect("at least one instance");
        let w = self.config.cost.obstacle_weight;
        let cost = if w > 0.0 {
            cost + run.intrusion.mul_scalar(w)
        } else {
            cost
        };
        let cost = if self.rollout().drive.is_some() {
            cost + run.drive
        } else {
            cost
        };
        (cost, terms, states)
    }
}

/// The value of a 1-element tensor.
pub fn scalar(t: &Tensor<1>) -> f64 {
    t.clone()
        .into_data()
        .try_into_vec::<f32>()
        .expect("f32 scalar")[0] as f64
}
