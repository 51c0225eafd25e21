//! The closed loop of `husky-sim run`, usable as a library:
//! [`run_scenario`] loads a scenario and its policy, checks that they fit,
//! builds the world and runs it, returning the [`RunReport`].
//!
//! Each control tick:
//! 1. read every robot's base pose (x, y, yaw; yaw unwrapped over time);
//! 2. one batched [`Commander::command`] call for all robots, the physical
//!    ones and the kinematic-mode unicycles together (for a policy: map to the
//!    policy's coordinates, one `Policy::act_batch`, map back);
//! 3. saturate |v| ≤ max_speed, |ω| ≤ max_yaw_rate; with `[safety]`, the
//!    slide filter ([`crate::sim::safety`]) then turns a robot whose
//!    look-ahead point is in an obstacle's grown footprint along it, and the
//!    result is saturated again (this command is what is recorded);
//! 4. diff-drive mapping to wheel speeds and wheel motors;
//! 5. `steps_per_tick` physics steps (obstacle contacts checked every step);
//!    the unicycles advance exactly over the same period;
//! 6. observers get the frame, then the tick's events.

use crate::config::scenario::{footprint_distance, Scenario, INITIAL_OBSTACLE_CLEARANCE_M};
use crate::control::policy::Policy;
use crate::error::{Error, Result};
use crate::geom::wrap_angle;
use crate::interrupt;
use crate::report::{ReportBuilder, ReportMeta, RunReport, TargetReport, Timing};
use crate::sim::drive::{unicycle_step, DiffDrive};
use crate::sim::observe::{RobotFrame, RunEvent, RunObserver, SceneInfo, TickFrame, UnicycleState};
use crate::sim::robot::{RobotModel, RobotParams};
use crate::sim::safety::SlideFilter;
use crate::sim::world::SimWorld;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A robot counts as tipped over when its up axis' world-Z component drops
/// below this (60° from vertical).
pub const TIP_OVER_UP_Z: f64 = 0.5;

/// Where the (v, ω) commands come from.
pub trait Commander {
    /// What to write in the report's `policy` field.
    fn describe(&self) -> String;
    /// Fill `controls` (rows of v m/s, ω rad/s, before saturation) for
    /// `states` (rows of x m, y m, θ rad in the world) at time `t_s`.
    fn command(&mut self, t_s: f64, states: &[f64], controls: &mut [f64]);
}

/// A learned policy, with the scenario's coordinate and time mapping:
/// the policy sees `(x / s, y / s, θ)` at time `t · k`; its `(v, ω)` becomes
/// `(v · s · k, ω · k)` in m/s and rad/s.
pub struct PolicyCommander {
    policy: Policy,
    path: PathBuf,
    position_scale: f64,
    time_scale: f64,
    scaled: Vec<f64>,
}

impl PolicyCommander {
    /// Wrap a policy.
    pub fn new(policy: Policy, path: PathBuf, position_scale: f64, time_scale: f64) -> Self {
        Self {
            policy,
            path,
            position_scale,
            time_scale,
            scaled: Vec::new(),
        }
    }

    /// The wrapped policy.
    pub fn policy(&self) -> &Policy {
        &self.policy
    }
}

impl Commander for PolicyCommander {
    fn describe(&self) -> String {
        self.path.display().to_string()
    }

    fn command(&mut self, t_s: f64, states: &[f64], controls: &mut [f64]) {
        let s = self.position_scale;
        let k = self.time_scale;
        if self.scaled.len() != states.len() {
            self.scaled.resize(states.len(), 0.0);
        }
        for (dst, src) in self.scaled.chunks_exact_mut(3).zip(states.chunks_exact(3)) {
            dst[0] = src[0] / s;
            dst[1] = src[1] / s;
            dst[2] = src[2];
        }
        self.policy.act_batch(&self.scaled, t_s * k, controls);
        for u in controls.chunks_exact_mut(2) {
            u[0] *= s * k;
            u[1] *= k;
        }
    }
}

/// The same command for every robot at every tick (tests, calibration, benches).
#[derive(Debug, Clone, Copy)]
pub struct ConstantCommander {
    /// Forward speed (m/s).
    pub v: f64,
    /// Yaw rate (rad/s).
    pub omega: f64,
}

