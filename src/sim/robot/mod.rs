//! A skid-steer robot model loaded from URDF with rapier3d-urdf (which wraps
//! urdf-rs; no second URDF loader here), and its instances in the world.
//!
//! The model is read once: link masses scaled, the loader's body and collider
//! blueprints set (damping, friction, no sleeping), the four wheel joints found
//! and measured (radius, track, wheelbase, axle height). Each robot of the
//! fleet is then a clone of that template, placed with
//! `UrdfRobot::append_transform` and inserted with impulse joints (multibody
//! joints turn badly, see DESIGN.md §6). With `robot.wheel_model =
//! "contact"` each robot is instead one body carrying all the template's
//! colliders ([`contact`]).

mod checks;
pub mod contact;
mod pose;

use checks::check_urdf;
pub use pose::{pose3, up_z_of, wheel_angle, yaw_of};
use pose::{urdf_pose, visual_shape};

use crate::config::scenario::{RobotConfig, WheelModel, WorldConfig};
use crate::error::{Error, Result};
use crate::sim::observe::{PlacedShape, RobotGeometry};
use rapier3d::math::{Pose, Real, Rotation, Vector};
use rapier3d::prelude::*;
use rapier3d_urdf::urdf_rs;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfRobot};
use std::path::{Path, PathBuf};

/// How to build the robot's rigid bodies and colliders.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotParams {
    /// Wheel joint names; `None` finds the URDF's continuous joints.
    pub wheel_joints: Option<Vec<String>>,
    /// Friction coefficient of every collider of the robot.
    pub friction: f64,
    /// Linear damping of every link (1/s).
    pub linear_damping: f64,
    /// Angular damping of every link (1/s).
    pub angular_damping: f64,
    /// Multiplies every link's mass and inertia.
    pub mass_scale: f64,
    /// Torque limit of each wheel motor (N·m).
    pub motor_max_torque_nm: f64,
    /// rapier velocity-motor stiffness (`factor`).
    pub motor_factor: f64,
    /// Whether robots collide with each other (they always collide with the
    /// ground and the obstacles).
    pub robot_collisions: bool,
    /// How the wheels are simulated.
    pub wheel_model: WheelModel,
}

impl Default for RobotParams {
    /// The parameters of a default `[robot]` on a default `[world]`.
    fn default() -> Self {
        let (r, w) = (RobotConfig::default(), WorldConfig::default());
        Self::of(&r, &w)
    }
}

impl RobotParams {
    /// The parameters a scenario's `[robot]` and `[world]` give.
    pub fn of(robot: &RobotConfig, world: &WorldConfig) -> Self {
        Self {
            wheel_joints: robot.wheel_joints.clone(),
            friction: robot.wheel_friction,
            linear_damping: robot.linear_damping,
            angular_damping: robot.angular_damping,
            mass_scale: robot.mass_scale,
            motor_max_torque_nm: robot.motor_max_torque_nm(),
            motor_factor: robot.motor_factor(),
            robot_collisions: world.robot_collisions,
            wheel_model: robot.wheel_model(),
        }
    }
}

/// One wheel of the model.
#[derive(Debug, Clone, PartialEq)]
pub struct WheelInfo {
    /// URDF joint name.
    pub joint_name: String,
    /// URDF child link name.
    pub link_name: String,
    /// Index of the joint in the template's `joints`.
    joint_index: usize,
    /// Index of the wheel link in the template's `links`.
    link_index: usize,
    /// Whether the wheel is on the left (+y) side.
    pub left: bool,
    /// Wheel centre in the base frame (m).
    pub offset_m: [f64; 3],
    /// Rolling radius (m), from the collision shape.
    pub radius_m: f64,
}

