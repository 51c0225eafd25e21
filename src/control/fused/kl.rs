//! The kernel KL at every instance and its gradient, streamed row by row
//! without materialising the M × M kernel matrices.

// The kernels index several arrays with one counter.
#![allow(clippy::needless_range_loop)]

use super::simd::{self, Simd, LANES};
use super::*;

/// Row blocks of the symmetric self-term passes per instance (fixed, so the
/// partial sums always add up in the same order).
pub(super) const SELF_BLOCKS: usize = 8;

/// The samples of every instance, feature-major with `m8` lanes per
/// coordinate, scaled by `s = √(log2(e) / (2 δ²))` so that the kernel is
/// `2^−|x̃_i − x̃_j|²`.
pub(super) struct Kl {
    pub(super) m: usize,
    pub(super) m8: usize,
    pub(super) dc: usize,
    /// Per instance: scaled reverse states `q̃` and forward samples `r̃` (cost coordinates).
    pub(super) q: Vec<Vec<f32>>,
    pub(super) r: Vec<Vec<f32>>,
    /// Per instance: the scale s.
    pub(super) s: Vec<f64>,
    /// Per instance: ∂cost/∂KL · 1/(M δ²).
    pub(super) coef: Vec<f64>,
    /// ln(M_r / M_q).
    pub(super) size_correction: f64,
    /// Row ranges of the self-term blocks (even starts).
    pub(super) blocks: Vec<(usize, usize)>,
    /// The cost takes ln(1 + KL) per instance (`cost.log_divergence`).
    pub(super) log_divergence: bool,
    /// Each sample's own term in the self sum (`cost.self_weight`).
    pub(super) self_weight: f32,
}

/// The cross term of one row: `−ln Σ_j K(q_i − r_j)` and the softmax-weighted
/// offset `Σ_j F_ij (r̃_j − q̃_i) / Y_i` (scaled coordinates).
#[derive(Clone, Copy, Default)]
pub(super) struct CrossRow {
    pub(super) value: f64,
    pub(super) gc: [f32; MAX_COST_DIMS],
}

impl Kl {
    pub(super) fn new(problem: &Problem, chunks: &[Chunk], s: &Setup, m: usize) -> Self {
        let m8 = padded(m);
        let dc = s.kl_features.len();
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
            let length = f64::from(s.angle_length[k]);
            let mut qk = vec![SENTINEL; dc * m8];
            for c in chunks {
                let xs = &c.xs[step * s.d * c.cw..];
                for (dd, &feature) in s.kl_features.iter().enumerate() {
                    let dim = feature.dim();
                    for lane in 0..c.n {
                        let x = f64::from(xs[dim * c.cw + lane]);
                        qk[dd * m8 + c.offset + lane] = feature.value(x, length) as f32 * sk;
                    }
                }
            }
            q.push(qk);
            let f = &problem.forward_at_instances[k];
            let mut rk = vec![SENTINEL; dc * m8];
            for j in 0..f.len() {
                for (dd, &feature) in s.kl_features.iter().enumerate() {
                    let x = f.data[j * f.dim + feature.dim()];
                    rk[dd * m8 + j] = feature.value(x, length) as f32 * sk;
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
            log_divergence: problem.config.cost.log_divergence,
            self_weight: problem.config.cost.self_weight as f32,
        }
    }

    /// The divergence per instance and its gradient with respect to the
    /// reverse states, per instance `[dc][m8]`, already weighted.
    pub(super) fn run(&self, isa: Isa) -> (Vec<f64>, Vec<Vec<f32>>) {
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
                // The diagonal term w exp(0), then the off-diagonal sums.
                let mut z = self.self_weight;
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
            let chain = if self.log_divergence {
                log_divergence_slope(values[k])
            } else {
                1.0
            };
            let coef = chain * self.coef[k] / self.s[k];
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

/// With `cost.log_divergence`, an instance costs ln(1 + KL), floored where
/// the estimate dips below −1/2 (it is an estimate: slightly negative near
/// the floor).
pub(super) fn log_divergence(kl: f64) -> f64 {
    (1.0 + kl.max(-0.5)).ln()
}

/// The slope of [`log_divergence`].
pub(super) fn log_divergence_slope(kl: f64) -> f64 {
    if kl < -0.5 {
        0.0
    } else {
        1.0 / (1.0 + kl)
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
pub(super) fn kl_cross_rows<S: Simd>(kl: &Kl, idx0: usize, out: &mut [CrossRow]) {
    let mut buf = vec![0.0f32; kl.m8];
    for (e, o) in out.iter_mut().enumerate() {
        let idx = idx0 + e;
        let (k, i) = (idx / kl.m, idx % kl.m);
        *o = with_dc!(kl.dc, DC => cross_row::<S, DC>(&kl.q[k], &kl.r[k], kl.m8, i, &mut buf));
    }
}

#[inline(always)]
pub(super) fn kl_self_z_rows<S: Simd>(kl: &Kl, k: usize, lo: usize, hi: usize, part: &mut [f32]) {
    let mut buf = vec![0.0f32; kl.m8];
    for i in lo..hi {
        with_dc!(kl.dc, DC => self_z_row::<S, DC>(&kl.q[k], kl.m, kl.m8, i, part, &mut buf));
    }
}

#[inline(always)]
pub(super) fn kl_self_grad_rows<S: Simd>(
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
pub(super) fn lane_weights<S: Simd>(v: usize, after: Option<usize>, m: usize) -> S::V {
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
pub(super) fn splat_row<S: Simd, const DC: usize>(q: &[f32], m8: usize, i: usize) -> [S::V; DC] {
    let mut qi = [S::splat(0.0); DC];
    for (dd, v) in qi.iter_mut().enumerate() {
        *v = S::splat(q[dd * m8 + i]);
    }
    qi
}

/// Interleave this many independent vectors per loop iteration: the exp
/// chains are long and the FP scheduler small, so one chain per iteration
/// leaves the FMA pipes idle.
pub(super) const UNROLL: usize = 4;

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
pub(super) fn dist_n<S: Simd, const DC: usize, const U: usize>(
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
pub(super) fn cross_row<S: Simd, const DC: usize>(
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
pub(super) fn self_z_row<S: Simd, const DC: usize>(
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
pub(super) fn self_distances<S: Simd, const DC: usize>(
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
pub(super) fn self_grad_row<S: Simd, const DC: usize>(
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
