//! `husky-sim bench physics` and `husky-sim bench run`.
//!
//! - **physics**: Huskies on flat ground at 240 Hz (2 rapier substeps, the
//!   default; 256 also at 4) on the default contact wheels (256 and 1024
//!   also with `robot.wheel_model = "joints"`), with robot collisions off
//!   (4, 64, 256, 1024 robots: the fleet split into worlds of
//!   [`crate::sim::world::ROBOTS_PER_WORLD`], stepped in parallel) and on
//!   (256 robots: one world, the separation layer), each on 1 thread and on
//!   all of rayon's: (a) bare physics steps with fixed wheel commands, and
//!   (b) the whole closed loop of [`runner::run_loop`] with a policy at 20 Hz
//!   (batched inference, diff-drive mapping, motors, the kinematic unicycles,
//!   the report observer). The policy is `assets/policies/husky.json` when it
//!   exists, else a synthetic MLP of the training architecture
//!   (4 → 100 → 50 → 2, ReLU, tanh bounds [1, 2]) with seeded random weights;
//!   the output names which. The side-by-side MuJoCo figure comes from
//!   `docs/bench/mujoco_husky.py`.
//! - **run**: the whole `husky-sim run scenarios/four_husky.toml` (setup,
//!   closed loop, report), without and with the `.rrd` recording.
//!
//! Each figure is the median of `--reps` repetitions; results are printed
//! and written to `out/bench/<what>.json`.

use crate::config::scenario::{
    FleetConfig, PolicyConfig, RobotConfig, Scenario, ScenarioFile, TargetConfig, UniformBox,
    WorldConfig,
};
use crate::control::policy::{DenseLayer, MlpWeights, Policy, PolicyFile, PolicyMeta};
use crate::error::{Error, Result};
use crate::report::median;
use crate::sim::runner::{self, ConstantCommander, PolicyCommander, RunOptions};
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One measured configuration.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// What was measured.
    pub mode: String,
    /// Number of robots.
    pub robots: usize,
    /// Physics steps per measurement.
    pub steps: u64,
    /// Median wall time (s).
    pub wall_s: f64,
    /// Physics steps per second.
    pub steps_per_s: f64,
    /// Robot-steps per second.
    pub robot_steps_per_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Median on-CPU time of the measuring thread (s), from
    /// `/proc/thread-self/schedstat` (Linux); `None` elsewhere. On a shared
    /// machine wall time includes waiting for a core; CPU time does not.
    pub cpu_s: Option<f64>,
    /// Robot-steps per CPU second, when `cpu_s` is known.
    pub robot_steps_per_cpu_s: Option<f64>,
}

