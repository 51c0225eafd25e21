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
//!   with the instance's bandwidth, over the cost coordinates, weighted.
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

mod simd;

use super::policy::MlpWeights;
use super::system::ControlAffine;
use super::train::Problem;
use crate::config::train::{CostKind, TrainConfig};
use rayon::prelude::*;
use simd::{Portable, Simd, LANES};

/// Most cost coordinates the fused kernel KL handles.
pub const MAX_COST_DIMS: usize = 6;

/// Target chunk size (samples) of the rollout (at least two chunks).
const CHUNK: usize = 512;

/// Padding value of the KL sample arrays: far from every real sample, so
/// its kernel weight underflows.
const SENTINEL: f32 = 1e15;

/// Why the fused epoch cannot train `config` (`None`: it can).
pub fn unsupported(config: &TrainConfig) -> Option<String> {
    if !config.obstacles.is_empty() {
        return Some("obstacles (the fused epoch has no sliding step)".into());
    }
    if config.cost.kind != CostKind::Kl {
        return Some(
            "cost.kind = \"moments\" (the fused epoch computes the kernel KL only)".into(),
        );
    }
    let Some(system) = super::system::by_name(&config.system) else {
        return Some(format!("an unknown system {:?}", config.system));
    };
    if system.name() != "unicycle" && !has_jacobians(system.as_ref()) {
        return Some(format!(
            "the system {:?} (it provides no Jacobians)",
            config.system
        ));
    }
    if config.cost_dims().len() > MAX_COST_DIMS {
        return Some(format!("more than {MAX_COST_DIMS} cost.dims"));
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
        let kl = Kl::new(problem, &self.chunks, &setup, m);
        let (per_instance, grad) = kl.run(self.isa);
        let cost = per_instance
            .iter()
            .zip(&problem.weights)
            .map(|(v, w)| v * w)
            .sum();
        let m8 = kl.m8;
        self.chunks
            .par_iter_mut()
            .for_each(|c| run_chunk_backward(c, &setup, &grad, m8));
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
            resize(&mut c.xin, (s.d + 1) * cw);
            resize(&mut c.h1, s.layers[0].no * cw);
            resize(&mut c.bias0, s.layers[0].no);
            resize(&mut c.raw, s.m * cw);
            resize(&mut c.ga, s.maxw * cw);
            resize(&mut c.gb, s.maxw * cw);
            resize(&mut c.adj, s.d * cw);
            resize(&mut c.adjx, s.d * cw);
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
    isa: Isa,
}

impl<'a> Setup<'a> {
    fn new(problem: &'a Problem<'a>, net: &'a MlpWeights, isa: Isa) -> Self {
        let meta = &problem.meta;
        let d = meta.state_dim;
        let steps = problem.config.steps();
        let dt_s = problem.config.forward.dt_s;
        let t_in = (0..steps)
            .map(|k| super::policy::time_input(k as f64 * dt_s, meta) as f32)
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
        assert_eq!(layers[0].ni, d + 1, "network input width");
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
}

// ---------------------------------------------------------------------------
// Entry points: one instance per instruction set.

fn run_chunk_forward(c: &mut Chunk, s: &Setup, start: &[f64]) {
    match s.isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => {
            #[target_feature(enable = "avx2,fma")]
            unsafe fn avx2(c: &mut Chunk, s: &Setup, start: &[f64]) {
                chunk_forward::<simd::Avx2>(c, s, start)
            }
            // SAFETY: Isa::Avx2 is only chosen after detecting avx2 and fma.
            unsafe { avx2(c, s, start) }
        }
        Isa::Portable => chunk_forward::<Portable>(c, s, start),
    }
}

fn run_chunk_backward(c: &mut Chunk, s: &Setup, grad: &[Vec<f32>], m8: usize) {
    match s.isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => {
            #[target_feature(enable = "avx2,fma")]
            unsafe fn avx2(c: &mut Chunk, s: &Setup, grad: &[Vec<f32>], m8: usize) {
                chunk_backward::<simd::Avx2>(c, s, grad, m8)
            }
            // SAFETY: Isa::Avx2 is only chosen after detecting avx2 and fma.
            unsafe { avx2(c, s, grad, m8) }
        }
        Isa::Portable => chunk_backward::<Portable>(c, s, grad, m8),
    }
}

// ---------------------------------------------------------------------------
// Dense layers on feature-major blocks.

/// Epilogue of a tile pass.
const EPI_NONE: u8 = 0;
const EPI_RELU: u8 = 1;
const EPI_MASK: u8 = 2;

/// `out[r][s] = bias_r + Σ_k w[r·sr + k·sk] · inp[k][s]` for `rows` rows and
/// all `cw` lanes, followed by the epilogue: ReLU, or zero where
/// `mask[r][s] ≤ 0` (the ReLU derivative of the layer below).
///
/// # Safety
/// `w` must cover every `r·sr + k·sk`, `bias` (if not null) `rows` values,
/// `inp` `kn × cw`, `out` and `mask` (with `EPI_MASK`) `rows × cw` values.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn matmul_pass<S: Simd, const EPI: u8>(
    w: *const f32,
    sr: usize,
    sk: usize,
    kn: usize,
    bias: *const f32,
    rows: usize,
    inp: *const f32,
    out: *mut f32,
    mask: *const f32,
    cw: usize,
) {
    // SAFETY (whole function): offsets stay within the ranges the caller guarantees.
    unsafe {
        // Blocks of SBLOCK vectors of lanes: the input block stays in L1
        // while every row tile passes over it.
        let nv = cw / LANES;
        let mut b0 = 0;
        while b0 < nv {
            let b1 = (b0 + SBLOCK).min(nv);
            // 5 rows × 2 vectors: 10 accumulators, 2 loads and 5 broadcasts
            // per 10 FMAs, 13 registers (no spills).
            let mut r0 = 0;
            while r0 + 5 <= rows {
                rows_pass::<S, 5, EPI>(w, sr, sk, kn, bias, r0, inp, out, mask, cw, b0, b1);
                r0 += 5;
            }
            match rows - r0 {
                4 => rows_pass::<S, 4, EPI>(w, sr, sk, kn, bias, r0, inp, out, mask, cw, b0, b1),
                3 => rows_pass::<S, 3, EPI>(w, sr, sk, kn, bias, r0, inp, out, mask, cw, b0, b1),
                2 => rows_pass::<S, 2, EPI>(w, sr, sk, kn, bias, r0, inp, out, mask, cw, b0, b1),
                1 => rows_pass::<S, 1, EPI>(w, sr, sk, kn, bias, r0, inp, out, mask, cw, b0, b1),
                _ => {}
            }
            b0 = b1;
        }
    }
}

