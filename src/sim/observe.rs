//! What the closed-loop runner exposes to observers (the rerun recorder, the
//! report builder, tests): a static scene description once, then one frame per
//! control tick and discrete events. Plain data, no rapier types, so observers
//! do not depend on the physics engine.

use serde::Serialize;

/// A rigid transform in the world frame (Z-up), SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose3 {
    /// Translation (m).
    pub translation: [f64; 3],
    /// Unit quaternion, `[x, y, z, w]`.
    pub rotation_xyzw: [f64; 4],
}

impl Pose3 {
    /// The identity transform.
    pub const IDENTITY: Pose3 = Pose3 {
        translation: [0.0; 3],
        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
    };
}

/// A primitive shape for drawing (in its own frame; cylinders along local Z
/// unless stated).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum VisualShape {
    /// Axis-aligned box with half extents (m).
    Cuboid {
        /// Half extents along local x, y, z.
        half_extents: [f64; 3],
    },
    /// Sphere.
    Ball {
        /// Radius (m).
        radius: f64,
    },
    /// Cylinder along local Z.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Half of the length (m).
        half_height: f64,
    },
    /// A convex polygon in local x–y extruded along Z from -half_height to +half_height.
    ConvexPrism {
        /// Polygon vertices (m), counter-clockwise.
        points: Vec<[f64; 2]>,
        /// Half of the extrusion height (m).
        half_height: f64,
    },
}

/// One shape placed relative to its parent frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlacedShape {
    /// Shape in its own frame.
    pub shape: VisualShape,
    /// Pose of the shape relative to the parent (link or world).
    pub pose: Pose3,
}

/// A robot's drawable geometry, taken from its URDF once.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotGeometry {
    /// Chassis shapes relative to the base link.
    pub chassis: Vec<PlacedShape>,
    /// One entry per wheel, in the order of [`RobotFrame::wheel_angles`]:
    /// the wheel's shape relative to its own link, and the link's rest pose
    /// relative to the base (the joint origin). Wheels spin about local Y.
    pub wheels: Vec<(String, PlacedShape, Pose3)>,
}

/// An obstacle as built in the world.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObstacleInfo {
    /// Name from the scenario (or `obstacle_<i>`).
    pub name: String,
    /// Shape and world pose.
    pub placed: PlacedShape,
}

/// Everything static about a run, logged once.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneInfo {
    /// Scenario name (file stem unless the scenario names itself).
    pub name: String,
    /// Robot names, e.g. `husky_0`, in fleet order.
    pub robot_names: Vec<String>,
    /// Geometry shared by every robot of the fleet.
    pub robot_geometry: RobotGeometry,
    /// Obstacles.
    pub obstacles: Vec<ObstacleInfo>,
    /// Target mean (x, y) in m.
    pub target_xy: [f64; 2],
    /// Success radius around the target mean (m).
    pub success_radius: f64,
    /// Half-size of the ground plane to draw (m).
    pub ground_half_extent: f64,
    /// Control ticks per second.
    pub control_rate_hz: f64,
    /// Number of control ticks the run will take.
    pub ticks: u64,
    /// Whether the slide filter (`[safety]`) is on: recorders then plot, per
    /// tick, which robots it steered.
    pub slide_filter: bool,
    /// Whether the separation layer (`[separation]`) is on.
    pub separation: bool,
    /// Whether the obstacle avoidance (`[avoidance]`) is on.
    pub avoidance: bool,
}

/// One robot at one control tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RobotFrame {
    /// Base link pose in the world.
    pub base: Pose3,
    /// Wheel rotation angles (rad) about their axles, same order as the geometry.
    pub wheel_angles: [f64; 4],
    /// Commanded forward speed v (m/s), after saturation.
    pub cmd_v: f64,
    /// Commanded yaw rate ω (rad/s), after saturation.
    pub cmd_omega: f64,
    /// The policy's own forward speed (m/s, saturated), before the obstacle
    /// avoidance, the slide filter and the separation layer changed it.
    pub policy_cmd_v: f64,
    /// Commanded wheel speeds (rad/s), same order as the geometry.
    pub wheel_speeds: [f64; 4],
    /// Planar distance from the base to the target mean (m).
    pub distance_to_target: f64,
    /// Whether the obstacle avoidance (`[avoidance]`) changed this tick's
    /// command.
    pub avoided: bool,
    /// Whether the avoidance had the robot follow an obstacle's boundary.
    pub following: bool,
    /// Whether the robot waited for its turn at a doorway
    /// ([`crate::sim::doorways`]).
    pub waiting: bool,
    /// Whether the slide filter (`[safety]`) changed this tick's command.
    pub filtered: bool,
    /// Whether the separation layer (`[separation]`) changed it.
    pub separated: bool,
    /// Whether the robot touched another robot during this tick.
    pub touching_robot: bool,
    /// Reversals of the commanded speed so far: sign changes of `cmd_v`
    /// between commands beyond [`crate::sim::events::REVERSAL_DEAD_BAND_MPS`].
    pub speed_reversals: u32,
}

/// The ideal unicycle's state at one tick (kinematic mode).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct UnicycleState {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Heading θ (rad).
    pub theta: f64,
}