/// A robot model ready to be instantiated.
#[derive(Clone)]
pub struct RobotModel {
    /// The URDF file.
    pub path: PathBuf,
    /// Robot name from the URDF.
    pub name: String,
    template: UrdfRobot,
    base_index: usize,
    /// The four wheels, in the order of the observer's wheel arrays.
    pub wheels: Vec<WheelInfo>,
    /// Wheel radius R (m).
    pub wheel_radius_m: f64,
    /// Track: lateral distance between left and right wheel centres (m).
    pub track_m: f64,
    /// Wheelbase: longitudinal distance between front and rear axles (m).
    pub wheelbase_m: f64,
    /// Height of the base link's origin above flat ground when the wheels
    /// touch it (m).
    pub base_height_m: f64,
    /// Sum of the (scaled) link masses (kg).
    pub total_mass_kg: f64,
    /// Drawable geometry.
    pub geometry: RobotGeometry,
    params: RobotParams,
    /// The one-body robot of `wheel_model = "contact"`.
    contact: Option<contact::ContactTemplate>,
}

impl std::fmt::Debug for RobotModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotModel")
            .field("path", &self.path)
            .field("name", &self.name)
            .field("wheels", &self.wheels)
            .field("wheel_radius_m", &self.wheel_radius_m)
            .field("track_m", &self.track_m)
            .field("wheelbase_m", &self.wheelbase_m)
            .field("base_height_m", &self.base_height_m)
            .field("total_mass_kg", &self.total_mass_kg)
            .finish()
    }
}

/// Handles of one robot in the world.
#[derive(Debug, Clone)]
pub struct RobotHandles {
    /// The base link's body.
    pub base: RigidBodyHandle,
    /// The wheels.
    pub wheels: WheelHandles,
    /// Every body of the robot.
    pub bodies: Vec<RigidBodyHandle>,
    /// Every collider of the robot.
    pub colliders: Vec<ColliderHandle>,
}

/// A robot's wheels in the world.
#[derive(Debug, Clone)]
pub enum WheelHandles {
    /// `wheel_model = "joints"`: bodies and motorised joints, model order.
    Joints {
        /// Wheel bodies.
        bodies: [RigidBodyHandle; 4],
        /// Wheel joints.
        joints: [ImpulseJointHandle; 4],
    },
    /// `wheel_model = "contact"`: each wheel's colliders on the base body,
    /// model order (driven by [`contact::ContactWheels`]).
    Contact([Vec<ColliderHandle>; 4]),
}

