//! The closed loop of `husky-sim run`, usable as a library:
//! [`run_scenario`] loads a scenario and its policy, checks that they fit,
//! builds the world and runs it, returning the [`RunReport`].
//!
//! Each control tick:
//! 1. read every robot's base pose (x, y, yaw; yaw unwrapped over time);
//! 2. one batched [`Commander::command`] call for all robots, the physical
//!    ones and the kinematic-mode unicycles together (for a policy: map to the
//!    policy's coordinates, one `Policy::act_batch`, map back); where a
//!    crowd is steered ([`crate::sim::crowd`]) the positions it sees are
//!    shifted: by each robot's slot offset until the horizon, a slot's seek
//!    driving it after (`after_horizon = "pack"`, [`crate::sim::pack`]), or
//!    by the re-centring offset past the horizon (`"recentre"`);
//! 3. saturate |v| ≤ max_speed, |ω| ≤ max_yaw_rate; with `[safety]`, the
//!    slide filter ([`crate::sim::safety`]) then turns a robot whose
//!    look-ahead point is in an obstacle's grown footprint along it, and the
//!    result is saturated again (this command is what is recorded);
//! 4. diff-drive mapping to wheel speeds and wheel motors;
//! 5. `steps_per_tick` physics steps (obstacle contacts checked every step);
//!    the unicycles advance exactly over the same period;
//! 6. observers get the frame, then the tick's events.

pub use crate::sim::commander::{Commander, ConstantCommander, PolicyCommander};
pub use crate::sim::events::TIP_OVER_UP_Z;
pub use crate::sim::setup::{
    bounds_note, build, check_policy, horizon_note, initial_poses, notes, prepare, reentry_note,
    robot_params, target_note, target_reach_note, target_reference_median, RunSetup,
};

