//! Where a policy was trained, and what a retrain needs to give the same
//! network bit for bit.
//!
//! Training is deterministic for a given config and seed, but floating-point
//! results depend on the order and kind of the arithmetic, and some of that
//! is chosen at run time from the CPU:
//!
//! - the fused engine's kernels: AVX2 + FMA where the CPU has both (also on
//!   AVX-512 CPUs: there is no wider path), else portable code that rounds
//!   differently (no fused multiply-add);
//! - burn's CPU backend (burn-flex) is built without its `simd` feature,
//!   because that feature dispatches to AVX-512 where present and so sums in
//!   another order on AVX-512 CPUs than on AVX2 ones; without it, burn's
//!   element-wise ops and reductions are plain sequential Rust;
//! - burn's matrix products (the `gemm` crate) use its AVX2 + FMA kernel on
//!   every CPU that has both (its AVX-512 kernel is not compiled in), but they
//!   split the inner dimension into blocks sized from the L1 data cache once
//!   it exceeds 512: on the burn engine with more than 512 samples, the
//!   gradient sums over samples depend on the L1 geometry.
//!
//! None of it depends on the number of threads. [`arithmetic`] names the
//! class of machines on which a config retrains to the same bits; the policy
//! file records it with the engine and the CPU ([`Provenance`]).

pub use crate::config::train::Engine;
use serde::{Deserialize, Serialize};

/// Batch size above which gemm's blocking of the inner dimension follows the
/// L1 data cache (see the module docs).
pub const GEMM_FIXED_BLOCK_MAX: usize = 512;

/// How and where a policy was trained.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Eq)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// The training engine: `fused` or `burn`.
    pub engine: String,
    /// The arithmetic the epochs ran on: wherever [`arithmetic`] gives the
    /// same string, the same config and seed train the same network.
    pub arithmetic: String,
    /// The CPU (model name and vector extensions); informational.
    pub cpu: String,
    /// Worker threads of the training; informational (results do not depend on it).
    pub threads: usize,
}

impl Provenance {
    /// The provenance of a training that runs here on `engine` (`Burn` or
    /// `Fused`, not `Auto`) with `samples` samples per epoch.
    pub fn here(engine: Engine, samples: usize) -> Self {
        Self {
            engine: engine.name().into(),
            arithmetic: arithmetic(engine, samples),
            cpu: cpu_description(),
            threads: rayon::current_num_threads(),
        }
    }
}

/// Whether this CPU has AVX2 and FMA (the vector kernels of the fused engine and of gemm).
pub fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The arithmetic class of a training here on `engine` with `samples`
/// samples: `x86_64 avx2+fma` on every x86-64 CPU with AVX2 and FMA (with or
/// without AVX-512), else the architecture and `portable`; for the burn
/// engine beyond [`GEMM_FIXED_BLOCK_MAX`] samples, the L1 data cache geometry
/// is added.
pub fn arithmetic(engine: Engine, samples: usize) -> String {
    let mut class = if has_avx2_fma() {
        "x86_64 avx2+fma".to_string()
    } else {
        format!("{} portable", std::env::consts::ARCH)
    };
    if engine == Engine::Burn && samples > GEMM_FIXED_BLOCK_MAX {
        class.push_str(&format!(", l1d {}", l1d_geometry()));
    }
    class
}

/// The CPU's model name and its widest vector extensions, e.g.
/// `Intel(R) Xeon(R) Platinum 8488C (avx2 fma avx512f)`.
pub fn cpu_description() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let mut features: Vec<&str> = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            features.push("avx2");
        }
        if std::is_x86_feature_detected!("fma") {
            features.push("fma");
        }
        if std::is_x86_feature_detected!("avx512f") {
            features.push("avx512f");
        }
    }
    if features.is_empty() {
        model
    } else {
        format!("{model} ({})", features.join(" "))
    }
}

/// The L1 data cache as `<KiB> KiB <ways>-way <line> B lines` from CPUID
/// (what gemm sizes its blocks from), or `unknown`.
pub fn l1d_geometry() -> String {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::__cpuid_count;
        let max_leaf = __cpuid_count(0, 0).eax;
        if max_leaf >= 4 {
            for sub in 0..8 {
                let r = __cpuid_count(4, sub);
                let kind = r.eax & 0x1f;
                if kind == 0 {
                    break;
                }
                let level = (r.eax >> 5) & 0x7;
                if kind == 1 && level == 1 {
                    let ways = ((r.ebx >> 22) & 0x3ff) + 1;
                    let partitions = ((r.ebx >> 12) & 0x3ff) + 1;
                    let line = (r.ebx & 0xfff) + 1;
                    let sets = r.ecx + 1;
                    let bytes = ways * partitions * line * sets;
                    return format!("{} KiB {ways}-way {line} B lines", bytes / 1024);
                }
            }
        }
        let max_ext = __cpuid_count(0x8000_0000, 0).eax;
        if max_ext >= 0x8000_0005 {
            let r = __cpuid_count(0x8000_0005, 0);
            let kib = r.ecx >> 24;
            let ways = (r.ecx >> 16) & 0xff;
            let line = r.ecx & 0xff;
            if kib > 0 {
                return format!("{kib} KiB {ways}-way {line} B lines");
            }
        }
    }
    "unknown".into()
}
