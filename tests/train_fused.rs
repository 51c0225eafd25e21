//! The fused epoch (`control::fused`) against burn's autodiff: the same cost
//! and the same gradient of every weight and bias, on the benchmark set-up
//! and on a shrunk Husky task (control bounds, an angle coordinate, cost on
//! x–y only), with obstacles (every contact, the intrusion cost) and with
//! the moment cost, plus the engine switch and a short training with each
//! engine.

mod support;

use burn::tensor::{Device, Tensor};
use husky_sim::bench::train::bench_config;
use husky_sim::config::train::{CostKind, Engine, ObstacleContact, TrainConfig};
use husky_sim::control::fused::{self, FusedEngine};
use husky_sim::control::network::Mlp;
use husky_sim::control::policy::MlpWeights;
use husky_sim::control::problem::{samples_tensor, scalar, Problem};
use husky_sim::control::train::{train, TrainObserver};
use husky_sim::geom::obstacles::ObstacleSpec;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;

use support::train::short;

struct Quiet;
impl TrainObserver for Quiet {}

/// Collects the gradient of every float parameter, in visit order (weight, bias per layer).
struct GradGrab<'a> {
    grads: &'a burn::tensor::Gradients,
    out: &'a mut Vec<Vec<f32>>,
}

impl burn::module::ModuleVisitor for GradGrab<'_> {
    fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
        let g = param
            .val()
            .grad(self.grads)
            .expect("a gradient for every parameter");
        self.out.push(g.into_data().try_into_vec::<f32>().unwrap());
    }
}

struct Reference {
    cost: f64,
    per_instance: Vec<f64>,
    /// weight, bias, weight, bias, ...
    grads: Vec<Vec<f32>>,
}

/// Cost and gradients by burn autodiff (the burn engine's epoch).
fn burn_epoch(problem: &Problem, weights: &MlpWeights) -> Reference {
    let device = Device::flex().autodiff();
    let net = Mlp::from_weights(weights, &device);
    let (start, forward) = problem.forward_tensors(&device);
    let (cost, terms, _) = problem.cost(&net, start, &forward);
    let value = scalar(&cost);
    let per_instance = terms.iter().map(scalar).collect();
    let grads = cost.backward();
    let mut out = Vec::new();
    {
        use burn::module::Module;
        net.visit(&mut GradGrab {
            grads: &grads,
            out: &mut out,
        });
    }
    Reference {
        cost: value,
        per_instance,
        grads: out,
    }
}

fn norm(v: &[f32]) -> f64 {
    v.iter().map(|&x| (x as f64).powi(2)).sum::<f64>().sqrt()
}

/// Compare the fused epoch with burn on `config`'s problem for a freshly
/// initialised network; returns the worst relative errors (cost, gradient).
fn compare(config: &TrainConfig, engine: &mut FusedEngine, seed: u64) -> (f64, f64) {
    compare_at(config, engine, &initial_weights(config, seed))
}

/// A freshly initialised network for `config`.
fn initial_weights(config: &TrainConfig, seed: u64) -> MlpWeights {
    let problem = Problem::new(config).unwrap();
    let mut widths = vec![husky_sim::control::features::input_width(&problem.meta)];
    widths.extend(&config.policy.hidden);
    widths.push(problem.meta.control_dim);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Mlp::init(&widths, &mut rng, &Device::flex()).to_weights()
}

