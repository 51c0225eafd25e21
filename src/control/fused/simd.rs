//! Eight-lane f32 vectors for the fused epoch: one trait, an AVX2 + FMA
//! implementation chosen at run time, and a portable one for every other
//! machine. Kernels are written once, generic over [`Simd`], and marked
//! `#[inline(always)]` so they are compiled with the features of the entry
//! point that instantiates them.
//!
//! The transcendental functions (exp, sin/cos, tanh) are the classic Cephes
//! polynomials, accurate to a few ulp over the ranges the epoch uses.

// The polynomial coefficients are written as published.
#![allow(clippy::excessive_precision)]

/// Lanes per vector.
pub const LANES: usize = 8;

/// `1.5 · 2^23`: adding it rounds an f32 of magnitude < 2^22 to an integer
/// that sits in the low mantissa bits.
const MAGIC: f32 = 12_582_912.0;

/// An eight-lane f32 vector type and its operations. Masks are vectors whose
/// lanes are all ones or all zeros.
pub trait Simd: Copy {
    /// The vector.
    type V: Copy;
    /// All lanes `x`.
    fn splat(x: f32) -> Self::V;
    /// Load 8 values.
    ///
    /// # Safety
    /// `p .. p + 8` must be readable.
    unsafe fn load(p: *const f32) -> Self::V;
    /// Store 8 values.
    ///
    /// # Safety
    /// `p .. p + 8` must be writable.
    unsafe fn store(p: *mut f32, v: Self::V);
    /// Hint that the cache line at `p` will be read soon (into L2).
    fn prefetch(_p: *const f32) {}
    /// a + b
    fn add(a: Self::V, b: Self::V) -> Self::V;
    /// a − b
    fn sub(a: Self::V, b: Self::V) -> Self::V;
    /// a · b
    fn mul(a: Self::V, b: Self::V) -> Self::V;
    /// a / b
    fn div(a: Self::V, b: Self::V) -> Self::V;
    /// a · b + c (fused where the hardware has it)
    fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// Lane-wise minimum.
    fn min(a: Self::V, b: Self::V) -> Self::V;
    /// Lane-wise maximum.
    fn max(a: Self::V, b: Self::V) -> Self::V;
    /// Mask a < b.
    fn lt(a: Self::V, b: Self::V) -> Self::V;
    /// Mask a > b.
    fn gt(a: Self::V, b: Self::V) -> Self::V;
    /// `m ? a : b` per lane.
    fn blend(m: Self::V, a: Self::V, b: Self::V) -> Self::V;
    /// `m ? a : 0` per lane.
    fn and(m: Self::V, a: Self::V) -> Self::V;
    /// Mask of lanes that are neither set in `a` nor in `b`: `!(a | b)`.
    fn nor(a: Self::V, b: Self::V) -> Self::V;
    /// Bitwise xor.
    fn xor(a: Self::V, b: Self::V) -> Self::V;
    /// Lane-wise floor.
    fn floor(a: Self::V) -> Self::V;
    /// Sum of the lanes.
    fn hsum(a: Self::V) -> f32;
    /// Minimum of the lanes.
    fn hmin(a: Self::V) -> f32;
    /// Lane l: the sum of the lanes of `a[l]`.
    fn reduce8(a: [Self::V; 8]) -> Self::V;
    /// `2^k` for `t = k + MAGIC` (k an integer in −126 ..= 127).
    fn pow2_from_magic(t: Self::V) -> Self::V;
    /// For `t = q + MAGIC`: (mask of odd q, sign bit where q mod 4 ≥ 2, sign
    /// bit where (q + 1) mod 4 ≥ 2), the quadrant logic of sin and cos.
    fn quadrant(t: Self::V) -> (Self::V, Self::V, Self::V);
}

/// e^x, lane-wise; inputs below −87 give e^−87 (callers only need it ≈ 0).
#[inline(always)]
pub fn exp<S: Simd>(x: S::V) -> S::V {
    exp_neg::<S>(S::min(x, S::splat(88.0)))
}

