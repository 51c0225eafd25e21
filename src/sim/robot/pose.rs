//! Poses and shapes between the URDF, rapier and plain data, and the angles
//! the runner reads off a robot's rotations.

use crate::sim::observe::{Pose3, VisualShape};
use rapier3d::glamx::EulerRot;
use rapier3d::math::{Pose, Real, Rotation, Vector};
use rapier3d_urdf::urdf_rs;

pub(super) fn urdf_pose(p: &urdf_rs::Pose) -> Pose {
    Pose::from_parts(
        Vector::new(p.xyz[0] as Real, p.xyz[1] as Real, p.xyz[2] as Real),
        Rotation::from_euler(
            EulerRot::ZYX,
            p.rpy[2] as Real,
            p.rpy[1] as Real,
            p.rpy[0] as Real,
        ),
    )
}

/// A rapier pose as plain data.
pub fn pose3(p: &Pose) -> Pose3 {
    let t = p.translation;
    let r = p.rotation;
    Pose3 {
        translation: [t.x as f64, t.y as f64, t.z as f64],
        rotation_xyzw: [r.x as f64, r.y as f64, r.z as f64, r.w as f64],
    }
}

pub(super) fn visual_shape(g: &urdf_rs::Geometry) -> Option<VisualShape> {
    match g {
        urdf_rs::Geometry::Box { size } => Some(VisualShape::Cuboid {
            half_extents: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0],
        }),
        urdf_rs::Geometry::Cylinder { radius, length } => Some(VisualShape::Cylinder {
            radius: *radius,
            half_height: length / 2.0,
        }),
        urdf_rs::Geometry::Sphere { radius } => Some(VisualShape::Ball { radius: *radius }),
        _ => None,
    }
}

/// Yaw (rad) of a rotation about world Z, in (-π, π].
pub fn yaw_of(r: &Rotation) -> f64 {
    let (x, y, z, w) = (r.x as f64, r.y as f64, r.z as f64, r.w as f64);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// World-Z component of the body's up axis (1 upright, 0 on its side).
pub fn up_z_of(r: &Rotation) -> f64 {
    let (x, y) = (r.x as f64, r.y as f64);
    1.0 - 2.0 * (x * x + y * y)
}

/// Rotation angle (rad) of a wheel about its axle (+y of the base), from the
/// base and wheel orientations.
pub fn wheel_angle(base: &Rotation, wheel: &Rotation) -> f64 {
    let q = base.inverse() * *wheel;
    let a = 2.0 * (q.y as f64).atan2(q.w as f64);
    crate::geom::wrap_angle(a)
}
