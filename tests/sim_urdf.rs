//! The shipped Husky URDF loads through rapier3d-urdf with the real Husky's
//! mass, wheel radius, track and wheelbase, and bad URDFs are refused.

use husky_sim::config::scenario::WheelModel;
use husky_sim::sim::robot::{RobotModel, RobotParams};
use husky_sim::Error;
use rapier3d::prelude::*;
use std::path::{Path, PathBuf};

fn urdf() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/husky/husky.urdf")
}

const EXPECTED_MASS: f64 = 46.0 + 4.0 * 2.637;

#[test]
fn husky_urdf_has_the_real_dimensions() {
    let m = RobotModel::load(&urdf(), &RobotParams::default()).unwrap();
    assert_eq!(m.wheels.len(), 4);
    assert!(
        (m.total_mass_kg - EXPECTED_MASS).abs() < 1e-9,
        "{}",
        m.total_mass_kg
    );
    assert!(
        (m.wheel_radius_m - 0.1651).abs() < 1e-6,
        "{}",
        m.wheel_radius_m
    );
    assert!((m.track_m - 0.5708).abs() < 1e-5, "{}", m.track_m);
    assert!((m.wheelbase_m - 0.512).abs() < 1e-5, "{}", m.wheelbase_m);
    assert!((m.base_height_m - (0.1651 - 0.03282)).abs() < 1e-6);
    assert_eq!(m.wheels.iter().filter(|w| w.left).count(), 2);
    assert_eq!(m.geometry.chassis.len(), 1);
    assert_eq!(m.geometry.wheels.len(), 4);
}

/// Masses as rapier sees them, after insertion and one step.
fn rapier_mass(params: &RobotParams) -> f64 {
    let m = RobotModel::load(&urdf(), params).unwrap();
    let mut w = PhysicsWorld::new();
    let h = m.spawn(
        &mut w.bodies,
        &mut w.colliders,
        &mut w.impulse_joints,
        0.0,
        0.0,
        0.0,
        0.0,
        0,
    );
    w.step();
    h.bodies.iter().map(|&b| w.bodies[b].mass() as f64).sum()
}

/// The robot's parameters on one wheel model, the rest as by default.
fn on(wheel_model: WheelModel) -> RobotParams {
    RobotParams {
        wheel_model,
        ..RobotParams::default()
    }
}

/// The five links of the joints and the one body of the contact wheels
/// both carry the URDF's mass.
#[test]
fn rapier_bodies_carry_the_urdf_masses() {
    for model in [WheelModel::Joints, WheelModel::Contact] {
        let total = rapier_mass(&on(model));
        assert!(
            (total - EXPECTED_MASS).abs() < 1e-3,
            "{model:?}: rapier total mass {total}"
        );
    }
}

#[test]
fn mass_scale_scales_every_link() {
    for model in [WheelModel::Joints, WheelModel::Contact] {
        let p = RobotParams {
            mass_scale: 1.5,
            ..on(model)
        };
        let total = rapier_mass(&p);
        assert!(
            (total - 1.5 * EXPECTED_MASS).abs() < 2e-3,
            "{model:?}: {total}"
        );
        let m = RobotModel::load(&urdf(), &p).unwrap();
        assert!((m.total_mass_kg - 1.5 * EXPECTED_MASS).abs() < 1e-9);
    }
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn urdf_without_wheel_joints_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(urdf())
        .unwrap()
        .replace("type=\"continuous\"", "type=\"fixed\"");
    let p = write(dir.path(), "fixed_wheels.urdf", &text);
    match RobotModel::load(&p, &RobotParams::default()) {
        Err(Error::Urdf { message, .. }) => {
            assert!(message.contains("expected 4 wheel joints"), "{message}")
        }
        other => panic!("expected a URDF error, got {other:?}"),
    }
}

#[test]
fn named_wheel_joints_must_exist() {
    let p = RobotParams {
        wheel_joints: Some(vec![
            "front_left_wheel".into(),
            "front_right_wheel".into(),
            "rear_left_wheel".into(),
            "middle_wheel".into(),
        ]),
        ..RobotParams::default()
    };
    match RobotModel::load(&urdf(), &p) {
        Err(Error::Urdf { message, .. }) => assert!(message.contains("middle_wheel"), "{message}"),
        other => panic!("expected a URDF error, got {other:?}"),
    }
}

#[test]
fn empty_root_link_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(urdf()).unwrap().replace(
        "<link name=\"base_link\">",
        "<link name=\"base_footprint\"/>\n  <joint name=\"footprint_joint\" type=\"fixed\">\n    \
         <parent link=\"base_footprint\"/><child link=\"base_link\"/>\n  </joint>\n  <link name=\"base_link\">",
    );
    let p = write(dir.path(), "footprint.urdf", &text);
    match RobotModel::load(&p, &RobotParams::default()) {
        Err(Error::Urdf { message, .. }) => {
            assert!(message.contains("base_footprint"), "{message}")
        }
        other => panic!("expected a URDF error, got {other:?}"),
    }
}

#[test]
fn garbage_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "bad.urdf", "<robot name=\"x\"><link></robot>");
    assert!(matches!(
        RobotModel::load(&p, &RobotParams::default()),
        Err(Error::Urdf { .. })
    ));
}
