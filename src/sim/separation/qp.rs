//! The separation layer's quadratic programme in two variables: the command
//! nearest the policy's that keeps a set of half-planes and the limits.

/// One linear constraint `a · u ≥ b` on a command in units of the limits,
/// u = (v / v_max, ω / ω_max).
pub(super) type HalfPlane = ([f64; 2], f64);

/// The nearest command to `u0` that keeps the constraints `cons`, else the
/// nearest one that does not close in faster than `closing_mps` (m/s),
/// else standing still.
pub(super) fn solve(u0: [f64; 2], cons: &[HalfPlane], closing_mps: f64) -> [f64; 2] {
    closest_feasible(u0, cons).unwrap_or_else(|| {
        let relaxed: Vec<HalfPlane> = cons
            .iter()
            .map(|&(a, b)| (a, b.min(0.0) - closing_mps))
            .collect();
        closest_feasible(u0, &relaxed).unwrap_or([0.0, 0.0])
    })
}

/// The point of {u : |u_0| ≤ 1, |u_1| ≤ 1, a · u ≥ b for every constraint}
/// nearest `u0`, or `None` when that set is empty. Exact: the nearest point
/// of a convex polygon is `u0` itself, the projection on one of its edges'
/// lines, or one of its vertices, all of which are candidates.
pub(super) fn closest_feasible(u0: [f64; 2], cons: &[HalfPlane]) -> Option<[f64; 2]> {
    const TOL: f64 = 1e-9;
    let mut all: Vec<HalfPlane> = vec![
        ([1.0, 0.0], -1.0),
        ([-1.0, 0.0], -1.0),
        ([0.0, 1.0], -1.0),
        ([0.0, -1.0], -1.0),
    ];
    all.extend(cons.iter().filter(|(a, _)| a[0].hypot(a[1]) > 1e-12));
    // A constraint with no direction holds for every command or for none.
    if cons
        .iter()
        .any(|(a, b)| a[0].hypot(a[1]) <= 1e-12 && *b > TOL)
    {
        return None;
    }
    let feasible = |u: [f64; 2]| {
        all.iter()
            .all(|(a, b)| a[0] * u[0] + a[1] * u[1] >= b - TOL)
    };
    if feasible(u0) {
        return Some(u0);
    }
    let mut best: Option<([f64; 2], f64)> = None;
    let mut consider = |u: [f64; 2]| {
        if feasible(u) {
            let gap = (u[0] - u0[0]).powi(2) + (u[1] - u0[1]).powi(2);
            if best.is_none_or(|(_, g)| gap < g) {
                best = Some((u, gap));
            }
        }
    };
    for (k, (a, b)) in all.iter().enumerate() {
        let norm2 = a[0] * a[0] + a[1] * a[1];
        let excess = (b - (a[0] * u0[0] + a[1] * u0[1])) / norm2;
        consider([u0[0] + excess * a[0], u0[1] + excess * a[1]]);
        for (a2, b2) in &all[k + 1..] {
            let det = a[0] * a2[1] - a[1] * a2[0];
            if det.abs() < 1e-12 {
                continue;
            }
            consider([(b * a2[1] - a[1] * b2) / det, (a[0] * b2 - b * a2[0]) / det]);
        }
    }
    best.map(|(u, _)| u)
}
