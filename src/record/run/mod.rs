//! [`RunRecorder`]: a [`RunObserver`] that records a run to rerun.
//!
//! # Entity paths
//!
//! Robot and wheel names come from the [`SceneInfo`] (e.g. `husky_0`, and the
//! wheel names of the URDF, e.g. `front_left_wheel`); `<obstacle>` is the
//! obstacle's name. Every name is one path part (escaped if it has a `/`).
//!
//! Static (logged once, on every timeline):
//!
//! | entity | archetype | what |
//! | --- | --- | --- |
//! | `world` | ViewCoordinates | right-handed, Z up (REP-103) |
//! | `world/ground` | Boxes3D | the ground plane, a thin slab below z = 0 |
//! | `world/target/pole` | Cylinders3D | a pole at the target mean |
//! | `world/target/success_radius` | Cylinders3D + LineStrips3D | disc and rim of the success radius |
//! | `world/target/slots` | Points3D, only where the fleet is packed into slots (`policy.after_horizon = "pack"`) | the slots (x, y) |
//! | `world/obstacles/<obstacle>` | Transform3D + Boxes3D / Ellipsoids3D / Cylinders3D / Mesh3D | obstacle pose and real shape (convex prisms as meshes) |
//! | `world/<robot>/chassis` | Boxes3D / … | chassis shapes from the URDF, relative to the base |
//! | `world/<robot>/<wheel>` | Transform3D | the joint origin relative to the base |
//! | `world/<robot>/<wheel>/spin` | Cylinders3D (or the wheel's shape) + Boxes3D | tyre and a spoke bar that makes the spin visible |
//! | `world/trajectories`, `world/kinematic` | LineStrips3D colours and radii | one instance per robot |
//! | `plots/*` | SeriesLines | series names (`husky_0`, `husky_0/<wheel>`) and colours |
//!
//! On the `sim_time` timeline (duration, s) and the `tick` sequence (0 is the
//! initial state from `on_start`, then 1, 2, … one row per control tick):
//!
//! | entity | archetype | what |
//! | --- | --- | --- |
//! | `world/<robot>` | Transform3D (translation, quaternion) | base pose in the world |
//! | `world/<robot>/<wheel>/spin` | Transform3D (rotation_axis_angle) | the spin about the axle (Y), wrapped to [-π, π) |
//! | `world/trajectories` | LineStrips3D | per tick, one segment per robot (previous → current base x, y, on the ground) |
//! | `world/kinematic` | LineStrips3D | the same for the kinematic-mode unicycles, a faint ghost |
//! | `world/paths` | LineStrips3D (one per robot) | the whole path so far, re-sent at each flush (every 1024 ticks, at the end) |
//! | `plots/distance` | Scalars (one per robot) | planar distance to the target mean (m) |
//! | `plots/distance_kinematic` | Scalars (one per robot) | the same in kinematic mode (m) |
//! | `plots/cmd_v` | Scalars (one per robot) | commanded forward speed (m/s) |
//! | `plots/cmd_omega` | Scalars (one per robot) | commanded yaw rate (rad/s) |
//! | `plots/wheel_speed` | Scalars (wheels × robots, robot-major) | commanded wheel speeds (rad/s) |
//! | `plots/speed_reversals` | Scalars (one per robot) | reversals of the commanded speed so far (sign changes beyond a 0.05 m/s dead band) |
//! | `plots/slide_filter` | Scalars (one per robot), only with the slide filter on | at tick k: 1 where the filter changed the command the robot drove with since tick k − 1, else 0 |
//! | `plots/separation` | Scalars (one per robot), only with the separation layer on | the same for the separation layer (robots yielding to each other) |
//! | `plots/recentre_offset` | Scalars (x, y), only where the crowd is re-centred (`policy.after_horizon = "recentre"`) | the offset the policy is shown the robots' positions shifted by (m) |
//! | `plots/avoidance` | Scalars (one per robot), only with the obstacle avoidance on | 0 where the policy's command passed, 1 where the avoidance bent it round an obstacle, 2 while the robot followed a boundary |
//! | `events` | TextLog | entered the success radius (INFO), left it (WARN), first action of the slide filter (DEBUG), stuck (WARN) and free again (INFO), a kinematic unicycle inside an obstacle (DEBUG), obstacle contact (WARN), tipped over (ERROR), run end |
//!
//! The trajectories are logged as one segment per tick, not the whole path per
//! tick (which grows quadratically); the blueprint's 3-D view shows everything
//! from -∞ up to the time cursor, so the viewer draws the path so far.
//!
//! # Cost
//!
//! Per-tick data is only copied into flat buffers in `on_tick`. Every
//! `chunk_rows` ticks (file targets, default 1024) or every 100 ms of wall time
//! (live viewers) the buffers go out with `send_columns`: one chunk per entity,
//! with one archetype per fleet for the trajectories and the plots.
//!
//! # Files
//!
//! A file target is written to [`crate::io::temp_path`] and renamed to its
//! final name in `on_finish`, after the stream is flushed and the file's footer
//! written. If the recorder is dropped without `on_finish` (an error path), the
//! temporary file is removed and nothing appears under the final name.

