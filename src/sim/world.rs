//! The rapier world of a run: ground, fixed obstacles, and a fleet of robots
//! with wheel motors.
//!
//! Robots that cannot touch each other (`world.robot_collisions = false`)
//! are split into rapier worlds of [`ROBOTS_PER_WORLD`] robots each, every
//! one with its own ground and copy of the obstacles, and the worlds are
//! stepped in parallel (rayon, one world per task). The split depends only
//! on the fleet size, never on the number of threads, so results do not
//! depend on it. Robots that can collide share one world.

use crate::config::scenario::{FrictionModelConfig, ObstacleConfig, ObstacleShape, WorldConfig};
use crate::error::{Error, Result};
use crate::sim::drive::DiffDrive;
use crate::sim::observe::{ObstacleInfo, PlacedShape, Pose3, VisualShape};
use crate::sim::robot::contact::ContactWheels;
use crate::sim::robot::{
    pose3, up_z_of, wheel_angle, yaw_of, RobotHandles, RobotModel, WheelHandles,
};
use rapier3d::math::{Pose, Real, Rotation, Vector};
use rapier3d::prelude::*;
use std::collections::BTreeSet;
use std::path::Path;

/// A contact closer than this (m) counts as touching an obstacle.
pub const CONTACT_DISTANCE_M: f64 = 1e-3;

/// Robots per rapier world when robots cannot touch each other. Fixed, so
/// the split (and every result) is the same on any number of threads; large
/// enough that a world's fixed cost per step is small against its robots'.
pub const ROBOTS_PER_WORLD: usize = 32;

/// One rapier world: ground, obstacles and some of the robots.
struct Part {
    physics: PhysicsWorld,
    robots: Vec<RobotHandles>,
    obstacle_colliders: Vec<ColliderHandle>,
    /// The fleet index of its first robot.
    first_robot: usize,
    /// The robots' wheels under `wheel_model = "contact"` (empty otherwise).
    wheels: ContactWheels,
}

/// The physics world and everything in it.
pub struct SimWorld {
    /// The robot model every robot is an instance of.
    pub model: RobotModel,
    /// The (v, ω) → wheel-speed mapping.
    pub drive: DiffDrive,
    /// Obstacles as built.
    pub obstacles: Vec<ObstacleInfo>,
    /// The rapier worlds; robot i lives in `parts[i / robots_per_part]`.
    parts: Vec<Part>,
    robots_per_part: usize,
    robot_count: usize,
    config: WorldConfig,
    obstacle_specs: Vec<(ObstacleConfig, String)>,
    motor_factor: Real,
}

// The worlds are stepped on rayon's threads.
const _: () = {
    const fn assert_send<T: Send>() {}
    assert_send::<Part>();
};

impl SimWorld {
    /// An empty world with flat ground (the plane z = 0).
    pub fn new(cfg: &WorldConfig, model: RobotModel, drive: DiffDrive) -> Self {
        let motor_factor = model.params().motor_factor as Real;
        Self {
            model,
            drive,
            obstacles: Vec::new(),
            parts: Vec::new(),
            robots_per_part: if cfg.robot_collisions {
                usize::MAX
            } else {
                ROBOTS_PER_WORLD
            },
            robot_count: 0,
            config: cfg.clone(),
            obstacle_specs: Vec::new(),
            motor_factor,
        }
    }