impl Commander for ConstantCommander {
    fn describe(&self) -> String {
        format!("constant v = {} m/s, omega = {} rad/s", self.v, self.omega)
    }
    fn command(&mut self, _t_s: f64, _states: &[f64], controls: &mut [f64]) {
        for u in controls.chunks_exact_mut(2) {
            u[0] = self.v;
            u[1] = self.omega;
        }
    }
}

/// Relative slack of [`check_policy`]'s bound check (rounding of the limits).
const BOUND_TOLERANCE: f64 = 0.01;

/// The robot's speed and yaw-rate limits (m/s, rad/s).
pub fn robot_limits(scenario: &Scenario) -> [f64; 2] {
    let r = &scenario.file.robot;
    [r.max_speed_mps, r.max_yaw_rate_rps]
}

/// The policy's control bounds in robot units (m/s, rad/s), through the
/// scenario's position and time scales; `None` for an unbounded policy.
pub fn bounds_in_robot_units(scenario: &Scenario, policy: &Policy) -> Option<[f64; 2]> {
    let p = &scenario.file.policy;
    let b = policy.meta.control_bounds.as_ref()?;
    Some([b[0] * p.position_scale * p.time_scale, b[1] * p.time_scale])
}

/// A note when the policy's bounds stay below the robot's limits (the robot
/// can follow it, but never uses its full speed), else `None`.
pub fn bounds_note(scenario: &Scenario, policy: &Policy) -> Option<String> {
    let b = bounds_in_robot_units(scenario, policy)?;
    let l = robot_limits(scenario);
    (b[0] < l[0] * (1.0 - BOUND_TOLERANCE) || b[1] < l[1] * (1.0 - BOUND_TOLERANCE)).then(|| {
        format!(
            "the policy commands at most {:.3} m/s and {:.3} rad/s, below the robot's limits \
             ({} m/s, {} rad/s): the robot will not use its full speed",
            b[0], b[1], l[0], l[1]
        )
    })
}

/// Refuse a policy whose metadata does not fit the scenario.
pub fn check_policy(scenario: &Scenario, policy: &Policy, path: &Path) -> Result<()> {
    let bad = |message: String| Error::Policy {
        path: path.to_path_buf(),
        message,
    };
    let m = &policy.meta;
    if m.system != "unicycle" {
        return Err(bad(format!(
            "controls the system {:?}; a Husky scenario needs a \"unicycle\" policy",
            m.system
        )));
    }
    if m.state_dim != 3 || m.control_dim != 2 {
        return Err(bad(format!(
            "has state_dim {} and control_dim {}; the unicycle needs 3 (x, y, θ) and 2 (v, ω)",
            m.state_dim, m.control_dim
        )));
    }
    if !m.angle_dims.contains(&2) {
        return Err(bad(
            "does not treat θ (state 2) as an angle (`meta.angle_dims` lacks 2); robot headings \
             are unbounded"
                .into(),
        ));
    }
    let limits = robot_limits(scenario);
    match bounds_in_robot_units(scenario, policy) {
        None => {
            return Err(bad(format!(
                "has no control bounds (`meta.control_bounds` is null): it may command more than \
                 the robot's {} m/s and {} rad/s, and the saturated commands are not what it was \
                 trained with; train it with policy.control_bounds",
                limits[0], limits[1]
            )))
        }
        Some(b) => {
            for (k, (name, unit, field)) in [
                ("speed", "m/s", "robot.max_speed_mps"),
                ("yaw rate", "rad/s", "robot.max_yaw_rate_rps"),
            ]
            .into_iter()
            .enumerate()
            {
                if b[k] > limits[k] * (1.0 + BOUND_TOLERANCE) {
                    return Err(bad(format!(
                        "commands a {name} up to {:.3} {unit} (meta.control_bounds[{k}] with the \
                         scenario's policy scales), more than {field} = {} {unit}: the robot \
                         would saturate where the policy was trained not to",
                        b[k], limits[k]
                    )));
                }
            }
        }
    }
    let s = scenario.file.policy.position_scale;
    let f = &scenario.file.fleet;
    let (lo, hi) = match (&f.uniform, &f.poses) {
        (Some(b), _) => ([b.x_m[0], b.y_m[0]], [b.x_m[1], b.y_m[1]]),
        (None, Some(p)) => {
            let mut lo = [f64::INFINITY; 2];
            let mut hi = [f64::NEG_INFINITY; 2];
            for q in p {
                for d in 0..2 {
                    lo[d] = lo[d].min(q[d]);
                    hi[d] = hi[d].max(q[d]);
                }
            }
            (lo, hi)
        }
        (None, None) => unreachable!("validated"),
    };
    for d in 0..2 {
        let (a, b) = (lo[d] / s, hi[d] / s);
        let tol = 1e-9 * (1.0 + m.domain_high[d].abs());
        if a < m.domain_low[d] - tol || b > m.domain_high[d] + tol {
            return Err(bad(format!(
                "was trained on {} in [{}, {}] (policy units), but the fleet starts in [{}, {}] m \
                 = [{a}, {b}] policy units with policy.position_scale = {s}",
                ["x", "y"][d],
                m.domain_low[d],
                m.domain_high[d],
                lo[d],
                hi[d]
            )));
        }
    }
    let tm = [m.target_mean[0] * s, m.target_mean[1] * s];
    let sm = scenario.file.target.mean_m;
    let gap = (tm[0] - sm[0]).hypot(tm[1] - sm[1]);
    if gap > scenario.file.target.success_radius_m {
        return Err(bad(format!(
            "steers to ({:.3}, {:.3}) m, but the scenario's target.mean_m is ({}, {}) ({gap:.3} m \
             apart, more than target.success_radius_m)",
            tm[0], tm[1], sm[0], sm[1]
        )));
    }
    Ok(())
}