/// As [`compare`], for the network `weights`.
fn compare_at(config: &TrainConfig, engine: &mut FusedEngine, weights: &MlpWeights) -> (f64, f64) {
    assert!(fused::unsupported(config).is_none());
    let problem = Problem::new(config).unwrap();
    let weights = weights.clone();
    let reference = burn_epoch(&problem, &weights);
    let mine = engine.epoch(&problem, &weights, true);
    let cost_err = (mine.cost - reference.cost).abs() / reference.cost.abs();
    assert!(
        cost_err < 1e-5,
        "cost: fused {} vs burn {} (relative {cost_err:.2e})",
        mine.cost,
        reference.cost
    );
    for (k, (a, b)) in mine
        .per_instance
        .iter()
        .zip(&reference.per_instance)
        .enumerate()
    {
        assert!(
            (a - b).abs() <= 1e-5 * b.abs().max(1e-2),
            "instance {k}: fused {a} vs burn {b}"
        );
    }
    let mut worst: f64 = 0.0;
    for (l, (w, b)) in mine.grads.iter().enumerate() {
        for (what, fused, burn) in [
            ("weight", w, &reference.grads[2 * l]),
            ("bias", b, &reference.grads[2 * l + 1]),
        ] {
            assert_eq!(fused.len(), burn.len());
            let diff: Vec<f32> = fused.iter().zip(burn).map(|(a, b)| a - b).collect();
            let rel = norm(&diff) / norm(burn);
            let max_abs = diff.iter().fold(0.0f32, |m, d| m.max(d.abs())) as f64;
            let max_ref = burn.iter().fold(0.0f32, |m, d| m.max(d.abs())) as f64;
            eprintln!(
                "layer {l} {what}: |g| = {:.3e}, relative error {rel:.2e}, max abs error {max_abs:.2e} (max |g| {max_ref:.2e})",
                norm(burn)
            );
            assert!(rel < 1e-4, "layer {l} {what}: relative error {rel:.2e}");
            assert!(
                max_abs < 1e-4 * max_ref,
                "layer {l} {what}: max abs error {max_abs:.2e} of {max_ref:.2e}"
            );
            worst = worst.max(rel);
        }
    }
    (cost_err, worst)
}

/// The Husky task (scenarios/train_husky.toml) shrunk: fewer samples, a
/// shorter horizon, smaller network.
fn husky_small(samples: usize) -> TrainConfig {
    let text = format!(
        r#"
name = "husky_small"
seed = 3
system = "unicycle"
[domain]
low = [-20.0, -20.0, -3.141592653589793]
high = [20.0, 20.0, 3.141592653589793]
angle_dims = [2]
[target]
mean = [0.0, 0.0, 0.0]
std = [0.4472, 0.4472, 1.0]
uniform_dims = [2]
[forward]
samples = {samples}
sigma = 0.1414
schedule = "geometric"
alpha = 0.1
sigma_min = 0.3
horizon_s = 16.0
dt_s = 0.25
[cost]
kind = "kl"
instances = 8
bandwidth = 0.3
relative_bandwidth = true
instance_weights = [1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 3.0, 4.0]
[policy]
hidden = [40, 24]
control_bounds = [1.0, 2.0]
[optim]
epochs = 30
learning_rate = 0.003
grad_clip_norm = 1.0
"#
    );
    TrainConfig::from_toml_str(&text, Path::new("husky_small.toml")).unwrap()
}

#[test]
fn fused_epoch_matches_burn_on_the_bench_setup() {
    let config = bench_config(120);
    let mut engine = FusedEngine::new();
    let (c, g) = compare(&config, &mut engine, 1);
    eprintln!(
        "bench, simd = {}: cost {c:.1e}, gradient {g:.1e}",
        engine.is_simd()
    );
    let mut portable = FusedEngine::portable();
    let (c, g) = compare(&config, &mut portable, 1);
    eprintln!("bench, portable: cost {c:.1e}, gradient {g:.1e}");
}

#[test]
fn fused_epoch_matches_burn_with_bounds_and_angles() {
    let config = husky_small(100);
    let mut engine = FusedEngine::new();
    let (c, g) = compare(&config, &mut engine, 2);
    eprintln!(
        "husky, simd = {}: cost {c:.1e}, gradient {g:.1e}",
        engine.is_simd()
    );
    let mut portable = FusedEngine::portable();
    let (c, g) = compare(&config, &mut portable, 2);
    eprintln!("husky, portable: cost {c:.1e}, gradient {g:.1e}");
}

/// `config` with all four terms of the running cost on the controls.
fn with_drive_terms(mut config: TrainConfig) -> TrainConfig {
    config.cost.reverse_weight = 0.5;
    config.cost.effort_weight = 0.2;
    config.cost.turn_weight = 0.3;
    config.cost.path_weight = 0.4;
    config
}