    /// A new rapier world with the ground and every obstacle so far.
    fn new_part(&self) -> Result<Part> {
        let cfg = &self.config;
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(
            cfg.gravity_mps2[0] as Real,
            cfg.gravity_mps2[1] as Real,
            cfg.gravity_mps2[2] as Real,
        );
        let ip = &mut physics.integration_parameters;
        ip.dt = cfg.timestep_s as Real;
        ip.num_solver_iterations = cfg.substeps;
        ip.num_internal_pgs_iterations = cfg.solver_iterations;
        ip.friction_model = match cfg.friction_model {
            FrictionModelConfig::Simplified => FrictionModel::Simplified,
            FrictionModelConfig::Coulomb => FrictionModel::Coulomb,
        };
        // An infinite plane: its contacts with cylinder wheels are much cheaper
        // than a big cuboid's (`ground_half_extent_m` only sizes the drawing).
        let ground = ColliderBuilder::new(SharedShape::halfspace(Vector::Z))
            .friction(cfg.ground_friction as Real)
            .build();
        physics.colliders.insert(ground);
        let mut part = Part {
            physics,
            robots: Vec::new(),
            obstacle_colliders: Vec::new(),
            first_robot: self.robot_count,
            wheels: ContactWheels::new(self.model.wheel_radius_m),
        };
        for (o, field) in &self.obstacle_specs {
            let (collider, _) = obstacle_collider(o, Path::new(""), field)?;
            part.obstacle_colliders
                .push(part.physics.colliders.insert(collider));
        }
        Ok(part)
    }

    /// Add a fixed obstacle (before the robots); `path` is the scenario
    /// file (for messages).
    pub fn add_obstacle(
        &mut self,
        o: &ObstacleConfig,
        name: String,
        path: &Path,
        field: &str,
    ) -> Result<()> {
        let (_, placed) = obstacle_collider(o, path, field)?;
        self.obstacle_specs.push((o.clone(), field.to_string()));
        for part in &mut self.parts {
            let (collider, _) = obstacle_collider(o, path, field)?;
            part.obstacle_colliders
                .push(part.physics.colliders.insert(collider));
        }
        self.obstacles.push(ObstacleInfo { name, placed });
        Ok(())
    }
}

/// The collider of obstacle `o` and its drawing.
fn obstacle_collider(
    o: &ObstacleConfig,
    path: &Path,
    field: &str,
) -> Result<(Collider, PlacedShape)> {
    let p = o.position_m;
    let pose = Pose::from_parts(
        Vector::new(p[0] as Real, p[1] as Real, p[2] as Real),
        Rotation::from_rotation_z(o.yaw_rad as Real),
    );
    let (shape, collider_pose, visual) = match o.shape {
        ObstacleShape::Cuboid => {
            let h = o.half_extents_m.unwrap_or([0.5; 3]);
            (
                SharedShape::cuboid(h[0] as Real, h[1] as Real, h[2] as Real),
                pose,
                VisualShape::Cuboid { half_extents: h },
            )
        }
        ObstacleShape::Ball => {
            let r = o.radius_m.unwrap_or(0.5);
            (
                SharedShape::ball(r as Real),
                pose,
                VisualShape::Ball { radius: r },
            )
        }
        ObstacleShape::Cylinder => {
            let r = o.radius_m.unwrap_or(0.5);
            let hh = o.half_height_m.unwrap_or(0.5);
            // rapier's cylinder is along Y; turn it to the obstacle's Z.
            (
                SharedShape::cylinder(hh as Real, r as Real),
                pose * Pose::rotation(Vector::X * std::f32::consts::FRAC_PI_2),
                VisualShape::Cylinder {
                    radius: r,
                    half_height: hh,
                },
            )
        }
        ObstacleShape::Prism => {
            let mut pts = o.points_m.clone().unwrap_or_default();
            let hh = o.half_height_m.unwrap_or(0.5);
            if crate::geom::signed_area(&pts) < 0.0 {
                pts.reverse();
            }
            let verts: Vec<Vector> = pts
                .iter()
                .flat_map(|q| {
                    [
                        Vector::new(q[0] as Real, q[1] as Real, -hh as Real),
                        Vector::new(q[0] as Real, q[1] as Real, hh as Real),
                    ]
                })
                .collect();
            let shape = SharedShape::convex_hull(&verts).ok_or_else(|| {
                Error::invalid(
                    path,
                    format!("{field}.points_m"),
                    "a polygon with a non-degenerate convex hull",
                )
            })?;
            (
                shape,
                pose,
                VisualShape::ConvexPrism {
                    points: pts,
                    half_height: hh,
                },
            )
        }
    };
    let collider = ColliderBuilder::new(shape)
        .position(collider_pose)
        .friction(o.friction as Real)
        .build();
    Ok((
        collider,
        PlacedShape {
            shape: visual,
            pose: pose3(&pose),
        },
    ))
}