/// On-CPU time of the calling thread (s), Linux only.
pub fn thread_cpu_s() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Wall and CPU time of `f`.
fn timed(f: impl FnOnce() -> Result<()>) -> Result<(f64, Option<f64>)> {
    let c0 = thread_cpu_s();
    let t0 = Instant::now();
    f()?;
    let wall = t0.elapsed().as_secs_f64();
    let cpu = match (c0, thread_cpu_s()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    Ok((wall, cpu))
}

fn find_asset(rel: &str) -> PathBuf {
    let p = PathBuf::from(rel);
    if p.exists() {
        p
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
    }
}

/// Metadata of a unicycle policy in metres over (−`half_extent_m`, `half_extent_m`)²
/// with the Husky's bounds (1 m/s, 2 rad/s): the fixture shared by the
/// benchmarks and the tests, which build networks by hand.
pub fn unicycle_meta(half_extent_m: f64, input_scale_m: f64, horizon_s: f64) -> PolicyMeta {
    let d = half_extent_m;
    PolicyMeta {
        system: "unicycle".into(),
        state_dim: 3,
        control_dim: 2,
        state_units: vec!["m".into(), "m".into(), "rad".into()],
        control_units: vec!["m/s".into(), "rad/s".into()],
        domain_low: vec![-d, -d, -std::f64::consts::PI],
        domain_high: vec![d, d, std::f64::consts::PI],
        angle_dims: vec![2],
        horizon_s,
        time_scale_s: horizon_s,
        dt_s: 0.05,
        state_offset: vec![0.0; 3],
        state_scale: vec![input_scale_m, input_scale_m, std::f64::consts::PI],
        control_bounds: Some(vec![1.0, 2.0]),
        target_mean: vec![0.0; 3],
        target_std: vec![0.45, 0.45, 1.0],
        cost_dims: vec![0, 1],
        train_config_toml: String::new(),
        metrics: serde_json::Value::Null,
        crate_version: env!("CARGO_PKG_VERSION").into(),
        trained_on: None,
        cos_sin_angles: false,
        target_frame: false,
        target_axis_rad: None,
    }
}

/// A unicycle policy file whose network has zero weights: it commands the
/// constants `(1.0 · tanh(bv), 2.0 · tanh(bw))` everywhere in (−`domain_m`, `domain_m`)².
pub fn constant_policy_file(bv: f32, bw: f32, domain_m: f64) -> PolicyFile {
    PolicyFile::new(
        unicycle_meta(domain_m, domain_m, 60.0),
        MlpWeights::from_layers(vec![DenseLayer {
            inputs: 4,
            outputs: 2,
            weight: vec![0.0; 8],
            bias: vec![bv, bw],
        }]),
    )
}

/// A synthetic unicycle policy of the training architecture with seeded
/// random weights (for throughput only: its commands are meaningless).
pub fn synthetic_policy(seed: u64) -> Policy {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let widths = [4usize, 100, 50, 2];
    let layers = widths
        .windows(2)
        .map(|w| {
            let scale = (2.0 / w[0] as f32).sqrt();
            DenseLayer {
                inputs: w[0],
                outputs: w[1],
                weight: (0..w[0] * w[1])
                    .map(|_| rng.random_range(-scale..scale))
                    .collect(),
                bias: vec![0.0; w[1]],
            }
        })
        .collect();
    let file = PolicyFile::new(
        unicycle_meta(200.0, 20.0, 65.0),
        MlpWeights::from_layers(layers),
    );
    Policy::from_file(file, Path::new("<synthetic>")).expect("synthetic policy is valid")
}

/// A flat-ground scenario with `n` Huskies spread 3 m apart, run for `duration_s`.
pub fn flat_scenario(n: usize, duration_s: f64) -> Result<Scenario> {
    let half = 1.5 * (n as f64).sqrt() * 3.0 / 2.0 + 2.0;
    let file = ScenarioFile {
        name: Some(format!("bench_{n}")),
        duration_s,
        control_rate_hz: 20.0,
        seed: 7,
        world: WorldConfig {
            ground_half_extent_m: half + 20.0,
            ..WorldConfig::default()
        },
        robot: RobotConfig {
            urdf: find_asset("assets/husky/husky.urdf")
                .canonicalize()
                .unwrap_or_else(|_| find_asset("assets/husky/husky.urdf")),
            linear_damping: 0.1,
            angular_damping: 0.1,
            ..RobotConfig::default()
        },
        fleet: FleetConfig {
            count: n,
            uniform: Some(UniformBox {
                x_m: [-half, half],
                y_m: [-half, half],
                yaw_rad: [-std::f64::consts::PI, std::f64::consts::PI],
            }),
            poses: None,
            min_separation_m: 1.5,
        },
        policy: PolicyConfig::default(),
        target: TargetConfig {
            mean_m: [0.0, 0.0],
            covariance_m2: [[0.2, 0.0], [0.0, 0.2]],
            success_radius_m: 1.0,
        },
        obstacles: Vec::new(),
        safety: Default::default(),
        separation: Default::default(),
        avoidance: Default::default(),
        output: Default::default(),
    };
    Scenario::from_file(file, Path::new("<bench>"))
}

fn row(mode: &str, robots: usize, steps: u64, times: &[(f64, Option<f64>)], dt: f64) -> BenchRow {
    let walls: Vec<f64> = times.iter().map(|t| t.0).collect();
    let cpus: Option<Vec<f64>> = times.iter().map(|t| t.1).collect();
    let cpu_s = cpus.map(|c| median(&c));
    let wall_s = median(&walls);
    let steps_per_s = steps as f64 / wall_s;
    BenchRow {
        mode: mode.into(),
        robots,
        steps,
        wall_s,
        steps_per_s,
        robot_steps_per_s: steps_per_s * robots as f64,
        real_time_factor: steps as f64 * dt / wall_s,
        cpu_s,
        robot_steps_per_cpu_s: cpu_s.map(|c| steps as f64 * robots as f64 / c),
    }
}

/// Measure, print and keep one row; the calling thread's CPU time means
/// nothing for a multi-threaded row, so it is left out there.
fn push_row(
    rows: &mut Vec<BenchRow>,
    mode: &str,
    robots: usize,
    steps: u64,
    times: &[(f64, Option<f64>)],
    dt: f64,
    threads: usize,
) {
    let times: Vec<(f64, Option<f64>)> = times
        .iter()
        .map(|&(w, c)| (w, c.filter(|_| threads == 1)))
        .collect();
    let r = row(mode, robots, steps, &times, dt);
    print_row(&r);
    rows.push(r);
}

fn print_row(r: &BenchRow) {
    let cpu = match (r.cpu_s, r.robot_steps_per_cpu_s) {
        (Some(c), Some(x)) => format!(" | cpu {c:.3} s, {x:.0} robot-steps/cpu-s"),
        _ => String::new(),
    };
    crate::outln!(
        "{:<59} {:>4} robots {:>6} steps {:>7.3} s {:>9.1} steps/s {:>8.0} robot-steps/s {:>6.2}x real time{cpu}",
        r.mode, r.robots, r.steps, r.wall_s, r.steps_per_s, r.robot_steps_per_s, r.real_time_factor
    );
}

/// `husky-sim bench physics`.
pub fn bench_physics(reps: usize) -> Result<Vec<BenchRow>> {
    let reps = reps.max(1);
    let policy_path = find_asset("assets/policies/husky.json");
    let (policy, policy_name) = if policy_path.is_file() {
        (
            Policy::load(&policy_path)?,
            policy_path.display().to_string(),
        )
    } else {
        (synthetic_policy(1), "synthetic 4-100-50-2 MLP".to_string())
    };
    let cores = rayon::current_num_threads();
    crate::outln!(
        "husky-sim bench physics: 240 Hz, flat ground; on 1 thread and on {cores}; wheels driven \
         by contact tangent velocity (the default robot.wheel_model, one body per robot), or on \
         motorised impulse joints (`joints`)"
    );
    crate::outln!("policy in the loop: {policy_name}, 20 Hz, with the kinematic unicycles");
    crate::outln!(
        "robot collisions off: the fleet is split into worlds of {} robots, stepped in parallel; \
         on: one world, with the separation layer",
        crate::sim::world::ROBOTS_PER_WORLD
    );
    let mut rows = Vec::new();
    // (substeps, robots, robot collisions, simulated seconds, wheel model);
    // the default world has 2 substeps.
    use crate::config::scenario::WheelModel::{Contact, Joints};
    let configs = [
        (2, 4, false, 20.0, Contact),
        (2, 64, false, 10.0, Contact),
        (2, 256, false, 5.0, Contact),
        (2, 1024, false, 2.0, Contact),
        (2, 256, true, 5.0, Contact),
        (4, 256, false, 5.0, Contact),
        (2, 256, false, 5.0, Joints),
        (2, 1024, false, 2.0, Joints),
        (2, 256, true, 5.0, Joints),
    ];
    let mut thread_counts = vec![1];
    if cores > 1 {
        thread_counts.push(cores);
    }
    for (substeps, n, collisions, duration, wheels) in configs {
        let mut sc = flat_scenario(n, duration)?;
        sc.file.world.substeps = substeps;
        sc.file.world.robot_collisions = collisions;
        sc.file.robot.wheel_model = Some(wheels);
        let dt = sc.file.world.timestep_s;
        let steps = sc.ticks * sc.steps_per_tick as u64;
        // Every label names its wheel model: an unnamed row meant the
        // joints until the contact wheels became the default.
        let label = format!(
            "{}, {substeps} substeps, collisions {}",
            if wheels == Joints {
                "joints"
            } else {
                "contact"
            },
            if collisions { "on" } else { "off" }
        );
        for &threads in &thread_counts {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|e| Error::Runtime(format!("bench: a thread pool of {threads}: {e}")))?;
            // (a) bare physics, wheel commands set once.
            let mut walls = Vec::new();
            for _ in 0..reps {
                let mut setup = runner::build(&sc, sc.file.seed)?;
                for i in 0..n {
                    setup.world.set_command(i, 0.5, 0.2);
                }
                walls.push(pool.install(|| {
                    timed(|| {
                        setup.world.advance(steps as usize, None);
                        Ok(())
                    })
                })?);
            }
            push_row(
                &mut rows,
                &format!("{label}, physics only, {threads} thr"),
                n,
                steps,
                &walls,
                dt,
                threads,
            );
            // (b) the closed loop with the policy.
            let mut walls = Vec::new();
            for _ in 0..reps {
                let mut setup = runner::build(&sc, sc.file.seed)?;
                let mut cmd = PolicyCommander::new(policy.clone(), policy_path.clone(), 1.0, 1.0);
                walls.push(pool.install(|| {
                    timed(|| {
                        runner::run_loop(&mut setup, &mut cmd, &mut [], RunOptions::default())
                            .map(|_| ())
                    })
                })?);
            }
            push_row(
                &mut rows,
                &format!("{label}, loop + policy, {threads} thr"),
                n,
                steps,
                &walls,
                dt,
                threads,
            );
        }
    }
    // The runner's overhead alone: constant commands through the loop.
    let mut sc = flat_scenario(256, 5.0)?;
    sc.file.world.robot_collisions = false;
    let steps = sc.ticks * sc.steps_per_tick as u64;
    let mut walls = Vec::new();
    for _ in 0..reps {
        let mut setup = runner::build(&sc, sc.file.seed)?;
        let mut cmd = ConstantCommander { v: 0.5, omega: 0.2 };
        walls.push(timed(|| {
            runner::run_loop(&mut setup, &mut cmd, &mut [], RunOptions::default()).map(|_| ())
        })?);
    }
    push_row(
        &mut rows,
        &format!(
            "contact, 2 substeps, collisions off, loop, constant, {} thr",
            rayon::current_num_threads()
        ),
        256,
        steps,
        &walls,
        sc.file.world.timestep_s,
        rayon::current_num_threads(),
    );
    write_rows("physics", &rows)?;
    Ok(rows)
}