/// The whole fleet at one control tick. Time is the state *after* the tick's
/// physics steps, i.e. tick k is at `time_s = k / control_rate`, k ≥ 1.
#[derive(Debug, Clone, PartialEq)]
pub struct TickFrame<'a> {
    /// Tick index, starting at 1.
    pub tick: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Physical robots.
    pub robots: &'a [RobotFrame],
    /// Kinematic-mode unicycles from the same initial states (empty if disabled).
    pub kinematic: &'a [UnicycleState],
    /// The offset (m) the re-centring servo shows the policy the robots'
    /// positions shifted by (`None`: no servo in this run; from tick 0 on
    /// where there is one).
    pub recentre_offset_m: Option<[f64; 2]>,
    /// The fleet's slots (m) where it is packed into them
    /// (`policy.after_horizon = "pack"`); given with the first frame, for
    /// the scene.
    pub slots: Option<&'a [[f64; 2]]>,
}

/// Something that happened to one robot.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum RunEvent {
    /// The robot came within the success radius (for the first time, or
    /// again after [`RunEvent::LeftSuccessRadius`]).
    EnteredSuccessRadius {
        /// Index in the fleet.
        robot: usize,
        /// Simulated time (s).
        time_s: f64,
    },
    /// The robot left the success radius it had entered.
    LeftSuccessRadius {
        /// Index in the fleet.
        robot: usize,
        /// Simulated time (s).
        time_s: f64,
    },
    /// The robot is held: it has stayed within
    /// [`crate::sim::events::STUCK_RADIUS_M`] of one spot for
    /// [`crate::sim::events::STUCK_AFTER_S`] outside the success radius,
    /// while the slide filter or the obstacle avoidance changed at least
    /// half of its commands.
    Stuck {
        /// Index in the fleet.
        robot: usize,
        /// Simulated time (s) at which it had been held that long.
        time_s: f64,
    },
    /// A stuck robot got more than [`crate::sim::events::STUCK_RADIUS_M`]
    /// away from where it was held (or reached the success radius).
    Unstuck {
        /// Index in the fleet.
        robot: usize,
        /// Simulated time (s).
        time_s: f64,
    },
    /// The robot started touching an obstacle.
    ObstacleContact {
        /// Index in the fleet.
        robot: usize,
        /// Obstacle name.
        obstacle: String,
        /// Simulated time (s).
        time_s: f64,
    },
    /// Two robots started touching (`robot` < `other`).
    RobotContact {
        /// Index in the fleet.
        robot: usize,
        /// The other robot's index.
        other: usize,
        /// Simulated time (s).
        time_s: f64,
    },
    /// The slide filter changed the robot's command for the first time: it
    /// met an obstacle's grown footprint and was turned along it.
    SlideFilterEngaged {
        /// Index in the fleet.
        robot: usize,
        /// Simulated time (s).
        time_s: f64,
    },
    /// The centre of the robot's kinematic-mode unicycle was inside an
    /// obstacle's footprint at a tick's end, for the first time. The ideal
    /// model has no contacts and drives on through, where the physical robot
    /// is stopped (already when its chassis touches, earlier than this), so
    /// its final distance (and the transfer gap) flatters the model.
    KinematicInsideObstacle {
        /// Index in the fleet.
        robot: usize,
        /// Obstacle name.
        obstacle: String,
        /// Simulated time (s).
        time_s: f64,
    },
    /// The obstacle avoidance began to take the robot along an obstacle's
    /// boundary, the target being behind it (see [`crate::sim::avoidance`]).
    BoundaryFollowStarted {
        /// Index in the fleet.
        robot: usize,
        /// Simulated time (s).
        time_s: f64,
    },
    /// The robot left the boundary, nearer the target, with the target on
    /// the free side (or the boundary out of range).
    BoundaryFollowEnded {
        /// Index in the fleet.
        robot: usize,
        /// Simulated time (s).
        time_s: f64,
    },
    /// The avoidance had delayed the robot and left it behind the policy's
    /// schedule: its clock was set back to where the schedule has robots as
    /// far out ([`crate::sim::reentry`]).
    ScheduleReentered {
        /// Index in the fleet.
        robot: usize,
        /// Simulated time (s).
        time_s: f64,
        /// Its distance from the target's mean (m).
        distance_m: f64,
        /// Its clock set back to this (run seconds).
        clock_s: f64,
    },
    /// The robot's up axis tilted past the tip-over threshold.
    TippedOver {
        /// Index in the fleet.
        robot: usize,
        /// Simulated time (s).
        time_s: f64,
    },
}

/// Receives a run as it happens. Every method has a no-op default.
pub trait RunObserver {
    /// Called once before the first tick, with the initial frame (tick 0).
    fn on_start(&mut self, _scene: &SceneInfo, _initial: &TickFrame<'_>) -> crate::Result<()> {
        Ok(())
    }
    /// Called after every control tick.
    fn on_tick(&mut self, _frame: &TickFrame<'_>) -> crate::Result<()> {
        Ok(())
    }
    /// Called when an event happens (after the tick's `on_tick`).
    fn on_event(&mut self, _event: &RunEvent, _scene: &SceneInfo) -> crate::Result<()> {
        Ok(())
    }
    /// Called once at the end (also after an interrupt); flush here.
    fn on_finish(&mut self) -> crate::Result<()> {
        Ok(())
    }
}

/// An observer that ignores everything.
pub struct NullObserver;
impl RunObserver for NullObserver {}
