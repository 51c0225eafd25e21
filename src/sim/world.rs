//! The rapier world of a run: ground, fixed obstacles, and a fleet of robots
//! with wheel motors.

use crate::config::scenario::{FrictionModelConfig, ObstacleConfig, ObstacleShape, WorldConfig};
use crate::error::{Error, Result};
use crate::sim::drive::DiffDrive;
use crate::sim::observe::{ObstacleInfo, PlacedShape, Pose3, VisualShape};
use crate::sim::robot::{pose3, up_z_of, wheel_angle, yaw_of, RobotHandles, RobotModel};
use rapier3d::math::{Pose, Real, Rotation, Vector};
use rapier3d::prelude::*;
use std::path::Path;

/// A contact closer than this (m) counts as touching an obstacle.
pub const CONTACT_DISTANCE_M: f64 = 1e-3;

/// The physics world and everything in it.
pub struct SimWorld {
    /// rapier's bundle of sets and pipelines.
    pub physics: PhysicsWorld,
    /// The robot model every robot is an instance of.
    pub model: RobotModel,
    /// The (v, ω) → wheel-speed mapping.
    pub drive: DiffDrive,
    /// One entry per robot, fleet order.
    pub robots: Vec<RobotHandles>,
    /// Obstacles as built.
    pub obstacles: Vec<ObstacleInfo>,
    obstacle_colliders: Vec<ColliderHandle>,
    motor_factor: Real,
}

impl SimWorld {
    /// An empty world with flat ground (the plane z = 0).
    pub fn new(cfg: &WorldConfig, model: RobotModel, drive: DiffDrive) -> Self {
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
        let motor_factor = model.params().motor_factor as Real;
        Self {
            physics,
            model,
            drive,
            robots: Vec::new(),
            obstacles: Vec::new(),
            obstacle_colliders: Vec::new(),
            motor_factor,
        }
    }

    /// Add a fixed obstacle; `path` is the scenario file (for messages).
    pub fn add_obstacle(
        &mut self,
        o: &ObstacleConfig,
        name: String,
        path: &Path,
        field: &str,
    ) -> Result<()> {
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
        let h = self.physics.colliders.insert(collider);
        self.obstacle_colliders.push(h);
        self.obstacles.push(ObstacleInfo {
            name,
            placed: PlacedShape {
                shape: visual,
                pose: pose3(&pose),
            },
        });
        Ok(())
    }

    /// Add a robot on the ground at `(x, y)` heading `yaw`; returns its index.
    pub fn spawn_robot(&mut self, x: f64, y: f64, yaw: f64) -> usize {
        let i = self.robots.len();
        let p = &mut self.physics;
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
        self.robots.push(h);
        i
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
        let joints = &mut self.physics.impulse_joints;
        for (k, &h) in self.robots[i].wheel_joints.iter().enumerate() {
            if let Some(j) = joints.get_mut(h, true) {
                j.data
                    .set_motor_velocity(JointAxis::AngX, speeds[k] as Real, self.motor_factor);
            }
        }
    }

    /// One physics step.
    pub fn step(&mut self) {
        self.physics.step();
    }

    /// Robot `i`'s base pose in the world.
    pub fn base_pose(&self, i: usize) -> &Pose {
        self.physics.bodies[self.robots[i].base].position()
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
        let b = &self.physics.bodies;
        let base = b[self.robots[i].base].position().rotation;
        std::array::from_fn(|k| {
            wheel_angle(
                &base,
                &b[self.robots[i].wheel_bodies[k]].position().rotation,
            )
        })
    }

    /// Planar speed of robot `i`'s base (m/s) and its yaw rate (rad/s).
    pub fn base_velocity(&self, i: usize) -> (f64, f64) {
        let b = &self.physics.bodies[self.robots[i].base];
        let v = b.linvel();
        ((v.x as f64).hypot(v.y as f64), b.angvel().z as f64)
    }

    /// Number of obstacles.
    pub fn obstacle_count(&self) -> usize {
        self.obstacle_colliders.len()
    }

    /// Mark `touching[robot * obstacles + obstacle] = true` for every robot
    /// collider closer than [`CONTACT_DISTANCE_M`] to an obstacle (exact
    /// parry distance, for the pairs rapier's broad phase reports).
    pub fn mark_obstacle_contacts(&self, touching: &mut [bool]) {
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
                let robot = (c.user_data - 1) as usize;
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

    /// Exact distance (m) between robot `i`'s colliders and obstacle `k`
    /// (negative when penetrating), by a parry query. For tests and checks,
    /// not the hot loop.
    pub fn obstacle_distance(&self, i: usize, k: usize) -> f64 {
        let cs = &self.physics.colliders;
        let o = &cs[self.obstacle_colliders[k]];
        self.robots[i]
            .colliders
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