#[test]
fn fused_epoch_matches_burn_with_the_running_cost_on_the_controls() {
    // The reversing and effort terms (issue 14) and the log divergence, on the bounded Husky task
    // and on the unbounded notebook one; the terms must matter, or the
    // comparison checks nothing new.
    let mut config = with_drive_terms(husky_small(100));
    let (c, g) = compare(&config, &mut FusedEngine::new(), 2);
    eprintln!("husky with drive cost: cost {c:.1e}, gradient {g:.1e}");
    // And with the divergences compared on a log scale, and the heading
    // fed as (cos θ, sin θ).
    config.cost.log_divergence = true;
    let (c, g) = compare(&config, &mut FusedEngine::new(), 2);
    eprintln!("husky with drive cost and log divergence: cost {c:.1e}, gradient {g:.1e}");
    config.policy.cos_sin_angles = true;
    let (c, g) = compare(&config, &mut FusedEngine::new(), 2);
    eprintln!("husky, all of it and cos/sin headings: cost {c:.1e}, gradient {g:.1e}");
    let (c, g) = compare(&config, &mut FusedEngine::portable(), 3);
    eprintln!("the same, portable: cost {c:.1e}, gradient {g:.1e}");
    // And with the target in the robot's frame as the only state input,
    // the target off the origin so that its mean enters the inputs.
    config.policy.target_frame = true;
    config.target.mean = vec![1.5, -2.0, 0.0];
    let (c, g) = compare(&config, &mut FusedEngine::new(), 2);
    eprintln!("husky with target-frame inputs: cost {c:.1e}, gradient {g:.1e}");
    let (c, g) = compare(&config, &mut FusedEngine::portable(), 3);
    eprintln!("the same, portable: cost {c:.1e}, gradient {g:.1e}");
    // And a target that is not round, whose major axis the network sees
    // from the robot's frame (two more inputs).
    config.target.std = vec![0.7, 0.35, 1.0];
    config.target.correlation_xy = 0.4;
    let problem = Problem::new(&config).unwrap();
    assert!(problem.meta.target_axis_rad.is_some());
    assert_eq!(husky_sim::control::features::input_width(&problem.meta), 6);
    let (c, g) = compare(&config, &mut FusedEngine::new(), 2);
    eprintln!("husky with the target's axis: cost {c:.1e}, gradient {g:.1e}");
    let (c, g) = compare(&config, &mut FusedEngine::portable(), 3);
    eprintln!("the same, portable: cost {c:.1e}, gradient {g:.1e}");
    let mut notebook = bench_config(120);
    notebook.cost.reverse_weight = 0.3;
    notebook.cost.effort_weight = 0.1;
    let (c, g) = compare(&notebook, &mut FusedEngine::new(), 2);
    eprintln!("notebook with drive cost: cost {c:.1e}, gradient {g:.1e}");
    let plain = bench_config(120);
    let net = Mlp::init(
        &[4, 100, 50, 2],
        &mut ChaCha8Rng::seed_from_u64(9),
        &Device::flex(),
    )
    .to_weights();
    let (with_drive, without) = (
        Problem::new(&notebook).unwrap(),
        Problem::new(&plain).unwrap(),
    );
    let with = FusedEngine::new().epoch(&with_drive, &net, false).cost;
    let without = FusedEngine::new().epoch(&without, &net, false).cost;
    assert!(
        with > without + 1e-3,
        "the running cost adds to the cost: {with} vs {without}"
    );
}

/// The heading compared as (c δ cos θ, c δ sin θ) beside (x, y)
/// (`cost.angle_weight`): the same cost and gradient on both engines, and
/// the features change the cost.
#[test]
fn fused_epoch_matches_burn_with_the_heading_in_the_divergence() {
    let plain = with_drive_terms(husky_small(100));
    let mut config = plain.clone();
    config.cost.angle_weight = 2.0;
    config.cost.log_divergence = true;
    let (c, g) = compare(&config, &mut FusedEngine::new(), 2);
    eprintln!("husky with the heading compared: cost {c:.1e}, gradient {g:.1e}");
    let (c, g) = compare(&config, &mut FusedEngine::portable(), 3);
    eprintln!("the same, portable: cost {c:.1e}, gradient {g:.1e}");
    let net = initial_weights(&config, 2);
    let with = FusedEngine::new().epoch(&Problem::new(&config).unwrap(), &net, false);
    let without = FusedEngine::new().epoch(&Problem::new(&plain).unwrap(), &net, false);
    assert!(
        (with.cost - without.cost).abs() > 1e-3,
        "the heading features change the cost: {} vs {}",
        with.cost,
        without.cost
    );
}

