//! What a URDF must satisfy before rapier3d-urdf sees it.

use super::urdf_err;
use crate::error::Result;
use crate::geom::MAX_ABS_ANGLE_RAD;
use rapier3d_urdf::urdf_rs;
use std::path::Path;

/// Shape sizes (m) a robot's URDF may give. The physics runs in f32: a wheel
/// radius of 1e-300 became 0 there (and a box of 1e39 infinite), and the
/// robot stood still without an error. 0.1 mm to 1 km holds any robot.
const SIZE_RANGE_M: (f64, f64) = (1e-4, 1e3);
/// Mesh scales (visual meshes only): millimetre meshes scale by 1e-3.
const MESH_SCALE_RANGE: (f64, f64) = (1e-6, 1e6);
/// Largest offset (m) of an origin from its link or joint frame.
const MAX_OFFSET_M: f64 = 1e3;
/// Largest link mass (kg) and principal inertia (kg m²), far beyond any
/// robot and well inside f32.
const MAX_MASS_KG: f64 = 1e6;

/// Check what rapier3d-urdf takes on trust (it panics on a joint to a
/// missing link or a shape of negative size, and silently skips mesh
/// collision shapes, which this build cannot load), with bounds that keep
/// every value a robot's in f32: link and joint names, poses (offsets up to
/// [`MAX_OFFSET_M`], angles up to [`MAX_ABS_ANGLE_RAD`]), shape sizes in
/// [`SIZE_RANGE_M`], masses and inertias in 0..=[`MAX_MASS_KG`], and mesh
/// files that exist.
pub(super) fn check_urdf(robot: &urdf_rs::Robot, path: &Path, mesh_dir: &Path) -> Result<()> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let within = |v: &[f64], max: f64| v.iter().all(|x| x.is_finite() && x.abs() <= max);
    let pose_ok =
        |p: &urdf_rs::Pose| within(&p.xyz.0, MAX_OFFSET_M) && within(&p.rpy.0, MAX_ABS_ANGLE_RAD);
    for (i, link) in robot.links.iter().enumerate() {
        let name = &link.name;
        if robot.links[..i].iter().any(|l| &l.name == name) {
            return Err(urdf_err(path, format!("link `{name}` is defined twice")));
        }
        let m = link.inertial.mass.value;
        let inertia = &link.inertial.inertia;
        let (ixx, iyy, izz) = (inertia.ixx, inertia.iyy, inertia.izz);
        if !(m.is_finite() && (0.0..=MAX_MASS_KG).contains(&m)) {
            return Err(urdf_err(
                path,
                format!("link `{name}`: mass {m:?}, expected a number in 0..={MAX_MASS_KG:e} kg"),
            ));
        }
        let products = [inertia.ixy, inertia.ixz, inertia.iyz];
        if !within(&[ixx, iyy, izz], MAX_MASS_KG)
            || !within(&products, MAX_MASS_KG)
            || ixx < 0.0
            || iyy < 0.0
            || izz < 0.0
            || !pose_ok(&link.inertial.origin)
        {
            return Err(urdf_err(
                path,
                format!("link `{name}`: inertia ({ixx:?}, {iyy:?}, {izz:?}) or its origin, expected ixx, iyy, izz in 0..={MAX_MASS_KG:e} kg m², products at most that large, an origin within {MAX_OFFSET_M} m and {MAX_ABS_ANGLE_RAD} rad"),
            ));
        }
        // A mass needs an inertia and no mass none: a chassis of zero
        // inertia flew off (7–17 m up within 10 s). A massless link is a
        // bare frame (the root and the wheels must have mass: `RobotModel`).
        let principal = [ixx, iyy, izz];
        let massless = m == 0.0 && principal.iter().all(|&i| i == 0.0);
        let solid = m > 0.0 && principal.iter().all(|&i| i > 0.0);
        if !massless && !solid {
            return Err(urdf_err(
                path,
                format!(
                    "link `{name}`: mass {m:?} and inertia ({ixx:?}, {iyy:?}, {izz:?}), \
                     expected either all zero (a bare frame) or a mass and ixx, iyy, izz \
                     all above 0"
                ),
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
            let in_range = |what: &str, v: &[f64], (low, high): (f64, f64)| -> Result<()> {
                if v.iter().all(|x| (low..=high).contains(x)) {
                    Ok(())
                } else {
                    Err(urdf_err(
                        path,
                        format!("link `{name}`: {kind} {what} {v:?}, expected values in {low:e}..={high:e}"),
                    ))
                }
            };
            let size = |what: &str, v: &[f64]| in_range(what, v, SIZE_RANGE_M);
            if !pose_ok(origin) {
                return Err(urdf_err(
                    path,
                    format!("link `{name}`: {kind} origin, expected offsets within {MAX_OFFSET_M} m and angles within {MAX_ABS_ANGLE_RAD} rad"),
                ));
            }
            match geometry {
                urdf_rs::Geometry::Box { size: s } => size("box size (m)", &s.0)?,
                urdf_rs::Geometry::Cylinder { radius, length } => {
                    size("cylinder radius and length (m)", &[*radius, *length])?
                }
                urdf_rs::Geometry::Capsule { radius, length } => {
                    size("capsule radius and length (m)", &[*radius, *length])?
                }
                urdf_rs::Geometry::Sphere { radius } => size("sphere radius (m)", &[*radius])?,
                urdf_rs::Geometry::Mesh { filename, scale } => {
                    if let Some(s) = scale {
                        in_range("mesh scale", &s.0, MESH_SCALE_RANGE)?;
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
                format!("joint `{name}`: origin and axis must be finite (offsets within {MAX_OFFSET_M} m, angles within {MAX_ABS_ANGLE_RAD} rad), the axis non-zero"),
            ));
        }
    }
    Ok(())
}

/// Deepest element nesting a URDF may have (the Husky's is 4): the XML
/// parser recurses once per level, and 40 000 levels overflowed its stack.
const MAX_XML_DEPTH: usize = 100;

/// Refuse a URDF nested deeper than [`MAX_XML_DEPTH`] before it is parsed.
/// Comments, CDATA, processing instructions and declarations do not nest;
/// anything malformed is left for the parser to report.
pub(super) fn check_xml_depth(text: &str, path: &Path) -> Result<()> {
    let b = text.as_bytes();
    let find = |from: usize, pat: &str| text[from..].find(pat).map(|k| from + k);
    let mut depth = 0usize;
    let mut i = 0;
    while let Some(open) = find(i, "<") {
        let rest = &text[open..];
        let skip_to = |end: &str| find(open, end).map(|k| k + end.len());
        let next = if rest.starts_with("<!--") {
            skip_to("-->")
        } else if rest.starts_with("<![CDATA[") {
            skip_to("]]>")
        } else if rest.starts_with("<?") {
            skip_to("?>")
        } else if rest.starts_with("<!") {
            // A DOCTYPE's internal subset holds '>'s of its own.
            match (find(open, "["), find(open, ">")) {
                (Some(sq), Some(gt)) if sq < gt => skip_to("]>"),
                _ => skip_to(">"),
            }
        } else {
            // The tag's end, past quoted attribute values.
            let mut k = open + 1;
            let mut quote = None;
            while k < b.len() {
                match (quote, b[k]) {
                    (None, b'"' | b'\'') => quote = Some(b[k]),
                    (Some(q), c) if c == q => quote = None,
                    (None, b'>') => break,
                    _ => {}
                }
                k += 1;
            }
            if k == b.len() {
                None
            } else {
                if rest.starts_with("</") {
                    depth = depth.saturating_sub(1);
                } else if b[k - 1] != b'/' {
                    depth += 1;
                    if depth > MAX_XML_DEPTH {
                        return Err(urdf_err(
                            path,
                            format!(
                                "elements nested more than {MAX_XML_DEPTH} deep, expected a \
                                 URDF's few levels (robot, link, collision, geometry, …)"
                            ),
                        ));
                    }
                }
                Some(k + 1)
            }
        };
        match next {
            Some(n) => i = n,
            None => break,
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn depth_ok(text: &str) -> bool {
        check_xml_depth(text, Path::new("t.urdf")).is_ok()
    }

    #[test]
    fn nesting_counts_elements_not_comments_or_self_closing_tags() {
        let deep = |n: usize| format!("{}{}", "<a>".repeat(n), "</a>".repeat(n));
        assert!(depth_ok(&deep(MAX_XML_DEPTH)));
        assert!(!depth_ok(&deep(MAX_XML_DEPTH + 1)));
        // Siblings do not nest.
        assert!(depth_ok(&"<a></a>".repeat(10 * MAX_XML_DEPTH)));
        let flat = format!(
            "<?xml version=\"1.0\"?><!DOCTYPE r [<!ENTITY e \"x\">]><r>{}{}</r>",
            "<b x=\"a>b\" />".repeat(500),
            "<!-- <c> -->".repeat(500)
        );
        assert!(depth_ok(&flat));
        assert!(depth_ok(&format!(
            "<r><![CDATA[{}]]></r>",
            "<a>".repeat(500)
        )));
        // Unterminated input is the parser's to report.
        assert!(depth_ok("<robot name=\"x"));
    }
}
