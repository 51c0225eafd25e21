//! The statistics every figure of the crate is summarised by: the run
//! report's fleet figures, the sweep tables and the regression bars use the
//! same [`DistanceStats`] (and the same nearest-rank percentile), so a
//! number means the same thing wherever it is printed.

use serde::{Deserialize, Serialize};

/// Statistics of one set of final distances (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DistanceStats {
    /// Mean (m).
    pub mean_m: f64,
    /// Median (m).
    pub median_m: f64,
    /// 95th percentile (nearest rank) (m).
    pub p95_m: f64,
    /// Maximum (m).
    pub max_m: f64,
    /// Fraction within the success radius.
    pub success_fraction: f64,
}

impl DistanceStats {
    /// Statistics of `d` with success radius `radius` (all NaN when empty).
    pub fn of(d: &[f64], radius: f64) -> Self {
        if d.is_empty() {
            return Self {
                mean_m: f64::NAN,
                median_m: f64::NAN,
                p95_m: f64::NAN,
                max_m: f64::NAN,
                success_fraction: f64::NAN,
            };
        }
        let s = sorted(d);
        Self {
            mean_m: mean(&s),
            median_m: median(&s),
            p95_m: percentile(&s, 0.95),
            max_m: s[s.len() - 1],
            success_fraction: s.iter().filter(|&&x| x <= radius).count() as f64 / s.len() as f64,
        }
    }
}

/// Spread of one per-robot figure over a fleet (or a sweep's robots): the
/// robots that have the figure (e.g. a time of entry) are counted in `of`;
/// with none there is no spread (`None`, so reports stay comparable).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Robots that have the figure.
    pub of: usize,
    /// Mean.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// 95th percentile (nearest rank).
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

impl Spread {
    /// The spread of `values` (`None` when empty).
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let s = sorted(values);
        Some(Self {
            of: s.len(),
            mean: mean(&s),
            median: median(&s),
            p95: percentile(&s, 0.95),
            max: s[s.len() - 1],
        })
    }

    /// The spread of the values that are there.
    pub fn of_some(values: impl IntoIterator<Item = Option<f64>>) -> Option<Self> {
        let v: Vec<f64> = values.into_iter().flatten().collect();
        Self::of(&v)
    }
}

fn sorted(values: &[f64]) -> Vec<f64> {
    let mut v = values.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    v
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// The median of a list (mean of the middle two for an even length; NaN
/// when empty).
pub fn median(values: &[f64]) -> f64 {
    let v = sorted(values);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The nearest-rank `q`-quantile (0 < q ≤ 1) of a sorted, non-empty list.
pub(crate) fn percentile(sorted: &[f64], q: f64) -> f64 {
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_a_known_list() {
        let d: Vec<f64> = (1..=20).map(f64::from).collect();
        let s = DistanceStats::of(&d, 5.0);
        assert_eq!(s.mean_m, 10.5);
        assert_eq!(s.median_m, 10.5);
        assert_eq!(s.p95_m, 19.0);
        assert_eq!(s.max_m, 20.0);
        assert_eq!(s.success_fraction, 0.25);
        assert!(DistanceStats::of(&[], 1.0).mean_m.is_nan());
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        let sp = Spread::of_some([Some(4.0), None, Some(2.0)]).unwrap();
        assert_eq!(
            (sp.of, sp.mean, sp.median, sp.p95, sp.max),
            (2, 3.0, 3.0, 4.0, 4.0)
        );
        assert_eq!(Spread::of(&[]), None);
    }
}
