//! Drawing [`VisualShape`]s with rerun's primitive archetypes, plus the small
//! amount of rotation math the recorder needs.

use crate::sim::observe::{PlacedShape, Pose3, VisualShape};
use rerun::components::{Color, FillMode};
use rerun::{Boxes3D, Cylinders3D, Ellipsoids3D, EntityPath, Mesh3D, RecordingStream};

/// Hamilton product `a * b` of quaternions in `[x, y, z, w]` order.
pub(crate) fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

/// An angle wrapped to [-π, π) (0 if not finite): the same rotation in
/// fewer significant bits.
pub(crate) fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if a.is_finite() {
        (a + PI).rem_euclid(TAU) - PI
    } else {
        0.0
    }
}

/// Rotation by `angle` (rad) about the local Y axis, `[x, y, z, w]`.
#[cfg(test)]
pub(crate) fn quat_about_y(angle: f64) -> [f64; 4] {
    let (s, c) = (0.5 * angle).sin_cos();
    [0.0, s, 0.0, c]
}

/// Normalise a quaternion; a zero or non-finite one becomes the identity, so
/// bad input draws something sensible instead of failing.
pub(crate) fn quat_normalized(q: [f64; 4]) -> [f64; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n.is_finite() && n > 1e-12 {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    } else {
        [0.0, 0.0, 0.0, 1.0]
    }
}

/// As f32 for rerun.
pub(crate) fn f32x3(v: [f64; 3]) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}

/// As f32 for rerun.
pub(crate) fn f32x4(v: [f64; 4]) -> [f32; 4] {
    [v[0] as f32, v[1] as f32, v[2] as f32, v[3] as f32]
}

/// A rerun quaternion from a pose's rotation.
pub(crate) fn rr_quat(q: [f64; 4]) -> rerun::Quaternion {
    rerun::Quaternion::from_xyzw(f32x4(quat_normalized(q)))
}

/// A convex polygon (counter-clockwise, in x–y) extruded along z into a
/// triangle mesh with flat normals: `(positions, normals, triangles)`.
/// Fewer than three points give an empty mesh.
#[allow(clippy::type_complexity)]
pub(crate) fn prism_mesh(
    points: &[[f64; 2]],
    half_height: f64,
    pose: &Pose3,
) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mut pos = Vec::new();
    let mut nrm = Vec::new();
    let mut tri = Vec::new();
    let n = points.len();
    if n < 3 {
        return (pos, nrm, tri);
    }
    let q = quat_normalized(pose.rotation_xyzw);
    let place = |p: [f64; 3]| -> [f32; 3] {
        let r = rotate(q, p);
        f32x3([
            r[0] + pose.translation[0],
            r[1] + pose.translation[1],
            r[2] + pose.translation[2],
        ])
    };
    let dir = |v: [f64; 3]| f32x3(rotate(q, v));
    let h = half_height;
    // Caps (fan triangulation is exact for a convex polygon).
    for (z, up) in [(h, 1.0), (-h, -1.0)] {
        let base = pos.len() as u32;
        for p in points {
            pos.push(place([p[0], p[1], z]));
            nrm.push(dir([0.0, 0.0, up]));
        }
        for i in 1..(n as u32 - 1) {
            if up > 0.0 {
                tri.push([base, base + i, base + i + 1]);
            } else {
                tri.push([base, base + i + 1, base + i]);
            }
        }
    }
    // Sides: one quad per edge, with its own outward normal.
    for i in 0..n {
        let a = points[i];
        let b = points[(i + 1) % n];
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let len = (ex * ex + ey * ey).sqrt().max(1e-12);
        let normal = dir([ey / len, -ex / len, 0.0]);
        let base = pos.len() as u32;
        for p in [
            [a[0], a[1], -h],
            [b[0], b[1], -h],
            [b[0], b[1], h],
            [a[0], a[1], h],
        ] {
            pos.push(place(p));
            nrm.push(normal);
        }
        tri.push([base, base + 1, base + 2]);
        tri.push([base, base + 2, base + 3]);
    }
    (pos, nrm, tri)
}