mod columns;
mod event_text;
mod scene;

use super::blueprint::{self, Node};
use super::shapes::{self, f32x3, f32x4, quat_normalized, robot_color};
use super::stream::{rec_err, Sink};
use super::RecordTarget;
use crate::error::{Error, Result};
use crate::sim::observe::{RunEvent, RunObserver, SceneInfo, TickFrame};
use rerun::components::{Color, FillMode, Radius, TextLogLevel};
use rerun::{
    Angle, Boxes3D, Cylinders3D, EntityPath, EntityPathPart, LineStrips3D, Points3D, Quaternion,
    RotationAxisAngle, Scalars, SeriesLines, TextLog, TimeColumn, Transform3D, ViewCoordinates,
};
use std::time::{Duration, Instant};

/// The rerun application id of run recordings.
pub const RUN_APP_ID: &str = "husky-sim-run";

/// Rows buffered before a file recording sends them (one chunk per entity).
pub const DEFAULT_FILE_CHUNK_ROWS: usize = 1024;

/// Wall time between sends to a live viewer.
const LIVE_FLUSH_INTERVAL: Duration = Duration::from_millis(100);

/// Height above the ground at which trajectories are drawn (m).
const TRAJ_Z: f32 = 0.02;
/// Colour of the ground.
const GROUND_RGB: [u8; 3] = [205, 205, 195];
/// The 3-D views' grid (1 m, every 10 m when zoomed out): height and colour.
const GRID_Z: f32 = 0.004;
const GRID_RGBA: [u8; 4] = [110, 110, 100, 110];
/// Height of the kinematic ghost (m).
const GHOST_Z: f32 = 0.012;
/// Height of the slots' points (m).
const SLOT_Z: f32 = 0.008;

/// Open a run recorder for `target`; `None` for [`RecordTarget::Off`].
///
/// `scene_name` names the recording in the viewer.
pub fn open_run_recorder(target: &RecordTarget, scene_name: &str) -> Result<Option<RunRecorder>> {
    let live = matches!(target, RecordTarget::Spawn | RecordTarget::Connect(_));
    Ok(
        Sink::open(RUN_APP_ID, scene_name, target)?.map(|sink| RunRecorder {
            sink: Some(sink),
            layout: None,
            buf: Buffer::default(),
            chunk_rows: DEFAULT_FILE_CHUNK_ROWS,
            live,
            last_flush: Instant::now(),
            rows_sent: 0,
            last_tick: 0,
        }),
    )
}

/// Where the 3-D view's eye starts: above the field at an angle, from the
/// south (−y), far enough to see the robots' start positions, the target and
/// every obstacle. Returns (eye position, look target).
fn field_eye(scene: &SceneInfo, initial: &TickFrame<'_>) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut add = |x: f64, y: f64, r: f64| {
        if x.is_finite() && y.is_finite() && r.is_finite() {
            lo = [lo[0].min(x - r), lo[1].min(y - r)];
            hi = [hi[0].max(x + r), hi[1].max(y + r)];
        }
    };
    let [tx, ty] = scene.target_xy;
    add(tx, ty, scene.success_radius.max(1.0));
    for r in initial.robots {
        add(r.base.translation[0], r.base.translation[1], 1.0);
    }
    for k in initial.kinematic {
        add(k.x, k.y, 1.0);
    }
    for ob in &scene.obstacles {
        let t = ob.placed.pose.translation;
        add(t[0], t[1], shapes::bounding_radius(&ob.placed.shape));
    }
    if !(lo[0] <= hi[0] && lo[1] <= hi[1]) {
        lo = [-5.0, -5.0];
        hi = [5.0, 5.0];
    }
    let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let h = ((hi[0] - lo[0]).max(hi[1] - lo[1]) / 2.0).max(3.0);
    let eye = [c[0], c[1] - EYE_BACK * h, EYE_UP * h];
    (
        [eye[0] as f32, eye[1] as f32, eye[2] as f32],
        [c[0] as f32, c[1] as f32, 0.0],
    )
}

