//! The fused training epoch: the cost of [`Problem::cost`] and its gradient
//! with respect to every weight and bias, by a hand-written forward rollout
//! and a manual reverse pass, with no tensor library in between.
//!
//! It computes what burn's autodiff computes on the burn path
//! (`optim.engine = "burn"`), in f32, up to rounding:
//!
//! - the reverse rollout of [`super::rollout::Rollout::run_full`]: input
//!   `(wrap(x) − state_offset) / state_scale` and the time input, the ReLU
//!   MLP, the optional `u_max · tanh` bounds, the system's velocity, an
//!   explicit Euler step and the clamp to the domain, whose gradient is zero
//!   where a coordinate was clamped (as burn's `max_pair`/`min_pair`);
//! - the kernel KL of [`super::divergence::kernel_kl`] at every instance,
//!   with the instance's bandwidth, over the cost coordinates, weighted (or
//!   the moment distance, `cost.kind = "moments"`, `moments.rs`);
//! - the running cost on the controls ([`super::rollout::DriveCost`]), whose
//!   gradient joins the controls' adjoint at every step;
//! - obstacles: the slide, stop or pass of a step into one and the intrusion
//!   cost (`obstacles.rs`), between the proposal and the clamp.
//!
//! Samples are independent until the cost, so the rollout runs in chunks of
//! up to 512 samples (at least two) on the rayon pool, each keeping what its
//! reverse pass needs (states, hidden activations past the first layer,
//! controls); the first hidden layer is recomputed on the way back. Inside
//! a chunk every array is feature-major (`[feature][sample]`) so that one
//! SIMD vector holds 8 samples: dense layers are register-tiled outer
//! products, the dynamics and activations are lane-wise, and the time input
//! is folded into the first layer's bias.
//!
//! The kernel KL streams each row (distance, exp, sums) without
//! materialising the M × M kernel matrices, and its gradient comes in closed
//! form from the softmax weights of the two log-sum-exps. The samples are
//! pre-scaled so the kernel is `2^−|x̃_i − x̃_j|²`; the self term is
//! symmetric, so each pair is evaluated once per pass (rows in fixed blocks,
//! partial sums added in order); kernel values below 2^−80 (≈ 1e−24, far
//! below f32 resolution next to the sums, which are ≥ 1) are taken as 0,
//! which keeps their products out of the slow subnormal range.
//!
//! Chunking does not depend on the number of threads and every reduction
//! runs in a fixed order, so an epoch is bit-for-bit repeatable.
//!
//! Configs it does not cover (see [`unsupported`]) use the burn path.

// The kernels index several arrays with one counter.
#![allow(clippy::needless_range_loop)]

mod backward;
mod dense;
mod forward;
mod kl;
mod moments;
mod obstacles;
mod simd;

use backward::*;
use dense::*;
use forward::*;
use kl::*;
use moments::*;
use obstacles::*;

use super::policy::MlpWeights;
use super::problem::Problem;
use super::system::ControlAffine;
use crate::config::train::{CostKind, TrainConfig};
use rayon::prelude::*;
use simd::{Portable, LANES};

/// Most cost coordinates the fused kernel KL handles.
pub const MAX_COST_DIMS: usize = 6;

/// Target chunk size (samples) of the rollout (at least two chunks).
const CHUNK: usize = 512;

/// Padding value of the KL sample arrays: far from every real sample, so
/// its kernel weight underflows.
const SENTINEL: f32 = 1e15;

/// Why the fused epoch cannot train `config` (`None`: it can).
pub fn unsupported(config: &TrainConfig) -> Option<String> {
    let Some(system) = super::system::by_name(&config.system) else {
        return Some(format!("an unknown system {:?}", config.system));
    };
    if system.name() != "unicycle" && !has_jacobians(system.as_ref()) {
        return Some(format!(
            "the system {:?} (it provides no Jacobians)",
            config.system
        ));
    }
    let kl_features = config.cost_dims().len() + 2 * config.compared_angles().len();
    if config.cost.kind == CostKind::Kl && kl_features > MAX_COST_DIMS {
        return Some(format!(
            "more than {MAX_COST_DIMS} compared coordinates (cost.dims, two per angle with cost.angle_weight)"
        ));
    }
    None
}