impl SimWorld {
    /// Add a robot on the ground at `(x, y)` heading `yaw`; returns its index.
    pub fn spawn_robot(&mut self, x: f64, y: f64, yaw: f64) -> Result<usize> {
        let i = self.robot_count;
        if i / self.robots_per_part.max(1) >= self.parts.len() {
            let part = self.new_part()?;
            self.parts.push(part);
        }
        let part = self.parts.last_mut().expect("a world for the robot");
        let p = &mut part.physics;
        let h = self.model.spawn(
            &mut p.bodies,
            &mut p.colliders,
            &mut p.impulse_joints,
            x,
            y,
            yaw,
            0.002,
            i,
        );
        if let WheelHandles::Contact(wheels) = &h.wheels {
            part.wheels.add_robot(wheels);
        }
        part.robots.push(h);
        self.robot_count += 1;
        Ok(i)
    }

    /// Number of robots.
    pub fn robot_count(&self) -> usize {
        self.robot_count
    }

    /// Number of rapier worlds the fleet is split into.
    pub fn world_count(&self) -> usize {
        self.parts.len()
    }

    /// Robot `i`'s world and its handles there.
    fn slot(&self, i: usize) -> (&Part, &RobotHandles) {
        let part = &self.parts[i / self.robots_per_part];
        (part, &part.robots[i % self.robots_per_part])
    }

    /// Set robot `i`'s wheel motors from a command that is already saturated;
    /// returns the wheel speeds (rad/s) in model wheel order.
    pub fn set_command(&mut self, i: usize, v: f64, omega: f64) -> [f64; 4] {
        let (right, left) = self.drive.wheel_speeds(v, omega);
        let speeds: [f64; 4] = std::array::from_fn(|k| {
            if self.model.wheels[k].left {
                left
            } else {
                right
            }
        });
        self.set_wheel_speeds(i, &speeds);
        speeds
    }

    /// Set robot `i`'s four wheel motor targets (rad/s, model wheel order).
    pub fn set_wheel_speeds(&mut self, i: usize, speeds: &[f64; 4]) {
        let per = self.robots_per_part;
        let part = &mut self.parts[i / per];
        match &part.robots[i % per].wheels {
            WheelHandles::Joints { joints: wheels, .. } => {
                let joints = &mut part.physics.impulse_joints;
                for (k, &h) in wheels.iter().enumerate() {
                    if let Some(j) = joints.get_mut(h, true) {
                        j.data.set_motor_velocity(
                            JointAxis::AngX,
                            speeds[k] as Real,
                            self.motor_factor,
                        );
                    }
                }
            }
            WheelHandles::Contact(_) => {
                part.wheels.set(i % per, speeds);
            }
        }
    }

    /// One physics step.
    pub fn step(&mut self) {
        self.advance(1, None);
    }