/// Rotate `v` by unit quaternion `q` (`[x, y, z, w]`).
pub(crate) fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let p = quat_mul(
        quat_mul(q, [v[0], v[1], v[2], 0.0]),
        [-q[0], -q[1], -q[2], q[3]],
    );
    [p[0], p[1], p[2]]
}

/// Log `shapes` as static geometry of the entity `path` (in that entity's
/// frame), grouped into one archetype per primitive kind.
pub(crate) fn log_shapes_static(
    rec: &RecordingStream,
    path: &EntityPath,
    shapes: &[PlacedShape],
    color: Color,
) -> rerun::RecordingStreamResult<()> {
    let mut box_c = Vec::new();
    let mut box_h = Vec::new();
    let mut box_q = Vec::new();
    let mut ball_c = Vec::new();
    let mut ball_r = Vec::new();
    let mut ball_q = Vec::new();
    let mut cyl_c = Vec::new();
    let mut cyl_len = Vec::new();
    let mut cyl_r = Vec::new();
    let mut cyl_q = Vec::new();
    let (mut mp, mut mn, mut mt) = (Vec::new(), Vec::new(), Vec::new());
    for s in shapes {
        let c = f32x3(s.pose.translation);
        let q = rr_quat(s.pose.rotation_xyzw);
        match &s.shape {
            VisualShape::Cuboid { half_extents } => {
                box_c.push(c);
                box_h.push(f32x3(*half_extents));
                box_q.push(q);
            }
            VisualShape::Ball { radius } => {
                ball_c.push(c);
                ball_r.push(*radius as f32);
                ball_q.push(q);
            }
            VisualShape::Cylinder {
                radius,
                half_height,
            } => {
                cyl_c.push(c);
                cyl_len.push((2.0 * half_height) as f32);
                cyl_r.push(*radius as f32);
                cyl_q.push(q);
            }
            VisualShape::ConvexPrism {
                points,
                half_height,
            } => {
                let (p, n, t) = prism_mesh(points, *half_height, &s.pose);
                let off = mp.len() as u32;
                mp.extend(p);
                mn.extend(n);
                mt.extend(t.into_iter().map(|[a, b, c]| [a + off, b + off, c + off]));
            }
        }
    }
    if !box_c.is_empty() {
        rec.log_static(
            path.clone(),
            &Boxes3D::from_centers_and_half_sizes(box_c, box_h)
                .with_quaternions(box_q)
                .with_colors([color])
                .with_fill_mode(FillMode::Solid),
        )?;
    }
    if !ball_c.is_empty() {
        rec.log_static(
            path.clone(),
            &Ellipsoids3D::from_centers_and_radii(ball_c, ball_r)
                .with_quaternions(ball_q)
                .with_colors([color])
                .with_fill_mode(FillMode::Solid),
        )?;
    }
    if !cyl_c.is_empty() {
        rec.log_static(
            path.clone(),
            &Cylinders3D::from_lengths_and_radii(cyl_len, cyl_r)
                .with_centers(cyl_c)
                .with_quaternions(cyl_q)
                .with_colors([color])
                .with_fill_mode(FillMode::Solid),
        )?;
    }
    if !mt.is_empty() {
        rec.log_static(
            path.clone(),
            &Mesh3D::new(mp)
                .with_vertex_normals(mn)
                .with_triangle_indices(mt)
                .with_albedo_factor(color.0),
        )?;
    }
    Ok(())
}

