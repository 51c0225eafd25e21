//! The slots' geometry: a hexagonal lattice about the target, and the
//! least-squares assignment of robots to its points.

use crate::geom::obstacles::ObstacleField;

/// Lattice placements tried per axis of one cell.
const OFFSET_GRID: usize = 12;

/// A lattice placement's score (its farthest point's and centroid's
/// distance from the mean, summed; then its total) and its points.
type Placement = ((f64, f64), Vec<[f64; 2]>);

/// Robots per lattice cell of `spacing` (m) at the peak density of n
/// draws of N(·, `covariance`): n · cell area / (2π √det Σ).
pub fn robots_per_cell_at_peak(covariance: [[f64; 2]; 2], n: usize, spacing: f64) -> f64 {
    let [[a, b], [_, d]] = covariance;
    let det = (a * d - b * b).max(1e-12);
    let cell = spacing * spacing * 3f64.sqrt() / 2.0;
    n as f64 * cell / (2.0 * std::f64::consts::PI * det.sqrt())
}

/// The `n` points of a hexagonal lattice of `spacing` (m) nearest `mean`
/// in the metric of `covariance` (Mahalanobis), clear of `obstacles`;
/// of the lattice's placements over one cell, the one whose farthest
/// point and centroid are nearest the mean (their distances summed), then
/// the least total. Fewer than `n` where
/// obstacles cover the plane about the mean.
pub fn hexagonal_slots(
    mean: [f64; 2],
    covariance: [[f64; 2]; 2],
    n: usize,
    spacing: f64,
    obstacles: Option<&ObstacleField>,
) -> Vec<[f64; 2]> {
    if n == 0 {
        return Vec::new();
    }
    let [[a, b], [_, d]] = covariance;
    let det = (a * d - b * b).max(1e-12);
    let metric = |p: [f64; 2]| {
        let (x, y) = (p[0] - mean[0], p[1] - mean[1]);
        (d * x * x - 2.0 * b * x * y + a * y * y) / det
    };
    let row_step = spacing * 3f64.sqrt() / 2.0;
    // A square about the mean 1.5 times as wide as a disc of 2 n points:
    // room for an elongated pack, clipped there; twice as wide again
    // while obstacles leave fewer than n free points in it.
    let disc_radius =
        spacing * (2.0 * n as f64 * 3f64.sqrt() / (2.0 * std::f64::consts::PI)).sqrt();
    let mut reach = 1.5 * disc_radius + 2.0 * spacing;
    for _ in 0..4 {
        let free = lattice_points(mean, [0.0, 0.0], spacing, reach, obstacles).len();
        if free >= n {
            break;
        }
        reach *= 2.0;
    }
    let mut best: Option<Placement> = None;
    for k in 0..OFFSET_GRID * OFFSET_GRID {
        let offset = [
            (k % OFFSET_GRID) as f64 / OFFSET_GRID as f64 * spacing,
            (k / OFFSET_GRID) as f64 / OFFSET_GRID as f64 * row_step,
        ];
        let mut points: Vec<(f64, [f64; 2])> =
            lattice_points(mean, offset, spacing, reach, obstacles)
                .into_iter()
                .map(|p| (metric(p), p))
                .collect();
        points.sort_by(|p, q| {
            (p.0.total_cmp(&q.0))
                .then(p.1[0].total_cmp(&q.1[0]))
                .then(p.1[1].total_cmp(&q.1[1]))
        });
        take_balanced(&mut points, n, mean);
        // The farthest point's and the centroid's distance from the mean,
        // in the target's metric: a compact pack about the mean.
        let farthest = points.last().map_or(f64::INFINITY, |p| p.0.sqrt());
        let m = points.len().max(1) as f64;
        let centroid = points
            .iter()
            .fold([0.0, 0.0], |c, p| [c[0] + p.1[0] / m, c[1] + p.1[1] / m]);
        let score = farthest + metric(centroid).sqrt();
        let total: f64 = points.iter().map(|p| p.0).sum();
        let better =
            |(f, t): (f64, f64)| score < f - 1e-9 || (score < f + 1e-9 && total < t - 1e-9);
        if best.as_ref().is_none_or(|(score, _)| better(*score)) {
            best = Some(((score, total), points.into_iter().map(|p| p.1).collect()));
        }
    }
    best.map(|(_, s)| s).unwrap_or_default()
}

