//! The forward rollout of one chunk: network, bounded controls and the
//! system's explicit Euler step, keeping what the reverse pass needs.

// The kernels index several arrays with one counter.
#![allow(clippy::needless_range_loop)]

use super::simd::{self, Simd, LANES};
use super::*;

/// The target-frame inputs (p, q) = R(−θ)(μ − (x, y)) / S and the box
/// radius max(|x̂|, |ŷ|) (input rows 0, 1 and 2, from state rows 0, 1 (x,
/// y) and 2 (θ)): μ, 1 / S and the scaling of x and y.
pub(super) struct TargetFrame {
    pub target: [f32; 2],
    pub inv_scale: f32,
    /// The box radius (input row 2): the offsets and 1 / scales of x and y.
    pub boxed: [f32; 4],
    /// (cos 2φ, sin 2φ) of the target's major axis φ, for input rows 3 and
    /// 4 (`PolicyMeta::target_axis_rad`).
    pub axis: Option<[f32; 2]>,
}

impl TargetFrame {
    /// The target frame of `meta` (which has `target_frame`).
    pub(super) fn of(meta: &crate::control::policy::PolicyMeta) -> Self {
        Self {
            target: [meta.target_mean[0] as f32, meta.target_mean[1] as f32],
            inv_scale: (1.0 / crate::control::features::target_frame_scale(meta)) as f32,
            boxed: [
                meta.state_offset[0] as f32,
                meta.state_offset[1] as f32,
                (1.0 / meta.state_scale[0]) as f32,
                (1.0 / meta.state_scale[1]) as f32,
            ],
            // The axis inputs at heading 0: (cos 2φ, sin 2φ).
            axis: meta.target_axis_rad.map(|phi| {
                crate::control::features::target_axis_inputs(0.0, phi).map(|v| v as f32)
            }),
        }
    }
}