fn has_jacobians(system: &dyn ControlAffine) -> bool {
    let (d, m) = (system.state_dim(), system.control_dim());
    system.jacobians_one(
        &vec![0.0; d],
        &vec![0.0; m],
        &mut vec![0.0; d * d],
        &mut vec![0.0; d * m],
    )
}

/// What one fused epoch computed.
#[derive(Debug, Clone)]
pub struct Epoch {
    /// The weighted cost, as [`Problem::cost`].
    pub cost: f64,
    /// The divergence at each instance.
    pub per_instance: Vec<f64>,
    /// Per layer: ∂cost/∂weight (`inputs × outputs`, row-major as
    /// [`super::policy::DenseLayer`]) and ∂cost/∂bias.
    pub grads: Vec<(Vec<f32>, Vec<f32>)>,
    /// The reverse states at each instance, `[M, d]` row-major (empty unless asked for).
    pub states: Vec<Vec<f32>>,
}

/// Instruction set of the kernels, chosen once per engine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Isa {
    #[cfg(target_arch = "x86_64")]
    Avx2,
    Portable,
}

impl Isa {
    fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if super::provenance::has_avx2_fma() {
            return Isa::Avx2;
        }
        Isa::Portable
    }
}

/// The fused engine: reusable buffers for the epochs of one training run.
pub struct FusedEngine {
    isa: Isa,
    chunks: Vec<Chunk>,
}

impl Default for FusedEngine {
    fn default() -> Self {
        Self::new()
    }
}

impl FusedEngine {
    /// An engine using the best instruction set of this CPU.
    pub fn new() -> Self {
        Self {
            isa: Isa::detect(),
            chunks: Vec::new(),
        }
    }

    /// An engine using the portable kernels only (for tests).
    pub fn portable() -> Self {
        Self {
            isa: Isa::Portable,
            chunks: Vec::new(),
        }
    }

    /// Whether the SIMD (AVX2 + FMA) kernels are in use.
    pub fn is_simd(&self) -> bool {
        self.isa != Isa::Portable
    }

    /// The cost of `net` on `problem` and its gradient. `problem.config`
    /// must pass [`unsupported`].
    pub fn epoch(&mut self, problem: &Problem, net: &MlpWeights, want_states: bool) -> Epoch {
        let setup = Setup::new(problem, net, self.isa);
        let m = problem.forward_final.len();
        self.layout(m, &setup);
        let start = &problem.forward_final.data;
        self.chunks
            .par_iter_mut()
            .for_each(|c| run_chunk_forward(c, &setup, start));
        let states = if want_states {
            self.instance_states(&setup, m)
        } else {
            Vec::new()
        };
        let m8 = padded(m);
        let (per_instance, grad) = match problem.config.cost.kind {
            CostKind::Kl => Kl::new(problem, &self.chunks, &setup, m).run(self.isa),
            CostKind::Moments => moments(problem, &self.chunks, &setup, m, m8),
        };
        let cost = per_instance
            .iter()
            .zip(&problem.weights)
            .map(|(&v, w)| {
                w * if problem.config.cost.log_divergence {
                    log_divergence(v)
                } else {
                    v
                }
            })
            .sum::<f64>();
        self.chunks
            .par_iter_mut()
            .for_each(|c| run_chunk_backward(c, &setup, &grad, m8));
        // The running cost on the controls and the intrusion cost, summed
        // in chunk order.
        let cost = cost
            + self
                .chunks
                .iter()
                .map(|c| c.drive_cost + c.obstacle_cost)
                .sum::<f64>();
        let mut grads: Vec<(Vec<f32>, Vec<f32>)> = setup
            .layers
            .iter()
            .map(|l| (vec![0.0; l.ni * l.no], vec![0.0; l.no]))
            .collect();
        for c in &self.chunks {
            for ((w, b), (cw, cb)) in grads.iter_mut().zip(&c.grads) {
                w.iter_mut().zip(cw).for_each(|(a, b)| *a += b);
                b.iter_mut().zip(cb).for_each(|(a, b)| *a += b);
            }
        }
        Epoch {
            cost,
            per_instance,
            grads,
            states,
        }
    }

