//! How well a fleet's final positions match p_target as a distribution.
//!
//! The paper's method is density control: a policy is good when the final
//! positions of many robots are distributed like p_target, not when each
//! robot sits on the mean. A fleet's figure is the energy distance between
//! its final positions and a fixed reference sample of p_target,
//! E = 2 E|X − Y| − E|X − X'| − E|Y − Y'| (Székely and Rizzo; the
//! V-statistic, in metres; zero only for equal distributions). A finite
//! sample of p_target itself does not score zero, so the figure comes with
//! the estimator's own floor: the same statistic for samples of the same
//! size drawn from p_target, its mean and 95th percentile over
//! [`FLOOR_DRAWS`] draws. A fleet at or below the floor's p95 cannot be told
//! from p_target at that sample size. A sweep pools the final positions of
//! all its runs (see `husky-sim sweep`).

use super::stats::percentile;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Size of the reference sample of p_target.
pub const REFERENCE_SAMPLES: usize = 1000;

/// Draws of the floor.
pub const FLOOR_DRAWS: usize = 32;

/// Most final positions the match compares. Its cost grows with the square
/// of their number (all pairs, once for the positions and once per floor
/// draw), so more positions (a sweep pooling many runs of a large fleet) are
/// compared by a seeded subsample of this size, and the floor is that of
/// this size.
pub const MAX_MATCHED: usize = 4096;

/// The energy distance of a set of final positions to p_target, with the
/// floor of the estimator at that sample size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DistributionMatch {
    /// Final positions compared (at most [`MAX_MATCHED`]).
    pub samples: usize,
    /// Energy distance to the reference sample of p_target (m).
    pub energy_distance_m: f64,
    /// Mean of the same statistic for `samples` draws from p_target (m).
    pub floor_mean_m: f64,
    /// Its 95th percentile (nearest rank, over [`FLOOR_DRAWS`] draws) (m).
    pub floor_p95_m: f64,
}

impl DistributionMatch {
    /// The match of `finals` (x, y in m) to N(`mean`, `cov`); every draw is
    /// seeded from `seed`. `None` for no positions.
    pub fn of(finals: &[[f64; 2]], mean: [f64; 2], cov: [[f64; 2]; 2], seed: u64) -> Option<Self> {
        if finals.is_empty() {
            return None;
        }
        let subsample: Vec<[f64; 2]>;
        let finals = if finals.len() > MAX_MATCHED {
            // Its own stream: the reference and the floor stay those of the
            // same seed and size.
            let mut pick = ChaCha8Rng::seed_from_u64(seed ^ 0x5b5a_3b1e_0000_0003);
            subsample = rand::seq::index::sample(&mut pick, finals.len(), MAX_MATCHED)
                .into_iter()
                .map(|i| finals[i])
                .collect();
            &subsample[..]
        } else {
            finals
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xd157_7a26_e7e5_0002);
        let reference = gaussian_samples(mean, cov, REFERENCE_SAMPLES, &mut rng);
        let within_reference = mean_pair_distance(&reference, &reference);
        let score = |x: &[[f64; 2]]| {
            let e = 2.0 * mean_pair_distance(x, &reference)
                - mean_pair_distance(x, x)
                - within_reference;
            e.max(0.0)
        };
        // The draws come from the one seeded stream, in order; their scores
        // (n × 1000 and n × n distances each) are independent.
        let draws: Vec<Vec<[f64; 2]>> = (0..FLOOR_DRAWS)
            .map(|_| gaussian_samples(mean, cov, finals.len(), &mut rng))
            .collect();
        let mut floor: Vec<f64> = {
            use rayon::prelude::*;
            draws.par_iter().map(|x| score(x)).collect()
        };
        floor.sort_by(f64::total_cmp);
        Some(Self {
            samples: finals.len(),
            energy_distance_m: score(finals),
            floor_mean_m: floor.iter().sum::<f64>() / floor.len() as f64,
            floor_p95_m: percentile(&floor, 0.95),
        })
    }

    /// Whether the positions cannot be told from p_target at this sample
    /// size (the statistic is at most the floor's p95).
    pub fn within_floor(&self) -> bool {
        self.energy_distance_m <= self.floor_p95_m
    }
}