/// The close-up's eye, behind (−y) and above the target (m).
const CLOSE_UP_BACK_M: f32 = 3.2;
const CLOSE_UP_UP_M: f32 = 2.6;

/// The eye's offset behind (−y) and above the field centre, in field half-sizes.
const EYE_BACK: f64 = 1.05;
const EYE_UP: f64 = 1.5;

/// Records a run (see the module docs for what goes where).
pub struct RunRecorder {
    /// `None` once finished.
    sink: Option<Sink>,
    /// Set by `on_start`.
    layout: Option<Layout>,
    buf: Buffer,
    chunk_rows: usize,
    live: bool,
    last_flush: Instant,
    rows_sent: u64,
    last_tick: u64,
}

/// Everything fixed by `on_start`.
struct Layout {
    n: usize,
    /// Kinematic unicycles per frame (0 or `n`).
    nk: usize,
    /// Wheels drawn per robot (≤ 4).
    nw: usize,
    /// Whether `plots/slide_filter` is logged.
    slide_filter: bool,
    /// Whether `plots/separation` is logged.
    separation: bool,
    /// Whether `plots/avoidance` is logged.
    avoidance: bool,
    /// Whether `plots/recentre_offset` is logged.
    recentre: bool,
    names: Vec<String>,
    robot_paths: Vec<EntityPath>,
    /// `[robot * nw + wheel]`: the wheel link (static joint origin).
    wheel_paths: Vec<EntityPath>,
    /// `[robot * nw + wheel]`: its `spin` child (per-tick rotation, shapes).
    spin_paths: Vec<EntityPath>,
    /// Per wheel: joint origin translation and rotation relative to the base.
    wheel_rest: Vec<([f32; 3], [f64; 4])>,
    control_rate_hz: f64,
    planned_ticks: u64,
    success_radius: f64,
    /// Target mean (x, y) in m.
    target_xy: [f64; 2],
    /// Every base position so far (on the ground), per robot: the whole
    /// paths, re-sent at each flush on `world/paths`.
    history: Vec<Vec<[f32; 3]>>,
    /// Last base and kinematic positions (on the ground), for segments.
    prev: Vec<[f32; 3]>,
    prev_kin: Vec<[f32; 3]>,
}

/// Per-tick data, row-major (`[row * n + robot]`).
#[derive(Default)]
struct Buffer {
    time_s: Vec<f64>,
    tick: Vec<i64>,
    base_t: Vec<[f32; 3]>,
    base_q: Vec<[f32; 4]>,
    /// `[row * n * nw + robot * nw + wheel]`.
    wheel_angle: Vec<f32>,
    /// Two points per robot per row.
    traj: Vec<[f32; 3]>,
    kin: Vec<[f32; 3]>,
    dist: Vec<f64>,
    dist_kin: Vec<f64>,
    cmd_v: Vec<f64>,
    cmd_w: Vec<f64>,
    /// Reversals so far, one per robot per row.
    reversals: Vec<f64>,
    /// `[row * n * nw + robot * nw + wheel]`.
    wheel_speed: Vec<f64>,
    /// 1 where the slide filter acted (only with it on).
    filtered: Vec<f64>,
    /// 1 where the separation layer acted (only with it on).
    separated: Vec<f64>,
    /// 0 free, 1 bent round an obstacle, 2 following its boundary (only
    /// with the avoidance on).
    avoidance: Vec<f64>,
    /// The re-centring offset, x and y per row (only with the servo).
    recentre: Vec<f64>,
}

impl Buffer {
    fn rows(&self) -> usize {
        self.tick.len()
    }
    fn clear(&mut self) {
        *self = Buffer {
            time_s: Vec::with_capacity(self.time_s.capacity()),
            tick: Vec::with_capacity(self.tick.capacity()),
            base_t: Vec::with_capacity(self.base_t.capacity()),
            base_q: Vec::with_capacity(self.base_q.capacity()),
            wheel_angle: Vec::with_capacity(self.wheel_angle.capacity()),
            traj: Vec::with_capacity(self.traj.capacity()),
            kin: Vec::with_capacity(self.kin.capacity()),
            dist: Vec::with_capacity(self.dist.capacity()),
            dist_kin: Vec::with_capacity(self.dist_kin.capacity()),
            cmd_v: Vec::with_capacity(self.cmd_v.capacity()),
            cmd_w: Vec::with_capacity(self.cmd_w.capacity()),
            reversals: Vec::with_capacity(self.reversals.capacity()),
            wheel_speed: Vec::with_capacity(self.wheel_speed.capacity()),
            filtered: Vec::with_capacity(self.filtered.capacity()),
            separated: Vec::with_capacity(self.separated.capacity()),
            avoidance: Vec::with_capacity(self.avoidance.capacity()),
            recentre: Vec::with_capacity(self.recentre.capacity()),
        };
    }
}

