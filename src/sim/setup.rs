//! Everything of a run that can fail on bad input, before anything runs:
//! the policy checked against the scenario and the robot, the fleet's
//! initial poses drawn, the robot model loaded and the world built.

use crate::config::scenario::{
    footprint_distance, AfterHorizon, Scenario, INITIAL_OBSTACLE_CLEARANCE_M,
};
use crate::config::train::TrainConfig;
use crate::control::policy::Policy;
use crate::error::{Error, Result};
use crate::report::distribution::gaussian_samples;
use crate::sim::commander::{Commander, PolicyCommander};
use crate::sim::drive::DiffDrive;
use crate::sim::observe::SceneInfo;
use crate::sim::robot::{RobotModel, RobotParams};
use crate::sim::separation::Footprint;
use crate::sim::world::SimWorld;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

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

/// Everything worth telling before a run that is not wrong enough to refuse:
/// the notes below, in order.
pub fn notes(setup: &RunSetup, commander: &PolicyCommander) -> Vec<String> {
    let scenario = &setup.scenario;
    [
        bounds_note(scenario, commander.policy()),
        reentry_note(scenario, commander),
        target_note(scenario, commander.policy()),
        target_reach_note(setup),
        horizon_note(scenario, commander),
    ]
    .into_iter()
    .flatten()
    .collect()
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

/// A note when the avoidance's schedule re-entry is asked for but the
/// commander has no schedule (a policy file whose training config cannot be
/// read), else `None`.
pub fn reentry_note(scenario: &Scenario, commander: &dyn Commander) -> Option<String> {
    let f = &scenario.file;
    let asked = f.avoidance.active(!f.obstacles.is_empty()) && f.avoidance.schedule_reentry;
    (asked && commander.schedule().is_none()).then(|| {
        format!(
            "{}: its `meta.train_config_toml` is not a readable training config with a cost on \
             (x, y), so robots the avoidance delays do not re-enter its schedule",
            commander.describe()
        )
    })
}

/// A note when the run ends before the policy's horizon (in robot time),
/// else `None`: its robots may still be on their way, and the figures are
/// of a journey cut short.
pub fn horizon_note(scenario: &Scenario, commander: &dyn Commander) -> Option<String> {
    let horizon = commander.horizon_s()?;
    let duration = scenario.file.duration_s;
    (duration < horizon).then(|| {
        format!(
            "the run ends at duration_s = {duration} s, before {}'s horizon ({horizon:.1} s: \
             meta.horizon_s / policy.time_scale): robots may still be on their way",
            commander.describe()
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
    // An unreadable stored config only costs the schedule re-entry (see
    // `reentry_note`); a readable one that contradicts the metadata means
    // an edited file, which eval refuses too.
    let stored = TrainConfig::from_toml_str(&m.train_config_toml, path).ok();
    if let Some(config) = &stored {
        policy.check_stored_config(config, path)?;
    }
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
    let (lo, hi) = scenario.file.fleet.start_box();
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
    let (tm, policy_cov) = policy_target_m(scenario, policy, stored.as_ref());
    let t = &scenario.file.target;
    let sm = t.mean_m;
    let gap = (tm[0] - sm[0]).hypot(tm[1] - sm[1]);
    // Farther apart than either target's spread along its major axis, the
    // policy aims at another target, whatever the success radius (a radius
    // of 20 m passed a policy steering 15 m off).
    let spread = major_std(policy_cov).max(major_std(t.covariance_m2));
    if gap > spread {
        return Err(bad(format!(
            "steers to ({:.3}, {:.3}) m, but the scenario's target.mean_m is ({}, {}) ({gap:.3} m \
             apart, more than the targets' spread along their major axes, {spread:.3} m): train \
             a policy for this target (husky-sim train --scenario)",
            tm[0], tm[1], sm[0], sm[1]
        )));
    }
    Ok(())
}

/// The standard deviation along a covariance's major axis.
fn major_std(covariance: [[f64; 2]; 2]) -> f64 {
    crate::geom::symmetric_eigenvalues(covariance)
        .1
        .max(0.0)
        .sqrt()
}

/// The policy's p_target in (x, y), robot metres: its mean and covariance
/// (the correlation from its `stored` training config; 0 where that cannot
/// be read).
fn policy_target_m(
    scenario: &Scenario,
    policy: &Policy,
    stored: Option<&TrainConfig>,
) -> ([f64; 2], [[f64; 2]; 2]) {
    let m = &policy.meta;
    let s = scenario.file.policy.position_scale;
    let rho = stored.map_or(0.0, |c| c.target.correlation_xy);
    let (sx, sy) = (m.target_std[0] * s, m.target_std[1] * s);
    (
        [m.target_mean[0] * s, m.target_mean[1] * s],
        [[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]],
    )
}

/// A note when the policy was trained for a target covariance other than
/// the scenario's (by more than a quarter, in the Frobenius norm), else
/// `None`: the run's distribution figures measure against the scenario's.
pub fn target_note(scenario: &Scenario, policy: &Policy) -> Option<String> {
    let stored = TrainConfig::from_toml_str(&policy.meta.train_config_toml, Path::new("<policy>"));
    let (_, p) = policy_target_m(scenario, policy, stored.as_ref().ok());
    let s = scenario.file.target.covariance_m2;
    let norm = |a: [[f64; 2]; 2]| a.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
    let diff = [
        [p[0][0] - s[0][0], p[0][1] - s[0][1]],
        [p[1][0] - s[1][0], p[1][1] - s[1][1]],
    ];
    (norm(diff) > 0.25 * norm(s)).then(|| {
        format!(
            "the policy was trained to end with the covariance [[{:.3}, {:.3}], [{:.3}, {:.3}]] m², \
             the scenario's target.covariance_m2 is {s:?} m²: the energy distance and the \
             reference median measure the robots against the scenario's",
            p[0][0], p[0][1], p[1][0], p[1][1]
        )
    })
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
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7a26_e7a2_d15c_0001);
    let d: Vec<f64> = gaussian_samples([0.0, 0.0], t.covariance_m2, n, &mut rng)
        .iter()
        .map(|p| p[0].hypot(p[1]))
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

/// A note when the target mean lies closer to an obstacle than the robot's
/// footprint radius, so that no robot may be able to stop on it, else
/// `None`. Not refused: a target against a wall is a legitimate task, but
/// its success and distances then measure the obstacle as much as the
/// policy. (`train --scenario` refuses such a target: it cannot train
/// samples to end where a robot cannot be.)
pub fn target_reach_note(setup: &RunSetup) -> Option<String> {
    let f = &setup.scenario.file;
    if f.obstacles.is_empty() || setup.initial.is_empty() {
        return None;
    }
    let reach = setup.world.footprint(0).reach();
    let [x, y] = f.target.mean_m;
    let (k, d) = f
        .obstacles
        .iter()
        .map(|o| footprint_distance(o, x, y))
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    (d < reach).then(|| {
        format!(
            "target.mean_m ({x}, {y}) is {d:.3} m from obstacles[{k}], less than the robot's \
             footprint radius ({reach:.2} m): robots may not be able to stop on it, and the \
             figures then measure the obstacle as much as the policy"
        )
    })
}

/// Robot parameters from a scenario.
pub fn robot_params(scenario: &Scenario) -> RobotParams {
    RobotParams::of(&scenario.file.robot, &scenario.file.world)
}

/// The radius (m) of the robot's footprint about its base origin: the
/// farthest corner of its colliders' rectangle seen from above (the Husky:
/// 0.60 m). Refuses, as `run` does, obstacles out of the robots' height.
pub fn footprint_radius(scenario: &Scenario) -> Result<f64> {
    let mut world = empty_world(scenario)?;
    world.spawn_robot(0.0, 0.0, 0.0)?;
    check_obstacles_at_robot_height(scenario, &world)?;
    Ok(world.footprint(0).reach())
}

/// The scenario's world with its robot model loaded, without obstacles or robots.
fn empty_world(scenario: &Scenario) -> Result<SimWorld> {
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
        effective_track_factor: r.effective_track_factor(),
        max_speed_mps: r.max_speed_mps,
        max_yaw_rate_rps: r.max_yaw_rate_rps,
    };
    Ok(SimWorld::new(&scenario.file.world, model, drive))
}

/// With `world.robot_collisions` on, no two robots may start inside one
/// another: the physics throws overlapping bodies apart (two at one pose:
/// one ended on the other's roof). Listed poses are checked as placed;
/// drawn ones must be spaced so that no two can overlap at any heading,
/// whatever the seed.
fn check_starts_apart(
    scenario: &Scenario,
    footprint: &Footprint,
    initial: &[[f64; 3]],
) -> Result<()> {
    let f = &scenario.file.fleet;
    if f.poses.is_none() {
        let needed = 2.0 * footprint.reach();
        if f.min_separation_m < needed {
            return Err(Error::invalid(
                &scenario.path,
                "fleet.min_separation_m",
                format!(
                    "at least {:.3} m with world.robot_collisions on (twice the robot's \
                     footprint radius from its URDF colliders, so that drawn robots never start \
                     inside one another), found {} m",
                    // Rounded up, so that the value shown passes.
                    (needed * 1e3).ceil() / 1e3,
                    f.min_separation_m
                ),
            ));
        }
        return Ok(());
    }
    for i in 0..initial.len() {
        if let Some(j) = (0..i).find(|&j| footprint.overlaps_at(initial[i], initial[j])) {
            return Err(Error::invalid(
                &scenario.path,
                format!("fleet.poses[{i}]"),
                format!(
                    "a pose whose footprint (the URDF colliders' {:.2} x {:.2} m seen from \
                     above) does not overlap that of fleet.poses[{j}] with \
                     world.robot_collisions on",
                    footprint.max[0] - footprint.min[0],
                    footprint.max[1] - footprint.min[1]
                ),
            ));
        }
    }
    Ok(())
}

/// Refuse an obstacle wholly above the robots or below the ground: the
/// avoidance, the footprints of `train --scenario` and the target checks
/// take every obstacle as a wall from the ground up, so one the robots
/// pass under (or that is buried) would be steered round for nothing.
fn check_obstacles_at_robot_height(scenario: &Scenario, world: &SimWorld) -> Result<()> {
    let [lo, hi] = world.vertical_extent(0);
    let lo = lo.max(0.0);
    for (k, o) in scenario.file.obstacles.iter().enumerate() {
        let [bottom, top] = o.vertical_range();
        if bottom >= hi || top <= lo {
            return Err(Error::invalid(
                &scenario.path,
                format!("obstacles[{k}].position_m"),
                format!(
                    "an obstacle that reaches into the robots' height (z from {lo:.3} to {hi:.3} \
                     m, from the URDF colliders): every obstacle is taken as a wall from the \
                     ground up; found z from {bottom} to {top} m"
                ),
            ));
        }
    }
    Ok(())
}

/// Load the robot model, build the world and place the fleet.
pub fn build(scenario: &Scenario, seed: u64) -> Result<RunSetup> {
    let initial = initial_poses(scenario, seed)?;
    let mut world = empty_world(scenario)?;
    for (i, o) in scenario.file.obstacles.iter().enumerate() {
        let name = o.name.clone().unwrap_or_else(|| format!("obstacle_{i}"));
        world.add_obstacle(o, name, &scenario.path, &format!("obstacles[{i}]"))?;
    }
    for p in &initial {
        world.spawn_robot(p[0], p[1], p[2])?;
    }
    if !initial.is_empty() {
        check_obstacles_at_robot_height(scenario, &world)?;
    }
    if scenario.file.world.robot_collisions && initial.len() > 1 {
        let footprint = world.footprint(0);
        check_starts_apart(scenario, &footprint, &initial)?;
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
        separation: scenario
            .file
            .separation
            .active(scenario.file.world.robot_collisions),
        avoidance: scenario
            .file
            .avoidance
            .active(!scenario.file.obstacles.is_empty()),
    };
    Ok(RunSetup {
        scenario: scenario.clone(),
        seed,
        world,
        initial,
        scene,
    })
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
    let f = &scenario.file;
    let commander = match p.after_horizon_in(f.world.robot_collisions) {
        AfterHorizon::Stop => commander.stopping_at_horizon(),
        AfterHorizon::Hold | AfterHorizon::Recentre | AfterHorizon::Pack => commander,
    };
    Ok((setup, commander))
}