    /// Split `m` samples into chunks of whole vectors, independent of the
    /// thread count, and size their buffers.
    fn layout(&mut self, m: usize, s: &Setup) {
        let nv = m.div_ceil(LANES);
        let n_chunks = m.div_ceil(CHUNK).max(2).min(nv);
        let mut plan = Vec::with_capacity(n_chunks);
        let mut v0 = 0;
        for c in 0..n_chunks {
            let vs = nv / n_chunks + usize::from(c < nv % n_chunks);
            let offset = v0 * LANES;
            plan.push((offset, (vs * LANES).min(m - offset), vs * LANES));
            v0 += vs;
        }
        self.chunks.resize_with(n_chunks, Chunk::default);
        for (c, (offset, n, cw)) in self.chunks.iter_mut().zip(plan) {
            c.offset = offset;
            c.n = n;
            c.cw = cw;
            let steps = s.steps;
            resize(&mut c.xs, (steps + 1) * s.d * cw);
            resize(&mut c.hs, steps * s.hsz * cw);
            resize(&mut c.ys, steps * s.m * cw);
            resize(&mut c.xin, (s.n_in + 1) * cw);
            resize(&mut c.h1, s.layers[0].no * cw);
            resize(&mut c.bias0, s.layers[0].no);
            resize(&mut c.raw, s.m * cw);
            resize(&mut c.ga, s.maxw * cw);
            resize(&mut c.gb, s.maxw * cw);
            resize(&mut c.adj, s.d * cw);
            resize(&mut c.adjx, s.d * cw);
            if s.obstacles.is_some() {
                resize(&mut c.prop, s.d * cw);
                resize(&mut c.adjp, s.d * cw);
                c.contacts.resize_with(steps, Vec::new);
            }
            c.grads = s
                .layers
                .iter()
                .map(|l| (vec![0.0; l.ni * l.no], vec![0.0; l.no]))
                .collect();
        }
    }

    fn instance_states(&self, s: &Setup, m: usize) -> Vec<Vec<f32>> {
        s.instance_steps
            .iter()
            .map(|&step| {
                let mut out = vec![0.0; m * s.d];
                for c in &self.chunks {
                    let xs = &c.xs[step * s.d * c.cw..(step + 1) * s.d * c.cw];
                    for lane in 0..c.n {
                        for i in 0..s.d {
                            out[(c.offset + lane) * s.d + i] = xs[i * c.cw + lane];
                        }
                    }
                }
                out
            })
            .collect()
    }
}

/// `m` samples rounded up to whole SIMD vectors: the lanes per coordinate
/// of the cost's gradient arrays.
fn padded(m: usize) -> usize {
    m.div_ceil(LANES) * LANES
}

/// Size a buffer (its old contents stay: every buffer is written before it is read).
fn resize(v: &mut Vec<f32>, n: usize) {
    v.resize(n, 0.0);
}

/// One dense layer's weights.
struct LayerRef<'a> {
    ni: usize,
    no: usize,
    w: &'a [f32],
    b: &'a [f32],
    /// The weights transposed, `[no][ni]`, for the reverse pass.
    wt: Vec<f32>,
}

/// How the system's velocity is computed.
enum Dynamics<'a> {
    /// Lane-wise SIMD unicycle.
    Unicycle,
    /// Any system with Jacobians, per sample in f64.
    Generic(&'a dyn ControlAffine),
}