/// Vectors of lanes per cache block of [`matmul_pass`].
const SBLOCK: usize = 8;

#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn rows_pass<S: Simd, const R: usize, const EPI: u8>(
    w: *const f32,
    sr: usize,
    sk: usize,
    kn: usize,
    bias: *const f32,
    r0: usize,
    inp: *const f32,
    out: *mut f32,
    mask: *const f32,
    cw: usize,
    b0: usize,
    b1: usize,
) {
    // SAFETY: as matmul_pass.
    unsafe {
        let w = w.add(r0 * sr);
        let bias = if bias.is_null() { bias } else { bias.add(r0) };
        let out = out.add(r0 * cw);
        let mask = if EPI == EPI_MASK {
            mask.add(r0 * cw)
        } else {
            mask
        };
        let mut v0 = b0;
        while v0 + 2 <= b1 {
            tile::<S, R, 2, EPI>(w, sr, sk, kn, bias, inp, out, mask, cw, v0);
            v0 += 2;
        }
        if v0 < b1 {
            tile::<S, R, 1, EPI>(w, sr, sk, kn, bias, inp, out, mask, cw, v0);
        }
    }
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn tile<S: Simd, const R: usize, const V: usize, const EPI: u8>(
    w: *const f32,
    sr: usize,
    sk: usize,
    kn: usize,
    bias: *const f32,
    inp: *const f32,
    out: *mut f32,
    mask: *const f32,
    cw: usize,
    v0: usize,
) {
    // SAFETY: as matmul_pass.
    unsafe {
        let zero = S::splat(0.0);
        let mut acc = [[zero; V]; R];
        if !bias.is_null() {
            for (r, row) in acc.iter_mut().enumerate() {
                *row = [S::splat(*bias.add(r)); V];
            }
        }
        let ip = inp.add(v0 * LANES);
        for k in 0..kn {
            let mut x = [zero; V];
            for (v, xv) in x.iter_mut().enumerate() {
                *xv = S::load(ip.add(k * cw + v * LANES));
            }
            for (r, row) in acc.iter_mut().enumerate() {
                let wv = S::splat(*w.add(r * sr + k * sk));
                for v in 0..V {
                    row[v] = S::fma(wv, x[v], row[v]);
                }
            }
        }
        for (r, row) in acc.iter().enumerate() {
            for (v, &a) in row.iter().enumerate() {
                let at = r * cw + (v0 + v) * LANES;
                let a = match EPI {
                    EPI_RELU => S::max(a, zero),
                    EPI_MASK => S::and(S::gt(S::load(mask.add(at)), zero), a),
                    _ => a,
                };
                S::store(out.add(at), a);
            }
        }
    }
}

/// `dw[i][o] += Σ_s inp[i][s] · g[o][s]` and `db[o] += Σ_s g[o][s]` (and,
/// with `time_row = (row, t)`, `row[o] += t Σ_s g[o][s]`).
///
/// # Safety
/// `inp` must hold `ni × cw`, `g` `no × cw`, `dw` `ni × no` and `db` `no` values.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn weight_grad<S: Simd>(
    inp: *const f32,
    ni: usize,
    g: *const f32,
    no: usize,
    cw: usize,
    dw: *mut f32,
    db: *mut f32,
    time_row: Option<(*mut f32, f32)>,
) {
    // SAFETY: offsets stay within the ranges the caller guarantees.
    unsafe {
        // 4 × 2 accumulators, 4 + 2 loads per 8 FMAs: no register spills.
        // Gradient rows outer: their 2 rows stay in L1 while the input
        // rows stream past.
        let mut o0 = 0;
        while o0 < no {
            match no - o0 {
                1 => wgrad_cols::<S, 1>(inp, ni, g, no, cw, dw, o0),
                2 => wgrad_cols::<S, 2>(inp, ni, g, no, cw, dw, o0),
                3 => wgrad_cols::<S, 3>(inp, ni, g, no, cw, dw, o0),
                _ => wgrad_cols::<S, 4>(inp, ni, g, no, cw, dw, o0),
            }
            o0 += 4;
        }
        let nv = cw / LANES;
        for o in 0..no {
            // Four independent sums: one would wait on the add latency.
            let mut acc = [S::splat(0.0); 4];
            let gp = g.add(o * cw);
            let mut v = 0;
            while v + 4 <= nv {
                for (a, acc) in acc.iter_mut().enumerate() {
                    *acc = S::add(*acc, S::load(gp.add((v + a) * LANES)));
                }
                v += 4;
            }
            while v < nv {
                acc[0] = S::add(acc[0], S::load(gp.add(v * LANES)));
                v += 1;
            }
            let sum = S::hsum(S::add(S::add(acc[0], acc[1]), S::add(acc[2], acc[3])));
            *db.add(o) += sum;
            if let Some((row, t)) = time_row {
                // The time input t of every sample: Σ_s t g[o][s].
                *row.add(o) += t * sum;
            }
        }
    }
}

#[inline(always)]
unsafe fn wgrad_cols<S: Simd, const C: usize>(
    inp: *const f32,
    ni: usize,
    g: *const f32,
    no: usize,
    cw: usize,
    dw: *mut f32,
    o0: usize,
) {
    // SAFETY: as weight_grad.
    unsafe {
        let g = g.add(o0 * cw);
        let mut i0 = 0;
        while i0 + 2 <= ni {
            wgrad_tile::<S, 2, C>(inp.add(i0 * cw), g, cw, dw.add(i0 * no + o0), no);
            i0 += 2;
        }
        if i0 < ni {
            wgrad_tile::<S, 1, C>(inp.add(i0 * cw), g, cw, dw.add(i0 * no + o0), no);
        }
    }
}

