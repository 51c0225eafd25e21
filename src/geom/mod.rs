//! Planar geometry shared by config validation, training, the slide filter,
//! the runner and the recorder: angles, polygons and their hulls. Pure
//! functions of plain arrays, and the obstacle footprints ([`obstacles`]);
//! nothing here knows configs, tensors or the physics engine.

pub mod obstacles;

/// Largest magnitude of an angle an input may give (rad, about 159 turns):
/// the physics holds poses in f32, whose spacing near 1000 is 6e-5 rad, so
/// a larger heading turns into a coarse (and beyond f32's range, an
/// infinite) one there, while a heading of more than a few turns is a typo.
pub const MAX_ABS_ANGLE_RAD: f64 = 1000.0;

/// Wrap an angle to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    if r <= -std::f64::consts::PI {
        r += two_pi;
    }
    r
}

/// Steering a robot heading `theta` onto `heading`: the heading error,
/// wrapped to (−π, π], and `speed` scaled by how far the robot already faces
/// the heading (the cosine of the error, nothing beyond a quarter turn; a
/// negative `speed` keeps its sign), so it turns before it drives off the
/// way it should not go. The caller turns the error into a yaw rate.
pub fn steer_onto(heading: f64, theta: f64, speed: f64) -> (f64, f64) {
    let err = wrap_angle(heading - theta);
    (speed * err.cos().max(0.0), err)
}

/// Signed area of a polygon (positive when counter-clockwise).
pub fn signed_area(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    (0..n)
        .map(|i| {
            let a = p[i];
            let b = p[(i + 1) % n];
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        * 0.5
}

/// The eigenvalues `(smaller, larger)` of the symmetric 2 × 2 matrix
/// `[[a, b], [b, d]]` (a covariance: the variances along its axes).
pub fn symmetric_eigenvalues([[a, b], [_, d]]: [[f64; 2]; 2]) -> (f64, f64) {
    let (mid, half_gap) = (0.5 * (a + d), (0.25 * (a - d).powi(2) + b * b).sqrt());
    (mid - half_gap, mid + half_gap)
}

/// The convex hull of planar points, counter-clockwise (Andrew's monotone
/// chain), so a stored polygon lists only its corners, in order.
pub fn convex_hull(mut points: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    points.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(points.len() + 1);
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Whether the polygon's vertices, in the order given, form a strictly
/// convex polygon (either orientation).
pub fn is_strictly_convex(p: &[[f64; 2]]) -> bool {
    let n = p.len();
    if n < 3 {
        return false;
    }
    let mut sign = 0.0f64;
    let mut turn = 0.0f64;
    for i in 0..n {
        let a = p[i];
        let b = p[(i + 1) % n];
        let c = p[(i + 2) % n];
        let cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]);
        if cross.abs() < 1e-12 {
            return false;
        }
        if sign == 0.0 {
            sign = cross.signum();
        } else if cross.signum() != sign {
            return false;
        }
        let h1 = (b[1] - a[1]).atan2(b[0] - a[0]);
        let h2 = (c[1] - b[1]).atan2(c[0] - b[0]);
        let mut d = h2 - h1;
        while d > std::f64::consts::PI {
            d -= std::f64::consts::TAU;
        }
        while d <= -std::f64::consts::PI {
            d += std::f64::consts::TAU;
        }
        turn += d;
    }
    // A simple convex polygon turns exactly once.
    (turn.abs() - std::f64::consts::TAU).abs() < 1e-6
}

/// Signed distance from a point to a simple polygon (negative inside).
pub fn polygon_distance(p: &[[f64; 2]], x: f64, y: f64) -> f64 {
    let n = p.len();
    if n == 0 {
        return f64::INFINITY;
    }
    let mut best = f64::INFINITY;
    let mut inside = false;
    for i in 0..n {
        let a = p[i];
        let b = p[(i + 1) % n];
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let len2 = ex * ex + ey * ey;
        let t = if len2 > 0.0 {
            (((x - a[0]) * ex + (y - a[1]) * ey) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d = (x - a[0] - t * ex).hypot(y - a[1] - t * ey);
        best = best.min(d);
        if (a[1] > y) != (b[1] > y) && x < a[0] + (y - a[1]) / (b[1] - a[1]) * ex {
            inside = !inside;
        }
    }
    if inside {
        -best
    } else {
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steering_onto_a_heading_turns_before_it_drives() {
        // 60° off: half the speed, the error to the left.
        let (v, err) = steer_onto(1.0, 1.0 - std::f64::consts::FRAC_PI_3, 2.0);
        assert!((v - 1.0).abs() < 1e-12 && (err - std::f64::consts::FRAC_PI_3).abs() < 1e-12);
        // Across the ±π seam: the short way round, and beyond a quarter
        // turn no speed at all.
        let (v, err) = steer_onto(3.0, -3.0, 1.0);
        assert!((err - (6.0 - std::f64::consts::TAU)).abs() < 1e-12, "{err}");
        assert!(v > 0.9);
        let (v, _) = steer_onto(0.0, 2.0, 1.0);
        assert_eq!(v, 0.0);
        // Backwards commands keep their sign.
        assert!(steer_onto(0.0, 0.5, -1.0).0 < -0.8);
    }
}
