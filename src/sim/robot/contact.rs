//! The contact wheel model (`robot.wheel_model = "contact"`): each robot is
//! one rigid body carrying every collider of the URDF template (chassis and
//! wheels at their rest poses) and the template's combined mass properties.
//! A wheel drives through its ground contacts: [`ContactWheels`] sets their
//! tangent velocity (rapier's conveyor belt) to the wheel's surface speed
//! along the robot's forward axis, so friction pushes the robot as a wheel
//! rolling at the commanded rate would, and scrubs it sideways in a turn as
//! the four motorised wheels do. No joints are solved, which is where the
//! joint model spends most of its step (docs/fleets.md). The wheels have
//! no motor torque limit here: the drive force is limited by friction only.

use super::{RobotHandles, RobotModel, WheelHandles};
use rapier3d::math::{Pose, Real, Vector};
use rapier3d::prelude::*;

/// One collider of the template, in the base frame.
#[derive(Clone)]
struct TemplateCollider {
    shape: SharedShape,
    pose: Pose,
    friction: Real,
    /// The wheel (model order) it belongs to, if any.
    wheel: Option<usize>,
}

/// The one-body robot: colliders and mass properties in the base frame.
#[derive(Clone)]
pub struct ContactTemplate {
    colliders: Vec<TemplateCollider>,
    mass: MassProperties,
}

impl ContactTemplate {
    /// Combine the joint template of `model`: every link's URDF mass
    /// properties moved into the base frame and summed, every collider at
    /// its rest pose relative to the base.
    pub(super) fn of(model: &RobotModel) -> Self {
        let mut world = PhysicsWorld::new();
        let h = model.spawn_joints(
            &mut world.bodies,
            &mut world.colliders,
            &mut world.impulse_joints,
            &model.placement(0.0, 0.0, 0.0, 0.0),
            0,
        );
        let base_pose = *world.bodies[h.base].position();
        let wheel_bodies = match &h.wheels {
            WheelHandles::Joints { bodies, .. } => *bodies,
            WheelHandles::Contact(_) => unreachable!("spawn_joints builds joints"),
        };
        let mut mass = MassProperties::default();
        for &b in &h.bodies {
            let body = &mut world.bodies[b];
            body.recompute_mass_properties_from_colliders(&world.colliders);
            let rel = base_pose.inv_mul(body.position());
            mass += body.mass_properties().local_mprops.transform_by(&rel);
        }
        let colliders = h
            .colliders
            .iter()
            .map(|&c| {
                let col = &world.colliders[c];
                let parent = col.parent().expect("a robot collider is on a link");
                TemplateCollider {
                    shape: col.shared_shape().clone(),
                    pose: base_pose.inv_mul(col.position()),
                    friction: col.friction(),
                    wheel: wheel_bodies.iter().position(|&w| w == parent),
                }
            })
            .collect();
        Self { colliders, mass }
    }

    /// The combined mass (kg).
    pub fn mass_kg(&self) -> f64 {
        self.mass.mass() as f64
    }
}

impl RobotModel {
    /// Insert one robot of the contact model, its base at `place` (see
    /// [`RobotModel::spawn`]).
    pub(super) fn spawn_contact(
        &self,
        template: &ContactTemplate,
        bodies: &mut RigidBodySet,
        colliders: &mut ColliderSet,
        place: &Pose,
        robot_index: usize,
    ) -> RobotHandles {
        let params = self.params();
        let base = bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(*place)
                .linear_damping(params.linear_damping as Real)
                .angular_damping(params.angular_damping as Real)
                .can_sleep(false)
                .additional_mass_properties(template.mass),
        );
        let mut wheels: [Vec<ColliderHandle>; 4] = Default::default();
        let mut all = Vec::with_capacity(template.colliders.len());
        for t in &template.colliders {
            let mut builder = ColliderBuilder::new(t.shape.clone())
                .position(t.pose)
                .density(0.0)
                .friction(t.friction);
            if t.wheel.is_some() {
                builder = builder.active_hooks(ActiveHooks::MODIFY_SOLVER_CONTACTS);
            }
            let h = colliders.insert_with_parent(builder, base, bodies);
            if let Some(col) = colliders.get_mut(h) {
                self.tag_collider(col, robot_index);
            }
            if let Some(k) = t.wheel {
                wheels[k].push(h);
            }
            all.push(h);
        }
        RobotHandles {
            base,
            wheels: WheelHandles::Contact(wheels),
            bodies: vec![base],
            colliders: all,
        }
    }
}

/// The contact wheels of one rapier world: which collider is which wheel,
/// their commanded rates, and the angle each has turned (for drawing).
/// Wheel slot = robot's index in the world × 4 + wheel (model order).
#[derive(Debug)]
pub struct ContactWheels {
    /// The wheels' rolling radius (m).
    radius_m: f64,
    /// Per collider arena index (the world's colliders are never removed,
    /// so the index alone names one): its wheel slot + 1, or 0 for a
    /// collider that is no wheel. Looked up for every contact pair of every
    /// step, so an array, not a hash map.
    slot_of_collider: Vec<u32>,
    /// Commanded rate per slot (rad/s).
    rate_rps: Vec<f64>,
    /// Angle turned per slot (rad).
    angle_rad: Vec<f64>,
}