/// The points of a hexagonal lattice of `spacing` placed at `mean +
/// offset`, within `reach` of `mean` along each axis, clear of `obstacles`.
fn lattice_points(
    mean: [f64; 2],
    offset: [f64; 2],
    spacing: f64,
    reach: f64,
    obstacles: Option<&ObstacleField>,
) -> Vec<[f64; 2]> {
    let row_step = spacing * 3f64.sqrt() / 2.0;
    let rows = (reach / row_step).ceil() as i64;
    let cols = (reach / spacing).ceil() as i64 + 1;
    let mut points = Vec::new();
    for j in -rows..=rows {
        let shift = if j.rem_euclid(2) == 1 {
            0.5 * spacing
        } else {
            0.0
        };
        for i in -cols..=cols {
            let p = [
                mean[0] + offset[0] + i as f64 * spacing + shift,
                mean[1] + offset[1] + j as f64 * row_step,
            ];
            if !obstacles.is_some_and(|o| o.blocked(p[0], p[1])) {
                points.push(p);
            }
        }
    }
    points
}

/// Keep the first `k` of `points` (sorted by their metric, the first
/// field), where the points tied with the `k`-th on its ring are spread
/// evenly by angle about `mean`: a ring taken in part is not one-sided
/// (the 16 nearest points of a lattice about one of its points take 3 of
/// the 6 on a ring).
fn take_balanced(points: &mut Vec<(f64, [f64; 2])>, k: usize, mean: [f64; 2]) {
    if k == 0 || k >= points.len() {
        points.truncate(k);
        return;
    }
    let edge = points[k - 1].0;
    let tied = |m: f64| (m - edge).abs() <= 1e-9 * (1.0 + edge.abs());
    let first = points.iter().position(|p| tied(p.0)).unwrap_or(k - 1);
    let last = first + points[first..].iter().take_while(|p| tied(p.0)).count();
    let mut ring: Vec<(f64, [f64; 2])> = points[first..last].to_vec();
    let angle = |p: &[f64; 2]| (p[1] - mean[1]).atan2(p[0] - mean[0]);
    ring.sort_by(|a, b| angle(&a.1).total_cmp(&angle(&b.1)));
    let need = k - first;
    points.truncate(first);
    points.extend((0..need).map(|i| ring[i * ring.len() / need]));
}

/// The slot (index into `slots`, at least as many as `starts`) of each
/// start that minimises the total squared distance: the Hungarian method
/// in its shortest-augmenting-path form, O(n² k) for n starts and k slots.
pub fn least_squares_assignment(starts: &[[f64; 2]], slots: &[[f64; 2]]) -> Vec<usize> {
    let (n, k) = (starts.len(), slots.len());
    assert!(k >= n, "{k} slots for {n} robots");
    let cost = |i: usize, j: usize| {
        let (dx, dy) = (starts[i][0] - slots[j][0], starts[i][1] - slots[j][1]);
        dx * dx + dy * dy
    };
    // Potentials of rows (u) and columns (v), 1-based; column 0 is the
    // root of each augmenting path; owner[j]: the row matched to column j.
    let mut u = vec![0.0f64; n + 1];
    let mut v = vec![0.0f64; k + 1];
    let mut owner = vec![0usize; k + 1];
    let mut way = vec![0usize; k + 1];
    let mut min_to = vec![f64::INFINITY; k + 1];
    let mut used = vec![false; k + 1];
    for i in 1..=n {
        owner[0] = i;
        let mut j0 = 0;
        min_to.fill(f64::INFINITY);
        used.fill(false);
        loop {
            used[j0] = true;
            let i0 = owner[j0];
            let (mut delta, mut j1) = (f64::INFINITY, 0);
            for j in 1..=k {
                if used[j] {
                    continue;
                }
                let reduced = cost(i0 - 1, j - 1) - u[i0] - v[j];
                if reduced < min_to[j] {
                    min_to[j] = reduced;
                    way[j] = j0;
                }
                if min_to[j] < delta {
                    delta = min_to[j];
                    j1 = j;
                }
            }
            for j in 0..=k {
                if used[j] {
                    u[owner[j]] += delta;
                    v[j] -= delta;
                } else {
                    min_to[j] -= delta;
                }
            }
            j0 = j1;
            if owner[j0] == 0 {
                break;
            }
        }
        while j0 != 0 {
            let j1 = way[j0];
            owner[j0] = owner[j1];
            j0 = j1;
        }
    }
    let mut slot_of = vec![0usize; n];
    for (j, &i) in owner.iter().enumerate().skip(1) {
        if i != 0 {
            slot_of[i - 1] = j - 1;
        }
    }
    slot_of
}
