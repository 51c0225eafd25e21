//! A robot's footprint seen from above, and a robot placed at a pose: the
//! geometry the separation barrier is written in.

/// A robot's footprint: a rectangle in its base frame (x forward, y left).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// `[x_min, y_min]`, m.
    pub min: [f64; 2],
    /// `[x_max, y_max]`, m.
    pub max: [f64; 2],
}

impl Footprint {
    /// The footprint of extent `[x_min, x_max, y_min, y_max]` (m), as
    /// [`crate::sim::world::SimWorld::planar_extent`] gives it.
    pub fn of_extent(e: [f64; 4]) -> Self {
        Self {
            min: [e[0], e[2]],
            max: [e[1].max(e[0]), e[3].max(e[2])],
        }
    }

    /// The area (m²) one robot takes in a pack whose gaps are `margin_m`:
    /// the rectangle grown by half the margin on every side.
    pub fn packed_area_m2(&self, margin_m: f64) -> f64 {
        (self.max[0] - self.min[0] + margin_m) * (self.max[1] - self.min[1] + margin_m)
    }

    /// The corners in the base frame.
    pub(super) fn corners(&self) -> [[f64; 2]; 4] {
        let (a, b) = (self.min, self.max);
        [[a[0], a[1]], [b[0], a[1]], [b[0], b[1]], [a[0], b[1]]]
    }

    /// The largest distance of a corner from the base origin, m: the
    /// radius of the disc the robot sweeps turning on the spot.
    pub fn reach(&self) -> f64 {
        self.corners()
            .iter()
            .map(|c| c[0].hypot(c[1]))
            .fold(0.0, f64::max)
    }

    /// Whether two robots with this footprint at poses `a` and `b`
    /// (`[x, y, yaw]`) overlap (touching is not overlapping): the
    /// separating-axis test of the two rectangles.
    pub fn overlaps_at(&self, a: [f64; 3], b: [f64; 3]) -> bool {
        let (pa, pb) = (Placed::new(&a), Placed::new(&b));
        let ca = self.corners().map(|c| pa.world_point(c));
        let cb = self.corners().map(|c| pb.world_point(c));
        let axes = [
            pa.rotate([1.0, 0.0]),
            pa.rotate([0.0, 1.0]),
            pb.rotate([1.0, 0.0]),
            pb.rotate([0.0, 1.0]),
        ];
        let span = |cs: &[[f64; 2]; 4], n: [f64; 2]| {
            cs.iter()
                .map(|c| c[0] * n[0] + c[1] * n[1])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p), hi.max(p))
                })
        };
        axes.iter().all(|&n| {
            let ((a_lo, a_hi), (b_lo, b_hi)) = (span(&ca, n), span(&cb, n));
            a_lo < b_hi && b_lo < a_hi
        })
    }

    /// The signed distance of the base-frame point `p` to the rectangle
    /// (negative inside), the nearest boundary point and the outward unit
    /// normal there (from that point towards `p`).
    pub(super) fn signed_distance(&self, p: [f64; 2]) -> (f64, [f64; 2], [f64; 2]) {
        let centre = [
            0.5 * (self.min[0] + self.max[0]),
            0.5 * (self.min[1] + self.max[1]),
        ];
        let half = [
            0.5 * (self.max[0] - self.min[0]),
            0.5 * (self.max[1] - self.min[1]),
        ];
        let local = [p[0] - centre[0], p[1] - centre[1]];
        let over = [local[0].abs() - half[0], local[1].abs() - half[1]];
        if over[0] > 0.0 || over[1] > 0.0 {
            let q = [
                local[0].clamp(-half[0], half[0]),
                local[1].clamp(-half[1], half[1]),
            ];
            let d = [local[0] - q[0], local[1] - q[1]];
            let dist = d[0].hypot(d[1]);
            let n = [d[0] / dist, d[1] / dist];
            return (dist, [q[0] + centre[0], q[1] + centre[1]], n);
        }
        // Inside: out through the nearest side.
        let axis = usize::from(over[1] > over[0]);
        let side = if local[axis] >= 0.0 { 1.0 } else { -1.0 };
        let mut q = local;
        q[axis] = side * half[axis];
        let mut n = [0.0, 0.0];
        n[axis] = side;
        (over[axis], [q[0] + centre[0], q[1] + centre[1]], n)
    }
}

/// A robot at one tick: its pose and heading.
#[derive(Debug, Clone, Copy)]
pub(super) struct Placed {
    origin: [f64; 2],
    cos: f64,
    sin: f64,
}

impl Placed {
    pub(super) fn new(s: &[f64]) -> Self {
        let (sin, cos) = s[2].sin_cos();
        Self {
            origin: [s[0], s[1]],
            cos,
            sin,
        }
    }

    pub(super) fn world_point(&self, b: [f64; 2]) -> [f64; 2] {
        [
            self.origin[0] + self.cos * b[0] - self.sin * b[1],
            self.origin[1] + self.sin * b[0] + self.cos * b[1],
        ]
    }

    pub(super) fn body_point(&self, w: [f64; 2]) -> [f64; 2] {
        let d = [w[0] - self.origin[0], w[1] - self.origin[1]];
        [
            self.cos * d[0] + self.sin * d[1],
            -self.sin * d[0] + self.cos * d[1],
        ]
    }

    pub(super) fn rotate(&self, b: [f64; 2]) -> [f64; 2] {
        [
            self.cos * b[0] - self.sin * b[1],
            self.sin * b[0] + self.cos * b[1],
        ]
    }

    /// How fast `n · w` changes per unit of each normalised command
    /// component, for the world point `w` carried by this robot.
    pub(super) fn rate_along(&self, n: [f64; 2], w: [f64; 2], limits: [f64; 2]) -> [f64; 2] {
        let r = [w[0] - self.origin[0], w[1] - self.origin[1]];
        [
            limits[0] * (n[0] * self.cos + n[1] * self.sin),
            limits[1] * (n[1] * r[0] - n[0] * r[1]),
        ]
    }
}
