//! The scenario file (TOML) of `husky-sim run`: world, robot, fleet, policy,
//! target, obstacles, the safety filter, timing and outputs.
//!
//! Parsing is strict (`deny_unknown_fields` everywhere) and every value is
//! range-checked by [`ScenarioFile::validate`], so each bad value gives one
//! [`Error::Invalid`] naming the file, the dotted field and what is expected.
//!
//! **Paths.** `robot.urdf` and `policy.file` are resolved relative to the
//! directory that holds the scenario file (so `scenarios/four_husky.toml`
//! names `../assets/husky/husky.urdf`); absolute paths are used as they are.
//! `output.dir` is relative to the current working directory (default
//! `out/<name>`), like every other output path of the CLI.
//!
//! A minimal scenario:
//!
//! ```toml
//! duration_s = 80.0
//! control_rate_hz = 20.0
//! seed = 1
//!
//! [robot]
//! urdf = "../assets/husky/husky.urdf"
//!
//! [fleet]
//! count = 4
//! uniform = { x_m = [-20.0, 20.0], y_m = [-20.0, 20.0], yaw_rad = [-3.14159, 3.14159] }
//!
//! [target]
//! mean_m = [0.0, 0.0]
//! covariance_m2 = [[0.2, 0.0], [0.0, 0.2]]
//! success_radius_m = 1.0
//! ```

mod avoidance;
mod policy;
mod robot;
mod validate;

pub use avoidance::AvoidanceConfig;
pub use policy::{AfterHorizon, PolicyConfig};
pub use robot::{
    RobotConfig, WheelModel, CONTACT_EFFECTIVE_TRACK_FACTOR, JOINTS_EFFECTIVE_TRACK_FACTOR,
};
pub use validate::validate_obstacle;

use crate::config::{load_toml, Validator};
use crate::error::{Error, Result};
use crate::geom::obstacles::ObstacleSpec;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Most physics substeps per timestep.
pub const MAX_SUBSTEPS: usize = 64;
/// Most solver iterations per substep.
pub const MAX_SOLVER_ITERATIONS: usize = 1000;
/// Largest `robot.mass_scale` (beyond it the masses stop being a robot's).
pub const MAX_MASS_SCALE: f64 = 1000.0;
/// Largest gravity (m/s², about 100 g): the physics runs in f32, and a
/// beyond-f32 gravity froze the robots without an error.
pub const MAX_GRAVITY_MPS2: f64 = 1000.0;
/// Largest `robot.effective_track_factor`: skid-steer factors are 1 to 3
/// (the Husky's 2.07 and 1.75); far beyond them the wheel speeds of a turn
/// overflow f32 and the robot stands still.
pub const MAX_TRACK_FACTOR: f64 = 10.0;
/// Largest |coordinate| or size of anything placed in the world (m): the
/// physics runs in f32, whose resolution at 1e5 m is 8 mm, about what a
/// wheel's contact with the ground still tolerates; beyond it runs went on
/// without an error and meant nothing (a fleet 1e30 m out "ran").
pub const MAX_WORLD_M: f64 = 1e5;
/// Largest `robot.max_speed_mps` (m/s) and `robot.max_yaw_rate_rps` (rad/s):
/// the Husky's are 1 and 2; at 100 m/s a robot crosses its own length in
/// a few physics steps of 1/240 s, past what the contacts resolve.
pub const MAX_SPEED_MPS: f64 = 100.0;
/// See [`MAX_SPEED_MPS`].
pub const MAX_YAW_RATE_RPS: f64 = 100.0;
/// Most robots of a fleet (`fleet.count`). What a run costs beyond the
/// physics grows with the square of the fleet (the start draw's spacing
/// check, the report's distribution match over all pairs of final
/// positions): 4096 runs in seconds, four times the largest fleet
/// `husky-sim bench physics` measures (1024) and 64 times the largest
/// shipped scenario, where 100 000 effectively hung.
pub const MAX_FLEET: usize = 4096;
/// Most physics steps per control tick (`1 / control_rate_hz /
/// world.timestep_s`; the shipped scenarios take 12). A run checks for
/// Ctrl-C between ticks, so one tick must end in reasonable time; 1000 still
/// allows a 1/20000 s timestep at 20 Hz, or a 0.24 Hz control rate at 1/240 s.
pub const MAX_STEPS_PER_TICK: usize = 1000;
/// Most physics steps of a whole run (`duration_s / world.timestep_s`): about
/// 11.6 simulated hours at the default 1/240 s (the shipped scenarios take at
/// most 26 400), beyond which a run is a hang, not an experiment.
pub const MAX_PHYSICS_STEPS: u64 = 10_000_000;