fn part(name: &str) -> EntityPathPart {
    EntityPathPart::new(name)
}

fn path(parts: &[&str]) -> EntityPath {
    EntityPath::new(parts.iter().map(|p| part(p)).collect())
}

impl RunRecorder {
    /// Rows buffered before a file recording sends them (≥ 1). Smaller means
    /// more, smaller chunks (a bigger file); larger means more memory.
    pub fn set_chunk_rows(&mut self, rows: usize) {
        self.chunk_rows = rows.max(1);
    }

    /// The temporary file being written (file targets, before `on_finish`).
    pub fn temp_file(&self) -> Option<&std::path::Path> {
        self.sink.as_ref().and_then(|s| s.temp_file())
    }

    /// Rows (ticks, including tick 0) sent or buffered so far.
    pub fn rows_recorded(&self) -> u64 {
        self.rows_sent + self.buf.rows() as u64
    }

    fn sink(&self) -> Result<&Sink> {
        self.sink
            .as_ref()
            .ok_or_else(|| Error::Runtime("recording: used after on_finish".into()))
    }
}

impl RunObserver for RunRecorder {
    fn on_start(&mut self, scene: &SceneInfo, initial: &TickFrame<'_>) -> Result<()> {
        if self.layout.is_some() {
            return Err(Error::Runtime("recording: on_start called twice".into()));
        }
        let n = scene.robot_names.len();
        let nw = scene.robot_geometry.wheels.len().min(4);
        let names = scene.robot_names.clone();
        let robot_paths = names.iter().map(|nm| path(&["world", nm])).collect();
        let mut wheel_paths = Vec::with_capacity(n * nw);
        for nm in &names {
            for (wname, _, _) in scene.robot_geometry.wheels.iter().take(nw) {
                wheel_paths.push(path(&["world", nm, wname]));
            }
        }
        let spin_paths = wheel_paths
            .iter()
            .map(|p: &EntityPath| p.join(&EntityPath::new(vec![part("spin")])))
            .collect();
        let wheel_rest = scene
            .robot_geometry
            .wheels
            .iter()
            .take(nw)
            .map(|(_, _, rest)| (f32x3(rest.translation), quat_normalized(rest.rotation_xyzw)))
            .collect();
        let ground = |t: [f64; 3], z: f32| [t[0] as f32, t[1] as f32, z];
        let prev = initial
            .robots
            .iter()
            .map(|r| ground(r.base.translation, TRAJ_Z))
            .chain(std::iter::repeat([0.0, 0.0, TRAJ_Z]))
            .take(n)
            .collect();
        let prev_kin = initial
            .kinematic
            .iter()
            .map(|k| [k.x as f32, k.y as f32, GHOST_Z])
            .collect();
        let layout = Layout {
            n,
            nk: initial.kinematic.len(),
            nw,
            slide_filter: scene.slide_filter,
            separation: scene.separation,
            avoidance: scene.avoidance,
            recentre: initial.recentre_offset_m.is_some(),
            names,
            robot_paths,
            wheel_paths,
            spin_paths,
            wheel_rest,
            control_rate_hz: scene.control_rate_hz,
            planned_ticks: scene.ticks,
            success_radius: scene.success_radius,
            target_xy: scene.target_xy,
            history: vec![Vec::new(); n],
            prev,
            prev_kin,
        };
        self.log_scene(scene, &layout, initial)?;
        self.layout = Some(layout);
        self.push(initial)?;
        self.maybe_flush()
    }

    fn on_tick(&mut self, frame: &TickFrame<'_>) -> Result<()> {
        self.sink()?;
        self.push(frame)?;
        self.maybe_flush()
    }

    fn on_event(&mut self, event: &RunEvent, _scene: &SceneInfo) -> Result<()> {
        let Some(layout) = self.layout.as_ref() else {
            return Err(Error::Runtime("recording: event before on_start".into()));
        };
        let name = |i: usize| {
            layout
                .names
                .get(i)
                .cloned()
                .unwrap_or_else(|| format!("robot {i}"))
        };
        let (t, text, level) = event_text::describe(event, name, layout.success_radius);
        self.log_text(t, text, level)
    }