/// Draw (or list) the fleet's initial poses `(x m, y m, yaw rad)` from the
/// scenario's seed.
pub fn initial_poses(scenario: &Scenario, seed: u64) -> Result<Vec<[f64; 3]>> {
    let f = &scenario.file.fleet;
    if let Some(p) = &f.poses {
        return Ok(p.clone());
    }
    let b = f.uniform.as_ref().expect("validated");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out: Vec<[f64; 3]> = Vec::with_capacity(f.count);
    let draw = |rng: &mut ChaCha8Rng, r: [f64; 2]| {
        if r[1] > r[0] {
            rng.random_range(r[0]..r[1])
        } else {
            r[0]
        }
    };
    for _ in 0..f.count {
        let mut tries = 0;
        let mut near_obstacle = 0;
        loop {
            let p = [
                draw(&mut rng, b.x_m),
                draw(&mut rng, b.y_m),
                draw(&mut rng, b.yaw_rad),
            ];
            let clear_of_obstacles = scenario
                .file
                .obstacles
                .iter()
                .all(|o| footprint_distance(o, p[0], p[1]) >= INITIAL_OBSTACLE_CLEARANCE_M);
            let separated = out
                .iter()
                .all(|q| (p[0] - q[0]).hypot(p[1] - q[1]) >= f.min_separation_m);
            if clear_of_obstacles && separated {
                out.push(p);
                break;
            }
            near_obstacle += usize::from(!clear_of_obstacles);
            tries += 1;
            if tries > 10_000 {
                // Blame what rejected the draws: the obstacles, or the spacing.
                return Err(if near_obstacle * 10 >= tries * 9 {
                    Error::invalid(
                        &scenario.path,
                        "fleet.uniform",
                        format!(
                            "a start box not covered by the obstacles: {near_obstacle} of {tries} \
                             draws fell within {INITIAL_OBSTACLE_CLEARANCE_M} m of an obstacle \
                             (robot {} of {})",
                            out.len() + 1,
                            f.count
                        ),
                    )
                } else {
                    Error::invalid(
                        &scenario.path,
                        "fleet.min_separation_m",
                        format!(
                            "a separation that {} robots can keep in the fleet.uniform box \
                             (clear of obstacles); {} m is too large",
                            f.count, f.min_separation_m
                        ),
                    )
                });
            }
        }
    }
    Ok(out)
}