    /// `steps` physics steps of every world, in parallel. With
    /// `obstacle_contacts`, every step marks
    /// `touching[robot * obstacles + obstacle] = true` for every robot
    /// collider closer than [`CONTACT_DISTANCE_M`] to an obstacle (exact
    /// parry distance, for the pairs rapier's broad phase reports).
    pub fn advance(&mut self, steps: usize, obstacle_contacts: Option<&mut [bool]>) {
        use rayon::prelude::*;
        let n_obs = self.obstacles.len();
        let cells = self.robots_per_part.saturating_mul(n_obs.max(1));
        let mut slices: Vec<Option<&mut [bool]>> = match obstacle_contacts {
            Some(t) if n_obs > 0 => t.chunks_mut(cells).map(Some).collect(),
            _ => Vec::new(),
        };
        slices.resize_with(self.parts.len(), || None);
        let run = |(part, touching): (&mut Part, Option<&mut [bool]>)| {
            let mut touching = touching;
            for _ in 0..steps {
                if part.wheels.is_empty() {
                    part.physics.step();
                } else {
                    part.physics.step_with_events(&part.wheels, &());
                    let dt = part.physics.integration_parameters.dt as f64;
                    part.wheels.advance(dt);
                }
                if let Some(t) = touching.as_deref_mut() {
                    part.mark_obstacle_contacts(t);
                }
            }
        };
        if self.parts.len() == 1 {
            self.parts.iter_mut().zip(slices).for_each(run);
        } else {
            self.parts.par_iter_mut().zip(slices).for_each(run);
        }
    }

    /// Robot `i`'s base pose in the world.
    pub fn base_pose(&self, i: usize) -> &Pose {
        let (part, r) = self.slot(i);
        part.physics.bodies[r.base].position()
    }

    /// Robot `i`'s base pose as plain data.
    pub fn base_pose3(&self, i: usize) -> Pose3 {
        pose3(self.base_pose(i))
    }

    /// `(x, y, yaw, up_z)` of robot `i`'s base.
    pub fn planar(&self, i: usize) -> (f64, f64, f64, f64) {
        let p = self.base_pose(i);
        (
            p.translation.x as f64,
            p.translation.y as f64,
            yaw_of(&p.rotation),
            up_z_of(&p.rotation),
        )
    }

    /// Wheel angles of robot `i` about their axles (rad), model wheel order.
    pub fn wheel_angles(&self, i: usize) -> [f64; 4] {
        let (part, r) = self.slot(i);
        match &r.wheels {
            WheelHandles::Joints { bodies: wheels, .. } => {
                let b = &part.physics.bodies;
                let base = b[r.base].position().rotation;
                std::array::from_fn(|k| wheel_angle(&base, &b[wheels[k]].position().rotation))
            }
            WheelHandles::Contact(_) => part.wheels.angles(i % self.robots_per_part),
        }
    }

    /// Planar speed of robot `i`'s base (m/s) and its yaw rate (rad/s).
    pub fn base_velocity(&self, i: usize) -> (f64, f64) {
        let (part, r) = self.slot(i);
        let b = &part.physics.bodies[r.base];
        let v = b.linvel();
        ((v.x as f64).hypot(v.y as f64), b.angvel().z as f64)
    }

    /// The extent of robot `i`'s colliders in its base frame, seen from
    /// above: `[x_min, x_max, y_min, y_max]` (m).
    pub fn planar_extent(&self, i: usize) -> [f64; 4] {
        let base = self.base_pose(i);
        let (part, r) = self.slot(i);
        let cs = &part.physics.colliders;
        let mut e = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for &h in &r.colliders {
            let c = &cs[h];
            let aabb = c.shape().compute_aabb(&base.inv_mul(c.position()));
            e[0] = e[0].min(aabb.mins.x as f64);
            e[1] = e[1].max(aabb.maxs.x as f64);
            e[2] = e[2].min(aabb.mins.y as f64);
            e[3] = e[3].max(aabb.maxs.y as f64);
        }
        e
    }

    /// Robot `i`'s footprint: its [`Self::planar_extent`] as the rectangle
    /// the separation layer, the avoidance and the start checks use.
    pub fn footprint(&self, i: usize) -> crate::sim::separation::Footprint {
        crate::sim::separation::Footprint::of_extent(self.planar_extent(i))
    }