/// The network's state input (wrapped, normalised) of step `k`; the time
/// input is folded into layer 0's bias.
#[inline(always)]
pub(super) fn build_input<S: Simd>(xs: &[f32], xin: &mut [f32], s: &Setup, cw: usize) {
    if let Some(f) = &s.target_frame {
        target_frame_input::<S>(xs, xin, f, cw);
        return;
    }
    let pi = S::splat(std::f64::consts::PI as f32);
    let tau = S::splat(std::f64::consts::TAU as f32);
    for i in 0..s.d {
        let off = S::splat(s.off[i]);
        let scale = S::splat(s.scale[i]);
        let src = &xs[i * cw..(i + 1) * cw];
        if let Some(sin_row) = s.sin_row[i] {
            // (cos θ, sin θ): cos in the angle's row, sin in its extra row.
            for v in 0..cw / LANES {
                // SAFETY: v * LANES + 8 <= cw, both rows within (n_in + 1) × cw.
                unsafe {
                    let (sn, cs) = super::simd::sincos::<S>(S::load(src.as_ptr().add(v * LANES)));
                    S::store(xin.as_mut_ptr().add(i * cw + v * LANES), cs);
                    S::store(xin.as_mut_ptr().add(sin_row * cw + v * LANES), sn);
                }
            }
            continue;
        }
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

/// The target-frame inputs (p, q) = R(−θ)(μ − (x, y)) / S and the box
/// radius into input rows 0, 1 and 2, and the target's axis into rows 3
/// and 4 where it has one.
#[inline(always)]
fn target_frame_input<S: Simd>(xs: &[f32], xin: &mut [f32], f: &TargetFrame, cw: usize) {
    for v in 0..cw / LANES {
        let o = v * LANES;
        // SAFETY: state rows 0..3 lie within d × cw, input rows 0..3
        // within (n_in + 1) × cw.
        unsafe {
            let [p, q, sn, cs] = target_frame_at::<S>(xs, f, cw, o);
            if let Some(axis) = f.axis {
                let [c, s] = axis_inputs::<S>(sn, cs, axis);
                S::store(xin.as_mut_ptr().add(3 * cw + o), c);
                S::store(xin.as_mut_ptr().add(4 * cw + o), s);
            }
            let k = S::splat(f.inv_scale);
            S::store(xin.as_mut_ptr().add(o), S::mul(p, k));
            S::store(xin.as_mut_ptr().add(cw + o), S::mul(q, k));
            let [a, b] = scaled_xy::<S>(xs, f.boxed, cw, o);
            S::store(
                xin.as_mut_ptr().add(2 * cw + o),
                S::max(abs::<S>(a), abs::<S>(b)),
            );
        }
    }
}

/// The unscaled (p, q) of the lanes at `o` of the states `xs`, then the
/// (sin θ, cos θ) they were made with.
///
/// # Safety
/// `xs` must hold state rows 0..3 of width `cw`, and `o + LANES <= cw`.
#[inline(always)]
pub(super) unsafe fn target_frame_at<S: Simd>(
    xs: &[f32],
    f: &TargetFrame,
    cw: usize,
    o: usize,
) -> [S::V; 4] {
    let dx = S::sub(S::splat(f.target[0]), S::load(xs.as_ptr().add(o)));
    let dy = S::sub(S::splat(f.target[1]), S::load(xs.as_ptr().add(cw + o)));
    let (sn, cs) = super::simd::sincos::<S>(S::load(xs.as_ptr().add(2 * cw + o)));
    [
        S::add(S::mul(dx, cs), S::mul(dy, sn)),
        S::sub(S::mul(dy, cs), S::mul(dx, sn)),
        sn,
        cs,
    ]
}

/// (cos 2(φ − θ), sin 2(φ − θ)) from (sin θ, cos θ) and `axis` = (cos 2φ,
/// sin 2φ): [`crate::control::features::target_axis_inputs`] per lane.
#[inline(always)]
pub(super) fn axis_inputs<S: Simd>(sn: S::V, cs: S::V, axis: [f32; 2]) -> [S::V; 2] {
    let c2 = S::sub(S::mul(cs, cs), S::mul(sn, sn));
    let s2 = S::mul(S::splat(2.0), S::mul(sn, cs));
    let (ca, sa) = (S::splat(axis[0]), S::splat(axis[1]));
    [
        S::add(S::mul(ca, c2), S::mul(sa, s2)),
        S::sub(S::mul(sa, c2), S::mul(ca, s2)),
    ]
}

/// |a| per lane.
#[inline(always)]
pub(super) fn abs<S: Simd>(a: S::V) -> S::V {
    S::max(a, S::sub(S::splat(0.0), a))
}

/// The scaled (x̂, ŷ) of the lanes at `o` of the states `xs` (`bx`: the
/// offsets and 1 / scales of x and y).
///
/// # Safety
/// `xs` must hold state rows 0..2 of width `cw`, and `o + LANES <= cw`.
#[inline(always)]
pub(super) unsafe fn scaled_xy<S: Simd>(
    xs: &[f32],
    bx: [f32; 4],
    cw: usize,
    o: usize,
) -> [S::V; 2] {
    let a = S::mul(
        S::sub(S::load(xs.as_ptr().add(o)), S::splat(bx[0])),
        S::splat(bx[2]),
    );
    let b = S::mul(
        S::sub(S::load(xs.as_ptr().add(cw + o)), S::splat(bx[1])),
        S::splat(bx[3]),
    );
    [a, b]
}

/// The network's hidden layers and output for the input in `c.xin`, at
/// step `k`: layer 0 into `c.h1`, layers 1.. into the step's stored block,
/// the last into `c.raw`. With `only_first`, just layer 0.
#[inline(always)]
pub(super) fn network_forward<S: Simd>(c: &mut Chunk, s: &Setup, k: usize, only_first: bool) {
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
            let wt = &layer.w[s.n_in * layer.no..(s.n_in + 1) * layer.no];
            for ((b0, &b), &w) in c.bias0.iter_mut().zip(layer.b).zip(wt) {
                *b0 = b + t * w;
            }
            (c.bias0.as_ptr(), s.n_in)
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
pub(super) fn chunk_forward<S: Simd>(c: &mut Chunk, s: &Setup, start: &[f64]) {
    let (d, cw) = (s.d, c.cw);
    c.obstacle_cost = 0.0;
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
        match &s.obstacles {
            None => step_forward::<S, true>(x, y, xn, s, cw),
            Some(obstacles) => {
                // Propose, meet the obstacles, then clamp to the domain.
                step_forward::<S, false>(x, y, xn, s, cw);
                c.obstacle_cost += obstacles.forward(&mut c.contacts[k], x, xn, cw, c.n);
                clamp_rows(xn, s, cw);
            }
        }
    }
}

/// The system's explicit Euler step of the states `x` under the network
/// outputs `y` into `xn`, clamped to the domain with `CLAMP`, else the bare
/// proposal.
#[inline(always)]
pub(super) fn step_forward<S: Simd, const CLAMP: bool>(
    x: &[f32],
    y: &[f32],
    xn: &mut [f32],
    s: &Setup,
    cw: usize,
) {
    match s.dynamics {
        Dynamics::Unicycle => unicycle_forward::<S, CLAMP>(x, y, xn, s, cw),
        Dynamics::Generic(sys) => generic_forward(sys, x, y, xn, s, cw, CLAMP),
    }
}

/// Burn's clamp of every state row to the domain, in place.
pub(super) fn clamp_rows(xn: &mut [f32], s: &Setup, cw: usize) {
    for i in 0..s.d {
        for v in &mut xn[i * cw..(i + 1) * cw] {
            *v = clamp1(*v, s.low[i], s.high[i]);
        }
    }
}

/// `y = tanh(raw)` with control bounds, else `raw`.
#[inline(always)]
pub(super) fn controls_forward<S: Simd>(raw: &[f32], y: &mut [f32], s: &Setup, cw: usize) {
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
pub(super) fn clamp<S: Simd>(p: S::V, lo: S::V, hi: S::V) -> S::V {
    let t = S::blend(S::lt(p, lo), lo, p);
    S::blend(S::lt(hi, t), hi, t)
}

/// The unicycle's per-step constants as vectors, shared by the forward step
/// and the reverse pass (which recomputes the proposal rather than store it).
pub(super) struct UnicycleStep<S: Simd> {
    pub(super) dt: S::V,
    pub(super) bounds: [S::V; 2],
    pub(super) lo: [S::V; 3],
    pub(super) hi: [S::V; 3],
}

/// One unicycle proposal for 8 lanes: the bounded speed, sin θ, cos θ and
/// the unclamped next state.
pub(super) struct Proposal<S: Simd> {
    pub(super) u0: S::V,
    pub(super) sn: S::V,
    pub(super) cs: S::V,
    pub(super) p: [S::V; 3],
}

impl<S: Simd> UnicycleStep<S> {
    #[inline(always)]
    pub(super) fn new(s: &Setup) -> Self {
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
    pub(super) unsafe fn propose(&self, x: &[f32], y: &[f32], o: usize, cw: usize) -> Proposal<S> {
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
pub(super) fn unicycle_forward<S: Simd, const CLAMP: bool>(
    x: &[f32],
    y: &[f32],
    xn: &mut [f32],
    s: &Setup,
    cw: usize,
) {
    let k = UnicycleStep::<S>::new(s);
    for v in 0..cw / LANES {
        let o = v * LANES;
        // SAFETY: rows of cw lanes, o + 8 <= cw.
        unsafe {
            let p = k.propose(x, y, o, cw).p;
            for (i, pi) in p.into_iter().enumerate() {
                let v = if CLAMP {
                    clamp::<S>(pi, k.lo[i], k.hi[i])
                } else {
                    pi
                };
                S::store(xn.as_mut_ptr().add(i * cw + o), v);
            }
        }
    }
}

/// Burn's clamp, one value.
pub(super) fn clamp1(p: f32, lo: f32, hi: f32) -> f32 {
    let t = if p < lo { lo } else { p };
    if hi < t {
        hi
    } else {
        t
    }
}

pub(super) fn generic_forward(
    sys: &dyn ControlAffine,
    x: &[f32],
    y: &[f32],
    xn: &mut [f32],
    s: &Setup,
    cw: usize,
    clamp: bool,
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
            xn[i * cw + lane] = if clamp {
                clamp1(p, s.low[i], s.high[i])
            } else {
                p
            };
        }
    }
}

pub(super) fn control(y: f32, s: &Setup, j: usize) -> f32 {
    match &s.bounds {
        Some(b) => y * b[j],
        None => y,
    }
}