/// e^x, lane-wise, for x ≤ 88; inputs below −87 give e^−87.
#[inline(always)]
pub fn exp_neg<S: Simd>(x: S::V) -> S::V {
    let x = S::max(x, S::splat(-87.0));
    let t = S::fma(x, S::splat(std::f32::consts::LOG2_E), S::splat(MAGIC));
    let k = S::sub(t, S::splat(MAGIC));
    let r = S::fma(k, S::splat(-0.693_359_4), x);
    let r = S::fma(k, S::splat(2.121_944_4e-4), r);
    let mut p = S::splat(1.987_569_1e-4);
    p = S::fma(p, r, S::splat(1.398_199_9e-3));
    p = S::fma(p, r, S::splat(8.333_452e-3));
    p = S::fma(p, r, S::splat(4.166_579_6e-2));
    p = S::fma(p, r, S::splat(1.666_666_5e-1));
    p = S::fma(p, r, S::splat(5.000_000_1e-1));
    let y = S::fma(p, S::mul(r, r), S::add(r, S::splat(1.0)));
    S::mul(y, S::pow2_from_magic(t))
}

/// Below this exponent [`exp2_neg_n`] returns exactly 0: 2^−80 ≈ 8e−25 is
/// far below f32 resolution next to the kernel sums (≥ 1), and zero keeps
/// the products of such weights out of the (slow) subnormal range.
pub const EXP2_CUT: f32 = -80.0;

/// 2^y, lane-wise, for y ≤ 0, and 0 for y ≤ [`EXP2_CUT`], of `U`
/// independent vectors, interleaved step by step so the chains overlap in
/// the pipeline.
#[inline(always)]
pub fn exp2_neg_n<S: Simd, const U: usize>(y: [S::V; U]) -> [S::V; U] {
    // Minimax (relative error) polynomial of 2^r on |r| ≤ 1/2, degree 6:
    // 1.9e-9 before rounding.
    const C: [f32; 6] = [
        1.339_993_1e-3,
        9.618_489e-3,
        5.550_328_6e-2,
        2.402_264_6e-1,
        6.931_472e-1,
        1.0,
    ];
    let mut t = [S::splat(0.0); U];
    let mut r = [S::splat(0.0); U];
    let mut keep = [S::splat(0.0); U];
    let mut p = [S::splat(1.534_581_2e-4); U];
    for u in 0..U {
        keep[u] = S::gt(y[u], S::splat(EXP2_CUT));
        let yu = S::max(y[u], S::splat(EXP2_CUT));
        t[u] = S::add(yu, S::splat(MAGIC));
        r[u] = S::sub(yu, S::sub(t[u], S::splat(MAGIC)));
    }
    for c in C {
        for u in 0..U {
            p[u] = S::fma(p[u], r[u], S::splat(c));
        }
    }
    for u in 0..U {
        p[u] = S::and(keep[u], S::mul(p[u], S::pow2_from_magic(t[u])));
    }
    p
}

/// (sin x, cos x), lane-wise, for |x| < 10^4.
#[inline(always)]
pub fn sincos<S: Simd>(x: S::V) -> (S::V, S::V) {
    let t = S::fma(x, S::splat(std::f32::consts::FRAC_2_PI), S::splat(MAGIC));
    let q = S::sub(t, S::splat(MAGIC));
    let r = S::fma(q, S::splat(-1.570_312_5), x);
    let r = S::fma(q, S::splat(-4.837_513e-4), r);
    let r = S::fma(q, S::splat(-7.549_79e-8), r);
    let z = S::mul(r, r);
    let mut ps = S::splat(-1.951_529_6e-4);
    ps = S::fma(ps, z, S::splat(8.332_161e-3));
    ps = S::fma(ps, z, S::splat(-1.666_665_5e-1));
    let sin_r = S::fma(S::mul(ps, z), r, r);
    let mut pc = S::splat(2.443_315_7e-5);
    pc = S::fma(pc, z, S::splat(-1.388_731_6e-3));
    pc = S::fma(pc, z, S::splat(4.166_664_6e-2));
    let cos_r = S::fma(S::mul(pc, z), z, S::fma(S::splat(-0.5), z, S::splat(1.0)));
    let (odd, sin_sign, cos_sign) = S::quadrant(t);
    let s = S::blend(odd, cos_r, sin_r);
    let c = S::blend(odd, sin_r, cos_r);
    (S::xor(s, sin_sign), S::xor(c, cos_sign))
}

