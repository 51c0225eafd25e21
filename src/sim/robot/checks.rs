//! What a URDF must satisfy before rapier3d-urdf sees it.

use super::urdf_err;
use crate::error::Result;
use rapier3d_urdf::urdf_rs;
use std::path::Path;

/// Check what rapier3d-urdf takes on trust (it panics on a joint to a
/// missing link or a shape of negative size, and silently skips mesh
/// collision shapes, which this build cannot load): link and joint names,
/// finite poses, positive shape sizes, finite non-negative masses and
/// inertias, and mesh files that exist.
pub(super) fn check_urdf(robot: &urdf_rs::Robot, path: &Path, mesh_dir: &Path) -> Result<()> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let pose_ok = |p: &urdf_rs::Pose| finite(&p.xyz.0) && finite(&p.rpy.0);
    for (i, link) in robot.links.iter().enumerate() {
        let name = &link.name;
        if robot.links[..i].iter().any(|l| &l.name == name) {
            return Err(urdf_err(path, format!("link `{name}` is defined twice")));
        }
        let m = link.inertial.mass.value;
        let inertia = &link.inertial.inertia;
        let (ixx, iyy, izz) = (inertia.ixx, inertia.iyy, inertia.izz);
        if !(m.is_finite() && m >= 0.0) {
            return Err(urdf_err(
                path,
                format!("link `{name}`: mass {m}, expected a finite number >= 0"),
            ));
        }
        if !finite(&[ixx, iyy, izz, inertia.ixy, inertia.ixz, inertia.iyz])
            || ixx < 0.0
            || iyy < 0.0
            || izz < 0.0
            || !pose_ok(&link.inertial.origin)
        {
            return Err(urdf_err(
                path,
                format!("link `{name}`: inertia ({ixx}, {iyy}, {izz}) or its origin, expected finite values with ixx, iyy, izz >= 0"),
            ));
        }
        let shapes = link
            .collision
            .iter()
            .map(|c| ("collision", &c.geometry, &c.origin))
            .chain(
                link.visual
                    .iter()
                    .map(|v| ("visual", &v.geometry, &v.origin)),
            );
        for (kind, geometry, origin) in shapes {
            let positive = |what: &str, v: &[f64]| -> Result<()> {
                if v.iter().all(|x| x.is_finite() && *x > 0.0) {
                    Ok(())
                } else {
                    Err(urdf_err(
                        path,
                        format!("link `{name}`: {kind} {what} {v:?}, expected finite values > 0"),
                    ))
                }
            };
            if !pose_ok(origin) {
                return Err(urdf_err(
                    path,
                    format!("link `{name}`: {kind} origin is not finite"),
                ));
            }
            match geometry {
                urdf_rs::Geometry::Box { size } => positive("box size", &size.0)?,
                urdf_rs::Geometry::Cylinder { radius, length } => {
                    positive("cylinder radius and length", &[*radius, *length])?
                }
                urdf_rs::Geometry::Capsule { radius, length } => {
                    positive("capsule radius and length", &[*radius, *length])?
                }
                urdf_rs::Geometry::Sphere { radius } => positive("sphere radius", &[*radius])?,
                urdf_rs::Geometry::Mesh { filename, scale } => {
                    if let Some(s) = scale {
                        positive("mesh scale", &s.0)?;
                    }
                    let file = mesh_dir.join(filename.strip_prefix("file://").unwrap_or(filename));
                    if filename.starts_with("package://") || !file.is_file() {
                        return Err(urdf_err(
                            path,
                            format!("link `{name}`: {kind} mesh `{filename}` not found (looked for {}; package:// paths are not resolved)", file.display()),
                        ));
                    }
                    if kind == "collision" {
                        return Err(urdf_err(
                            path,
                            format!("link `{name}`: collision mesh `{filename}`: mesh collision shapes are not supported (use box, cylinder, capsule or sphere)"),
                        ));
                    }
                }
            }
        }
    }
    for (i, joint) in robot.joints.iter().enumerate() {
        let name = &joint.name;
        if robot.joints[..i].iter().any(|j| &j.name == name) {
            return Err(urdf_err(path, format!("joint `{name}` is defined twice")));
        }
        for (end, link) in [("parent", &joint.parent.link), ("child", &joint.child.link)] {
            if !robot.links.iter().any(|l| &l.name == link) {
                return Err(urdf_err(
                    path,
                    format!("joint `{name}`: {end} link `{link}` does not exist"),
                ));
            }
        }
        let axis = &joint.axis.xyz.0;
        if !pose_ok(&joint.origin) || !finite(axis) || axis.iter().all(|a| *a == 0.0) {
            return Err(urdf_err(
                path,
                format!("joint `{name}`: origin and axis must be finite, the axis non-zero"),
            ));
        }
    }
    Ok(())
}