/// Median distance to the mean of `n` samples from the target Gaussian.
pub fn target_reference_median(scenario: &Scenario, seed: u64, n: usize) -> f64 {
    let t = &scenario.file.target;
    let c = t.covariance_m2;
    // Cholesky of [[a, b], [b, d]].
    let l11 = c[0][0].sqrt();
    let l21 = c[0][1] / l11;
    let l22 = (c[1][1] - l21 * l21).max(0.0).sqrt();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7a26_e7a2_d15c_0001);
    let d: Vec<f64> = (0..n)
        .map(|_| {
            let z1: f64 = rng.sample(rand_distr::StandardNormal);
            let z2: f64 = rng.sample(rand_distr::StandardNormal);
            let dx = l11 * z1;
            let dy = l21 * z1 + l22 * z2;
            dx.hypot(dy)
        })
        .collect();
    crate::report::median(&d)
}

/// A world built from a scenario, ready to run.
pub struct RunSetup {
    /// The scenario.
    pub scenario: Scenario,
    /// Seed in effect.
    pub seed: u64,
    /// The world with ground, obstacles and robots.
    pub world: SimWorld,
    /// Initial poses `(x, y, yaw)`.
    pub initial: Vec<[f64; 3]>,
    /// The static scene for observers.
    pub scene: SceneInfo,
}

/// Robot parameters from a scenario.
pub fn robot_params(scenario: &Scenario) -> RobotParams {
    let r = &scenario.file.robot;
    RobotParams {
        wheel_joints: r.wheel_joints.clone(),
        friction: r.wheel_friction,
        linear_damping: r.linear_damping,
        angular_damping: r.angular_damping,
        mass_scale: r.mass_scale,
        motor_max_torque_nm: r.motor_max_torque_nm,
        motor_factor: r.motor_factor,
        robot_collisions: scenario.file.world.robot_collisions,
    }
}

/// Load the robot model, build the world and place the fleet.
pub fn build(scenario: &Scenario, seed: u64) -> Result<RunSetup> {
    if !scenario.urdf_path.is_file() {
        return Err(crate::config::scenario::missing_file(
            &scenario.path,
            "robot.urdf",
            &scenario.urdf_path,
        ));
    }
    let model = RobotModel::load(&scenario.urdf_path, &robot_params(scenario))?;
    let r = &scenario.file.robot;
    let drive = DiffDrive {
        wheel_radius_m: model.wheel_radius_m,
        track_m: model.track_m,
        effective_track_factor: r.effective_track_factor,
        max_speed_mps: r.max_speed_mps,
        max_yaw_rate_rps: r.max_yaw_rate_rps,
    };
    let initial = initial_poses(scenario, seed)?;
    let mut world = SimWorld::new(&scenario.file.world, model, drive);
    for (i, o) in scenario.file.obstacles.iter().enumerate() {
        let name = o.name.clone().unwrap_or_else(|| format!("obstacle_{i}"));
        world.add_obstacle(o, name, &scenario.path, &format!("obstacles[{i}]"))?;
    }
    for p in &initial {
        world.spawn_robot(p[0], p[1], p[2]);
    }
    let name = world.model.name.clone();
    let scene = SceneInfo {
        name: scenario.name.clone(),
        robot_names: (0..initial.len()).map(|i| format!("{name}_{i}")).collect(),
        robot_geometry: world.model.geometry.clone(),
        obstacles: world.obstacles.clone(),
        target_xy: scenario.file.target.mean_m,
        success_radius: scenario.file.target.success_radius_m,
        ground_half_extent: scenario.file.world.ground_half_extent_m,
        control_rate_hz: scenario.file.control_rate_hz,
        ticks: scenario.ticks,
        slide_filter: scenario.file.safety.slide_filter,
    };
    Ok(RunSetup {
        scenario: scenario.clone(),
        seed,
        world,
        initial,
        scene,
    })
}