/// `n` samples of N(`mean`, `cov`) (2-D, by the Cholesky factor).
pub fn gaussian_samples(
    mean: [f64; 2],
    cov: [[f64; 2]; 2],
    n: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<[f64; 2]> {
    let l11 = cov[0][0].max(0.0).sqrt();
    let l21 = if l11 > 0.0 { cov[0][1] / l11 } else { 0.0 };
    let l22 = (cov[1][1] - l21 * l21).max(0.0).sqrt();
    (0..n)
        .map(|_| {
            let z1: f64 = rng.sample(rand_distr::StandardNormal);
            let z2: f64 = rng.sample(rand_distr::StandardNormal);
            [mean[0] + l11 * z1, mean[1] + l21 * z1 + l22 * z2]
        })
        .collect()
}

/// The mean distance over all pairs (a_i, b_j), i and j independent (for
/// a = b the zero diagonal is included: the V-statistic).
fn mean_pair_distance(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    let sum: f64 = a
        .iter()
        .map(|p| {
            b.iter()
                // Not `hypot`: the coordinates are metres, far from
                // overflow, and libm's hypot is ~10× slower than this.
                .map(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
                .sum::<f64>()
        })
        .sum();
    sum / (a.len() * b.len()) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    const COV: [[f64; 2]; 2] = [[0.2, 0.0], [0.0, 0.2]];

    #[test]
    fn samples_of_the_target_score_within_the_floor_and_a_shifted_fleet_does_not() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let own = gaussian_samples([0.0, 0.0], COV, 64, &mut rng);
        let m = DistributionMatch::of(&own, [0.0, 0.0], COV, 1).unwrap();
        assert!(m.floor_mean_m > 0.0 && m.floor_mean_m < m.floor_p95_m);
        assert!(m.within_floor(), "{m:?}");
        // 0.5 m off the mean (a bit more than one standard deviation).
        let shifted: Vec<[f64; 2]> = own.iter().map(|p| [p[0] + 0.5, p[1]]).collect();
        let s = DistributionMatch::of(&shifted, [0.0, 0.0], COV, 1).unwrap();
        assert!(
            !s.within_floor() && s.energy_distance_m > 3.0 * m.floor_p95_m,
            "{s:?}"
        );
        // Every robot on the mean: far too narrow, also told apart.
        let point = vec![[0.0, 0.0]; 64];
        let p = DistributionMatch::of(&point, [0.0, 0.0], COV, 1).unwrap();
        assert!(!p.within_floor(), "{p:?}");
    }

    /// More positions than [`MAX_MATCHED`] are matched by a seeded
    /// subsample (n² pairs would take hours for a pooled sweep), which still
    /// tells a shifted fleet from the target.
    #[test]
    fn many_positions_are_matched_by_a_subsample() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let many = gaussian_samples([0.0, 0.0], COV, MAX_MATCHED + 1000, &mut rng);
        let m = DistributionMatch::of(&many, [0.0, 0.0], COV, 1).unwrap();
        assert_eq!(m.samples, MAX_MATCHED);
        assert_eq!(Some(m), DistributionMatch::of(&many, [0.0, 0.0], COV, 1));
        assert!(m.within_floor(), "{m:?}");
        let shifted: Vec<[f64; 2]> = many.iter().map(|p| [p[0] + 0.5, p[1]]).collect();
        let s = DistributionMatch::of(&shifted, [0.0, 0.0], COV, 1).unwrap();
        assert!(!s.within_floor(), "{s:?}");
    }

    #[test]
    fn the_energy_distance_of_two_points_is_known() {
        // One point at 0 against one at d: 2d - 0 - 0 = 2d.
        let a = [[0.0, 0.0]];
        let b = [[3.0, 4.0]];
        let e = 2.0 * mean_pair_distance(&a, &b)
            - mean_pair_distance(&a, &a)
            - mean_pair_distance(&b, &b);
        assert!((e - 10.0).abs() < 1e-12);
    }

    #[test]
    fn the_samples_have_the_target_moments() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let cov = [[0.5, 0.2], [0.2, 0.3]];
        let s = gaussian_samples([1.0, -2.0], cov, 40_000, &mut rng);
        let n = s.len() as f64;
        let m = [
            s.iter().map(|p| p[0]).sum::<f64>() / n,
            s.iter().map(|p| p[1]).sum::<f64>() / n,
        ];
        let c01 = s.iter().map(|p| (p[0] - m[0]) * (p[1] - m[1])).sum::<f64>() / n;
        assert!(
            (m[0] - 1.0).abs() < 0.02 && (m[1] + 2.0).abs() < 0.02,
            "{m:?}"
        );
        assert!((c01 - 0.2).abs() < 0.02, "{c01}");
    }
}