/// The whole scenario file.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Scenario name (default: the file stem). Names the output directory and
    /// the recording.
    #[serde(default)]
    pub name: Option<String>,
    /// Simulated duration (s), at least one control period; a run lasts
    /// the nearest whole number of periods (1.07 s at 20 Hz: 1.05 s).
    pub duration_s: f64,
    /// Control ticks per second, Hz (default: 20). The control period must
    /// be a whole number of physics timesteps.
    #[serde(default = "default_control_rate")]
    pub control_rate_hz: f64,
    /// Seed of every random draw of the run (initial poses, reference
    /// samples of the target; default: 0). `--seed` overrides it.
    #[serde(default)]
    pub seed: u64,
    /// Physics world.
    #[serde(default)]
    pub world: WorldConfig,
    /// The robot model and its drive (default: the shipped Husky).
    #[serde(default)]
    pub robot: RobotConfig,
    /// How many robots and where they start.
    pub fleet: FleetConfig,
    /// The feedback policy and its coordinate/time mapping.
    #[serde(default)]
    pub policy: PolicyConfig,
    /// Where the robots should end.
    pub target: TargetConfig,
    /// Fixed obstacles (rapier colliders).
    #[serde(default)]
    pub obstacles: Vec<ObstacleConfig>,
    /// A safety layer between the policy and the motors (off by default).
    #[serde(default)]
    pub safety: SafetyConfig,
    /// Robots yield to each other (on by default when robots collide).
    #[serde(default)]
    pub separation: SeparationConfig,
    /// Robots steer around obstacles (on by default when there are any).
    #[serde(default)]
    pub avoidance: AvoidanceConfig,
    /// Output paths.
    #[serde(default)]
    pub output: OutputConfig,
}

fn default_control_rate() -> f64 {
    20.0
}

fn one() -> f64 {
    1.0
}

/// rapier's friction model.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum FrictionModelConfig {
    /// rapier's default: one Coulomb constraint per 4 contacts plus a twist
    /// constraint (faster, less accurate).
    #[default]
    Simplified,
    /// One Coulomb friction constraint per contact point.
    Coulomb,
}

/// `[world]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Gravity, m/s², world frame Z-up (default: `[0, 0, -9.81]`).
    pub gravity_mps2: [f64; 3],
    /// Physics timestep, s, one rapier step (default: 1/240; at most 0.05 s,
    /// at least 1 / [`MAX_STEPS_PER_TICK`] of the control period).
    pub timestep_s: f64,
    /// rapier solver substeps per timestep (`num_solver_iterations`; rapier's
    /// TGS-soft solver integrates positions once per substep). Default 2: the
    /// drive, turn and obstacle tests hold at 2 and 4; 4 costs ~1.5x more.
    pub substeps: usize,
    /// Projected Gauss–Seidel iterations per substep
    /// (`num_internal_pgs_iterations`; default: 1).
    pub solver_iterations: usize,
    /// Friction coefficient of the ground (default: 1.0). rapier combines
    /// it with the robot's by the average.
    pub ground_friction: f64,
    /// rapier's friction model: `simplified` (the default) or `coulomb`.
    pub friction_model: FrictionModelConfig,
    /// Half-size of the square ground plane, m (default: 100).
    pub ground_half_extent_m: f64,
    /// Whether robots collide with each other (default: true). The paper's experiment drives
    /// each robot individually to p_target; several Huskies (1 m long) cannot
    /// all sit inside N(0, 0.2 I) at once, so the transfer experiment turns
    /// robot–robot contact off (ground and obstacles always collide).
    pub robot_collisions: bool,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            gravity_mps2: [0.0, 0.0, -9.81],
            timestep_s: 1.0 / 240.0,
            substeps: 2,
            solver_iterations: 1,
            ground_friction: 1.0,
            friction_model: FrictionModelConfig::Simplified,
            ground_half_extent_m: 100.0,
            robot_collisions: true,
        }
    }
}