/// Options of [`run_loop`].
#[derive(Debug, Clone, Copy)]
pub struct RunOptions {
    /// Run the ideal unicycle beside the physics.
    pub kinematic: bool,
    /// Show a progress bar on a terminal.
    pub progress: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            kinematic: true,
            progress: false,
        }
    }
}

/// The result of a run.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The report (partial when interrupted).
    pub report: RunReport,
    /// Whether Ctrl-C (or [`interrupt::request`]) stopped the run early.
    pub interrupted: bool,
}

fn notify_all(
    observers: &mut [&mut dyn RunObserver],
    builder: &mut ReportBuilder,
    mut f: impl FnMut(&mut dyn RunObserver) -> Result<()>,
) -> Result<()> {
    f(builder)?;
    for o in observers.iter_mut() {
        f(&mut **o)?;
    }
    Ok(())
}

/// Run the closed loop on a built world. Observers see `on_start`, one
/// `on_tick` per control tick with that tick's events after it, and always
/// `on_finish` (also after an error or an interrupt).
pub fn run_loop(
    setup: &mut RunSetup,
    commander: &mut dyn Commander,
    observers: &mut [&mut dyn RunObserver],
    opts: RunOptions,
) -> Result<RunOutcome> {
    let mut builder = ReportBuilder::new();
    let result = run_inner(setup, commander, observers, &mut builder, opts);
    let mut finish_err = None;
    for o in observers.iter_mut() {
        if let Err(e) = o.on_finish() {
            finish_err.get_or_insert(e);
        }
    }
    let (interrupted, timing) = result?;
    if let Some(e) = finish_err {
        return Err(e);
    }
    let sc = &setup.scenario;
    let report = builder.build(ReportMeta {
        scenario: sc.name.clone(),
        scenario_path: sc.path.display().to_string(),
        policy: commander.describe(),
        seed: setup.seed,
        completed: !interrupted,
        control_rate_hz: sc.file.control_rate_hz,
        timestep_s: sc.file.world.timestep_s,
        effective_track_factor: sc.file.robot.effective_track_factor,
        target: TargetReport {
            mean_m: sc.file.target.mean_m,
            covariance_m2: sc.file.target.covariance_m2,
            success_radius_m: sc.file.target.success_radius_m,
            reference_median_distance_m: target_reference_median(sc, setup.seed, 20_000),
        },
        timing,
    });
    Ok(RunOutcome {
        report,
        interrupted,
    })
}