/// tanh x, lane-wise: odd series below |x| = 0.625, `1 − 2 / (e^{2|x|} + 1)`
/// with the sign of x above.
#[inline(always)]
pub fn tanh<S: Simd>(x: S::V) -> S::V {
    let sign = S::xor(x, S::max(x, S::sub(S::splat(0.0), x)));
    let ax = S::xor(x, sign);
    // Large |x|.
    let e = exp::<S>(S::mul(ax, S::splat(2.0)));
    let big = S::sub(
        S::splat(1.0),
        S::div(S::splat(2.0), S::add(e, S::splat(1.0))),
    );
    // Small |x|: Cephes tanhf's polynomial.
    let z = S::mul(ax, ax);
    let mut p = S::splat(-5.704_988_7e-3);
    p = S::fma(p, z, S::splat(2.063_908_9e-2));
    p = S::fma(p, z, S::splat(-5.373_971_6e-2));
    p = S::fma(p, z, S::splat(1.333_144_2e-1));
    p = S::fma(p, z, S::splat(-3.333_328_2e-1));
    let small = S::fma(S::mul(p, z), ax, ax);
    let r = S::blend(S::lt(ax, S::splat(0.625)), small, big);
    S::xor(r, sign)
}

/// The portable implementation: plain arrays the compiler may vectorise.
#[derive(Clone, Copy)]
pub struct Portable;

#[inline(always)]
fn map2(a: [f32; 8], b: [f32; 8], f: impl Fn(f32, f32) -> f32) -> [f32; 8] {
    let mut r = [0.0; 8];
    for i in 0..8 {
        r[i] = f(a[i], b[i]);
    }
    r
}

#[inline(always)]
fn bits2(a: [f32; 8], b: [f32; 8], f: impl Fn(u32, u32) -> u32) -> [f32; 8] {
    map2(a, b, |x, y| f32::from_bits(f(x.to_bits(), y.to_bits())))
}

#[inline(always)]
fn mask(c: bool) -> f32 {
    f32::from_bits(if c { u32::MAX } else { 0 })
}