/// Everything an epoch needs besides the buffers, in f32.
struct Setup<'a> {
    d: usize,
    m: usize,
    steps: usize,
    dt: f32,
    /// Time input of the network at each step.
    t_in: Vec<f32>,
    off: Vec<f32>,
    scale: Vec<f32>,
    low: Vec<f32>,
    high: Vec<f32>,
    angle: Vec<bool>,
    /// Per state coordinate: the input row of its sin θ when angles enter as
    /// (cos θ, sin θ) (`PolicyMeta::cos_sin_angles`), else `None`.
    sin_row: Vec<Option<usize>>,
    /// The network's state feature rows (the time row comes after them).
    n_in: usize,
    /// The target-frame inputs (`PolicyMeta::target_frame`), instead of
    /// the state's.
    target_frame: Option<TargetFrame>,
    bounds: Option<Vec<f32>>,
    dynamics: Dynamics<'a>,
    layers: Vec<LayerRef<'a>>,
    /// Row offset of stored hidden layer l (l ≥ 1) within a step's block.
    hoff: Vec<usize>,
    /// Rows of stored hidden activations per step.
    hsz: usize,
    /// Widest layer output.
    maxw: usize,
    instance_steps: Vec<usize>,
    /// Instances measured after each step index 0 ..= steps.
    inst_at: Vec<Vec<usize>>,
    cost_dims: Vec<usize>,
    /// What the kernel KL compares, in order ([`super::problem::divergence_features`]).
    kl_features: Vec<KlFeature>,
    /// Per instance: c δ, the length of the angle features.
    angle_length: Vec<f32>,
    /// The running cost on the controls, if any.
    drive: Option<Drive>,
    /// The obstacles, if any.
    obstacles: Option<Obstacles<'a>>,
    isa: Isa,
}

/// One coordinate the kernel KL compares: a state coordinate, or c δ times
/// the cosine or sine of an angle coordinate.
#[derive(Debug, Clone, Copy, PartialEq)]
enum KlFeature {
    State(usize),
    Cos(usize),
    Sin(usize),
}

impl KlFeature {
    /// The features of `config`: its cost coordinates, then (cos, sin) of
    /// each compared angle.
    fn of(config: &TrainConfig) -> Vec<Self> {
        let mut f: Vec<Self> = config.cost_dims().into_iter().map(Self::State).collect();
        for a in config.compared_angles() {
            f.extend([Self::Cos(a), Self::Sin(a)]);
        }
        f
    }

    /// The feature's value for state coordinate value `x` (`length`: c δ).
    fn value(self, x: f64, length: f64) -> f64 {
        match self {
            Self::State(_) => x,
            Self::Cos(_) => length * x.cos(),
            Self::Sin(_) => length * x.sin(),
        }
    }

    /// The state coordinate it reads.
    fn dim(self) -> usize {
        match self {
            Self::State(d) | Self::Cos(d) | Self::Sin(d) => d,
        }
    }

    /// d(value)/dx at `x`.
    fn slope(self, x: f64, length: f64) -> f64 {
        match self {
            Self::State(_) => 1.0,
            Self::Cos(_) => -length * x.sin(),
            Self::Sin(_) => length * x.cos(),
        }
    }
}

/// [`super::rollout::DriveCost`] in the kernels' terms: the gradient of
/// Σ_k dt/M Σ_i [reverse · min(u_0, 0)² + Σ_j effort_j · u_j² / scale_j² +
/// path · |u_0 / scale_0|] with respect to each control (effort_j: the
/// effort weight, plus the turn weight for control 1).
struct Drive {
    reverse: f64,
    effort: Vec<f64>,
    path: f64,
    scale0: f64,
    inv_scale2: Vec<f64>,
    /// dt / M.
    per_sample_step: f64,
}