/// The radius of a sphere around the shape's origin that holds the shape,
/// for framing the view.
pub(crate) fn bounding_radius(shape: &VisualShape) -> f64 {
    match shape {
        VisualShape::Cuboid { half_extents: h } => h.iter().map(|x| x * x).sum::<f64>().sqrt(),
        VisualShape::Ball { radius } => *radius,
        VisualShape::Cylinder {
            radius,
            half_height,
        } => radius.hypot(*half_height),
        VisualShape::ConvexPrism {
            points,
            half_height,
        } => points
            .iter()
            .map(|p| p[0].hypot(p[1]))
            .fold(0.0, f64::max)
            .hypot(*half_height),
    }
}

/// A thin bar across a wheel, in the wheel link's frame, so that its spin is
/// visible (a spinning cylinder looks still): `(center, half size)`, or
/// `None` for wheel shapes whose spin is visible anyway (boxes, prisms).
pub(crate) fn wheel_spoke(shape: &PlacedShape) -> Option<([f32; 3], [f32; 3])> {
    let (r, half_w) = match &shape.shape {
        VisualShape::Cylinder {
            radius,
            half_height,
        } => (*radius, *half_height),
        VisualShape::Ball { radius } => (*radius, 0.3 * radius),
        VisualShape::Cuboid { .. } | VisualShape::ConvexPrism { .. } => return None,
    };
    Some((
        f32x3(shape.pose.translation),
        [
            (0.92 * r) as f32,
            (1.06 * half_w) as f32,
            (0.08 * r).max(0.005) as f32,
        ],
    ))
}

/// The number of distinct robot colours.
pub(crate) const PALETTE_LEN: usize = 10;

/// A fixed palette of distinguishable robot colours (cycled).
pub(crate) fn robot_color(i: usize) -> [u8; 3] {
    const PALETTE: [[u8; 3]; PALETTE_LEN] = [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ];
    PALETTE[i % PALETTE.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn rotation_about_y_turns_x_into_minus_z() {
        let q = quat_about_y(std::f64::consts::FRAC_PI_2);
        assert!(close(rotate(q, [1.0, 0.0, 0.0]), [0.0, 0.0, -1.0]));
        // Composition: two quarter turns are a half turn.
        let q2 = quat_mul(q, q);
        assert!(close(rotate(q2, [1.0, 0.0, 0.0]), [-1.0, 0.0, 0.0]));
    }

    #[test]
    fn wrapped_angles_are_the_same_rotation() {
        for a in [0.0, 3.0, -3.0, 7.0, -7.0, 1000.5, -1000.5] {
            let w = wrap_pi(a);
            assert!((-std::f64::consts::PI..std::f64::consts::PI).contains(&w));
            let (q, qw) = (quat_about_y(a), quat_about_y(w));
            // q and -q are the same rotation.
            let dot: f64 = q.iter().zip(&qw).map(|(x, y)| x * y).sum();
            assert!((dot.abs() - 1.0).abs() < 1e-9, "{a} -> {w}");
        }
        assert_eq!(wrap_pi(f64::NAN), 0.0);
    }

    #[test]
    fn prism_mesh_counts_and_outward_normals() {
        let sq = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
        let (p, n, t) = prism_mesh(&sq, 0.5, &Pose3::IDENTITY);
        // 2 caps × 4 vertices + 4 sides × 4 vertices; 2 × 2 + 4 × 2 triangles.
        assert_eq!(p.len(), 24);
        assert_eq!(n.len(), 24);
        assert_eq!(t.len(), 12);
        // First side (from (-1,-1) to (1,-1)) faces -y.
        assert_eq!(n[8], [0.0, -1.0, 0.0]);
        assert!(prism_mesh(&sq[..2], 0.5, &Pose3::IDENTITY).2.is_empty());
    }

    #[test]
    fn bad_quaternion_becomes_identity() {
        assert_eq!(quat_normalized([0.0; 4]), [0.0, 0.0, 0.0, 1.0]);
        assert_eq!(
            quat_normalized([f64::NAN, 0.0, 0.0, 1.0]),
            [0.0, 0.0, 0.0, 1.0]
        );
    }
}