/// `[fleet]`: `count` robots, either drawn uniformly (`uniform`) or listed
/// (`poses`), exactly one of the two.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FleetConfig {
    /// Number of robots (1 ..= [`MAX_FLEET`]).
    pub count: usize,
    /// Uniform initial poses in a box.
    #[serde(default)]
    pub uniform: Option<UniformBox>,
    /// Listed initial poses `[x m, y m, yaw rad]`, one per robot.
    #[serde(default)]
    pub poses: Option<Vec<[f64; 3]>>,
    /// Minimum distance between two robots' initial positions, m (default:
    /// 1.5), enforced by re-drawing (uniform) or checked (listed).
    #[serde(default = "default_separation")]
    pub min_separation_m: f64,
}

fn default_separation() -> f64 {
    1.5
}

impl FleetConfig {
    /// The box `([x_low, y_low], [x_high, y_high])` (m) the fleet starts
    /// in: the uniform ranges, or the listed positions' bounding box.
    pub fn start_box(&self) -> ([f64; 2], [f64; 2]) {
        match (&self.uniform, &self.poses) {
            (Some(b), _) => ([b.x_m[0], b.y_m[0]], [b.x_m[1], b.y_m[1]]),
            (None, poses) => {
                let mut lo = [f64::INFINITY; 2];
                let mut hi = [f64::NEG_INFINITY; 2];
                for q in poses.iter().flatten() {
                    for d in 0..2 {
                        lo[d] = lo[d].min(q[d]);
                        hi[d] = hi[d].max(q[d]);
                    }
                }
                (lo, hi)
            }
        }
    }
}

/// A box of initial poses.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct UniformBox {
    /// x range `[low, high]` (m).
    pub x_m: [f64; 2],
    /// y range `[low, high]` (m).
    pub y_m: [f64; 2],
    /// Heading range `[low, high]`, rad (default: `[-π, π]`).
    #[serde(default = "full_turn")]
    pub yaw_rad: [f64; 2],
}

fn full_turn() -> [f64; 2] {
    [-std::f64::consts::PI, std::f64::consts::PI]
}

/// `[target]`: a Gaussian in the plane and the radius that counts as success.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TargetConfig {
    /// Mean (x, y) in m.
    pub mean_m: [f64; 2],
    /// Covariance (m²), symmetric positive definite.
    pub covariance_m2: [[f64; 2]; 2],
    /// A robot has succeeded when it ends within this distance of the mean (m).
    pub success_radius_m: f64,
}

/// Shape of an obstacle.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ObstacleShape {
    /// Box: `half_extents_m`.
    Cuboid,
    /// Sphere: `radius_m`.
    Ball,
    /// Cylinder along the obstacle's local Z: `radius_m`, `half_height_m`.
    Cylinder,
    /// Convex polygon in local x–y extruded along Z: `points_m`, `half_height_m`.
    Prism,
}

/// `[[obstacles]]`: a fixed collider.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    /// Name (default `obstacle_<i>`).
    #[serde(default)]
    pub name: Option<String>,
    /// Which shape; decides which size fields are required.
    pub shape: ObstacleShape,
    /// Cuboid half extents (m).
    #[serde(default)]
    pub half_extents_m: Option<[f64; 3]>,
    /// Ball / cylinder radius (m).
    #[serde(default)]
    pub radius_m: Option<f64>,
    /// Cylinder / prism half height (m).
    #[serde(default)]
    pub half_height_m: Option<f64>,
    /// Prism polygon vertices in local x–y (m), convex, either orientation.
    #[serde(default)]
    pub points_m: Option<Vec<[f64; 2]>>,
    /// Position of the shape's centre in the world (m).
    pub position_m: [f64; 3],
    /// Rotation about the world Z axis, rad (default: 0).
    #[serde(default)]
    pub yaw_rad: f64,
    /// Friction coefficient (default: 1.0).
    #[serde(default = "one")]
    pub friction: f64,
}