impl Simd for Portable {
    type V = [f32; 8];
    #[inline(always)]
    fn splat(x: f32) -> Self::V {
        [x; 8]
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self::V {
        // SAFETY: the caller guarantees 8 readable values.
        unsafe { std::ptr::read_unaligned(p as *const [f32; 8]) }
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: Self::V) {
        // SAFETY: the caller guarantees 8 writable values.
        unsafe { std::ptr::write_unaligned(p as *mut [f32; 8], v) }
    }
    #[inline(always)]
    fn add(a: Self::V, b: Self::V) -> Self::V {
        map2(a, b, |x, y| x + y)
    }
    #[inline(always)]
    fn sub(a: Self::V, b: Self::V) -> Self::V {
        map2(a, b, |x, y| x - y)
    }
    #[inline(always)]
    fn mul(a: Self::V, b: Self::V) -> Self::V {
        map2(a, b, |x, y| x * y)
    }
    #[inline(always)]
    fn div(a: Self::V, b: Self::V) -> Self::V {
        map2(a, b, |x, y| x / y)
    }
    #[inline(always)]
    fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        let ab = map2(a, b, |x, y| x * y);
        map2(ab, c, |x, y| x + y)
    }
    #[inline(always)]
    fn min(a: Self::V, b: Self::V) -> Self::V {
        map2(a, b, |x, y| if x < y { x } else { y })
    }
    #[inline(always)]
    fn max(a: Self::V, b: Self::V) -> Self::V {
        map2(a, b, |x, y| if x > y { x } else { y })
    }
    #[inline(always)]
    fn lt(a: Self::V, b: Self::V) -> Self::V {
        map2(a, b, |x, y| mask(x < y))
    }
    #[inline(always)]
    fn gt(a: Self::V, b: Self::V) -> Self::V {
        map2(a, b, |x, y| mask(x > y))
    }
    #[inline(always)]
    fn blend(m: Self::V, a: Self::V, b: Self::V) -> Self::V {
        let mut r = [0.0; 8];
        for i in 0..8 {
            r[i] = if m[i].to_bits() != 0 { a[i] } else { b[i] };
        }
        r
    }
    #[inline(always)]
    fn and(m: Self::V, a: Self::V) -> Self::V {
        bits2(m, a, |x, y| x & y)
    }
    #[inline(always)]
    fn nor(a: Self::V, b: Self::V) -> Self::V {
        bits2(a, b, |x, y| !(x | y))
    }
    #[inline(always)]
    fn xor(a: Self::V, b: Self::V) -> Self::V {
        bits2(a, b, |x, y| x ^ y)
    }
    #[inline(always)]
    fn floor(a: Self::V) -> Self::V {
        a.map(f32::floor)
    }
    #[inline(always)]
    fn hsum(a: Self::V) -> f32 {
        ((a[0] + a[4]) + (a[2] + a[6])) + ((a[1] + a[5]) + (a[3] + a[7]))
    }
    #[inline(always)]
    fn hmin(a: Self::V) -> f32 {
        a.iter().copied().fold(f32::INFINITY, f32::min)
    }
    #[inline(always)]
    fn reduce8(a: [Self::V; 8]) -> Self::V {
        let mut r = [0.0; 8];
        for l in 0..8 {
            r[l] = Self::hsum(a[l]);
        }
        r
    }
    #[inline(always)]
    fn pow2_from_magic(t: Self::V) -> Self::V {
        t.map(|x| f32::from_bits(x.to_bits().wrapping_add(127) << 23))
    }
    #[inline(always)]
    fn quadrant(t: Self::V) -> (Self::V, Self::V, Self::V) {
        let mut odd = [0.0; 8];
        let mut s = [0.0; 8];
        let mut c = [0.0; 8];
        for i in 0..8 {
            let q = t[i].to_bits();
            odd[i] = mask(q & 1 != 0);
            s[i] = f32::from_bits((q & 2) << 30);
            c[i] = f32::from_bits((q.wrapping_add(1) & 2) << 30);
        }
        (odd, s, c)
    }
}