    /// The height range `[z_min, z_max]` (m, world frame) of robot `i`'s
    /// colliders.
    pub fn vertical_extent(&self, i: usize) -> [f64; 2] {
        let (part, r) = self.slot(i);
        let cs = &part.physics.colliders;
        let mut e = [f64::INFINITY, f64::NEG_INFINITY];
        for &h in &r.colliders {
            let c = &cs[h];
            let aabb = c.shape().compute_aabb(c.position());
            e[0] = e[0].min(aabb.mins.z as f64);
            e[1] = e[1].max(aabb.maxs.z as f64);
        }
        e
    }

    /// Number of obstacles.
    pub fn obstacle_count(&self) -> usize {
        self.obstacles.len()
    }
}

impl Part {
    /// The obstacle contacts of [`SimWorld::advance`] for this world's
    /// robots, with `touching` its robots' rows.
    fn mark_obstacle_contacts(&self, touching: &mut [bool]) {
        let n_obs = self.obstacle_colliders.len();
        let np = &self.physics.narrow_phase;
        let cs = &self.physics.colliders;
        for (k, &oh) in self.obstacle_colliders.iter().enumerate() {
            for pair in np.contact_pairs_with(oh) {
                let other = if pair.collider1 == oh {
                    pair.collider2
                } else {
                    pair.collider1
                };
                let Some(c) = cs.get(other) else { continue };
                if c.user_data == 0 {
                    continue;
                }
                let robot = (c.user_data - 1) as usize - self.first_robot;
                // The manifold's `dist` goes stale while rapier recycles a
                // pair's contacts, so measure the pair exactly (only pairs
                // whose bounding volumes overlap get here: few, and cheap).
                let idx = robot * n_obs + k;
                if !touching[idx] && parry_distance(c, &cs[oh]) <= CONTACT_DISTANCE_M {
                    touching[idx] = true;
                }
            }
        }
    }
}

impl SimWorld {
    /// Add `(a, b)` (a < b) to `touching` for every pair of robots whose
    /// colliders are closer than [`CONTACT_DISTANCE_M`] (exact parry
    /// distance, for the pairs rapier's broad phase reports).
    pub fn mark_robot_contacts(&self, touching: &mut BTreeSet<(usize, usize)>) {
        // Robots that can touch share one world.
        let Some(part) = self.parts.first().filter(|_| self.parts.len() == 1) else {
            return;
        };
        let cs = &part.physics.colliders;
        for pair in part.physics.narrow_phase.contact_pairs() {
            let (Some(c1), Some(c2)) = (cs.get(pair.collider1), cs.get(pair.collider2)) else {
                continue;
            };
            if c1.user_data == 0 || c2.user_data == 0 || c1.user_data == c2.user_data {
                continue;
            }
            let (a, b) = (
                c1.user_data.min(c2.user_data),
                c1.user_data.max(c2.user_data),
            );
            let pair = ((a - 1) as usize, (b - 1) as usize);
            if !touching.contains(&pair) && parry_distance(c1, c2) <= CONTACT_DISTANCE_M {
                touching.insert(pair);
            }
        }
    }

    /// Exact distance (m) between robot `i`'s colliders and obstacle `k`
    /// (negative when penetrating), by a parry query. For tests and checks,
    /// not the hot loop.
    pub fn obstacle_distance(&self, i: usize, k: usize) -> f64 {
        let (part, r) = self.slot(i);
        let cs = &part.physics.colliders;
        let o = &cs[part.obstacle_colliders[k]];
        r.colliders
            .iter()
            .map(|&h| {
                let c = &cs[h];
                parry_distance(c, o)
            })
            .fold(f64::INFINITY, f64::min)
    }
}

fn parry_distance(a: &Collider, b: &Collider) -> f64 {
    let d = rapier3d::parry::query::distance(a.position(), a.shape(), b.position(), b.shape())
        .map(|d| d.distance)
        .unwrap_or(Real::INFINITY) as f64;
    if d > 0.0 {
        return d;
    }
    match rapier3d::parry::query::contact(a.position(), a.shape(), b.position(), b.shape(), 0.0) {
        Ok(Some(c)) => c.dist as f64,
        _ => 0.0,
    }
}
