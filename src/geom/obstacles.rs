//! Obstacles in the x–y plane, built as parry3d shapes: the footprints
//! training configs list (`[[obstacles]]`) and scenarios' obstacles project
//! to, and the field of them that the forward process keeps samples out of,
//! the reverse rollout slides along (`control/rollout.rs`) and the slide
//! filter keeps robots out of (`sim/safety.rs`).

use parry3d::math::{Pose, Vector};
use parry3d::shape::{Ball, Cuboid, SharedShape};
use serde::{Deserialize, Serialize};

/// Half height of the prisms that stand for planar footprints: taller than
/// any footprint's inradius, so the nearest boundary point is on a side
/// (parry's hull of a much taller prism drops corners).
const Z_EXTENT: f32 = 20.0;

/// An obstacle's footprint in the plane (m, or state units).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObstacleSpec {
    /// A disc.
    Ball {
        /// Centre (x, y).
        center: [f64; 2],
        /// Radius.
        radius: f64,
    },
    /// A rectangle rotated by `yaw` about its centre.
    Cuboid {
        /// Centre (x, y).
        center: [f64; 2],
        /// Half extents along the rectangle's own axes.
        half_extents: [f64; 2],
        /// Rotation (rad), counter-clockwise.
        #[serde(default)]
        yaw: f64,
    },
    /// A convex polygon (its convex hull is used).
    ConvexPolygon {
        /// Vertices (x, y).
        points: Vec<[f64; 2]>,
    },
}

impl ObstacleSpec {
    /// This shape grown by `margin` on every side: discs and rectangles
    /// exactly (a rectangle keeps square corners, which covers the rounded
    /// ones), a polygon as the hull of its corners each ringed by a 16-gon
    /// that circumscribes the margin circle.
    pub fn grown(&self, margin: f64) -> Self {
        if margin <= 0.0 {
            return self.clone();
        }
        match self {
            ObstacleSpec::Ball { center, radius } => ObstacleSpec::Ball {
                center: *center,
                radius: radius + margin,
            },
            ObstacleSpec::Cuboid {
                center,
                half_extents,
                yaw,
            } => ObstacleSpec::Cuboid {
                center: *center,
                half_extents: [half_extents[0] + margin, half_extents[1] + margin],
                yaw: *yaw,
            },
            ObstacleSpec::ConvexPolygon { points } => {
                const RING: usize = 16;
                let r = margin / (std::f64::consts::PI / RING as f64).cos();
                let ringed = points
                    .iter()
                    .flat_map(|p| {
                        (0..RING).map(move |k| {
                            let a = std::f64::consts::TAU * k as f64 / RING as f64;
                            [p[0] + r * a.cos(), p[1] + r * a.sin()]
                        })
                    })
                    .collect();
                ObstacleSpec::ConvexPolygon {
                    points: super::convex_hull(ringed),
                }
            }
        }
    }

    /// The parry3d shape and its pose. The plane is z = 0; shapes extend
    /// ±`Z_EXTENT` (20) along z so a point at z = 0 is inside exactly when its
    /// (x, y) is, and its nearest boundary point lies on a side, not a cap.
    pub fn shape(&self) -> Option<(SharedShape, Pose)> {
        match self {
            ObstacleSpec::Ball { center, radius } => Some((
                SharedShape::new(Ball::new(*radius as f32)),
                Pose::from_translation(Vector::new(center[0] as f32, center[1] as f32, 0.0)),
            )),
            ObstacleSpec::Cuboid {
                center,
                half_extents,
                yaw,
            } => Some((
                SharedShape::new(Cuboid::new(Vector::new(
                    half_extents[0] as f32,
                    half_extents[1] as f32,
                    Z_EXTENT,
                ))),
                Pose::from_parts(
                    Vector::new(center[0] as f32, center[1] as f32, 0.0),
                    parry3d::math::Rotation::from_rotation_z(*yaw as f32),
                ),
            )),
            ObstacleSpec::ConvexPolygon { points } => {
                if points.len() < 3 {
                    return None;
                }
                let prism: Vec<Vector> = points
                    .iter()
                    .flat_map(|p| {
                        [
                            Vector::new(p[0] as f32, p[1] as f32, -Z_EXTENT),
                            Vector::new(p[0] as f32, p[1] as f32, Z_EXTENT),
                        ]
                    })
                    .collect();
                SharedShape::convex_hull(&prism).map(|s| (s, Pose::IDENTITY))
            }
        }
    }