/// `husky-sim bench run`.
pub fn bench_run(reps: usize) -> Result<Vec<BenchRow>> {
    let reps = reps.max(1);
    let path = find_asset("scenarios/four_husky.toml");
    let scenario = Scenario::load(&path)?;
    crate::outln!(
        "husky-sim bench run: {} (setup + loop + report; the recording to out/bench/four_husky.rrd)",
        path.display()
    );
    if !scenario.policy_path.is_file() {
        crate::outln!(
            "note: {} is missing; using the synthetic policy",
            scenario.policy_path.display()
        );
    }
    let mut rows = Vec::new();
    for record in [false, true] {
        let mut times = Vec::new();
        let mut steps = 0;
        for _ in 0..reps {
            times.push(timed(|| {
                let (mut setup, mut cmd) = if scenario.policy_path.is_file() {
                    runner::prepare(&scenario, None)?
                } else {
                    // No trained policy yet: time the same loop with a synthetic one.
                    let setup = runner::build(&scenario, scenario.file.seed)?;
                    let cmd = PolicyCommander::new(
                        synthetic_policy(1),
                        PathBuf::from("<synthetic>"),
                        1.0,
                        1.0,
                    );
                    (setup, cmd)
                };
                let target = if record {
                    crate::record::RecordTarget::File(PathBuf::from("out/bench/four_husky.rrd"))
                } else {
                    crate::record::RecordTarget::Off
                };
                let mut recorder = crate::record::open_run_recorder(&target, &scenario.name)?;
                let mut observers: Vec<&mut dyn crate::sim::observe::RunObserver> = Vec::new();
                if let Some(r) = recorder.as_mut() {
                    observers.push(r);
                }
                let out =
                    runner::run_loop(&mut setup, &mut cmd, &mut observers, RunOptions::default())?;
                steps = out.report.timing.physics_steps;
                Ok(())
            })?);
        }
        let r = row(
            if record {
                "four_husky.toml, recording to .rrd"
            } else {
                "four_husky.toml, no recording"
            },
            scenario.file.fleet.count,
            steps,
            &times,
            scenario.file.world.timestep_s,
        );
        print_row(&r);
        rows.push(r);
    }
    write_rows("run", &rows)?;
    Ok(rows)
}

fn write_rows(what: &str, rows: &[BenchRow]) -> Result<()> {
    let path = PathBuf::from("out/bench").join(format!("{what}.json"));
    let json = serde_json::to_string_pretty(rows)
        .map_err(|e| Error::Runtime(format!("cannot serialise bench results: {e}")))?;
    crate::io::write_atomic(&path, json.as_bytes())?;
    crate::outln!("results: {}", path.display());
    Ok(())
}