#[cfg(target_arch = "x86_64")]
pub use avx2::Avx2;

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::Simd;
    use std::arch::x86_64::*;

    /// AVX2 + FMA. Only instantiate inside functions compiled with
    /// `#[target_feature(enable = "avx2,fma")]`, after checking the CPU.
    #[derive(Clone, Copy)]
    pub struct Avx2;

    // SAFETY (every block below): these wrappers are only inlined into
    // functions compiled with avx2 and fma, called after run-time detection.
    impl Simd for Avx2 {
        type V = __m256;
        #[inline(always)]
        fn splat(x: f32) -> Self::V {
            unsafe { _mm256_set1_ps(x) }
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> Self::V {
            unsafe { _mm256_loadu_ps(p) }
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: Self::V) {
            unsafe { _mm256_storeu_ps(p, v) }
        }
        #[inline(always)]
        fn prefetch(p: *const f32) {
            // A hint: never faults, whatever the address.
            unsafe { _mm_prefetch::<_MM_HINT_T1>(p as *const i8) }
        }
        #[inline(always)]
        fn add(a: Self::V, b: Self::V) -> Self::V {
            unsafe { _mm256_add_ps(a, b) }
        }
        #[inline(always)]
        fn sub(a: Self::V, b: Self::V) -> Self::V {
            unsafe { _mm256_sub_ps(a, b) }
        }
        #[inline(always)]
        fn mul(a: Self::V, b: Self::V) -> Self::V {
            unsafe { _mm256_mul_ps(a, b) }
        }
        #[inline(always)]
        fn div(a: Self::V, b: Self::V) -> Self::V {
            unsafe { _mm256_div_ps(a, b) }
        }
        #[inline(always)]
        fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V {
            unsafe { _mm256_fmadd_ps(a, b, c) }
        }
        #[inline(always)]
        fn min(a: Self::V, b: Self::V) -> Self::V {
            unsafe { _mm256_min_ps(a, b) }
        }
        #[inline(always)]
        fn max(a: Self::V, b: Self::V) -> Self::V {
            unsafe { _mm256_max_ps(a, b) }
        }
        #[inline(always)]
        fn lt(a: Self::V, b: Self::V) -> Self::V {
            unsafe { _mm256_cmp_ps::<_CMP_LT_OQ>(a, b) }
        }
        #[inline(always)]
        fn gt(a: Self::V, b: Self::V) -> Self::V {
            unsafe { _mm256_cmp_ps::<_CMP_GT_OQ>(a, b) }
        }
        #[inline(always)]
        fn blend(m: Self::V, a: Self::V, b: Self::V) -> Self::V {
            unsafe { _mm256_blendv_ps(b, a, m) }
        }
        #[inline(always)]
        fn and(m: Self::V, a: Self::V) -> Self::V {
            unsafe { _mm256_and_ps(m, a) }
        }
        #[inline(always)]
        fn nor(a: Self::V, b: Self::V) -> Self::V {
            unsafe {
                let all = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
                _mm256_xor_ps(_mm256_or_ps(a, b), all)
            }
        }
        #[inline(always)]
        fn xor(a: Self::V, b: Self::V) -> Self::V {
            unsafe { _mm256_xor_ps(a, b) }
        }
        #[inline(always)]
        fn floor(a: Self::V) -> Self::V {
            unsafe { _mm256_floor_ps(a) }
        }
        #[inline(always)]
        fn hsum(a: Self::V) -> f32 {
            unsafe {
                let lo = _mm256_castps256_ps128(a);
                let hi = _mm256_extractf128_ps::<1>(a);
                let s = _mm_add_ps(lo, hi);
                let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
                let s = _mm_add_ss(s, _mm_shuffle_ps::<0b01>(s, s));
                _mm_cvtss_f32(s)
            }
        }
        #[inline(always)]
        fn hmin(a: Self::V) -> f32 {
            unsafe {
                let lo = _mm256_castps256_ps128(a);
                let hi = _mm256_extractf128_ps::<1>(a);
                let s = _mm_min_ps(lo, hi);
                let s = _mm_min_ps(s, _mm_movehl_ps(s, s));
                let s = _mm_min_ss(s, _mm_shuffle_ps::<0b01>(s, s));
                _mm_cvtss_f32(s)
            }
        }
        #[inline(always)]
        fn reduce8(a: [Self::V; 8]) -> Self::V {
            unsafe {
                let h01 = _mm256_hadd_ps(a[0], a[1]);
                let h23 = _mm256_hadd_ps(a[2], a[3]);
                let h45 = _mm256_hadd_ps(a[4], a[5]);
                let h67 = _mm256_hadd_ps(a[6], a[7]);
                let h0123 = _mm256_hadd_ps(h01, h23);
                let h4567 = _mm256_hadd_ps(h45, h67);
                let lo = _mm256_permute2f128_ps::<0x20>(h0123, h4567);
                let hi = _mm256_permute2f128_ps::<0x31>(h0123, h4567);
                _mm256_add_ps(lo, hi)
            }
        }
        #[inline(always)]
        fn pow2_from_magic(t: Self::V) -> Self::V {
            unsafe {
                let b = _mm256_add_epi32(_mm256_castps_si256(t), _mm256_set1_epi32(127));
                _mm256_castsi256_ps(_mm256_slli_epi32::<23>(b))
            }
        }
        #[inline(always)]
        fn quadrant(t: Self::V) -> (Self::V, Self::V, Self::V) {
            unsafe {
                let q = _mm256_castps_si256(t);
                let one = _mm256_set1_epi32(1);
                let two = _mm256_set1_epi32(2);
                let odd = _mm256_cmpeq_epi32(_mm256_and_si256(q, one), one);
                let s = _mm256_slli_epi32::<30>(_mm256_and_si256(q, two));
                let c = _mm256_slli_epi32::<30>(_mm256_and_si256(_mm256_add_epi32(q, one), two));
                (
                    _mm256_castsi256_ps(odd),
                    _mm256_castsi256_ps(s),
                    _mm256_castsi256_ps(c),
                )
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lanes<S: Simd>(f: impl Fn(S::V) -> S::V, x: [f32; 8]) -> [f32; 8] {
        let mut out = [0.0; 8];
        // SAFETY: 8 values each way.
        unsafe { S::store(out.as_mut_ptr(), f(S::load(x.as_ptr()))) };
        out
    }

    /// Worst relative error (absolute below `floor`) over a grid.
    fn worst<S: Simd>(
        f: impl Fn(S::V) -> S::V + Copy,
        exact: impl Fn(f64) -> f64,
        lo: f32,
        hi: f32,
        floor: f64,
    ) -> f64 {
        let mut err: f64 = 0.0;
        for k in 0..4000 {
            let x: [f32; 8] =
                std::array::from_fn(|l| lo + (hi - lo) * ((k * 8 + l) as f32 / 32000.0));
            let y = lanes::<S>(f, x);
            for l in 0..8 {
                let e = exact(x[l] as f64);
                err = err.max((y[l] as f64 - e).abs() / e.abs().max(floor));
            }
        }
        err
    }

    fn check<S: Simd>() {
        let e = worst::<S>(exp::<S>, f64::exp, -80.0, 80.0, 1e-300);
        assert!(e < 3e-7, "exp: {e:e}");
        let e = worst::<S>(
            |y| exp2_neg_n::<S, 1>([y])[0],
            |y| if y > EXP2_CUT as f64 { y.exp2() } else { 0.0 },
            -100.0,
            0.0,
            1e-300,
        );
        assert!(e < 3e-7, "exp2: {e:e}");
        let e = worst::<S>(|x| sincos::<S>(x).0, f64::sin, -150.0, 150.0, 1.0);
        assert!(e < 3e-7, "sin: {e:e}");
        let e = worst::<S>(|x| sincos::<S>(x).1, f64::cos, -150.0, 150.0, 1.0);
        assert!(e < 3e-7, "cos: {e:e}");
        let e = worst::<S>(tanh::<S>, f64::tanh, -12.0, 12.0, 1e-30);
        assert!(e < 3e-7, "tanh: {e:e}");
    }

    #[test]
    fn transcendental_functions_are_accurate_to_a_few_ulp() {
        check::<Portable>();
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            #[target_feature(enable = "avx2,fma")]
            unsafe fn avx2() {
                check::<Avx2>()
            }
            // SAFETY: the features were detected.
            unsafe { avx2() }
        }
    }

    #[test]
    fn reduce8_sums_each_vector() {
        let a: [[f32; 8]; 8] = std::array::from_fn(|i| std::array::from_fn(|l| (i * 8 + l) as f32));
        let r = Portable::reduce8(a);
        for i in 0..8 {
            assert_eq!(r[i], a[i].iter().sum::<f32>());
        }
    }
}