use crate::config::scenario::{Scenario, WheelModel};
use crate::error::Result;
use crate::geom::wrap_angle;
use crate::interrupt;
use crate::report::{CrowdMeta, ReportBuilder, ReportMeta, RunReport, TargetReport, Timing};
use crate::sim::avoidance::{HeadOnTurns, ObstacleAvoidance};
use crate::sim::crowd::CrowdSteering;
use crate::sim::doorways::DoorwayQueues;
use crate::sim::drive::unicycle_step;
use crate::sim::events::EventDetector;
use crate::sim::observe::{RobotFrame, RunEvent, RunObserver, TickFrame, UnicycleState};
use crate::sim::reentry::ScheduleReentry;
use crate::sim::safety::SlideFilter;
use crate::sim::separation::{SeparationFilter, EXACT_MOTION_CLOSING_MPS};
use crate::sim::world::SimWorld;
use std::path::Path;
use std::time::Instant;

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
    let (interrupted, timing, crowd) = result?;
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
        effective_track_factor: sc.file.robot.effective_track_factor(),
        wheel_model: sc.file.robot.wheel_model(),
        target: TargetReport {
            mean_m: sc.file.target.mean_m,
            covariance_m2: sc.file.target.covariance_m2,
            success_radius_m: sc.file.target.success_radius_m,
            reference_median_distance_m: target_reference_median(sc, setup.seed, 20_000),
        },
        timing,
        crowd,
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
) -> Result<(bool, Timing, CrowdMeta)> {
    let n = setup.initial.len();
    let sc = &setup.scenario;
    let world = &mut setup.world;
    let scene = &setup.scene;
    let target = sc.file.target.mean_m;
    let period = sc.control_dt();
    let steps_per_tick = sc.steps_per_tick;
    let ticks = sc.ticks;
    let has_obstacles = world.obstacle_count() > 0;
    let drive = world.drive;

    // Rows of the batched call: the robots, then (in kinematic mode) their
    // twins in the same order. Each robot's yaw is unwrapped over time, so
    // the policy sees a continuous heading.
    let mut yaw_unwrapped: Vec<f64> = setup.initial.iter().map(|p| p[2]).collect();
    let mut twins: Vec<UnicycleState> = if opts.kinematic {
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
    let rows = n + twins.len();
    let mut states = vec![0.0f64; rows * 3];
    let mut controls = vec![0.0f64; rows * 2];
    let mut filtered = vec![false; rows];
    let mut detector = EventDetector::new(
        n,
        twins.len(),
        &sc.file.obstacles,
        world.obstacles.iter().map(|o| o.name.clone()).collect(),
        sc.file.target.success_radius_m,
    );
    let mut events: Vec<RunEvent> = Vec::new();

    // Robot i's pose at a tick's end, with the tick's command (and the
    // layers' flags) kept from `commanded`; the detector fills in the rest.
    let read_frame = |world: &SimWorld, i: usize, commanded: &RobotFrame| {
        let pose = world.base_pose3(i);
        let [x, y, _] = pose.translation;
        RobotFrame {
            base: pose,
            wheel_angles: world.wheel_angles(i),
            distance_to_target: (x - target[0]).hypot(y - target[1]),
            speed_reversals: 0,
            touching_robot: false,
            ..*commanded
        }
    };
    let at_rest = RobotFrame {
        base: crate::sim::observe::Pose3::IDENTITY,
        wheel_angles: [0.0; 4],
        cmd_v: 0.0,
        cmd_omega: 0.0,
        policy_cmd_v: 0.0,
        wheel_speeds: [0.0; 4],
        distance_to_target: 0.0,
        filtered: false,
        speed_reversals: 0,
        separated: false,
        avoided: false,
        following: false,
        waiting: false,
        touching_robot: false,
    };
    // The robots' footprint reach (their half diagonal), where there are
    // robots.
    let reach = (n > 0).then(|| world.footprint(0).reach());
    let mut avoidance = reach.and_then(|reach| {
        ObstacleAvoidance::new(
            &sc.file.avoidance,
            &sc.file.obstacles,
            reach,
            target,
            drive.max_speed_mps,
            rows,
        )
    });
    let mut avoided = vec![false; rows];
    let mut policy_v = vec![0.0; rows];
    // Each row's policy clock: the run's time, held while the avoidance
    // has the robot follow a boundary.
    let mut clocks = vec![0.0f64; rows];
    let filter = SlideFilter::new(&sc.file.safety, &sc.file.obstacles);
    let robots_collide = sc.file.world.robot_collisions;
    // One layer for the robots and one for the twins (each keeps which of
    // its robots are backing off).
    let mut separation = (n > 0 && sc.file.separation.active(robots_collide)).then(|| {
        let layer = SeparationFilter::new(
            &sc.file.separation,
            world.footprint(0),
            [drive.max_speed_mps, drive.max_yaw_rate_rps],
            period,
            target,
        )
        .with_relaxed_closing(match sc.file.robot.wheel_model() {
            WheelModel::Contact => EXACT_MOTION_CLOSING_MPS,
            WheelModel::Joints => 0.0,
        });
        // The twins get the robots' layer, so the transfer gap compares
        // like with like.
        (layer.clone(), layer)
    });
    let mut separated = vec![false; rows];
    // The doorways' queues, for the robots and for the twins.
    let mut doorways = avoidance
        .as_ref()
        .filter(|_| separation.is_some() && sc.file.separation.queue_at_doorways)
        .zip(reach)
        .and_then(|(a, reach)| {
            let limits = [drive.max_speed_mps, drive.max_yaw_rate_rps];
            let queues = |rows| DoorwayQueues::new(a, reach, limits, period, rows);
            Some((queues(n)?, queues(rows - n)?))
        });
    // Robots that can collide and follow one boundary head-on: the later
    // turns back (for the robots, and for the twins).
    let mut head_on = reach
        .filter(|_| avoidance.is_some() && separation.is_some())
        .map(|reach| {
            (
                HeadOnTurns::new(reach, n),
                HeadOnTurns::new(reach, rows - n),
            )
        });
    // Per row: whether it follows a boundary, and whether it waits for a
    // doorway (either holds its policy clock).
    let mut follows = vec![false; rows];
    let mut waiting = vec![false; rows];
    // The re-centring servo or the slots, for the robots and for the twins.
    let mut crowd = commander.horizon_s().and_then(|from_s| {
        let limits = [drive.max_speed_mps, drive.max_yaw_rate_rps];
        CrowdSteering::of_scenario(sc, n, rows, world.planar_extent(0), from_s, limits)
    });
    // A packed fleet's robots need no re-entry: past its horizon the seek
    // drives a delayed robot onto its slot, while set back onto the
    // schedule it would be left to the learned field, which can stand still
    // for good at a state it never saw in training (turned away from its
    // slot beside an obstacle).
    let packed = crowd.as_ref().is_some_and(|c| c.slots().is_some());
    let mut reentry = commander
        .schedule()
        .filter(|_| avoidance.is_some() && sc.file.avoidance.schedule_reentry && !packed)
        .map(|schedule| ScheduleReentry::new(schedule.clone(), rows, period));
    let mut reentries: Vec<RunEvent> = Vec::new();

    // Tick 0.
    let mut frames: Vec<RobotFrame> = (0..n).map(|i| read_frame(world, i, &at_rest)).collect();
    detector.start(&frames);
    notify_all(observers, builder, |o| {
        o.on_start(
            scene,
            &TickFrame {
                tick: 0,
                time_s: 0.0,
                robots: &frames,
                kinematic: &twins,
                recentre_offset_m: crowd.as_ref().and_then(CrowdSteering::recentre_offset),
                slots: crowd.as_ref().and_then(CrowdSteering::slots),
            },
        )
    })?;

    let progress = opts.progress.then(|| progress_bar(ticks, &sc.name));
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
        let (robot_rows, twin_rows) = states.split_at_mut(3 * n);
        for (i, (yaw_c, s)) in yaw_unwrapped
            .iter_mut()
            .zip(robot_rows.chunks_exact_mut(3))
            .enumerate()
        {
            let (x, y, yaw, _) = world.planar(i);
            *yaw_c += wrap_angle(yaw - *yaw_c);
            s.copy_from_slice(&[x, y, *yaw_c]);
        }
        for (u, s) in twins.iter().zip(twin_rows.chunks_exact_mut(3)) {
            s.copy_from_slice(&[u.x, u.y, u.theta]);
        }
        // 2. one batched call (re-centred or slotted: on shifted positions);
        // past the horizon the slots' seek drives the robots.
        if let Some(crowd) = &mut crowd {
            commander.command(&clocks, crowd.shown(&clocks, &states), &mut controls);
            crowd.steer(&clocks, &states, &mut controls);
        } else {
            commander.command(&clocks, &states, &mut controls);
        }
        // Robots with slots go round obstacles towards their own.
        if let (Some(a), Some([robots, twins])) = (
            &mut avoidance,
            crowd.as_ref().and_then(CrowdSteering::goals),
        ) {
            a.set_goals(0, robots);
            a.set_goals(n, twins);
        }
        // 3-4. saturate (and with the slide filter, filter and saturate
        // again: its turn may ask for more than the limit), map, motors.
        // `controls` then holds the commands every row is driven with.
        for (row, (c, s)) in controls
            .chunks_exact_mut(2)
            .zip(states.chunks_exact(3))
            .enumerate()
        {
            let (mut v, mut w) = drive.saturate(c[0], c[1]);
            policy_v[row] = v;
            follows[row] = false;
            if let Some(a) = &mut avoidance {
                let out = a.apply(row, [s[0], s[1], s[2]], v, w);
                (v, w) = drive.saturate(out.v, out.omega);
                avoided[row] = out.changed;
                follows[row] = a.holds_clock(row);
            }
            c.copy_from_slice(&[v, w]);
        }
        if let (Some(a), Some((robot_turns, twin_turns))) = (&mut avoidance, &mut head_on) {
            let (robot_states, twin_states) = states.split_at(3 * n);
            robot_turns.apply(a, 0, robot_states, t);
            twin_turns.apply(a, n, twin_states, t);
        }
        // Robots that can collide take a doorway in turn.
        if let (Some((robot_queues, twin_queues)), Some(a)) = (&mut doorways, &avoidance) {
            let (robot_states, twin_states) = states.split_at(3 * n);
            let (robot_controls, twin_controls) = controls.split_at_mut(2 * n);
            let (robot_waits, twin_waits) = waiting.split_at_mut(n);
            robot_queues.apply(robot_states, |r| a.goal(r), robot_controls, robot_waits);
            twin_queues.apply(twin_states, |r| a.goal(n + r), twin_controls, twin_waits);
        }
        for (row, ((c, s), changed)) in controls
            .chunks_exact_mut(2)
            .zip(states.chunks_exact(3))
            .zip(&mut filtered)
            .enumerate()
        {
            let (mut v, mut w) = (c[0], c[1]);
            let clock_held = follows[row] || waiting[row];
            if !clock_held {
                clocks[row] += period;
            }
            if let Some(r) = &mut reentry {
                let time_left_s = (ticks - k - 1) as f64 * period;
                let intervened = clock_held || avoided[row];
                // Where the policy sees the robot: its distance to the
                // target is the one the schedule measures.
                let seen = crowd
                    .as_ref()
                    .map_or(s, |c| &c.last_shown()[3 * row..3 * row + 3]);
                let set_back = r.after_tick(
                    row,
                    intervened,
                    &mut clocks[row],
                    [seen[0], seen[1]],
                    time_left_s,
                );
                // The twins (rows >= n) re-enter as their robots do, and
                // without an event of their own.
                if let (Some(back), true) = (set_back, row < n) {
                    reentries.push(RunEvent::ScheduleReentered {
                        robot: row,
                        time_s: t + period,
                        distance_m: (s[0] - target[0]).hypot(s[1] - target[1]),
                        clock_s: back.to_s,
                    });
                }
            }
            if let Some(f) = &filter {
                let (fv, fw, hit) = f.apply([s[0], s[1], s[2]], v, w);
                (v, w) = drive.saturate(fv, fw);
                *changed = hit;
            }
            c.copy_from_slice(&[v, w]);
        }
        // The robots yield to each other, and the twins to each other.
        if let Some((robot_layer, twin_layer)) = &mut separation {
            let (robot_states, twin_states) = states.split_at(3 * n);
            let (robot_controls, twin_controls) = controls.split_at_mut(2 * n);
            let (robot_flags, twin_flags) = separated.split_at_mut(n);
            // Robots with slots are in each other's way towards their own.
            if let Some([robots, twins]) = crowd.as_ref().and_then(CrowdSteering::goals) {
                robot_layer.set_goals(robots);
                twin_layer.set_goals(twins);
            }
            // Along a boundary, the robot behind gives way.
            if let Some(a) = &avoidance {
                robot_layer.set_following((0..n).map(|row| a.follows_boundary(row)));
                twin_layer.set_following((n..rows).map(|row| a.follows_boundary(row)));
            }
            // At a doorway, the robot whose turn it is has the way.
            if let Some((robot_queues, twin_queues)) = &doorways {
                robot_layer.set_passing((0..n).map(|r| robot_queues.passes(r)));
                twin_layer.set_passing((0..rows - n).map(|r| twin_queues.passes(r)));
            }
            robot_layer.apply(robot_states, robot_controls, robot_flags);
            twin_layer.apply(twin_states, twin_controls, twin_flags);
        }
        for (i, f) in frames.iter_mut().enumerate() {
            let (v, w) = (controls[2 * i], controls[2 * i + 1]);
            let speeds = world.set_command(i, v, w);
            (f.cmd_v, f.cmd_omega, f.wheel_speeds) = (v, w, speeds);
            (f.filtered, f.separated) = (filtered[i], separated[i]);
            f.avoided = avoided[i];
            f.policy_cmd_v = policy_v[i];
            f.following = avoidance.as_ref().is_some_and(|a| a.holds_clock(i));
            f.waiting = waiting[i];
        }
        // 5. physics, and the twins over the same period.
        if robots_collide && n > 1 {
            // One world: step it and look for robot-robot contacts each step.
            for _ in 0..steps_per_tick {
                world.advance(1, has_obstacles.then(|| detector.contacts_mut()));
                world.mark_robot_contacts(detector.robot_contacts_mut());
            }
        } else {
            world.advance(
                steps_per_tick,
                has_obstacles.then(|| detector.contacts_mut()),
            );
        }
        steps_done += steps_per_tick as u64;
        for (u, c) in twins.iter_mut().zip(controls[2 * n..].chunks_exact(2)) {
            let [x, y, theta] = unicycle_step([u.x, u.y, u.theta], c[0], c[1], period);
            *u = UnicycleState { x, y, theta };
        }
        // 6. frames and events.
        let time_s = (k + 1) as f64 * period;
        // (`detect` fills in the reversal counts.)
        for (i, f) in frames.iter_mut().enumerate() {
            *f = read_frame(world, i, f);
        }
        let up_z = |i: usize| world.planar(i).3;
        detector.detect(t, time_s, &mut frames, up_z, &twins, &mut events);
        events.append(&mut reentries);
        let frame = TickFrame {
            tick: k + 1,
            time_s,
            robots: &frames,
            kinematic: &twins,
            recentre_offset_m: crowd.as_ref().and_then(CrowdSteering::recentre_offset),
            slots: None,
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
        crowd.map(|c| c.summary()).unwrap_or_default(),
    ))
}

/// A terminal progress bar over the run's ticks.
fn progress_bar(ticks: u64, name: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(ticks);
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} {msg} [{bar:30}] {pos}/{len} ticks, {elapsed} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    pb.set_message(name.to_string());
    pb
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
