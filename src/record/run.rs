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
//! | `plots/slide_filter` | Scalars (one per robot), only with the slide filter on | at tick k: 1 where the filter changed the command the robot drove with since tick k − 1, else 0 |
//! | `events` | TextLog | entered the success radius (INFO), first action of the slide filter (DEBUG), a kinematic unicycle inside an obstacle (DEBUG), obstacle contact (WARN), tipped over (ERROR), run end |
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

use super::blueprint::{self, Node};
use super::shapes::{self, f32x3, f32x4, quat_normalized, robot_color};
use super::stream::{rec_err, Sink};
use super::RecordTarget;
use crate::error::{Error, Result};
use crate::sim::observe::{RunEvent, RunObserver, SceneInfo, TickFrame};
use rerun::components::{Color, FillMode, Radius, TextLogLevel};
use rerun::{
    Angle, Boxes3D, Cylinders3D, EntityPath, EntityPathPart, LineStrips3D, Quaternion,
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
    /// `[row * n * nw + robot * nw + wheel]`.
    wheel_speed: Vec<f64>,
    /// 1 where the slide filter acted (only with it on).
    filtered: Vec<f64>,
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
            wheel_speed: Vec::with_capacity(self.wheel_speed.capacity()),
            filtered: Vec::with_capacity(self.filtered.capacity()),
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

    fn log_scene(&self, scene: &SceneInfo, layout: &Layout, initial: &TickFrame<'_>) -> Result<()> {
        let sink = self.sink()?;
        let rec = &sink.rec;
        let e = |err| rec_err(sink.label(), err);
        rec.log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(e)?;

        let g = scene.ground_half_extent;
        if g.is_finite() && g > 0.0 {
            rec.log_static(
                "world/ground",
                &Boxes3D::from_centers_and_half_sizes(
                    [[0.0, 0.0, -0.005]],
                    [[g as f32, g as f32, 0.005]],
                )
                .with_colors([Color::from_rgb(GROUND_RGB[0], GROUND_RGB[1], GROUND_RGB[2])])
                .with_fill_mode(FillMode::Solid),
            )
            .map_err(e)?;
        }

        let [tx, ty] = [scene.target_xy[0] as f32, scene.target_xy[1] as f32];
        rec.log_static(
            "world/target/pole",
            &Cylinders3D::from_lengths_and_radii([1.2], [0.04])
                .with_centers([[tx, ty, 0.6]])
                .with_colors([Color::from_rgb(200, 30, 30)])
                .with_fill_mode(FillMode::Solid),
        )
        .map_err(e)?;
        let r = scene.success_radius;
        if r.is_finite() && r > 0.0 {
            let r = r as f32;
            rec.log_static(
                "world/target/success_radius",
                &Cylinders3D::from_lengths_and_radii([0.004], [r])
                    .with_centers([[tx, ty, 0.002]])
                    .with_colors([Color::from_unmultiplied_rgba(40, 180, 60, 90)])
                    .with_fill_mode(FillMode::Solid),
            )
            .map_err(e)?;
            let rim: Vec<[f32; 3]> = (0..=96)
                .map(|k| {
                    let a = k as f32 / 96.0 * std::f32::consts::TAU;
                    [tx + r * a.cos(), ty + r * a.sin(), 0.006]
                })
                .collect();
            rec.log_static(
                "world/target/success_radius",
                &LineStrips3D::new([rim])
                    .with_colors([Color::from_rgb(30, 140, 50)])
                    .with_radii([0.015]),
            )
            .map_err(e)?;
        }

        for ob in &scene.obstacles {
            let p = path(&["world", "obstacles", &ob.name]);
            rec.log_static(
                p.clone(),
                &Transform3D::from_translation_rotation(
                    f32x3(ob.placed.pose.translation),
                    shapes::rr_quat(ob.placed.pose.rotation_xyzw),
                ),
            )
            .map_err(e)?;
            let local = crate::sim::observe::PlacedShape {
                shape: ob.placed.shape.clone(),
                pose: crate::sim::observe::Pose3::IDENTITY,
            };
            shapes::log_shapes_static(rec, &p, &[local], Color::from_rgb(120, 110, 100))
                .map_err(e)?;
        }

        let geo = &scene.robot_geometry;
        for (i, name) in layout.names.iter().enumerate() {
            let [cr, cg, cb] = robot_color(i);
            shapes::log_shapes_static(
                rec,
                &path(&["world", name, "chassis"]),
                &geo.chassis,
                Color::from_rgb(cr, cg, cb),
            )
            .map_err(e)?;
            for (w, (_, shape, _)) in geo.wheels.iter().take(layout.nw).enumerate() {
                // The joint origin, once, on the wheel; the spin about the
                // axle, per tick, on its child, which holds the shapes.
                let (t, rest) = layout.wheel_rest[w];
                rec.log_static(
                    layout.wheel_paths[i * layout.nw + w].clone(),
                    &Transform3D::from_translation_rotation(t, shapes::rr_quat(rest)),
                )
                .map_err(e)?;
                let wp = &layout.spin_paths[i * layout.nw + w];
                shapes::log_shapes_static(
                    rec,
                    wp,
                    std::slice::from_ref(shape),
                    Color::from_rgb(40, 40, 40),
                )
                .map_err(e)?;
                let Some((c, h)) = shapes::wheel_spoke(shape) else {
                    continue;
                };
                rec.log_static(
                    wp.clone(),
                    &Boxes3D::from_centers_and_half_sizes([c], [h])
                        .with_colors([Color::from_rgb(235, 200, 40)])
                        .with_fill_mode(FillMode::Solid),
                )
                .map_err(e)?;
            }
        }

        let colors: Vec<Color> = (0..layout.n)
            .map(|i| {
                let [r, g, b] = robot_color(i);
                Color::from_rgb(r, g, b)
            })
            .collect();
        rec.log_static(
            "world/trajectories",
            &LineStrips3D::update_fields()
                .with_colors(colors.clone())
                // In UI points: visible at any zoom of a 40 m field.
                .with_radii([Radius::new_ui_points(2.5)]),
        )
        .map_err(e)?;
        rec.log_static(
            "world/paths",
            &LineStrips3D::update_fields()
                .with_colors(colors.clone())
                .with_radii([Radius::new_ui_points(1.5)]),
        )
        .map_err(e)?;
        // The ghost: each robot's colour halfway to the ground's, thinner.
        let faint: Vec<Color> = (0..layout.n)
            .map(|i| {
                let c = robot_color(i);
                let mix = |k: usize| ((u16::from(c[k]) + u16::from(GROUND_RGB[k])) / 2) as u8;
                Color::from_rgb(mix(0), mix(1), mix(2))
            })
            .collect();
        rec.log_static(
            "world/kinematic",
            &LineStrips3D::update_fields()
                .with_colors(faint)
                .with_radii([Radius::new_ui_points(1.25)]),
        )
        .map_err(e)?;

        let ghost: Vec<Color> = (0..layout.n)
            .map(|i| {
                let [r, g, b] = robot_color(i);
                Color::from_unmultiplied_rgba(r, g, b, 110)
            })
            .collect();
        let mut series = vec![
            ("plots/distance", &colors),
            ("plots/distance_kinematic", &ghost),
            ("plots/cmd_v", &colors),
            ("plots/cmd_omega", &colors),
        ];
        if layout.slide_filter {
            series.push(("plots/slide_filter", &colors));
        }
        for (ent, cols) in series {
            rec.log_static(
                ent,
                &SeriesLines::new()
                    .with_names(layout.names.iter().map(|n| n.as_str()))
                    .with_colors(cols.clone()),
            )
            .map_err(e)?;
        }
        let mut wnames = Vec::new();
        let mut wcols = Vec::new();
        for (i, n) in layout.names.iter().enumerate() {
            for (wname, _, _) in geo.wheels.iter().take(layout.nw) {
                wnames.push(format!("{n}/{wname}"));
                wcols.push(colors[i]);
            }
        }
        rec.log_static(
            "plots/wheel_speed",
            &SeriesLines::new().with_names(wnames).with_colors(wcols),
        )
        .map_err(e)?;

        let (eye, look_at) = field_eye(scene, initial);
        let [tx, ty] = [scene.target_xy[0] as f32, scene.target_xy[1] as f32];
        let plot = |name: &str, entities: &[&str]| {
            Node::view("TimeSeries", name, "plots")
                .with_contents(entities)
                .with_whole_time_axis()
        };
        // A legend for up to a palette's worth of robots; beyond that it
        // would cover the plot (hovering a line names it).
        let legend = layout.n <= shapes::PALETTE_LEN;
        let mut plots = vec![
            plot(
                "distance to target (m)",
                &["+ $origin/distance", "+ $origin/distance_kinematic"],
            )
            .with_legend(legend),
            plot("commanded v (m/s)", &["+ $origin/cmd_v"]).with_legend(false),
            plot("commanded ω (rad/s)", &["+ $origin/cmd_omega"]).with_legend(false),
            plot("wheel speeds (rad/s)", &["+ $origin/wheel_speed"]).with_legend(false),
        ];
        let mut plot_weights = vec![3.0, 2.0, 2.0, 2.0];
        if layout.slide_filter {
            plots.push(
                plot("slide filter acting (1 = yes)", &["+ $origin/slide_filter"])
                    .with_legend(false),
            );
            plot_weights.push(1.5);
        }
        let root = Node::horizontal(
            vec![
                Node::vertical(
                    vec![
                        Node::view("3D", "world", "world")
                            .accumulating(&["sim_time", "tick"])
                            .with_eye(eye, look_at)
                            .with_grid(1.0, GRID_Z, GRID_RGBA),
                        Node::horizontal(
                            vec![
                                Node::view("3D", "around the target", "world")
                                    .accumulating(&["sim_time", "tick"])
                                    .with_eye(
                                        [tx, ty - CLOSE_UP_BACK_M, CLOSE_UP_UP_M],
                                        [tx, ty, 0.2],
                                    )
                                    .with_grid(1.0, GRID_Z, GRID_RGBA),
                                Node::view("TextLog", "events", "events"),
                            ],
                            vec![1.0, 1.0],
                        ),
                    ],
                    vec![5.0, 2.0],
                ),
                Node::vertical(plots, plot_weights),
            ],
            vec![3.0, 2.0],
        );
        blueprint::send(rec, RUN_APP_ID, &root, "sim_time").map_err(e)?;
        Ok(())
    }

    /// Copy one frame into the buffers.
    fn push(&mut self, frame: &TickFrame<'_>) -> Result<()> {
        let Some(layout) = self.layout.as_mut() else {
            return Err(Error::Runtime("recording: on_tick before on_start".into()));
        };
        if frame.robots.len() != layout.n {
            return Err(Error::Runtime(format!(
                "recording: tick {} has {} robots, the scene has {}",
                frame.tick,
                frame.robots.len(),
                layout.n
            )));
        }
        if frame.kinematic.len() != layout.nk {
            return Err(Error::Runtime(format!(
                "recording: tick {} has {} kinematic states, the first frame had {}",
                frame.tick,
                frame.kinematic.len(),
                layout.nk
            )));
        }
        let b = &mut self.buf;
        b.time_s.push(frame.time_s);
        b.tick.push(i64::try_from(frame.tick).unwrap_or(i64::MAX));
        for (i, r) in frame.robots.iter().enumerate() {
            let t = f32x3(r.base.translation);
            b.base_t.push(t);
            b.base_q.push(f32x4(quat_normalized(r.base.rotation_xyzw)));
            let ground = [t[0], t[1], TRAJ_Z];
            b.traj.push(layout.prev[i]);
            b.traj.push(ground);
            layout.history[i].push(ground);
            layout.prev[i] = ground;
            b.dist.push(r.distance_to_target);
            b.cmd_v.push(r.cmd_v);
            b.cmd_w.push(r.cmd_omega);
            if layout.slide_filter {
                b.filtered.push(if r.filtered { 1.0 } else { 0.0 });
            }
            for w in 0..layout.nw {
                b.wheel_angle
                    .push(shapes::wrap_pi(r.wheel_angles[w]) as f32);
                b.wheel_speed.push(r.wheel_speeds[w]);
            }
        }
        let tgt = layout.target_xy;
        for (i, k) in frame.kinematic.iter().enumerate() {
            let p = [k.x as f32, k.y as f32, GHOST_Z];
            b.kin.push(layout.prev_kin[i]);
            b.kin.push(p);
            layout.prev_kin[i] = p;
            b.dist_kin.push((k.x - tgt[0]).hypot(k.y - tgt[1]));
        }
        self.last_tick = frame.tick;
        Ok(())
    }

    /// Send the buffered rows, if any.
    fn flush(&mut self) -> Result<()> {
        let rows = self.buf.rows();
        if rows == 0 {
            return Ok(());
        }
        let (Some(sink), Some(layout)) = (self.sink.as_ref(), self.layout.as_ref()) else {
            return Ok(());
        };
        let rec = &sink.rec;
        let e = |err: &dyn std::fmt::Display| rec_err(sink.label(), err);
        let b = &self.buf;
        let (n, nw, nk) = (layout.n, layout.nw, layout.nk);
        let times = TimeColumn::new_duration_secs("sim_time", b.time_s.iter().copied());
        let ticks = TimeColumn::new_sequence("tick", b.tick.iter().copied());
        let idx = || [times.clone(), ticks.clone()];

        for i in 0..n {
            let tr = Transform3D::update_fields()
                .with_many_translation((0..rows).map(|r| b.base_t[r * n + i]))
                .with_many_quaternion((0..rows).map(|r| Quaternion::from_xyzw(b.base_q[r * n + i])))
                .columns_of_unit_batches()
                .map_err(|x| e(&x))?;
            rec.send_columns(layout.robot_paths[i].clone(), idx(), tr)
                .map_err(|x| e(&x))?;
            for w in 0..nw {
                let tr = Transform3D::update_fields()
                    .with_many_rotation_axis_angle((0..rows).map(|r| {
                        RotationAxisAngle::new(
                            [0.0, 1.0, 0.0],
                            Angle::from_radians(b.wheel_angle[r * n * nw + i * nw + w]),
                        )
                    }))
                    .columns_of_unit_batches()
                    .map_err(|x| e(&x))?;
                rec.send_columns(layout.spin_paths[i * nw + w].clone(), idx(), tr)
                    .map_err(|x| e(&x))?;
            }
        }

        let strips = |pts: &[[f32; 3]]| -> Vec<[[f32; 3]; 2]> {
            pts.chunks_exact(2).map(|s| [s[0], s[1]]).collect()
        };
        let traj = LineStrips3D::update_fields()
            .with_strips(strips(&b.traj))
            .columns(std::iter::repeat_n(n, rows))
            .map_err(|x| e(&x))?;
        rec.send_columns("world/trajectories", idx(), traj)
            .map_err(|x| e(&x))?;
        if nk > 0 {
            let kin = LineStrips3D::update_fields()
                .with_strips(strips(&b.kin))
                .columns(std::iter::repeat_n(nk, rows))
                .map_err(|x| e(&x))?;
            rec.send_columns("world/kinematic", idx(), kin)
                .map_err(|x| e(&x))?;
            let dk = Scalars::update_fields()
                .with_scalars(b.dist_kin.iter().copied())
                .columns(std::iter::repeat_n(nk, rows))
                .map_err(|x| e(&x))?;
            rec.send_columns("plots/distance_kinematic", idx(), dk)
                .map_err(|x| e(&x))?;
        }
        for (ent, vals, per_row) in [
            ("plots/distance", &b.dist, n),
            ("plots/cmd_v", &b.cmd_v, n),
            ("plots/cmd_omega", &b.cmd_w, n),
            ("plots/wheel_speed", &b.wheel_speed, n * nw),
            (
                "plots/slide_filter",
                &b.filtered,
                if layout.slide_filter { n } else { 0 },
            ),
        ] {
            if per_row == 0 {
                continue;
            }
            let cols = Scalars::update_fields()
                .with_scalars(vals.iter().copied())
                .columns(std::iter::repeat_n(per_row, rows))
                .map_err(|x| e(&x))?;
            rec.send_columns(ent, idx(), cols).map_err(|x| e(&x))?;
        }
        // The whole paths so far, at the last time of this chunk: what the
        // viewer shows at that time even without the accumulating view.
        let (Some(&t_last), Some(&k_last)) = (b.time_s.last(), b.tick.last()) else {
            return Ok(());
        };
        let paths = LineStrips3D::update_fields()
            .with_strips(layout.history.iter().cloned())
            .columns([n])
            .map_err(|x| e(&x))?;
        rec.send_columns(
            "world/paths",
            [
                TimeColumn::new_duration_secs("sim_time", [t_last]),
                TimeColumn::new_sequence("tick", [k_last]),
            ],
            paths,
        )
        .map_err(|x| e(&x))?;
        self.rows_sent += rows as u64;
        self.buf.clear();
        self.last_flush = Instant::now();
        Ok(())
    }

    fn maybe_flush(&mut self) -> Result<()> {
        let due = if self.live {
            self.last_flush.elapsed() >= LIVE_FLUSH_INTERVAL
        } else {
            self.buf.rows() >= self.chunk_rows
        };
        if due {
            self.flush()?;
        }
        Ok(())
    }

    fn log_text(&self, time_s: f64, text: String, level: &str) -> Result<()> {
        let sink = self.sink()?;
        let rec = &sink.rec;
        let rate = self.layout.as_ref().map_or(0.0, |l| l.control_rate_hz);
        if time_s.is_finite() {
            rec.set_duration_secs("sim_time", time_s.max(0.0));
            if rate.is_finite() && rate > 0.0 {
                rec.set_time_sequence("tick", (time_s * rate).round() as i64);
            }
        }
        let res = rec.log(
            "events",
            &TextLog::new(text).with_level(TextLogLevel::from(level)),
        );
        rec.reset_time();
        res.map_err(|x| rec_err(sink.label(), x))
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
        let (t, text, level) = match event {
            RunEvent::EnteredSuccessRadius { robot, time_s } => (
                *time_s,
                format!(
                    "{} entered the success radius ({:.2} m) at t = {:.2} s",
                    name(*robot),
                    layout.success_radius,
                    time_s
                ),
                TextLogLevel::INFO,
            ),
            RunEvent::ObstacleContact {
                robot,
                obstacle,
                time_s,
            } => (
                *time_s,
                format!(
                    "{} touched obstacle `{obstacle}` at t = {time_s:.2} s",
                    name(*robot)
                ),
                TextLogLevel::WARN,
            ),
            RunEvent::KinematicInsideObstacle {
                robot,
                obstacle,
                time_s,
            } => (
                *time_s,
                format!(
                    "{}'s kinematic unicycle drove into obstacle `{obstacle}` at t = {time_s:.2} s (the ideal model has no contacts)",
                    name(*robot)
                ),
                TextLogLevel::DEBUG,
            ),
            RunEvent::SlideFilterEngaged { robot, time_s } => (
                *time_s,
                format!(
                    "{} met an obstacle's footprint at t = {time_s:.2} s: the slide filter turns it along",
                    name(*robot)
                ),
                TextLogLevel::DEBUG,
            ),
            RunEvent::TippedOver { robot, time_s } => (
                *time_s,
                format!("{} tipped over at t = {time_s:.2} s", name(*robot)),
                TextLogLevel::ERROR,
            ),
        };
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
            wheel_speeds: [0.0; 4],
            distance_to_target: x.hypot(y),
            filtered: false,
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
        };
        let mut sc = scene(Vec::new());
        sc.target_xy = [f64::NAN, 0.0];
        let (eye, look) = field_eye(&sc, &frame);
        assert!(eye.iter().chain(&look).all(|v| v.is_finite()));
        assert!(eye[2] > 0.0);
    }
}
