//! Dense layers on feature-major blocks: register-tiled outer products for
//! the forward pass and the weight gradients of the fused epoch.

// The kernels index several arrays with one counter.
#![allow(clippy::needless_range_loop)]

use super::simd::{self, Simd, LANES};
use super::*;

pub(super) fn run_chunk_forward(c: &mut Chunk, s: &Setup, start: &[f64]) {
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

pub(super) fn run_chunk_backward(c: &mut Chunk, s: &Setup, grad: &[Vec<f32>], m8: usize) {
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
pub(super) const EPI_NONE: u8 = 0;
pub(super) const EPI_RELU: u8 = 1;
pub(super) const EPI_MASK: u8 = 2;

/// `out[r][s] = bias_r + Σ_k w[r·sr + k·sk] · inp[k][s]` for `rows` rows and
/// all `cw` lanes, followed by the epilogue: ReLU, or zero where
/// `mask[r][s] ≤ 0` (the ReLU derivative of the layer below).
///
/// # Safety
/// `w` must cover every `r·sr + k·sk`, `bias` (if not null) `rows` values,
/// `inp` `kn × cw`, `out` and `mask` (with `EPI_MASK`) `rows × cw` values.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) unsafe fn matmul_pass<S: Simd, const EPI: u8>(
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
pub(super) const SBLOCK: usize = 8;

#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) unsafe fn rows_pass<S: Simd, const R: usize, const EPI: u8>(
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
pub(super) unsafe fn tile<S: Simd, const R: usize, const V: usize, const EPI: u8>(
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
pub(super) unsafe fn weight_grad<S: Simd>(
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
pub(super) unsafe fn wgrad_cols<S: Simd, const C: usize>(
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
pub(super) unsafe fn wgrad_tile<S: Simd, const R: usize, const C: usize>(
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