    /// Signed planar distance (exact, f64) from (x, y) to the footprint's
    /// boundary: negative inside. What clearances are measured with (initial
    /// poses, the target); whether a point is *inside* is [`Self::contains`]'s
    /// answer everywhere, so that a point on a boundary gets one verdict.
    pub fn signed_distance(&self, x: f64, y: f64) -> f64 {
        match self {
            ObstacleSpec::Ball { center, radius } => (x - center[0]).hypot(y - center[1]) - radius,
            ObstacleSpec::Cuboid {
                center,
                half_extents,
                yaw,
            } => {
                let (s, c) = yaw.sin_cos();
                let (dx, dy) = (x - center[0], y - center[1]);
                // Into the rectangle's frame.
                let qx = (c * dx + s * dy).abs() - half_extents[0];
                let qy = (-s * dx + c * dy).abs() - half_extents[1];
                qx.max(0.0).hypot(qy.max(0.0)) + qx.max(qy).min(0.0)
            }
            ObstacleSpec::ConvexPolygon { points } => super::polygon_distance(points, x, y),
        }
    }

    /// Whether the planar point (x, y) lies inside (or on) the obstacle: the
    /// one inside test of the crate (training's forward process and slides,
    /// the slide filter, the kinematic twins' pass-through check, validation).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        match self.shape() {
            Some((shape, pose)) => {
                shape.contains_point(&pose, Vector::new(x as f32, y as f32, 0.0))
            }
            None => false,
        }
    }
}

/// The way out of an obstacle from a point inside it ([`ObstacleField::way_out`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WayOut {
    /// The nearest boundary point.
    pub point: [f32; 2],
    /// The unit direction from the point inside to it.
    pub dir: [f32; 2],
}

impl WayOut {
    /// Depth of (x, y) along the way out, `(point − (x, y)) · dir`, in f32
    /// as the training rollouts compute it.
    pub fn depth(&self, x: f32, y: f32) -> f32 {
        (self.point[0] - x) * self.dir[0] + (self.point[1] - y) * self.dir[1]
    }
}

/// A set of obstacles with their shapes built once.
pub struct ObstacleField {
    /// (index in the specs, shape, pose).
    shapes: Vec<(usize, SharedShape, Pose)>,
}

impl ObstacleField {
    /// Build the shapes of `specs` (invalid ones were refused by validation).
    pub fn new(specs: &[ObstacleSpec]) -> Self {
        Self {
            shapes: specs
                .iter()
                .enumerate()
                .filter_map(|(i, s)| s.shape().map(|(shape, pose)| (i, shape, pose)))
                .collect(),
        }
    }

    /// The shapes of `specs`, each grown by `margin` (see
    /// [`ObstacleSpec::grown`]); `None` for a margin of 0 or no obstacles,
    /// where the field would repeat the ungrown one.
    pub fn grown(specs: &[ObstacleSpec], margin: f64) -> Option<Self> {
        if margin <= 0.0 || specs.is_empty() {
            return None;
        }
        let grown: Vec<ObstacleSpec> = specs.iter().map(|s| s.grown(margin)).collect();
        Some(Self::new(&grown))
    }

    /// No obstacles at all.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// For a point (x, y) inside an obstacle, the nearest point of that
    /// obstacle's boundary (the way out); `None` in the free space. Where
    /// obstacles overlap, the nearest exit of those that contain the point.
    pub fn exit_point(&self, x: f64, y: f64) -> Option<[f64; 2]> {
        let gap = |b: &[f64; 2]| (b[0] - x).hypot(b[1] - y);
        self.exit_points(x, y)
            .into_iter()
            .min_by(|a, b| gap(a).total_cmp(&gap(b)))
    }

    /// For a point (x, y) inside an obstacle, the way out in f32 (as the
    /// training rollouts keep it): the exit point of [`Self::exit_point`]
    /// and the unit direction from (x, y) to it; `None` in the free space.
    pub fn way_out(&self, x: f64, y: f64) -> Option<WayOut> {
        self.exit_point(x, y).map(|b| {
            let (ex, ey) = (b[0] - x, b[1] - y);
            let len = ex.hypot(ey).max(1e-9);
            WayOut {
                point: [b[0] as f32, b[1] as f32],
                dir: [(ex / len) as f32, (ey / len) as f32],
            }
        })
    }

    /// For a point (x, y), the nearest boundary point of every obstacle that
    /// contains it (empty in the free space).
    pub fn exit_points(&self, x: f64, y: f64) -> Vec<[f64; 2]> {
        let p = Vector::new(x as f32, y as f32, 0.0);
        self.shapes
            .iter()
            .filter(|(_, s, pose)| s.contains_point(pose, p))
            .map(|(_, s, pose)| {
                let b = s.project_point(pose, p, false).point;
                [b.x as f64, b.y as f64]
            })
            .collect()
    }

    /// Whether (x, y) is inside any obstacle.
    pub fn blocked(&self, x: f64, y: f64) -> bool {
        self.first_containing(x, y).is_some()
    }

    /// The index (in the specs the field was built from) of the first
    /// obstacle that contains (x, y).
    pub fn first_containing(&self, x: f64, y: f64) -> Option<usize> {
        let p = Vector::new(x as f32, y as f32, 0.0);
        self.shapes
            .iter()
            .find(|(_, s, pose)| s.contains_point(pose, p))
            .map(|(i, _, _)| *i)
    }
}