impl ObstacleConfig {
    /// The ground footprint of a scenario obstacle grown by `margin` (m) on
    /// every side; see [`ObstacleSpec::grown`].
    pub fn grown_footprint(&self, margin: f64) -> ObstacleSpec {
        self.footprint().grown(margin)
    }

    /// The height range `[bottom, top]` (m) of the obstacle (its yaw turns
    /// it about z only).
    pub fn vertical_range(&self) -> [f64; 2] {
        let half = match self.shape {
            ObstacleShape::Ball => self.radius_m,
            ObstacleShape::Cuboid => self.half_extents_m.map(|h| h[2]),
            ObstacleShape::Cylinder | ObstacleShape::Prism => self.half_height_m,
        }
        .unwrap_or(0.0);
        let z = self.position_m[2];
        [z - half, z + half]
    }

    /// The exact ground footprint of a scenario obstacle (a ball counts with
    /// its full radius).
    pub fn footprint(&self) -> ObstacleSpec {
        let o = self;
        let center = [o.position_m[0], o.position_m[1]];
        match o.shape {
            ObstacleShape::Ball | ObstacleShape::Cylinder => ObstacleSpec::Ball {
                center,
                radius: o.radius_m.unwrap_or(0.0),
            },
            ObstacleShape::Cuboid => {
                let h = o.half_extents_m.unwrap_or([0.0; 3]);
                ObstacleSpec::Cuboid {
                    center,
                    half_extents: [h[0], h[1]],
                    yaw: o.yaw_rad,
                }
            }
            ObstacleShape::Prism => {
                let (c, s) = (o.yaw_rad.cos(), o.yaw_rad.sin());
                let points = o
                    .points_m
                    .as_deref()
                    .unwrap_or(&[])
                    .iter()
                    .map(|p| {
                        [
                            center[0] + c * p[0] - s * p[1],
                            center[1] + s * p[0] + c * p[1],
                        ]
                    })
                    .collect();
                ObstacleSpec::ConvexPolygon {
                    points: crate::geom::convex_hull(points),
                }
            }
        }
    }
}

/// `[safety]`: the slide filter (see [`crate::sim::safety`]), which gives
/// the robots the obstacle contact the policy was trained with.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Whether the filter is on (default false: the policy's commands go to
    /// the motors unchanged).
    pub slide_filter: bool,
    /// The footprints the robots keep out of: every obstacle's grown by this
    /// much, m (default: 0.9). Use the policy's training inflation
    /// (`obstacles_from.inflate_m`).
    pub inflate_m: f64,
    /// How far ahead the filter looks, s at the commanded velocity
    /// (default: 0.5).
    pub lookahead_s: f64,
    /// Time constant of the turn onto the boundary's tangent, s (default: 0.25).
    pub turn_time_s: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            slide_filter: false,
            inflate_m: 0.9,
            lookahead_s: 0.5,
            turn_time_s: 0.25,
        }
    }
}

/// `[separation]`: the robot–robot safety layer (see
/// [`crate::sim::separation`]), which keeps robots that can collide apart
/// by changing a command only where two robots are about to meet.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SeparationConfig {
    /// Whether the layer is on (default: on exactly when
    /// `world.robot_collisions` is; robots that cannot touch need no layer).
    pub enabled: Option<bool>,
    /// The gap kept between two robots' footprints, m (default: 0.1). Each
    /// footprint is the rectangle of the URDF's collision shapes seen from
    /// above.
    pub margin_m: f64,
    /// The barrier's rate γ, 1/s (default: 5): two robots may close their gap
    /// h at most at γ·h, so they slow down smoothly as they meet (2 left
    /// fleet16's pack looser: median 2.11 m against 1.98 m on held-out
    /// seeds, docs/fleets.md).
    pub rate_hz: f64,
    /// Whether robots take a doorway (a gap between obstacles too narrow
    /// for two to turn in side by side) one way at a time, nearest first
    /// (default: true; see [`crate::sim::doorways`]).
    pub queue_at_doorways: bool,
}