/// Each sample's own kernel term weighed below 1 (`cost.self_weight`): the
/// same cost and gradient on both engines, and the weight changes the cost.
#[test]
fn fused_epoch_matches_burn_with_a_self_weight() {
    let mut config = with_drive_terms(husky_small(100));
    config.cost.angle_weight = 1.0;
    config.cost.log_divergence = true;
    let plain = config.clone();
    config.cost.self_weight = 0.25;
    let (c, g) = compare(&config, &mut FusedEngine::new(), 4);
    eprintln!("husky with self weight 0.25: cost {c:.1e}, gradient {g:.1e}");
    let net = initial_weights(&config, 4);
    let with = FusedEngine::new()
        .epoch(&Problem::new(&config).unwrap(), &net, false)
        .cost;
    let without = FusedEngine::new()
        .epoch(&Problem::new(&plain).unwrap(), &net, false)
        .cost;
    assert!(
        (with - without).abs() > 1e-3,
        "the self weight changes the cost: {with} vs {without}"
    );
}

#[test]
fn fused_epoch_matches_burn_at_a_trained_network() {
    // Saturated controls, clamped and wrapped states, a cloud near its
    // target: what a trained policy does, checked at one.
    let mut config = husky_small(100);
    config.optim.engine = Engine::Burn;
    let trained = train(&config, &mut Quiet).unwrap();
    let (c, g) = compare_at(&config, &mut FusedEngine::new(), &trained.policy.network);
    eprintln!("husky, trained: cost {c:.1e}, gradient {g:.1e}");
    let mut config = bench_config(120);
    config.optim.epochs = 30;
    config.optim.engine = Engine::Burn;
    let trained = train(&config, &mut Quiet).unwrap();
    let (c, g) = compare_at(&config, &mut FusedEngine::new(), &trained.policy.network);
    eprintln!("bench, trained: cost {c:.1e}, gradient {g:.1e}");
}

#[test]
fn fused_epoch_matches_burn_for_a_system_through_its_jacobians() {
    // The Brockett integrator goes through the generic (per-sample f64) path.
    let text = r#"
name = "brockett_small"
seed = 4
system = "brockett"
[domain]
low = [-3.0, -3.0, -3.0]
high = [3.0, 3.0, 3.0]
[target]
mean = [0.0, 0.0, 0.0]
std = [0.3, 0.3, 0.3]
[forward]
samples = 90
sigma = 1.0
horizon_s = 2.0
dt_s = 0.05
[cost]
instances = 4
bandwidth = 0.3
dims = [0, 2]
[policy]
hidden = [24, 12, 8]
control_bounds = [2.0, 2.0]
input_scaling = "none"
[optim]
epochs = 1
learning_rate = 0.01
"#;
    let config = TrainConfig::from_toml_str(text, Path::new("brockett.toml")).unwrap();
    let (c, g) = compare(&config, &mut FusedEngine::new(), 5);
    eprintln!("brockett: cost {c:.1e}, gradient {g:.1e}");
}

/// `config` with a disc where the paper's is (larger) and a rotated box,
/// met as `contact`, with the intrusion cost at `clearance`.
fn with_obstacles(
    mut config: TrainConfig,
    contact: ObstacleContact,
    clearance: f64,
) -> TrainConfig {
    config.obstacles = vec![
        ObstacleSpec::Ball {
            center: [-1.5, -1.5],
            radius: 0.9,
        },
        ObstacleSpec::Cuboid {
            center: [1.0, 0.5],
            half_extents: [0.7, 1.2],
            yaw: 0.3,
        },
    ];
    config.cost.obstacle_contact = contact;
    config.cost.obstacle_weight = 100.0;
    config.cost.obstacle_clearance = clearance;
    config
}

