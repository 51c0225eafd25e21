//! The reverse pass of one chunk: back-propagation through time of the
//! rollout, accumulating the weight and bias gradients.

// The kernels index several arrays with one counter.
#![allow(clippy::needless_range_loop)]

use super::forward::{abs, scaled_xy};
use super::simd::{Simd, LANES};
use super::*;
use crate::control::rollout::PATH_SMOOTHING;

#[inline(always)]
pub(super) fn chunk_backward<S: Simd>(c: &mut Chunk, s: &Setup, grad: &[Vec<f32>], m8: usize) {
    let (d, cw) = (s.d, c.cw);
    for g in &mut c.grads {
        g.0.fill(0.0);
        g.1.fill(0.0);
    }
    c.adj.fill(0.0);
    c.drive_cost = 0.0;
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
            let length = f64::from(s.angle_length[inst]);
            for (dd, &feature) in s.kl_features.iter().enumerate() {
                let dim = feature.dim();
                let g = &grad[inst][dd * m8 + c.offset..dd * m8 + c.offset + c.n];
                let after = &c.xs[(k + 1) * d * cw + dim * cw..][..c.n];
                let adj = &mut c.adj[dim * cw..dim * cw + c.n];
                if let KlFeature::State(_) = feature {
                    for (a, &gv) in adj.iter_mut().zip(g) {
                        *a += gv;
                    }
                } else {
                    for ((a, &gv), &x) in adj.iter_mut().zip(g).zip(after) {
                        *a += gv * feature.slope(f64::from(x), length) as f32;
                    }
                }
            }
        }
        build_input::<S>(&c.xs[k * d * cw..], &mut c.xin, s, cw);
        network_forward::<S>(c, s, k, true);
        let x = &c.xs[k * d * cw..(k + 1) * d * cw];
        let y = &c.ys[k * s.m * cw..(k + 1) * s.m * cw];
        // Dynamics: adjoint of x_k (without the network path) into adjx,
        // of the raw network output into ga.
        match &s.obstacles {
            None => step_backward::<S, true>(x, y, &c.adj, &mut c.adjx, &mut c.ga, s, cw),
            Some(obstacles) => {
                // The proposal again, then back through the clamp and the
                // obstacles to its adjoint, then through the step.
                step_forward::<S, false>(x, y, &mut c.prop, s, cw);
                obstacles.backward(
                    &c.contacts[k],
                    x,
                    &mut c.prop,
                    &c.adj,
                    &mut c.adjp,
                    &mut c.direct,
                    s,
                    cw,
                );
                step_backward::<S, false>(x, y, &c.adjp, &mut c.adjx, &mut c.ga, s, cw);
                for &(lane, a) in &c.direct {
                    c.adjx[lane as usize] += a[0];
                    c.adjx[cw + lane as usize] += a[1];
                }
            }
        }
        if let Some(drive) = &s.drive {
            c.drive_cost += drive_backward(drive, y, &mut c.ga, s, cw, c.n);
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
                    let n_in = s.n_in;
                    (
                        n_in,
                        Some((dw.as_mut_ptr().add(n_in * layer.no), s.t_in[k])),
                    )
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
                        s.n_in,
                        c.ga.as_ptr(),
                        c.gb.as_mut_ptr(),
                        std::ptr::null(),
                        cw,
                    );
                }
            }
        }
        if k > 0 {
            let x = &c.xs[k * d * cw..(k + 1) * d * cw];
            if let Some(f) = &s.target_frame {
                target_frame_backward::<S>(x, &c.gb, &c.adjx, &mut c.adj, f, cw);
                continue;
            }
            // Through the input normalisation (the wrap has derivative 1),
            // or through (cos θ, sin θ).
            for i in 0..d {
                if let Some(sin_row) = s.sin_row[i] {
                    for v in 0..cw / LANES {
                        let o = i * cw + v * LANES;
                        // SAFETY: rows i and sin_row lie within (n_in + 1) × cw.
                        unsafe {
                            let (sn, cs) = super::simd::sincos::<S>(S::load(x.as_ptr().add(o)));
                            let g_cos = S::load(c.gb.as_ptr().add(o));
                            let g_sin = S::load(c.gb.as_ptr().add(sin_row * cw + v * LANES));
                            // d cos = −sin dθ, d sin = cos dθ.
                            let gx = S::sub(S::mul(g_sin, cs), S::mul(g_cos, sn));
                            let a = S::add(S::load(c.adjx.as_ptr().add(o)), gx);
                            S::store(c.adj.as_mut_ptr().add(o), a);
                        }
                    }
                    continue;
                }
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

/// The adjoint of the state through the target-frame inputs: `adj` =
/// `adjx` + the input rows' adjoint `gb` through (p, q) = k R(−θ)(μ −
/// (x, y)) (∂/∂x = −k (cos θ, −sin θ), ∂/∂y = −k (sin θ, cos θ),
/// ∂/∂θ = k (q, −p), p and q unscaled), the box radius and the target's
/// axis.
fn target_frame_backward<S: Simd>(
    x: &[f32],
    gb: &[f32],
    adjx: &[f32],
    adj: &mut [f32],
    f: &TargetFrame,
    cw: usize,
) {
    let k = S::splat(f.inv_scale);
    for v in 0..cw / LANES {
        let o = v * LANES;
        // SAFETY: state rows 0..3 within d × cw, input rows 0..3 within
        // (n_in + 1) × cw.
        unsafe {
            let [p, q, sn, cs] = super::forward::target_frame_at::<S>(x, f, cw, o);
            let gp = S::mul(S::load(gb.as_ptr().add(o)), k);
            let gq = S::mul(S::load(gb.as_ptr().add(cw + o)), k);
            let gx = S::sub(S::mul(gq, sn), S::mul(gp, cs));
            let gy = S::sub(S::splat(0.0), S::add(S::mul(gp, sn), S::mul(gq, cs)));
            let mut gt = S::sub(S::mul(gp, q), S::mul(gq, p));
            if let Some(axis) = f.axis {
                // d/dθ (cos 2(φ − θ), sin 2(φ − θ)) = 2 (sin, −cos).
                let [c, s] = super::forward::axis_inputs::<S>(sn, cs, axis);
                let gc = S::load(gb.as_ptr().add(3 * cw + o));
                let gs = S::load(gb.as_ptr().add(4 * cw + o));
                let g = S::sub(S::mul(gc, s), S::mul(gs, c));
                gt = S::add(gt, S::mul(S::splat(2.0), g));
            }
            // The box radius max(|x̂|, |ŷ|): the larger carries g · sign / scale.
            let [a, b] = scaled_xy::<S>(x, f.boxed, cw, o);
            let g = S::load(gb.as_ptr().add(2 * cw + o));
            let zero = S::splat(0.0);
            let neg = S::sub(zero, g);
            let x_wins = S::lt(abs::<S>(b), abs::<S>(a));
            let sa = S::blend(S::lt(a, zero), neg, g);
            let sb = S::blend(S::lt(b, zero), neg, g);
            let gx = S::add(gx, S::blend(x_wins, S::mul(sa, S::splat(f.boxed[2])), zero));
            let gy = S::add(gy, S::blend(x_wins, zero, S::mul(sb, S::splat(f.boxed[3]))));
            for (row, g) in [(0, gx), (1, gy), (2, gt)] {
                let at = row * cw + o;
                let a = S::add(S::load(adjx.as_ptr().add(at)), g);
                S::store(adj.as_mut_ptr().add(at), a);
            }
        }
    }
}

/// One step of the running cost on the controls: adds its gradient to the
/// controls' adjoint `g` (real lanes only) and returns its value.
pub(super) fn drive_backward(
    drive: &Drive,
    y: &[f32],
    g: &mut [f32],
    s: &Setup,
    cw: usize,
    n: usize,
) -> f64 {
    let mut value = 0.0;
    let w = drive.per_sample_step;
    for j in 0..s.m {
        for lane in 0..n {
            let u = control(y[j * cw + lane], s, j) as f64;
            let mut phi = drive.effort[j] * u * u * drive.inv_scale2[j];
            let mut dphi = 2.0 * drive.effort[j] * u * drive.inv_scale2[j];
            if j == 0 && drive.path > 0.0 {
                let (a, eps) = (u / drive.scale0, PATH_SMOOTHING);
                let r = (a * a + eps * eps).sqrt();
                phi += drive.path * (r - eps);
                dphi += drive.path * a / r / drive.scale0;
            }
            if j == 0 && u < 0.0 {
                phi += drive.reverse * u * u;
                dphi += 2.0 * drive.reverse * u;
            }
            value += w * phi;
            g[j * cw + lane] += (w * dphi) as f32;
        }
    }
    value
}

/// Prefetch every cache line of `block`.
#[inline(always)]
pub(super) fn prefetch_block<S: Simd>(block: &[f32]) {
    for i in (0..block.len()).step_by(16) {
        S::prefetch(block[i..].as_ptr());
    }
}

/// The adjoint of the raw network output from that of the controls (in `g`, in place).
#[inline(always)]
pub(super) fn raw_backward<S: Simd>(y: &[f32], g: &mut [f32], s: &Setup, cw: usize) {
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

/// The reverse of [`step_forward`]: from the adjoint `adj` of the next
/// states, the adjoint of the states (without the network path) into `adjx`
/// and of the network outputs into `gu`. With `CLAMP`, `adj` is the
/// adjoint of the clamped states and the clamp's mask applies; without,
/// it is the proposal's.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn step_backward<S: Simd, const CLAMP: bool>(
    x: &[f32],
    y: &[f32],
    adj: &[f32],
    adjx: &mut [f32],
    gu: &mut [f32],
    s: &Setup,
    cw: usize,
) {
    match s.dynamics {
        Dynamics::Unicycle => unicycle_backward::<S, CLAMP>(x, y, adj, adjx, gu, s, cw),
        Dynamics::Generic(sys) => generic_backward(sys, x, y, adj, adjx, gu, s, cw, CLAMP),
    }
}

/// Mask of lanes where burn's clamp passes the gradient: `low ≤ p ≤ high`.
#[inline(always)]
pub(super) fn passes<S: Simd>(p: S::V, lo: S::V, hi: S::V) -> S::V {
    S::nor(S::lt(p, lo), S::lt(hi, p))
}

#[inline(always)]
pub(super) fn unicycle_backward<S: Simd, const CLAMP: bool>(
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
                let a = S::load(adj.as_ptr().add(i * cw + o));
                if CLAMP {
                    S::and(passes::<S>(p[i], k.lo[i], k.hi[i]), a)
                } else {
                    a
                }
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
pub(super) fn generic_backward(
    sys: &dyn ControlAffine,
    x: &[f32],
    y: &[f32],
    adj: &[f32],
    adjx: &mut [f32],
    gu: &mut [f32],
    s: &Setup,
    cw: usize,
    clamp: bool,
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
            let pass = !clamp || p.is_nan() || (p >= s.low[i] && p <= s.high[i]);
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