impl<'a> Setup<'a> {
    fn new(problem: &'a Problem<'a>, net: &'a MlpWeights, isa: Isa) -> Self {
        let meta = &problem.meta;
        let d = meta.state_dim;
        let steps = problem.config.steps();
        let dt_s = problem.config.forward.dt_s;
        let t_in = (0..steps)
            .map(|k| super::features::time_input(k as f64 * dt_s, meta) as f32)
            .collect();
        let mut low: Vec<f32> = meta.domain_low.iter().map(|&v| v as f32).collect();
        let mut high: Vec<f32> = meta.domain_high.iter().map(|&v| v as f32).collect();
        let mut angle = vec![false; d];
        for &i in &meta.angle_dims {
            low[i] = -1e30;
            high[i] = 1e30;
            angle[i] = true;
        }
        let layers: Vec<LayerRef<'a>> = net
            .layers
            .iter()
            .map(|l| {
                let (ni, no) = (l.inputs, l.outputs);
                let mut wt = vec![0.0; ni * no];
                for i in 0..ni {
                    for o in 0..no {
                        wt[o * ni + i] = l.weight[i * no + o];
                    }
                }
                LayerRef {
                    ni,
                    no,
                    w: &l.weight,
                    b: &l.bias,
                    wt,
                }
            })
            .collect();
        assert!(layers.len() >= 2, "the fused epoch needs a hidden layer");
        let n_in = super::features::state_features(meta);
        assert_eq!(layers[0].ni, n_in + 1, "network input width");
        let mut sin_row = vec![None; d];
        if meta.cos_sin_angles {
            for (j, &i) in meta.angle_dims.iter().enumerate() {
                sin_row[i] = Some(d + j);
            }
        }
        let target_frame = meta.target_frame.then(|| TargetFrame::of(meta));
        let mut hoff = vec![0; layers.len()];
        let mut hsz = 0;
        for l in 1..layers.len() - 1 {
            hoff[l] = hsz;
            hsz += layers[l].no;
        }
        let maxw = layers.iter().map(|l| l.no.max(l.ni)).max().unwrap_or(1);
        let mut inst_at = vec![Vec::new(); steps + 1];
        for (k, &s) in problem.instance_steps.iter().enumerate() {
            inst_at[s].push(k);
        }
        let system = problem.system.as_ref();
        Self {
            d,
            m: meta.control_dim,
            steps,
            dt: dt_s as f32,
            t_in,
            off: meta.state_offset.iter().map(|&v| v as f32).collect(),
            scale: meta.state_scale.iter().map(|&v| v as f32).collect(),
            low,
            high,
            angle,
            sin_row,
            n_in,
            target_frame,
            bounds: meta
                .control_bounds
                .as_ref()
                .map(|b| b.iter().map(|&v| v as f32).collect()),
            dynamics: if system.name() == "unicycle" {
                Dynamics::Unicycle
            } else {
                Dynamics::Generic(system)
            },
            layers,
            hoff,
            hsz,
            maxw,
            instance_steps: problem.instance_steps.clone(),
            inst_at,
            cost_dims: problem.config.cost_dims(),
            kl_features: KlFeature::of(problem.config),
            angle_length: problem
                .bandwidths
                .iter()
                .map(|&h| (problem.config.cost.angle_weight * h) as f32)
                .collect(),
            drive: super::rollout::DriveCost::of(problem.config, meta, problem.drive_scale).map(
                |c| Drive {
                    reverse: c.reverse,
                    effort: (0..c.scale.len())
                        .map(|j| c.effort + if j == 1 { c.turn } else { 0.0 })
                        .collect(),
                    path: c.path,
                    scale0: c.scale[0],
                    inv_scale2: c.scale.iter().map(|v| 1.0 / (v * v)).collect(),
                    per_sample_step: dt_s / problem.forward_final.len() as f64,
                },
            ),
            obstacles: Obstacles::of(problem),
            isa,
        }
    }
}

/// A chunk of samples and what its reverse pass needs, feature-major with
/// `cw` lanes per feature (`n` real samples from global index `offset`, the
/// rest padding that carries no gradient).
#[derive(Default)]
struct Chunk {
    offset: usize,
    n: usize,
    cw: usize,
    /// States before each step and after the last: `(steps + 1) × d × cw`.
    xs: Vec<f32>,
    /// Hidden activations of layers 1.. per step: `steps × hsz × cw`.
    hs: Vec<f32>,
    /// Per step: tanh(raw) with control bounds, else raw: `steps × m × cw`.
    ys: Vec<f32>,
    xin: Vec<f32>,
    /// Layer 0's bias with the time input folded in, for the current step.
    bias0: Vec<f32>,
    h1: Vec<f32>,
    raw: Vec<f32>,
    ga: Vec<f32>,
    gb: Vec<f32>,
    adj: Vec<f32>,
    adjx: Vec<f32>,
    grads: Vec<(Vec<f32>, Vec<f32>)>,
    /// This chunk's share of the running cost on the controls.
    drive_cost: f64,
    /// With obstacles: per step, the samples that met them.
    contacts: Vec<Vec<Contact>>,
    /// With obstacles: the recomputed proposals and their adjoint (`d × cw`).
    prop: Vec<f32>,
    adjp: Vec<f32>,
    /// With obstacles: the planar adjoint stopped samples pass to their state.
    direct: Vec<(u32, [f32; 2])>,
    /// This chunk's share of the intrusion cost.
    obstacle_cost: f64,
}