#[test]
fn fused_epoch_matches_burn_with_obstacles() {
    // Every contact (slide, stop, pass), the intrusion cost against the
    // obstacles themselves and against them grown by a clearance, on the
    // unbounded notebook task and on the bounded Husky-like one with
    // wrapped headings (its domain shrunk so that the obstacles are met).
    for contact in [
        ObstacleContact::Slide,
        ObstacleContact::Stop,
        ObstacleContact::Pass,
    ] {
        for clearance in [0.0, 0.15] {
            let config = with_obstacles(bench_config(120), contact, clearance);
            assert_obstacles_matter(&config, 6);
            let (c, g) = compare(&config, &mut FusedEngine::new(), 6);
            eprintln!(
                "notebook, {contact:?}, clearance {clearance}: cost {c:.1e}, gradient {g:.1e}"
            );
        }
    }
    let mut husky = husky_small(100);
    husky.domain.low = vec![-3.0, -3.0, -std::f64::consts::PI];
    husky.domain.high = vec![3.0, 3.0, std::f64::consts::PI];
    husky.forward.sigma = 0.5;
    let config = with_obstacles(husky, ObstacleContact::Slide, 0.15);
    assert_obstacles_matter(&config, 7);
    let (c, g) = compare(&config, &mut FusedEngine::new(), 7);
    eprintln!("husky, slide: cost {c:.1e}, gradient {g:.1e}");
    let (c, g) = compare(&config, &mut FusedEngine::portable(), 7);
    eprintln!("husky, slide, portable: cost {c:.1e}, gradient {g:.1e}");
}

/// The obstacles must matter, or comparing with them checks nothing new:
/// some reverse samples of the network of `seed` meet them, and they change
/// the cost.
fn assert_obstacles_matter(config: &TrainConfig, seed: u64) {
    let net = initial_weights(config, seed);
    let problem = Problem::new(config).unwrap();
    let device = Device::flex();
    let start = samples_tensor(&problem.forward_final, &device);
    let run = problem
        .rollout()
        .run_full(&Mlp::from_weights(&net, &device), start, &[]);
    let met = run.blocked.iter().filter(|&&b| b).count();
    assert!(
        met * 20 >= run.blocked.len(),
        "only {met} of {} reverse samples meet an obstacle",
        run.blocked.len()
    );
    let mut free = config.clone();
    free.obstacles.clear();
    let with = FusedEngine::new().epoch(&problem, &net, false).cost;
    let without = FusedEngine::new()
        .epoch(&Problem::new(&free).unwrap(), &net, false)
        .cost;
    assert!(
        (with - without).abs() > 1e-3 * without.abs(),
        "the obstacles change the cost: {with} vs {without}"
    );
}

#[test]
fn fused_epoch_matches_burn_with_the_moment_cost() {
    let mut config = bench_config(120);
    config.cost.kind = CostKind::Moments;
    let (c, g) = compare(&config, &mut FusedEngine::new(), 8);
    eprintln!("notebook, moments: cost {c:.1e}, gradient {g:.1e}");
    let mut config = husky_small(100);
    config.cost.kind = CostKind::Moments;
    config.cost.log_divergence = true;
    let (c, g) = compare(&config, &mut FusedEngine::new(), 9);
    eprintln!("husky, moments, log: cost {c:.1e}, gradient {g:.1e}");
}

#[test]
fn engine_auto_picks_fused_for_every_config_and_burn_only_when_asked() {
    let config = short();
    assert_eq!(config.optim.engine, Engine::Auto);
    assert!(husky_sim::control::train::uses_fused(&config));
    // The default is not written into a policy's stored config.
    assert!(!toml::to_string(&config).unwrap().contains("engine"));
    let mut burn = short();
    burn.optim.engine = Engine::Burn;
    assert!(!husky_sim::control::train::uses_fused(&burn));
    let obstacles = with_obstacles(short(), ObstacleContact::Slide, 0.15);
    let mut moments = short();
    moments.cost.kind = CostKind::Moments;
    for (name, config) in [("obstacles", obstacles), ("moments", moments)] {
        assert!(husky_sim::control::train::uses_fused(&config), "{name}");
        assert!(fused::unsupported(&config).is_none(), "{name}");
    }
}