impl Default for SeparationConfig {
    fn default() -> Self {
        Self {
            enabled: None,
            margin_m: 0.1,
            rate_hz: 5.0,
            queue_at_doorways: true,
        }
    }
}

impl SeparationConfig {
    /// Whether the layer acts in a world with `robot_collisions`.
    pub fn active(&self, robot_collisions: bool) -> bool {
        self.enabled.unwrap_or(robot_collisions)
    }
}

/// `[output]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// Output directory, relative to the working directory (default `out/<name>`).
    pub dir: Option<PathBuf>,
    /// Report file name inside the output directory (default `report.json`).
    pub report: Option<String>,
}

/// A parsed and validated scenario with its paths resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The scenario file it came from.
    pub path: PathBuf,
    /// Scenario name.
    pub name: String,
    /// The file's contents (validated).
    pub file: ScenarioFile,
    /// `robot.urdf` resolved against the scenario directory.
    pub urdf_path: PathBuf,
    /// `policy.file` resolved against the scenario directory.
    pub policy_path: PathBuf,
    /// Output directory.
    pub out_dir: PathBuf,
    /// Report path inside the output directory.
    pub report_path: PathBuf,
    /// Physics steps per control tick.
    pub steps_per_tick: usize,
    /// Number of control ticks.
    pub ticks: u64,
}

impl Scenario {
    /// Read, parse and validate a scenario file.
    pub fn load(path: &Path) -> Result<Self> {
        let file: ScenarioFile = load_toml(path)?;
        Self::from_file(file, path)
    }

    /// Validate a parsed scenario; `path` gives the directory that relative
    /// paths are resolved against, and the file name used in messages.
    pub fn from_file(file: ScenarioFile, path: &Path) -> Result<Self> {
        let (steps_per_tick, ticks) = file.validate(path)?;
        let name = match &file.name {
            Some(n) => n.clone(),
            None => path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "scenario".into()),
        };
        let base = path.parent().unwrap_or_else(|| Path::new(""));
        let resolve = |p: &Path| {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        };
        let urdf_path = resolve(&file.robot.urdf);
        let policy_path = resolve(&file.policy.file);
        let out_dir = file
            .output
            .dir
            .clone()
            .unwrap_or_else(|| PathBuf::from("out").join(&name));
        let report_name = file
            .output
            .report
            .clone()
            .unwrap_or_else(|| "report.json".into());
        let report_path = out_dir.join(&report_name);
        Ok(Self {
            path: path.to_path_buf(),
            name,
            file,
            urdf_path,
            policy_path,
            out_dir,
            report_path,
            steps_per_tick,
            ticks,
        })
    }

    /// Change the output directory (the report keeps its file name).
    pub fn set_out_dir(&mut self, dir: PathBuf) {
        let report_name = self
            .report_path
            .file_name()
            .map(|n| n.to_os_string())
            .unwrap_or_else(|| "report.json".into());
        self.report_path = dir.join(report_name);
        self.out_dir = dir;
    }

    /// Control period (s).
    pub fn control_dt(&self) -> f64 {
        1.0 / self.file.control_rate_hz
    }
}

/// A scenario error for a file that exists but whose URDF/policy path is missing.
pub fn missing_file(path: &Path, field: &str, target: &Path) -> Error {
    Error::invalid(
        path,
        field,
        format!(
            "an existing file, `{}` {}",
            target.display(),
            crate::config::why_not_a_file(target)
        ),
    )
}

/// Planar distance (m) from the point `(x, y)` to the obstacle's footprint
/// (its shape projected on the ground plane; a ball counts with its full
/// radius). Negative inside. Used to keep initial poses clear of obstacles.
pub fn footprint_distance(o: &ObstacleConfig, x: f64, y: f64) -> f64 {
    o.footprint().signed_distance(x, y)
}

/// Clearance (m) an initial position keeps from every obstacle footprint:
/// about the Husky's half diagonal plus a margin.
pub const INITIAL_OBSTACLE_CLEARANCE_M: f64 = 0.9;