fn run_inner(
    setup: &mut RunSetup,
    commander: &mut dyn Commander,
    observers: &mut [&mut dyn RunObserver],
    builder: &mut ReportBuilder,
    opts: RunOptions,
) -> Result<(bool, Timing)> {
    let n = setup.initial.len();
    let sc = &setup.scenario;
    let world = &mut setup.world;
    let scene = &setup.scene;
    let target = sc.file.target.mean_m;
    let radius = sc.file.target.success_radius_m;
    let period = sc.control_dt();
    let steps_per_tick = sc.steps_per_tick;
    let ticks = sc.ticks;
    let n_obs = world.obstacle_count();
    let drive = world.drive;

    let rows = if opts.kinematic { 2 * n } else { n };
    let mut states = vec![0.0f64; rows * 3];
    let mut controls = vec![0.0f64; rows * 2];
    let mut yaw_cont: Vec<f64> = setup.initial.iter().map(|p| p[2]).collect();
    let mut kin: Vec<UnicycleState> = if opts.kinematic {
        setup
            .initial
            .iter()
            .map(|p| UnicycleState {
                x: p[0],
                y: p[1],
                theta: p[2],
            })
            .collect()
    } else {
        Vec::new()
    };
    let mut frames: Vec<RobotFrame> = Vec::with_capacity(n);
    let mut touching = vec![false; n * n_obs];
    let mut was_touching = vec![false; n * n_obs];
    let mut succeeded = vec![false; n];
    let mut tipped = vec![false; n];
    let mut met_footprint = vec![false; n];
    // Per kinematic unicycle: it has been inside an obstacle's footprint.
    let mut kin_inside = vec![false; kin.len()];
    // Per row (robots, then kinematic unicycles): the filter changed this tick's command.
    let mut filtered = vec![false; rows];
    let mut events: Vec<RunEvent> = Vec::new();

    let dist = |x: f64, y: f64| (x - target[0]).hypot(y - target[1]);
    let read_frame = |world: &SimWorld, i: usize, cmd: (f64, f64), speeds: [f64; 4]| {
        let pose = world.base_pose3(i);
        RobotFrame {
            base: pose,
            wheel_angles: world.wheel_angles(i),
            cmd_v: cmd.0,
            cmd_omega: cmd.1,
            wheel_speeds: speeds,
            distance_to_target: dist(pose.translation[0], pose.translation[1]),
            filtered: false,
        }
    };
    let filter = SlideFilter::new(&sc.file.safety, &sc.file.obstacles);

    // Tick 0.
    for i in 0..n {
        frames.push(read_frame(world, i, (0.0, 0.0), [0.0; 4]));
        succeeded[i] = frames[i].distance_to_target <= radius;
    }
    notify_all(observers, builder, |o| {
        o.on_start(
            scene,
            &TickFrame {
                tick: 0,
                time_s: 0.0,
                robots: &frames,
                kinematic: &kin,
            },
        )
    })?;

    let progress = if opts.progress {
        let pb = indicatif::ProgressBar::new(ticks);
        pb.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {msg} [{bar:30}] {pos}/{len} ticks, {elapsed} (eta {eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        pb.set_message(sc.name.clone());
        Some(pb)
    } else {
        None
    };

    let start = Instant::now();
    let mut steps_done: u64 = 0;
    let mut interrupted = false;
    for k in 0..ticks {
        if interrupt::requested() {
            interrupted = true;
            break;
        }
        let t = k as f64 * period;
        // 1. observe.
        for i in 0..n {
            let (x, y, yaw, _) = world.planar(i);
            yaw_cont[i] += wrap_angle(yaw - yaw_cont[i]);
            states[3 * i] = x;
            states[3 * i + 1] = y;
            states[3 * i + 2] = yaw_cont[i];
        }
        for (j, u) in kin.iter().enumerate() {
            let r = n + j;
            states[3 * r] = u.x;
            states[3 * r + 1] = u.y;
            states[3 * r + 2] = u.theta;
        }
        // 2. one batched call.
        commander.command(t, &states, &mut controls);
        // 3-4. saturate (and with the slide filter, filter and saturate
        // again: its turn may ask for more than the limit), map, motors.
        // `controls` then holds the commands every row is driven with.
        for (r, changed) in filtered.iter_mut().enumerate() {
            let (mut v, mut w) = drive.saturate(controls[2 * r], controls[2 * r + 1]);
            if let Some(f) = &filter {
                let pose = [states[3 * r], states[3 * r + 1], states[3 * r + 2]];
                let (fv, fw, c) = f.apply(pose, v, w);
                (v, w) = drive.saturate(fv, fw);
                *changed = c;
            }
            controls[2 * r] = v;
            controls[2 * r + 1] = w;
        }
        for i in 0..n {
            let (v, w) = (controls[2 * i], controls[2 * i + 1]);
            let speeds = world.set_command(i, v, w);
            frames[i].cmd_v = v;
            frames[i].cmd_omega = w;
            frames[i].wheel_speeds = speeds;
            frames[i].filtered = filtered[i];
        }
        // 5. physics.
        for _ in 0..steps_per_tick {
            world.step();
            if n_obs > 0 {
                world.mark_obstacle_contacts(&mut touching);
            }
        }
        steps_done += steps_per_tick as u64;
        for (u, c) in kin.iter_mut().zip(controls[2 * n..].chunks_exact(2)) {
            let s = unicycle_step([u.x, u.y, u.theta], c[0], c[1], period);
            *u = UnicycleState {
                x: s[0],
                y: s[1],
                theta: s[2],
            };
        }
        // 6. frames and events.
        let time_s = (k + 1) as f64 * period;
        events.clear();
        for (j, u) in kin.iter().enumerate() {
            if kin_inside[j] {
                continue;
            }
            // The centre at the tick's end, against the exact footprint.
            let inside = sc
                .file
                .obstacles
                .iter()
                .zip(&world.obstacles)
                .find(|(o, _)| footprint_distance(o, u.x, u.y) < 0.0);
            if let Some((_, info)) = inside {
                kin_inside[j] = true;
                events.push(RunEvent::KinematicInsideObstacle {
                    robot: j,
                    obstacle: info.name.clone(),
                    time_s,
                });
            }
        }
        for i in 0..n {
            let f = RobotFrame {
                filtered: frames[i].filtered,
                ..read_frame(
                    world,
                    i,
                    (frames[i].cmd_v, frames[i].cmd_omega),
                    frames[i].wheel_speeds,
                )
            };
            frames[i] = f;
            if !succeeded[i] && f.distance_to_target <= radius {
                succeeded[i] = true;
                events.push(RunEvent::EnteredSuccessRadius { robot: i, time_s });
            }
            if !met_footprint[i] && f.filtered {
                met_footprint[i] = true;
                // At the start of the tick whose command it changed.
                events.push(RunEvent::SlideFilterEngaged {
                    robot: i,
                    time_s: t,
                });
            }
            if !tipped[i] && world.planar(i).3 < TIP_OVER_UP_Z {
                tipped[i] = true;
                events.push(RunEvent::TippedOver { robot: i, time_s });
            }
            for o in 0..n_obs {
                let idx = i * n_obs + o;
                if touching[idx] && !was_touching[idx] {
                    events.push(RunEvent::ObstacleContact {
                        robot: i,
                        obstacle: world.obstacles[o].name.clone(),
                        time_s,
                    });
                }
            }
        }
        if n_obs > 0 {
            std::mem::swap(&mut touching, &mut was_touching);
            touching.iter_mut().for_each(|b| *b = false);
        }
        let frame = TickFrame {
            tick: k + 1,
            time_s,
            robots: &frames,
            kinematic: &kin,
        };
        notify_all(observers, builder, |o| o.on_tick(&frame))?;
        for e in &events {
            notify_all(observers, builder, |o| o.on_event(e, scene))?;
        }
        if let Some(pb) = &progress {
            if k % 20 == 0 {
                pb.set_position(k + 1);
            }
        }
    }
    if let Some(pb) = progress {
        pb.finish_and_clear();
    }
    let wall_s = start.elapsed().as_secs_f64();
    let sim_s = steps_done as f64 * sc.file.world.timestep_s;
    let steps_per_s = steps_done as f64 / wall_s.max(1e-12);
    Ok((
        interrupted,
        Timing {
            wall_s,
            physics_steps: steps_done,
            steps_per_s,
            robot_steps_per_s: steps_per_s * n as f64,
            real_time_factor: sim_s / wall_s.max(1e-12),
        },
    ))
}

/// Load a scenario (with an optional seed override), its policy, check that
/// they fit, build the world and run it. The library form of `husky-sim run`
/// without the recording and without writing files.
pub fn run_scenario(
    path: &Path,
    seed: Option<u64>,
    observers: &mut [&mut dyn RunObserver],
) -> Result<RunOutcome> {
    let scenario = Scenario::load(path)?;
    let (mut setup, mut commander) = prepare(&scenario, seed)?;
    run_loop(&mut setup, &mut commander, observers, RunOptions::default())
}

/// Load and check the policy of a scenario, then build the world: everything
/// that can fail on bad input, before anything runs or is written.
pub fn prepare(scenario: &Scenario, seed: Option<u64>) -> Result<(RunSetup, PolicyCommander)> {
    let seed = seed.unwrap_or(scenario.file.seed);
    if !scenario.policy_path.is_file() {
        return Err(crate::config::scenario::missing_file(
            &scenario.path,
            "policy.file",
            &scenario.policy_path,
        ));
    }
    let policy = Policy::load(&scenario.policy_path)?;
    check_policy(scenario, &policy, &scenario.policy_path)?;
    let setup = build(scenario, seed)?;
    let p = &scenario.file.policy;
    let commander = PolicyCommander::new(
        policy,
        scenario.policy_path.clone(),
        p.position_scale,
        p.time_scale,
    );
    Ok((setup, commander))
}