#[test]
fn short_training_with_the_fused_engine_cuts_the_cost_like_burn() {
    let run = |engine: Engine| {
        let mut config = short();
        config.optim.engine = engine;
        train(&config, &mut Quiet).unwrap()
    };
    let burn = run(Engine::Burn);
    let fused = run(Engine::Fused);
    let (b0, b1) = (burn.log[0].cost, burn.log.last().unwrap().cost);
    let (f0, f1) = (fused.log[0].cost, fused.log.last().unwrap().cost);
    eprintln!("burn {b0} -> {b1}, fused {f0} -> {f1}");
    assert!(
        (f0 - b0).abs() < 1e-4 * b0,
        "first epoch: fused {f0} vs burn {b0}"
    );
    assert!(
        f1 < 0.67 * f0,
        "fused: 40 epochs should cut the cost by a third: {f0} -> {f1}"
    );
    let (cut_b, cut_f) = (b1 / b0, f1 / f0);
    assert!(
        (cut_f - cut_b).abs() < 0.05,
        "the same cost cut: burn {cut_b:.3}, fused {cut_f:.3}"
    );
    let (db, df) = (
        burn.eval.summary.mean_xy_distance,
        fused.eval.summary.mean_xy_distance,
    );
    assert!(
        (db - df).abs() < 0.1,
        "final distance: burn {db}, fused {df}"
    );
    // Repeatable bit for bit.
    let again = run(Engine::Fused);
    assert_eq!(
        serde_json::to_string(&fused.policy).unwrap(),
        serde_json::to_string(&again.policy).unwrap()
    );
}

#[test]
fn the_drive_ramp_scales_the_running_cost_on_both_engines() {
    // `cost.drive_ramp_epochs` sets `Problem::drive_scale` each epoch: a
    // quarter of the way through the ramp, the cost is the one of a config
    // whose four drive weights are a quarter of these.
    let config = with_drive_terms(husky_small(100));
    let net = initial_weights(&config, 2);
    let mut ramped = Problem::new(&config).unwrap();
    ramped.drive_scale = [0.25; 4];
    let mut quarter = config.clone();
    for w in [
        &mut quarter.cost.reverse_weight,
        &mut quarter.cost.effort_weight,
        &mut quarter.cost.turn_weight,
        &mut quarter.cost.path_weight,
    ] {
        *w *= 0.25;
    }
    let quarter = Problem::new(&quarter).unwrap();
    let full = Problem::new(&config).unwrap();
    let cost = |p: &Problem| FusedEngine::new().epoch(p, &net, false).cost;
    let (a, b, c) = (cost(&ramped), cost(&quarter), cost(&full));
    assert!((a - b).abs() <= 1e-9 * b.abs(), "fused: {a} vs {b}");
    assert!(c > a + 1e-3, "the full weights cost more: {c} vs {a}");
    let (burn_ramped, burn_quarter) = (
        burn_epoch(&ramped, &net).cost,
        burn_epoch(&quarter, &net).cost,
    );
    assert!(
        (burn_ramped - burn_quarter).abs() <= 1e-6 * burn_quarter.abs(),
        "burn: {burn_ramped} vs {burn_quarter}"
    );
}

#[test]
fn the_drive_scale_follows_the_ramp_and_the_divergence() {
    use husky_sim::control::rollout::drive_scale;
    let mut config = husky_small(100);
    assert_eq!(drive_scale(&config, 1, None), [1.0; 4]);
    config.cost.drive_ramp_epochs = 100;
    assert_eq!(drive_scale(&config, 25, Some(3.0)), [0.25; 4]);
    assert_eq!(drive_scale(&config, 400, Some(3.0)), [1.0; 4]);
    // Priced against the KL: the reversing term stays, the others follow
    // 1 / (1 + D_T) above the floor (the floor before any epoch).
    config.cost.drive_ramp_epochs = 0;
    config.cost.drive_floor = Some(0.5);
    assert_eq!(drive_scale(&config, 1, None), [1.0, 0.5, 0.5, 0.5]);
    assert_eq!(drive_scale(&config, 9, Some(3.0)), [1.0, 0.5, 0.5, 0.5]);
    assert_eq!(drive_scale(&config, 9, Some(0.25)), [1.0, 0.8, 0.8, 0.8]);
    assert_eq!(drive_scale(&config, 9, Some(-0.1)), [1.0; 4]);
}