#[inline(always)]
unsafe fn wgrad_tile<S: Simd, const R: usize, const C: usize>(
    inp: *const f32,
    g: *const f32,
    cw: usize,
    dw: *mut f32,
    no: usize,
) {
    // SAFETY: as weight_grad.
    unsafe {
        let zero = S::splat(0.0);
        let mut acc = [[zero; C]; R];
        for v in 0..cw / LANES {
            let mut x = [zero; R];
            for (r, xr) in x.iter_mut().enumerate() {
                *xr = S::load(inp.add(r * cw + v * LANES));
            }
            for c in 0..C {
                let gc = S::load(g.add(c * cw + v * LANES));
                for r in 0..R {
                    acc[r][c] = S::fma(x[r], gc, acc[r][c]);
                }
            }
        }
        if R * C == LANES {
            // One transposing reduction for all eight sums.
            let mut all = [zero; LANES];
            for r in 0..R {
                for c in 0..C {
                    all[r * C + c] = acc[r][c];
                }
            }
            let mut sums = [0.0f32; LANES];
            S::store(sums.as_mut_ptr(), S::reduce8(all));
            for r in 0..R {
                for c in 0..C {
                    *dw.add(r * no + c) += sums[r * C + c];
                }
            }
        } else {
            for (r, row) in acc.iter().enumerate() {
                for (c, &a) in row.iter().enumerate() {
                    *dw.add(r * no + c) += S::hsum(a);
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------
// The rollout of one chunk.

/// The network's state input (wrapped, normalised) of step `k`; the time
/// input is folded into layer 0's bias.
#[inline(always)]
fn build_input<S: Simd>(xs: &[f32], xin: &mut [f32], s: &Setup, cw: usize) {
    let pi = S::splat(std::f64::consts::PI as f32);
    let tau = S::splat(std::f64::consts::TAU as f32);
    for i in 0..s.d {
        let off = S::splat(s.off[i]);
        let scale = S::splat(s.scale[i]);
        let src = &xs[i * cw..(i + 1) * cw];
        let dst = &mut xin[i * cw..(i + 1) * cw];
        for v in 0..cw / LANES {
            // SAFETY: v * LANES + 8 <= cw.
            unsafe {
                let mut x = S::load(src.as_ptr().add(v * LANES));
                if s.angle[i] {
                    let turns = S::floor(S::div(S::add(x, pi), tau));
                    x = S::sub(x, S::mul(turns, tau));
                }
                S::store(
                    dst.as_mut_ptr().add(v * LANES),
                    S::div(S::sub(x, off), scale),
                );
            }
        }
    }
}

/// The network's hidden layers and output for the input in `c.xin`, at
/// step `k`: layer 0 into `c.h1`, layers 1.. into the step's stored block,
/// the last into `c.raw`. With `only_first`, just layer 0.
#[inline(always)]
fn network_forward<S: Simd>(c: &mut Chunk, s: &Setup, k: usize, only_first: bool) {
    let cw = c.cw;
    let last = s.layers.len() - 1;
    let hs = c.hs[k * s.hsz * cw..].as_mut_ptr();
    for (l, layer) in s.layers.iter().enumerate() {
        if only_first && l > 0 {
            break;
        }
        let inp: *const f32 = match l {
            0 => c.xin.as_ptr(),
            1 => c.h1.as_ptr(),
            // SAFETY: hoff[l − 1] + ni rows lie within the step's block.
            _ => unsafe { hs.add(s.hoff[l - 1] * cw) },
        };
        let out: *mut f32 = if l == last {
            c.raw.as_mut_ptr()
        } else if l == 0 {
            c.h1.as_mut_ptr()
        } else {
            // SAFETY: as above.
            unsafe { hs.add(s.hoff[l] * cw) }
        };
        // The time input is the same for every sample: fold it into the bias.
        let (b, kn) = if l == 0 {
            let t = s.t_in[k];
            let wt = &layer.w[s.d * layer.no..(s.d + 1) * layer.no];
            for ((b0, &b), &w) in c.bias0.iter_mut().zip(layer.b).zip(wt) {
                *b0 = b + t * w;
            }
            (c.bias0.as_ptr(), s.d)
        } else {
            (layer.b.as_ptr(), layer.ni)
        };
        // SAFETY: the buffers were sized by `layout` for these widths.
        unsafe {
            let w = layer.w.as_ptr();
            let np = std::ptr::null();
            if l == last {
                matmul_pass::<S, EPI_NONE>(w, 1, layer.no, kn, b, layer.no, inp, out, np, cw);
            } else {
                matmul_pass::<S, EPI_RELU>(w, 1, layer.no, kn, b, layer.no, inp, out, np, cw);
            }
        }
    }
}

#[inline(always)]
fn chunk_forward<S: Simd>(c: &mut Chunk, s: &Setup, start: &[f64]) {
    let (d, cw) = (s.d, c.cw);
    for i in 0..d {
        for lane in 0..cw {
            c.xs[i * cw + lane] = if lane < c.n {
                start[(c.offset + lane) * d + i] as f32
            } else {
                0.0
            };
        }
    }
    for k in 0..s.steps {
        build_input::<S>(&c.xs[k * d * cw..], &mut c.xin, s, cw);
        network_forward::<S>(c, s, k, false);
        let (before, after) = c.xs.split_at_mut((k + 1) * d * cw);
        let x = &before[k * d * cw..];
        let xn = &mut after[..d * cw];
        let y = &mut c.ys[k * s.m * cw..(k + 1) * s.m * cw];
        controls_forward::<S>(&c.raw, y, s, cw);
        match s.dynamics {
            Dynamics::Unicycle => unicycle_forward::<S>(x, y, xn, s, cw),
            Dynamics::Generic(sys) => generic_forward(sys, x, y, xn, s, cw),
        }
    }
}

/// `y = tanh(raw)` with control bounds, else `raw`.
#[inline(always)]
fn controls_forward<S: Simd>(raw: &[f32], y: &mut [f32], s: &Setup, cw: usize) {
    if s.bounds.is_none() {
        y.copy_from_slice(&raw[..s.m * cw]);
        return;
    }
    for v in 0..s.m * cw / LANES {
        // SAFETY: within m × cw.
        unsafe {
            let r = S::load(raw.as_ptr().add(v * LANES));
            S::store(y.as_mut_ptr().add(v * LANES), simd::tanh::<S>(r));
        }
    }
}

/// Burn's `max_pair(low)` then `min_pair(high)`.
#[inline(always)]
fn clamp<S: Simd>(p: S::V, lo: S::V, hi: S::V) -> S::V {
    let t = S::blend(S::lt(p, lo), lo, p);
    S::blend(S::lt(hi, t), hi, t)
}

/// The unicycle's per-step constants as vectors, shared by the forward step
/// and the reverse pass (which recomputes the proposal rather than store it).
struct UnicycleStep<S: Simd> {
    dt: S::V,
    bounds: [S::V; 2],
    lo: [S::V; 3],
    hi: [S::V; 3],
}

/// One unicycle proposal for 8 lanes: the bounded speed, sin θ, cos θ and
/// the unclamped next state.
struct Proposal<S: Simd> {
    u0: S::V,
    sn: S::V,
    cs: S::V,
    p: [S::V; 3],
}

impl<S: Simd> UnicycleStep<S> {
    #[inline(always)]
    fn new(s: &Setup) -> Self {
        let (b0, b1) = match &s.bounds {
            Some(b) => (b[0], b[1]),
            None => (1.0, 1.0),
        };
        Self {
            dt: S::splat(s.dt),
            bounds: [S::splat(b0), S::splat(b1)],
            lo: [S::splat(s.low[0]), S::splat(s.low[1]), S::splat(s.low[2])],
            hi: [
                S::splat(s.high[0]),
                S::splat(s.high[1]),
                S::splat(s.high[2]),
            ],
        }
    }

    /// The proposal of lanes `o..o + 8` of the states `x` and the network
    /// outputs `y` (rows of `cw` lanes).
    ///
    /// # Safety
    /// `o + 8 <= cw`, `x` holds 3 rows and `y` 2 rows of `cw` lanes.
    #[inline(always)]
    unsafe fn propose(&self, x: &[f32], y: &[f32], o: usize, cw: usize) -> Proposal<S> {
        unsafe {
            let x0 = S::load(x.as_ptr().add(o));
            let x1 = S::load(x.as_ptr().add(cw + o));
            let x2 = S::load(x.as_ptr().add(2 * cw + o));
            let u0 = S::mul(S::load(y.as_ptr().add(o)), self.bounds[0]);
            let u1 = S::mul(S::load(y.as_ptr().add(cw + o)), self.bounds[1]);
            let (sn, cs) = simd::sincos::<S>(x2);
            let p = [
                S::add(x0, S::mul(S::mul(u0, cs), self.dt)),
                S::add(x1, S::mul(S::mul(u0, sn), self.dt)),
                S::add(x2, S::mul(u1, self.dt)),
            ];
            Proposal { u0, sn, cs, p }
        }
    }
}

#[inline(always)]
fn unicycle_forward<S: Simd>(x: &[f32], y: &[f32], xn: &mut [f32], s: &Setup, cw: usize) {
    let k = UnicycleStep::<S>::new(s);
    for v in 0..cw / LANES {
        let o = v * LANES;
        // SAFETY: rows of cw lanes, o + 8 <= cw.
        unsafe {
            let p = k.propose(x, y, o, cw).p;
            for (i, pi) in p.into_iter().enumerate() {
                S::store(
                    xn.as_mut_ptr().add(i * cw + o),
                    clamp::<S>(pi, k.lo[i], k.hi[i]),
                );
            }
        }
    }
}

/// Burn's clamp, one value.
fn clamp1(p: f32, lo: f32, hi: f32) -> f32 {
    let t = if p < lo { lo } else { p };
    if hi < t {
        hi
    } else {
        t
    }
}

fn generic_forward(
    sys: &dyn ControlAffine,
    x: &[f32],
    y: &[f32],
    xn: &mut [f32],
    s: &Setup,
    cw: usize,
) {
    let (d, m) = (s.d, s.m);
    let mut xv = vec![0.0; d];
    let mut uv = vec![0.0; m];
    let mut xdot = vec![0.0; d];
    for lane in 0..cw {
        for i in 0..d {
            xv[i] = x[i * cw + lane] as f64;
        }
        for j in 0..m {
            uv[j] = control(y[j * cw + lane], s, j) as f64;
        }
        sys.velocity_one(&xv, &uv, &mut xdot);
        for i in 0..d {
            let xi = x[i * cw + lane];
            let p = xi + (xdot[i] as f32) * s.dt;
            xn[i * cw + lane] = clamp1(p, s.low[i], s.high[i]);
        }
    }
}

fn control(y: f32, s: &Setup, j: usize) -> f32 {
    match &s.bounds {
        Some(b) => y * b[j],
        None => y,
    }
}

// ---------------------------------------------------------------------------
// The reverse pass of one chunk.

#[inline(always)]
fn chunk_backward<S: Simd>(c: &mut Chunk, s: &Setup, grad: &[Vec<f32>], m8: usize) {
    let (d, cw) = (s.d, c.cw);
    for g in &mut c.grads {
        g.0.fill(0.0);
        g.1.fill(0.0);
    }
    c.adj.fill(0.0);
    let last = s.layers.len() - 1;
    for k in (0..s.steps).rev() {
        // What the next step back reads was stored long ago (DRAM by now):
        // ask for it while this step computes.
        if k > 0 {
            prefetch_block::<S>(&c.hs[(k - 1) * s.hsz * cw..k * s.hsz * cw]);
            prefetch_block::<S>(&c.xs[(k - 1) * d * cw..k * d * cw]);
            prefetch_block::<S>(&c.ys[(k - 1) * s.m * cw..k * s.m * cw]);
        }
        // The cost's gradient at the states after step k.
        for &inst in &s.inst_at[k + 1] {
            for (dd, &dim) in s.cost_dims.iter().enumerate() {
                let g = &grad[inst][dd * m8 + c.offset..dd * m8 + c.offset + c.n];
                for (a, &gv) in c.adj[dim * cw..dim * cw + c.n].iter_mut().zip(g) {
                    *a += gv;
                }
            }
        }
        build_input::<S>(&c.xs[k * d * cw..], &mut c.xin, s, cw);
        network_forward::<S>(c, s, k, true);
        let x = &c.xs[k * d * cw..(k + 1) * d * cw];
        let y = &c.ys[k * s.m * cw..(k + 1) * s.m * cw];
        // Dynamics: adjoint of x_k (without the network path) into adjx,
        // of the raw network output into ga.
        match s.dynamics {
            Dynamics::Unicycle => {
                unicycle_backward::<S>(x, y, &c.adj, &mut c.adjx, &mut c.ga, s, cw)
            }
            Dynamics::Generic(sys) => {
                generic_backward(sys, x, y, &c.adj, &mut c.adjx, &mut c.ga, s, cw)
            }
        }
        raw_backward::<S>(y, &mut c.ga, s, cw);
        // The network, top down; the gradient ping-pongs between ga and gb.
        let hs = c.hs[k * s.hsz * cw..].as_ptr();
        for l in (0..=last).rev() {
            let layer = &s.layers[l];
            let inp: *const f32 = match l {
                0 => c.xin.as_ptr(),
                1 => c.h1.as_ptr(),
                // SAFETY: hoff[l − 1] + ni rows lie within the step's block.
                _ => unsafe { hs.add(s.hoff[l - 1] * cw) },
            };
            let (dw, db) = &mut c.grads[l];
            // SAFETY: buffers sized by `layout` for these widths.
            unsafe {
                // Layer 0: the state rows, and the time row from the bias sums.
                let (ni, time_row) = if l == 0 {
                    (d, Some((dw.as_mut_ptr().add(d * layer.no), s.t_in[k])))
                } else {
                    (layer.ni, None)
                };
                weight_grad::<S>(
                    inp,
                    ni,
                    c.ga.as_ptr(),
                    layer.no,
                    cw,
                    dw.as_mut_ptr(),
                    db.as_mut_ptr(),
                    time_row,
                );
                let w = layer.wt.as_ptr();
                if l > 0 {
                    matmul_pass::<S, EPI_MASK>(
                        w,
                        1,
                        layer.ni,
                        layer.no,
                        std::ptr::null(),
                        layer.ni,
                        c.ga.as_ptr(),
                        c.gb.as_mut_ptr(),
                        inp,
                        cw,
                    );
                    std::mem::swap(&mut c.ga, &mut c.gb);
                } else if k > 0 {
                    matmul_pass::<S, EPI_NONE>(
                        w,
                        1,
                        layer.ni,
                        layer.no,
                        std::ptr::null(),
                        d,
                        c.ga.as_ptr(),
                        c.gb.as_mut_ptr(),
                        std::ptr::null(),
                        cw,
                    );
                }
            }
        }
        if k > 0 {
            // Through the input normalisation (the wrap has derivative 1).
            for i in 0..d {
                let scale = S::splat(s.scale[i]);
                for v in 0..cw / LANES {
                    let o = i * cw + v * LANES;
                    // SAFETY: within d × cw.
                    unsafe {
                        let gx = S::div(S::load(c.gb.as_ptr().add(o)), scale);
                        let a = S::add(S::load(c.adjx.as_ptr().add(o)), gx);
                        S::store(c.adj.as_mut_ptr().add(o), a);
                    }
                }
            }
        }
    }
}

/// Prefetch every cache line of `block`.
#[inline(always)]
fn prefetch_block<S: Simd>(block: &[f32]) {
    for i in (0..block.len()).step_by(16) {
        S::prefetch(block[i..].as_ptr());
    }
}

/// The adjoint of the raw network output from that of the controls (in `g`, in place).
#[inline(always)]
fn raw_backward<S: Simd>(y: &[f32], g: &mut [f32], s: &Setup, cw: usize) {
    let Some(b) = &s.bounds else {
        return;
    };
    let one = S::splat(1.0);
    for j in 0..s.m {
        let bj = S::splat(b[j]);
        for v in 0..cw / LANES {
            let o = j * cw + v * LANES;
            // SAFETY: within m × cw.
            unsafe {
                let yv = S::load(y.as_ptr().add(o));
                let gu = S::mul(S::load(g.as_ptr().add(o)), bj);
                let r = S::mul(gu, S::sub(one, S::mul(yv, yv)));
                S::store(g.as_mut_ptr().add(o), r);
            }
        }
    }
}

/// Mask of lanes where burn's clamp passes the gradient: `low ≤ p ≤ high`.
#[inline(always)]
fn passes<S: Simd>(p: S::V, lo: S::V, hi: S::V) -> S::V {
    S::nor(S::lt(p, lo), S::lt(hi, p))
}

#[inline(always)]
fn unicycle_backward<S: Simd>(
    x: &[f32],
    y: &[f32],
    adj: &[f32],
    adjx: &mut [f32],
    gu: &mut [f32],
    s: &Setup,
    cw: usize,
) {
    let k = UnicycleStep::<S>::new(s);
    let dt = k.dt;
    for v in 0..cw / LANES {
        let o = v * LANES;
        // SAFETY: rows of cw lanes, o + 8 <= cw.
        unsafe {
            let Proposal { u0, sn, cs, p } = k.propose(x, y, o, cw);
            let pass = |i: usize| {
                S::and(
                    passes::<S>(p[i], k.lo[i], k.hi[i]),
                    S::load(adj.as_ptr().add(i * cw + o)),
                )
            };
            let (a0, a1, a2) = (pass(0), pass(1), pass(2));
            // p0 = x0 + u0 cos θ dt, p1 = x1 + u0 sin θ dt, p2 = θ + u1 dt.
            let g0 = S::mul(S::fma(cs, a0, S::mul(sn, a1)), dt);
            let g1 = S::mul(a2, dt);
            let turn = S::sub(S::mul(cs, a1), S::mul(sn, a0));
            let ax2 = S::fma(S::mul(u0, dt), turn, a2);
            S::store(adjx.as_mut_ptr().add(o), a0);
            S::store(adjx.as_mut_ptr().add(cw + o), a1);
            S::store(adjx.as_mut_ptr().add(2 * cw + o), ax2);
            S::store(gu.as_mut_ptr().add(o), g0);
            S::store(gu.as_mut_ptr().add(cw + o), g1);
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn generic_backward(
    sys: &dyn ControlAffine,
    x: &[f32],
    y: &[f32],
    adj: &[f32],
    adjx: &mut [f32],
    gu: &mut [f32],
    s: &Setup,
    cw: usize,
) {
    let (d, m) = (s.d, s.m);
    let mut xv = vec![0.0; d];
    let mut uv = vec![0.0; m];
    let mut xdot = vec![0.0; d];
    let mut jx = vec![0.0; d * d];
    let mut ju = vec![0.0; d * m];
    let mut ap = vec![0.0f32; d];
    for lane in 0..cw {
        for i in 0..d {
            xv[i] = x[i * cw + lane] as f64;
        }
        for j in 0..m {
            uv[j] = control(y[j * cw + lane], s, j) as f64;
        }
        sys.velocity_one(&xv, &uv, &mut xdot);
        let ok = sys.jacobians_one(&xv, &uv, &mut jx, &mut ju);
        debug_assert!(ok, "checked by `unsupported`");
        for i in 0..d {
            let xi = x[i * cw + lane];
            let p = xi + (xdot[i] as f32) * s.dt;
            // Burn's clamp passes the gradient unless p < low or high < p.
            let pass = p.is_nan() || (p >= s.low[i] && p <= s.high[i]);
            ap[i] = if pass { adj[i * cw + lane] } else { 0.0 };
        }
        for k in 0..d {
            let mut a = ap[k] as f64;
            for i in 0..d {
                a += s.dt as f64 * jx[i * d + k] * ap[i] as f64;
            }
            adjx[k * cw + lane] = a as f32;
        }
        for j in 0..m {
            let mut a = 0.0;
            for i in 0..d {
                a += s.dt as f64 * ju[i * m + j] * ap[i] as f64;
            }
            gu[j * cw + lane] = a as f32;
        }
    }
}

// ---------------------------------------------------------------------------
// The kernel KL at every instance and its gradient.

/// Row blocks of the symmetric self-term passes per instance (fixed, so the
/// partial sums always add up in the same order).
const SELF_BLOCKS: usize = 8;

/// The samples of every instance, feature-major with `m8` lanes per
/// coordinate, scaled by `s = √(log2(e) / (2 δ²))` so that the kernel is
/// `2^−|x̃_i − x̃_j|²`.
struct Kl {
    m: usize,
    m8: usize,
    dc: usize,
    /// Per instance: scaled reverse states `q̃` and forward samples `r̃` (cost coordinates).
    q: Vec<Vec<f32>>,
    r: Vec<Vec<f32>>,
    /// Per instance: the scale s.
    s: Vec<f64>,
    /// Per instance: ∂cost/∂KL · 1/(M δ²).
    coef: Vec<f64>,
    /// ln(M_r / M_q).
    size_correction: f64,
    /// Row ranges of the self-term blocks (even starts).
    blocks: Vec<(usize, usize)>,
}

/// The cross term of one row: `−ln Σ_j K(q_i − r_j)` and the softmax-weighted
/// offset `Σ_j F_ij (r̃_j − q̃_i) / Y_i` (scaled coordinates).
#[derive(Clone, Copy, Default)]
struct CrossRow {
    value: f64,
    gc: [f32; MAX_COST_DIMS],
}

impl Kl {
    fn new(problem: &Problem, chunks: &[Chunk], s: &Setup, m: usize) -> Self {
        let m8 = m.div_ceil(LANES) * LANES;
        let dc = s.cost_dims.len();
        let n = s.instance_steps.len();
        let scales: Vec<f64> = problem
            .bandwidths
            .iter()
            .map(|&h| (std::f64::consts::LOG2_E * 0.5 / (h * h)).sqrt())
            .collect();
        let mut q = Vec::with_capacity(n);
        let mut r = Vec::with_capacity(n);
        for (k, &step) in s.instance_steps.iter().enumerate() {
            let sk = scales[k] as f32;
            let mut qk = vec![SENTINEL; dc * m8];
            for c in chunks {
                let xs = &c.xs[step * s.d * c.cw..];
                for (dd, &dim) in s.cost_dims.iter().enumerate() {
                    for lane in 0..c.n {
                        qk[dd * m8 + c.offset + lane] = xs[dim * c.cw + lane] * sk;
                    }
                }
            }
            q.push(qk);
            let f = &problem.forward_at_instances[k];
            let mut rk = vec![SENTINEL; dc * m8];
            for j in 0..f.len() {
                for (dd, &dim) in s.cost_dims.iter().enumerate() {
                    rk[dd * m8 + j] = f.data[j * f.dim + dim] as f32 * sk;
                }
            }
            r.push(rk);
        }
        let mr = problem.forward_at_instances[0].len();
        assert_eq!(mr, m, "forward and reverse clouds of equal size");
        let coef = problem
            .bandwidths
            .iter()
            .zip(&problem.weights)
            .map(|(&h, &w)| w / (m as f64 * h * h))
            .collect();
        // Row i of the upper triangle holds m − i pairs: cut it into blocks
        // of equal work, starting at even rows (rows go in pairs).
        let mut bounds = vec![0usize];
        for b in 1..SELF_BLOCKS {
            let x = m as f64 * (1.0 - (1.0 - b as f64 / SELF_BLOCKS as f64).sqrt());
            let i = ((x as usize) & !1).max(*bounds.last().unwrap()).min(m);
            bounds.push(i);
        }
        bounds.push(m);
        let blocks = bounds.windows(2).map(|w| (w[0], w[1])).collect();
        Self {
            m,
            m8,
            dc,
            q,
            r,
            s: scales,
            coef,
            size_correction: (mr as f64 / m as f64).ln(),
            blocks,
        }
    }

    /// The divergence per instance and its gradient with respect to the
    /// reverse states, per instance `[dc][m8]`, already weighted.
    fn run(&self, isa: Isa) -> (Vec<f64>, Vec<Vec<f32>>) {
        let (m, m8, n, dc) = (self.m, self.m8, self.q.len(), self.dc);
        let block = 8;
        let mut cross = vec![CrossRow::default(); n * m];
        cross
            .par_chunks_mut(block)
            .enumerate()
            .for_each(|(b, out)| kl_cross(isa, self, b * block, out));
        let tasks: Vec<(usize, usize, usize)> = (0..n)
            .flat_map(|k| self.blocks.iter().map(move |&(lo, hi)| (k, lo, hi)))
            .collect();
        let zparts: Vec<Vec<f32>> = tasks
            .par_iter()
            .map(|&(k, lo, hi)| {
                let mut part = vec![0.0f32; m8];
                kl_self_z(isa, self, k, lo, hi, &mut part);
                part
            })
            .collect();
        let nb = self.blocks.len();
        let mut invz = vec![vec![0.0f32; m8]; n];
        let mut values = vec![self.size_correction; n];
        for k in 0..n {
            let mut sum = 0.0;
            for i in 0..m {
                // The diagonal term exp(0) = 1, then the off-diagonal sums.
                let mut z = 1.0f32;
                for b in 0..nb {
                    z += zparts[k * nb + b][i];
                }
                invz[k][i] = 1.0 / z;
                sum += (z as f64).ln() + cross[k * m + i].value;
            }
            values[k] += sum / m as f64;
        }
        let gparts: Vec<Vec<f32>> = tasks
            .par_iter()
            .map(|&(k, lo, hi)| {
                let mut part = vec![0.0f32; dc * m8];
                kl_self_grad(isa, self, k, lo, hi, &invz[k], &mut part);
                part
            })
            .collect();
        let mut grad = vec![vec![0.0f32; dc * m8]; n];
        for (k, g) in grad.iter_mut().enumerate() {
            let coef = self.coef[k] / self.s[k];
            for dd in 0..dc {
                for i in 0..m {
                    let mut gs = 0.0f32;
                    for b in 0..nb {
                        gs += gparts[k * nb + b][dd * m8 + i];
                    }
                    let gc = cross[k * m + i].gc[dd];
                    g[dd * m8 + i] = (coef * (gs as f64 - gc as f64)) as f32;
                }
            }
        }
        (values, grad)
    }
}

/// `fn $name(isa, args…)` calling `$generic::<S>(args…)` with the kernels of `isa`.
macro_rules! dispatch {
    (fn $name:ident => $generic:ident ( $($arg:ident : $ty:ty),* )) => {
        #[allow(clippy::too_many_arguments)]
        fn $name(isa: Isa, $($arg: $ty),*) {
            match isa {
                #[cfg(target_arch = "x86_64")]
                Isa::Avx2 => {
                    #[allow(clippy::too_many_arguments)]
                    #[target_feature(enable = "avx2,fma")]
                    unsafe fn avx2($($arg: $ty),*) {
                        $generic::<simd::Avx2>($($arg),*)
                    }
                    // SAFETY: Isa::Avx2 is only chosen after detecting avx2 and fma.
                    unsafe { avx2($($arg),*) }
                }
                Isa::Portable => $generic::<Portable>($($arg),*),
            }
        }
    };
}

dispatch!(fn kl_cross => kl_cross_rows(kl: &Kl, idx0: usize, out: &mut [CrossRow]));
dispatch!(fn kl_self_z => kl_self_z_rows(kl: &Kl, k: usize, lo: usize, hi: usize, part: &mut [f32]));
dispatch!(fn kl_self_grad => kl_self_grad_rows(kl: &Kl, k: usize, lo: usize, hi: usize, invz: &[f32], part: &mut [f32]));

/// Expands `$body` with the const `$dc` equal to the runtime `dc` (1 ..= 6).
macro_rules! with_dc {
    ($dc_val:expr, $dc:ident => $body:expr) => {
        match $dc_val {
            1 => {
                const $dc: usize = 1;
                $body
            }
            2 => {
                const $dc: usize = 2;
                $body
            }
            3 => {
                const $dc: usize = 3;
                $body
            }
            4 => {
                const $dc: usize = 4;
                $body
            }
            5 => {
                const $dc: usize = 5;
                $body
            }
            _ => {
                const $dc: usize = 6;
                $body
            }
        }
    };
}

#[inline(always)]
fn kl_cross_rows<S: Simd>(kl: &Kl, idx0: usize, out: &mut [CrossRow]) {
    let mut buf = vec![0.0f32; kl.m8];
    for (e, o) in out.iter_mut().enumerate() {
        let idx = idx0 + e;
        let (k, i) = (idx / kl.m, idx % kl.m);
        *o = with_dc!(kl.dc, DC => cross_row::<S, DC>(&kl.q[k], &kl.r[k], kl.m8, i, &mut buf));
    }
}

#[inline(always)]
fn kl_self_z_rows<S: Simd>(kl: &Kl, k: usize, lo: usize, hi: usize, part: &mut [f32]) {
    let mut buf = vec![0.0f32; kl.m8];
    for i in lo..hi {
        with_dc!(kl.dc, DC => self_z_row::<S, DC>(&kl.q[k], kl.m, kl.m8, i, part, &mut buf));
    }
}

#[inline(always)]
fn kl_self_grad_rows<S: Simd>(
    kl: &Kl,
    k: usize,
    lo: usize,
    hi: usize,
    invz: &[f32],
    part: &mut [f32],
) {
    let mut buf = vec![0.0f32; kl.m8];
    for i in lo..hi {
        with_dc!(kl.dc, DC => self_grad_row::<S, DC>(&kl.q[k], invz, kl.m, kl.m8, i, part, &mut buf));
    }
}

/// Lane weights of vector `v`: 1 for samples `after < j < m`, else 0.
#[inline(always)]
fn lane_weights<S: Simd>(v: usize, after: Option<usize>, m: usize) -> S::V {
    let mut w = [0.0f32; LANES];
    for (l, x) in w.iter_mut().enumerate() {
        let j = v * LANES + l;
        *x = if j < m && after.is_none_or(|a| j > a) {
            1.0
        } else {
            0.0
        };
    }
    // SAFETY: 8 values.
    unsafe { S::load(w.as_ptr()) }
}

#[inline(always)]
fn splat_row<S: Simd, const DC: usize>(q: &[f32], m8: usize, i: usize) -> [S::V; DC] {
    let mut qi = [S::splat(0.0); DC];
    for (dd, v) in qi.iter_mut().enumerate() {
        *v = S::splat(q[dd * m8 + i]);
    }
    qi
}

/// Interleave this many independent vectors per loop iteration: the exp
/// chains are long and the FP scheduler small, so one chain per iteration
/// leaves the FMA pipes idle.
const UNROLL: usize = 4;

/// `f(v, u)` for the vectors `from .. to`, `UNROLL` at a time, then singly.
macro_rules! unrolled {
    ($from:expr, $to:expr, $u:ident, $v:ident => $body:expr) => {{
        let (from, to) = ($from, $to);
        let mut $v = from;
        while $v + UNROLL <= to {
            const $u: usize = UNROLL;
            $body;
            $v += UNROLL;
        }
        while $v < to {
            const $u: usize = 1;
            $body;
            $v += 1;
        }
    }};
}

/// Squared distances from `qi` of the samples in vectors `v .. v + U` of `x`.
#[inline(always)]
fn dist_n<S: Simd, const DC: usize, const U: usize>(
    x: &[f32],
    m8: usize,
    v: usize,
    qi: &[S::V; DC],
) -> ([S::V; U], [[S::V; DC]; U]) {
    let mut diff = [[S::splat(0.0); DC]; U];
    let mut d2 = [S::splat(0.0); U];
    for dd in 0..DC {
        for u in 0..U {
            // SAFETY: (v + u) < nv, within DC × m8.
            let xv = unsafe { S::load(x.as_ptr().add(dd * m8 + (v + u) * LANES)) };
            diff[u][dd] = S::sub(xv, qi[dd]);
            d2[u] = S::fma(diff[u][dd], diff[u][dd], d2[u]);
        }
    }
    (d2, diff)
}

/// The cross term of row `i`: its largest kernel value, then the shifted
/// sum and the weighted offset, in three sweeps over the row kept in `buf`
/// (`m8` values): distances, then the kernel (a loop of exps alone, whose
/// chains the CPU can overlap), then the weighted sums. Padding lanes hold
/// far-away samples, so their kernel values are exactly 0.
#[inline(always)]
fn cross_row<S: Simd, const DC: usize>(
    q: &[f32],
    r: &[f32],
    m8: usize,
    i: usize,
    buf: &mut [f32],
) -> CrossRow {
    let nv = m8 / LANES;
    let qi = splat_row::<S, DC>(q, m8, i);
    let bp = buf.as_mut_ptr();
    let mut dmin = [S::splat(f32::INFINITY); UNROLL];
    unrolled!(0, nv, U, v => {
        let (d2, _) = dist_n::<S, DC, U>(r, m8, v, &qi);
        for u in 0..U {
            dmin[u] = S::min(dmin[u], d2[u]);
            // SAFETY: v + u < nv, within m8.
            unsafe { S::store(bp.add((v + u) * LANES), d2[u]) };
        }
    });
    let mut dmv = dmin[0];
    for d in &dmin[1..] {
        dmv = S::min(dmv, *d);
    }
    let dm = S::hmin(dmv);
    let dm_v = S::splat(dm);
    let mut yacc = [S::splat(0.0); UNROLL];
    unrolled!(0, nv, U, v => {
        let mut y = [S::splat(0.0); U];
        for u in 0..U {
            // SAFETY: as above.
            y[u] = S::sub(dm_v, unsafe { S::load(bp.add((v + u) * LANES)) });
        }
        let f = simd::exp2_neg_n::<S, U>(y);
        for u in 0..U {
            yacc[u] = S::add(yacc[u], f[u]);
            // SAFETY: as above.
            unsafe { S::store(bp.add((v + u) * LANES), f[u]) };
        }
    });
    // Σ_j F_ij r̃_j (the offset Σ F (r̃ − q̃) follows from Y), two sets of
    // accumulators against the FMA latency.
    let mut ga = [S::splat(0.0); DC];
    let mut gb = [S::splat(0.0); DC];
    let mut v = 0;
    while v < nv {
        // SAFETY: v, v + 1 < nv, within m8 and DC × m8.
        unsafe {
            let f = S::load(bp.add(v * LANES));
            for dd in 0..DC {
                let x = S::load(r.as_ptr().add(dd * m8 + v * LANES));
                ga[dd] = S::fma(f, x, ga[dd]);
            }
            if v + 1 < nv {
                let f = S::load(bp.add((v + 1) * LANES));
                for dd in 0..DC {
                    let x = S::load(r.as_ptr().add(dd * m8 + (v + 1) * LANES));
                    gb[dd] = S::fma(f, x, gb[dd]);
                }
            }
        }
        v += 2;
    }
    let mut ys = yacc[0];
    for y in &yacc[1..] {
        ys = S::add(ys, *y);
    }
    let y = S::hsum(ys);
    let mut gc = [0.0; MAX_COST_DIMS];
    for dd in 0..DC {
        gc[dd] = S::hsum(S::add(ga[dd], gb[dd])) / y - q[dd * m8 + i];
    }
    CrossRow {
        // −(ln Y + max), max = −D̃_min ln 2 in natural units.
        value: -(y as f64).ln() + dm as f64 * std::f64::consts::LN_2,
        gc,
    }
}

/// Self term of row `i` over the columns after it: add `2^−D̃_ij` to
/// `part[i]` and, by symmetry, to `part[j]`. Sweeps as [`cross_row`].
#[inline(always)]
fn self_z_row<S: Simd, const DC: usize>(
    q: &[f32],
    m: usize,
    m8: usize,
    i: usize,
    part: &mut [f32],
    buf: &mut [f32],
) {
    let nv = m8 / LANES;
    let vi = i / LANES;
    let qi = splat_row::<S, DC>(q, m8, i);
    let bp = buf.as_mut_ptr();
    self_distances::<S, DC>(q, m8, vi, nv, &qi, bp);
    let mut zi = [S::splat(0.0); UNROLL];
    let pp = part.as_mut_ptr();
    unrolled!(vi, nv, U, v => {
        let mut y = [S::splat(0.0); U];
        for u in 0..U {
            // SAFETY: v + u < nv, within m8.
            y[u] = S::sub(S::splat(0.0), unsafe { S::load(bp.add((v + u) * LANES)) });
        }
        let mut e = simd::exp2_neg_n::<S, U>(y);
        for u in 0..U {
            if v + u == vi {
                e[u] = S::mul(e[u], lane_weights::<S>(v + u, Some(i), m));
            }
            zi[u] = S::add(zi[u], e[u]);
            // SAFETY: as above.
            unsafe {
                let p = pp.add((v + u) * LANES);
                S::store(p, S::add(S::load(p), e[u]));
            }
        }
    });
    let mut z = zi[0];
    for x in &zi[1..] {
        z = S::add(z, *x);
    }
    part[i] += S::hsum(z);
}

/// `buf[v] = |q̃_j − q̃_i|²` for the vectors `vi .. nv`.
#[inline(always)]
fn self_distances<S: Simd, const DC: usize>(
    q: &[f32],
    m8: usize,
    vi: usize,
    nv: usize,
    qi: &[S::V; DC],
    bp: *mut f32,
) {
    unrolled!(vi, nv, U, v => {
        let (d2, _) = dist_n::<S, DC, U>(q, m8, v, qi);
        for u in 0..U {
            // SAFETY: v + u < nv, within m8.
            unsafe { S::store(bp.add((v + u) * LANES), d2[u]) };
        }
    });
}

/// Self-term gradient of row `i` over the columns after it:
/// `c_ij = (1/Z_i + 1/Z_j) 2^−D̃_ij`, `g_i += c_ij (q̃_j − q̃_i)` and, by
/// symmetry, `g_j −= c_ij (q̃_j − q̃_i)`, into `part` (`[DC][m8]`). Sweeps as
/// [`cross_row`].
#[inline(always)]
fn self_grad_row<S: Simd, const DC: usize>(
    q: &[f32],
    invz: &[f32],
    m: usize,
    m8: usize,
    i: usize,
    part: &mut [f32],
    buf: &mut [f32],
) {
    let nv = m8 / LANES;
    let vi = i / LANES;
    let qi = splat_row::<S, DC>(q, m8, i);
    let zi = S::splat(invz[i]);
    let bp = buf.as_mut_ptr();
    self_distances::<S, DC>(q, m8, vi, nv, &qi, bp);
    unrolled!(vi, nv, U, v => {
        let mut y = [S::splat(0.0); U];
        for u in 0..U {
            // SAFETY: v + u < nv, within m8.
            y[u] = S::sub(S::splat(0.0), unsafe { S::load(bp.add((v + u) * LANES)) });
        }
        let e = simd::exp2_neg_n::<S, U>(y);
        for u in 0..U {
            // SAFETY: as above.
            unsafe {
                let zj = S::load(invz.as_ptr().add((v + u) * LANES));
                let mut c = S::mul(e[u], S::add(zi, zj));
                if v + u == vi {
                    c = S::mul(c, lane_weights::<S>(v + u, Some(i), m));
                }
                S::store(bp.add((v + u) * LANES), c);
            }
        }
    });
    let mut acc = [S::splat(0.0); DC];
    let pp = part.as_mut_ptr();
    for v in vi..nv {
        // SAFETY: v < nv, within m8 and DC × m8.
        unsafe {
            let c = S::load(bp.add(v * LANES));
            for dd in 0..DC {
                let x = S::load(q.as_ptr().add(dd * m8 + v * LANES));
                let t = S::mul(c, S::sub(x, qi[dd]));
                acc[dd] = S::add(acc[dd], t);
                let p = pp.add(dd * m8 + v * LANES);
                S::store(p, S::sub(S::load(p), t));
            }
        }
    }
    for dd in 0..DC {
        part[dd * m8 + i] += S::hsum(acc[dd]);
    }
}