fn urdf_err(path: &Path, message: impl Into<String>) -> Error {
    Error::Urdf {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

impl RobotModel {
    /// Read a URDF and prepare the template. Fails with [`Error::Urdf`] when
    /// the file does not parse, the root link is empty (e.g. a bare
    /// `base_footprint`), or there are not exactly four wheel joints (two on
    /// each side) with cylinder or sphere collision shapes.
    pub fn load(path: &Path, params: &RobotParams) -> Result<Self> {
        let text = crate::io::read_to_string(path)?;
        checks::check_xml_depth(&text, path)?;
        let mut robot = urdf_rs::read_from_string(&text).map_err(|e| {
            urdf_err(
                path,
                format!("does not parse as a URDF (XML with one <robot> element): {e}"),
            )
        })?;
        let mesh_dir = path.parent().unwrap_or_else(|| Path::new("."));
        let mut model = Self::from_robot(&mut robot, path, mesh_dir, params)?;
        if params.wheel_model == WheelModel::Contact {
            model.contact = Some(contact::ContactTemplate::of(&model));
        }
        Ok(model)
    }

    fn from_robot(
        robot: &mut urdf_rs::Robot,
        path: &Path,
        mesh_dir: &Path,
        params: &RobotParams,
    ) -> Result<Self> {
        if robot.links.is_empty() {
            return Err(urdf_err(path, "has no links"));
        }
        check_urdf(robot, path, mesh_dir)?;
        // Scale masses before rapier sees them.
        for link in &mut robot.links {
            let s = params.mass_scale;
            link.inertial.mass.value *= s;
            let i = &mut link.inertial.inertia;
            i.ixx *= s;
            i.ixy *= s;
            i.ixz *= s;
            i.iyy *= s;
            i.iyz *= s;
            i.izz *= s;
        }
        let total_mass_kg: f64 = robot.links.iter().map(|l| l.inertial.mass.value).sum();

        // The root link: the one that is no joint's child.
        let roots: Vec<usize> = (0..robot.links.len())
            .filter(|&i| {
                !robot
                    .joints
                    .iter()
                    .any(|j| j.child.link == robot.links[i].name)
            })
            .collect();
        if roots.len() != 1 {
            return Err(urdf_err(
                path,
                format!("expected one root link, found {}", roots.len()),
            ));
        }
        let root = roots[0];
        let root_name = robot.links[root].name.clone();
        if robot.links[root].inertial.mass.value <= 0.0 {
            return Err(urdf_err(
                path,
                format!(
                    "the root link `{root_name}` has no mass; make the chassis link \
                     (base_link) the root, not an empty frame such as base_footprint"
                ),
            ));
        }

        // Wheel joints.
        let wheel_joint_ids: Vec<usize> = match &params.wheel_joints {
            Some(names) => names
                .iter()
                .map(|n| {
                    robot
                        .joints
                        .iter()
                        .position(|j| &j.name == n)
                        .ok_or_else(|| urdf_err(path, format!("has no joint named `{n}`")))
                })
                .collect::<Result<_>>()?,
            None => (0..robot.joints.len())
                .filter(|&i| robot.joints[i].joint_type == urdf_rs::JointType::Continuous)
                .collect(),
        };
        if let Some(j) =
            (1..wheel_joint_ids.len()).find(|&k| wheel_joint_ids[..k].contains(&wheel_joint_ids[k]))
        {
            return Err(urdf_err(
                path,
                format!(
                    "wheel joint `{}` is named twice in robot.wheel_joints; expected four different joints",
                    robot.joints[wheel_joint_ids[j]].name
                ),
            ));
        }
        if wheel_joint_ids.len() != 4 {
            return Err(urdf_err(
                path,
                format!(
                    "expected 4 wheel joints (continuous joints, two per side), found {}",
                    wheel_joint_ids.len()
                ),
            ));
        }
        for &j in &wheel_joint_ids {
            let jt = &robot.joints[j].joint_type;
            if !matches!(
                jt,
                urdf_rs::JointType::Continuous | urdf_rs::JointType::Revolute
            ) {
                return Err(urdf_err(
                    path,
                    format!(
                        "wheel joint `{}` is {jt:?}, expected continuous",
                        robot.joints[j].name
                    ),
                ));
            }
        }

        let options = UrdfLoaderOptions {
            create_colliders_from_collision_shapes: true,
            create_colliders_from_visual_shapes: false,
            apply_imported_mass_props: true,
            enable_joint_collisions: false,
            make_roots_fixed: false,
            collider_blueprint: ColliderBuilder::default()
                .density(0.0)
                .friction(params.friction as Real),
            rigid_body_blueprint: RigidBodyBuilder::dynamic()
                .linear_damping(params.linear_damping as Real)
                .angular_damping(params.angular_damping as Real)
                .can_sleep(false),
            ..UrdfLoaderOptions::default()
        };
        let template = UrdfRobot::from_robot(robot, options, mesh_dir);
        let base_index = template
            .links
            .iter()
            .position(|l| l.urdf_link_index == root)
            .ok_or_else(|| urdf_err(path, format!("root link `{root_name}` was dropped")))?;
        if !template.links[base_index].body.is_dynamic() {
            return Err(urdf_err(
                path,
                format!("root link `{root_name}` would be fixed; make base_link the root"),
            ));
        }
        let base_pose = *template.links[base_index].body.position();

        let mut wheels = Vec::with_capacity(4);
        for &j in &wheel_joint_ids {
            let uj = &robot.joints[j];
            let joint_index = template
                .joints
                .iter()
                .position(|tj| tj.urdf_joint_index == j)
                .ok_or_else(|| urdf_err(path, format!("wheel joint `{}` was dropped", uj.name)))?;
            let link_index = template.joints[joint_index].link2;
            let link = &robot.links[template.links[link_index].urdf_link_index];
            // A massless wheel never turned the robot (it stood still).
            if link.inertial.mass.value <= 0.0 {
                return Err(urdf_err(
                    path,
                    format!(
                        "wheel link `{}` has no mass, expected a mass above 0 and ixx, iyy, \
                         izz above 0 (<inertial>)",
                        link.name
                    ),
                ));
            }
            let radius = link
                .collision
                .iter()
                .find_map(|c| match &c.geometry {
                    urdf_rs::Geometry::Cylinder { radius, .. } => Some(*radius),
                    urdf_rs::Geometry::Sphere { radius } => Some(*radius),
                    _ => None,
                })
                .ok_or_else(|| {
                    urdf_err(
                        path,
                        format!(
                            "wheel link `{}` needs a cylinder or sphere collision shape",
                            link.name
                        ),
                    )
                })?;
            let wheel_pose = *template.links[link_index].body.position();
            let rel = base_pose.inv_mul(&wheel_pose);
            let o = rel.translation;
            let axis = Vector::new(
                uj.axis.xyz[0] as Real,
                uj.axis.xyz[1] as Real,
                uj.axis.xyz[2] as Real,
            );
            if axis.normalize_or_zero().y < 0.99 {
                return Err(urdf_err(
                    path,
                    format!(
                        "wheel joint `{}` must turn about +y (axis 0 1 0), found axis {:?}",
                        uj.name, uj.axis.xyz
                    ),
                ));
            }
            wheels.push(WheelInfo {
                joint_name: uj.name.clone(),
                link_name: link.name.clone(),
                joint_index,
                link_index,
                left: o.y > 0.0,
                offset_m: [o.x as f64, o.y as f64, o.z as f64],
                radius_m: radius,
            });
        }
        let lefts: Vec<&WheelInfo> = wheels.iter().filter(|w| w.left).collect();
        let rights: Vec<&WheelInfo> = wheels.iter().filter(|w| !w.left).collect();
        if lefts.len() != 2 || rights.len() != 2 {
            return Err(urdf_err(
                path,
                format!(
                    "expected two wheels on each side (y > 0 left, y < 0 right), found {} left \
                     and {} right",
                    lefts.len(),
                    rights.len()
                ),
            ));
        }
        let r0 = wheels[0].radius_m;
        if wheels
            .iter()
            .any(|w| (w.radius_m - r0).abs() > 0.01 * r0 || w.radius_m <= 0.0)
        {
            return Err(urdf_err(path, "wheel radii differ by more than 1 %"));
        }
        let wheel_radius_m = wheels.iter().map(|w| w.radius_m).sum::<f64>() / 4.0;
        let mean =
            |ws: &[&WheelInfo], k: usize| ws.iter().map(|w| w.offset_m[k]).sum::<f64>() / 2.0;
        let track_m = mean(&lefts, 1) - mean(&rights, 1);
        let xs: Vec<f64> = wheels.iter().map(|w| w.offset_m[0]).collect();
        let wheelbase_m = xs.iter().cloned().fold(f64::MIN, f64::max)
            - xs.iter().cloned().fold(f64::MAX, f64::min);
        let axle_z = wheels.iter().map(|w| w.offset_m[2]).sum::<f64>() / 4.0;
        let base_height_m = wheel_radius_m - axle_z;

        // Drawable geometry from the collision shapes.
        let placed = |link: &urdf_rs::Link| -> Vec<PlacedShape> {
            link.collision
                .iter()
                .filter_map(|c| {
                    visual_shape(&c.geometry).map(|shape| PlacedShape {
                        shape,
                        pose: pose3(&urdf_pose(&c.origin)),
                    })
                })
                .collect()
        };
        let chassis = placed(&robot.links[root]);
        let wheel_geo = wheels
            .iter()
            .map(|w| {
                let link = robot.links.iter().find(|l| l.name == w.link_name).unwrap();
                let shape = placed(link).into_iter().next().unwrap();
                let rest = base_pose.inv_mul(template.links[w.link_index].body.position());
                (w.joint_name.clone(), shape, pose3(&rest))
            })
            .collect();

        Ok(Self {
            path: path.to_path_buf(),
            name: robot.name.clone(),
            template,
            base_index,
            wheels,
            wheel_radius_m,
            track_m,
            wheelbase_m,
            base_height_m,
            total_mass_kg,
            geometry: RobotGeometry {
                chassis,
                wheels: wheel_geo,
            },
            params: params.clone(),
            contact: None,
        })
    }

    /// Insert one robot with its base at `(x, y)` on flat ground (wheels
    /// `drop_m` above it), heading `yaw`, as the wheel model builds it.
    /// `robot_index + 1` is stored in every collider's `user_data` so
    /// contacts can be attributed.
    #[allow(clippy::too_many_arguments)]
    pub fn spawn(
        &self,
        bodies: &mut RigidBodySet,
        colliders: &mut ColliderSet,
        joints: &mut ImpulseJointSet,
        x: f64,
        y: f64,
        yaw: f64,
        drop_m: f64,
        robot_index: usize,
    ) -> RobotHandles {
        let place = self.placement(x, y, yaw, drop_m);
        match &self.contact {
            Some(t) => self.spawn_contact(t, bodies, colliders, &place, robot_index),
            None => self.spawn_joints(bodies, colliders, joints, &place, robot_index),
        }
    }

    /// The base pose of a robot at `(x, y)` heading `yaw`, its wheels
    /// `drop_m` above flat ground.
    fn placement(&self, x: f64, y: f64, yaw: f64, drop_m: f64) -> Pose {
        Pose::from_parts(
            Vector::new(x as Real, y as Real, (self.base_height_m + drop_m) as Real),
            Rotation::from_rotation_z(yaw as Real),
        )
    }

    /// [`Self::spawn`] with the wheels on motorised joints, the base at `place`.
    fn spawn_joints(
        &self,
        bodies: &mut RigidBodySet,
        colliders: &mut ColliderSet,
        joints: &mut ImpulseJointSet,
        place: &Pose,
        robot_index: usize,
    ) -> RobotHandles {
        let mut robot = self.template.clone();
        robot.append_transform(place);
        let handles = robot.insert_using_impulse_joints(bodies, colliders, joints);
        let all_colliders: Vec<ColliderHandle> = handles
            .links
            .iter()
            .flat_map(|l| l.colliders.iter().map(|c| c.handle))
            .collect();
        for &c in &all_colliders {
            if let Some(col) = colliders.get_mut(c) {
                self.tag_collider(col, robot_index);
            }
        }
        let wheel_joints: [ImpulseJointHandle; 4] =
            std::array::from_fn(|k| handles.joints[self.wheels[k].joint_index].joint);
        let wheel_bodies: [RigidBodyHandle; 4] =
            std::array::from_fn(|k| handles.links[self.wheels[k].link_index].body);
        for &h in &wheel_joints {
            if let Some(j) = joints.get_mut(h, false) {
                j.data
                    .set_motor_velocity(JointAxis::AngX, 0.0, self.params.motor_factor as Real)
                    .set_motor_max_force(JointAxis::AngX, self.params.motor_max_torque_nm as Real);
            }
        }
        RobotHandles {
            base: handles.links[self.base_index].body,
            wheels: WheelHandles::Joints {
                bodies: wheel_bodies,
                joints: wheel_joints,
            },
            bodies: handles.links.iter().map(|l| l.body).collect(),
            colliders: all_colliders,
        }
    }

    /// Mark a collider of robot `robot_index`: the index + 1 in `user_data`
    /// (contacts are attributed by it), and without robot collisions the
    /// collision groups that keep robots apart.
    fn tag_collider(&self, col: &mut Collider, robot_index: usize) {
        col.user_data = robot_index as u128 + 1;
        if !self.params.robot_collisions {
            // Robots are in group 2 and ignore group 2: they still touch the
            // ground and the obstacles.
            col.set_collision_groups(InteractionGroups::new(
                Group::GROUP_2,
                Group::ALL.difference(Group::GROUP_2),
                InteractionTestMode::And,
            ));
        }
    }

    /// The loader parameters this model was built with.
    pub fn params(&self) -> &RobotParams {
        &self.params
    }
}