    fn on_finish(&mut self) -> Result<()> {
        if self.sink.is_none() {
            return Ok(());
        }
        let flushed = self.flush();
        let summary = self.layout.as_ref().map(|l| {
            let t = self.last_tick as f64 / l.control_rate_hz.max(f64::MIN_POSITIVE);
            if self.last_tick < l.planned_ticks {
                (
                    t,
                    format!(
                        "run stopped after {} of {} ticks (t = {t:.2} s)",
                        self.last_tick, l.planned_ticks
                    ),
                    TextLogLevel::WARN,
                )
            } else {
                (
                    t,
                    format!("run finished: {} ticks (t = {t:.2} s)", self.last_tick),
                    TextLogLevel::INFO,
                )
            }
        });
        let logged = match summary {
            Some((t, text, level)) => self.log_text(t, text, level),
            None => Ok(()),
        };
        let finished = match self.sink.take() {
            Some(sink) => sink.finish(),
            None => Ok(()),
        };
        flushed.and(logged).and(finished)
    }
}

impl Drop for RunRecorder {
    /// Without `on_finish` (an error path), remove the partial file instead
    /// of leaving it or publishing it.
    fn drop(&mut self) {
        if let Some(sink) = self.sink.take() {
            let temp = sink.temp_file().map(|p| p.to_path_buf());
            drop(sink);
            if let Some(t) = temp {
                let _ = std::fs::remove_file(t);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::observe::{
        ObstacleInfo, PlacedShape, Pose3, RobotFrame, RobotGeometry, VisualShape,
    };

    fn scene(obstacles: Vec<ObstacleInfo>) -> SceneInfo {
        SceneInfo {
            name: "t".into(),
            robot_names: vec!["a".into(), "b".into()],
            robot_geometry: RobotGeometry {
                chassis: Vec::new(),
                wheels: Vec::new(),
            },
            obstacles,
            target_xy: [0.0, 0.0],
            success_radius: 1.0,
            ground_half_extent: 100.0,
            control_rate_hz: 20.0,
            ticks: 10,
            slide_filter: false,
            separation: false,
            avoidance: false,
        }
    }

    fn robot(x: f64, y: f64) -> RobotFrame {
        RobotFrame {
            base: Pose3 {
                translation: [x, y, 0.1],
                rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
            },
            wheel_angles: [0.0; 4],
            cmd_v: 0.0,
            cmd_omega: 0.0,
            policy_cmd_v: 0.0,
            wheel_speeds: [0.0; 4],
            distance_to_target: x.hypot(y),
            filtered: false,
            speed_reversals: 0,
            separated: false,
            avoided: false,
            following: false,
            waiting: false,
            touching_robot: false,
        }
    }

    #[test]
    fn the_eye_frames_robots_target_and_obstacles_from_above_the_south() {
        let rock = ObstacleInfo {
            name: "rock".into(),
            placed: PlacedShape {
                shape: VisualShape::Ball { radius: 2.0 },
                pose: Pose3 {
                    translation: [30.0, 0.0, 1.0],
                    rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
                },
            },
        };
        let robots = [robot(-20.0, -10.0), robot(10.0, 10.0)];
        let frame = TickFrame {
            tick: 0,
            time_s: 0.0,
            robots: &robots,
            kinematic: &[],
            recentre_offset_m: None,
            slots: None,
        };
        let (eye, look) = field_eye(&scene(vec![rock]), &frame);
        // x from -21 (robot) to 32 (rock), y from -11 to 11: centre (5.5, 0).
        assert!(
            (look[0] - 5.5).abs() < 1e-4 && look[1].abs() < 1e-4,
            "{look:?}"
        );
        let h = 26.5_f32;
        assert!(
            (eye[1] - (look[1] - EYE_BACK as f32 * h)).abs() < 1e-3,
            "{eye:?}"
        );
        assert!((eye[2] - EYE_UP as f32 * h).abs() < 1e-3, "{eye:?}");

        // Nothing finite to frame: a default view, never NaN.
        let robots = [robot(f64::NAN, 0.0)];
        let frame = TickFrame {
            tick: 0,
            time_s: 0.0,
            robots: &robots,
            kinematic: &[],
            recentre_offset_m: None,
            slots: None,
        };
        let mut sc = scene(Vec::new());
        sc.target_xy = [f64::NAN, 0.0];
        let (eye, look) = field_eye(&sc, &frame);
        assert!(eye.iter().chain(&look).all(|v| v.is_finite()));
        assert!(eye[2] > 0.0);
    }
}
