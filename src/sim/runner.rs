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

pub use crate::sim::commander::{Commander, ConstantCommander, PolicyCommander};
pub use crate::sim::setup::{
    bounds_note, build, check_policy, initial_poses, prepare, robot_params,
    target_reference_median, RunSetup,
};

use crate::config::scenario::{footprint_distance, Scenario};
use crate::error::Result;
use crate::geom::wrap_angle;
use crate::interrupt;
use crate::report::{ReportBuilder, ReportMeta, RunReport, TargetReport, Timing};
use crate::sim::drive::unicycle_step;
use crate::sim::observe::{RobotFrame, RunEvent, RunObserver, TickFrame, UnicycleState};
use crate::sim::safety::SlideFilter;
use crate::sim::world::SimWorld;
use std::path::Path;
use std::time::Instant;

/// A robot counts as tipped over when its up axis' world-Z component drops
/// below this (60° from vertical).
pub const TIP_OVER_UP_Z: f64 = 0.5;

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