impl ContactWheels {
    /// No wheels yet; they roll on radius `radius_m`.
    pub fn new(radius_m: f64) -> Self {
        Self {
            radius_m,
            slot_of_collider: Vec::new(),
            rate_rps: Vec::new(),
            angle_rad: Vec::new(),
        }
    }

    /// Register the next robot's wheels (`WheelHandles::Contact`).
    pub fn add_robot(&mut self, wheels: &[Vec<ColliderHandle>; 4]) {
        let first = self.rate_rps.len();
        for (k, colliders) in wheels.iter().enumerate() {
            for &c in colliders {
                let index = c.into_raw_parts().0 as usize;
                if self.slot_of_collider.len() <= index {
                    self.slot_of_collider.resize(index + 1, 0);
                }
                self.slot_of_collider[index] = (first + k + 1) as u32;
            }
        }
        self.rate_rps.extend([0.0; 4]);
        self.angle_rad.extend([0.0; 4]);
    }

    /// Set robot `robot`'s (index in this world) wheel rates (rad/s).
    pub fn set(&mut self, robot: usize, rates: &[f64; 4]) {
        self.rate_rps[robot * 4..robot * 4 + 4].copy_from_slice(rates);
    }

    /// The angles robot `robot`'s wheels have turned (rad in (−π, π], model
    /// order), as the joint model's are read.
    pub fn angles(&self, robot: usize) -> [f64; 4] {
        std::array::from_fn(|k| crate::geom::wrap_angle(self.angle_rad[robot * 4 + k]))
    }

    /// After a step of `dt_s`: every wheel has turned at its rate.
    pub fn advance(&mut self, dt_s: f64) {
        for (a, &w) in self.angle_rad.iter_mut().zip(&self.rate_rps) {
            *a += w * dt_s;
        }
    }

    /// Whether there are contact wheels at all.
    pub fn is_empty(&self) -> bool {
        self.rate_rps.is_empty()
    }

    /// The wheel slot of collider `c`, if it is a wheel.
    fn slot(&self, c: ColliderHandle) -> Option<usize> {
        let index = c.into_raw_parts().0 as usize;
        match self.slot_of_collider.get(index) {
            Some(&s) if s > 0 => Some(s as usize - 1),
            _ => None,
        }
    }
}

impl PhysicsHooks for ContactWheels {
    fn modify_solver_contacts(&self, ctx: &mut ContactModificationContext) {
        // The solver drives the velocity of collider 2's surface relative to
        // collider 1's towards the tangent velocity: a wheel that pushes its
        // robot forward at s m/s moves the ground backwards under it.
        let (wheel, sign) = match (self.slot(ctx.collider1), self.slot(ctx.collider2)) {
            (Some(slot), _) => ((ctx.collider1, slot), -1.0),
            (None, Some(slot)) => ((ctx.collider2, slot), 1.0),
            (None, None) => return,
        };
        let Some(body) = ctx.colliders[wheel.0].parent() else {
            return;
        };
        let forward = ctx.bodies[body].position().rotation * Vector::X;
        let speed = sign * (self.rate_rps[wheel.1] * self.radius_m) as Real;
        let Some(m) = ctx.rigid_mut() else {
            return;
        };
        let n = *m.normal;
        let along = (forward - n * forward.dot(n)).normalize_or_zero();
        for c in m.solver_contacts.iter_mut() {
            c.tangent_velocity = along * speed;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::scenario::WheelModel;
    use crate::sim::robot::RobotParams;
    use std::path::Path;

    /// The one body carries the URDF's mass, its centre of mass inside the
    /// chassis, and every collider of the joint template, the wheels' among
    /// them.
    #[test]
    fn the_one_body_carries_the_urdf_masses_and_colliders() {
        let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/husky/husky.urdf");
        let params = RobotParams {
            wheel_model: WheelModel::Contact,
            ..RobotParams::default()
        };
        let model = RobotModel::load(&urdf, &params).unwrap();
        let t = model.contact.as_ref().expect("a contact template");
        let rel = (t.mass_kg() - model.total_mass_kg).abs() / model.total_mass_kg;
        assert!(
            rel < 1e-5,
            "mass {} kg, URDF {} kg",
            t.mass_kg(),
            model.total_mass_kg
        );
        let com = t.mass.local_com;
        assert!(
            com.x.abs() < 0.2 && com.y.abs() < 0.05,
            "centre of mass {com:?}"
        );
        let inertia = t.mass.principal_inertia();
        assert!(inertia.min_element() > 0.0, "inertia {inertia:?}");
        let wheels: Vec<usize> = t.colliders.iter().filter_map(|c| c.wheel).collect();
        for k in 0..4 {
            assert_eq!(wheels.iter().filter(|&&w| w == k).count(), 1, "wheel {k}");
        }
        assert!(t.colliders.len() > 4, "the chassis colliders too");
    }
}
