//! Guards the numerical building blocks of training: the kernel KL estimate,
//! the system dynamics, the forward process's geometry, and the gradient of
//! a rollout through the policy (autodiff against finite differences).

use burn::tensor::{Device, Tensor, TensorData};
use husky_sim::config::train::TrainConfig;
use husky_sim::control::diffusion::{run_forward, sample_target, Region, Samples};
use husky_sim::control::divergence::kernel_kl;
use husky_sim::control::network::Mlp;
use husky_sim::control::problem::{samples_tensor, scalar, Problem};
use husky_sim::control::system::{by_name, ControlAffine, Unicycle};
use husky_sim::geom::obstacles::ObstacleSpec;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::path::Path;

fn gaussian(m: usize, d: usize, shift: f64, seed: u64) -> Samples {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let data = (0..m * d)
        .map(|i| {
            let z: f64 = StandardNormal.sample(&mut rng);
            z + if i % d == 0 { shift } else { 0.0 }
        })
        .collect();
    Samples { dim: d, data }
}

#[test]
fn kernel_kl_is_zero_for_identical_sets_and_grows_with_separation() {
    let device = Device::flex();
    let a = samples_tensor(&gaussian(400, 2, 0.0, 1), &device);
    let same = scalar(&kernel_kl(a.clone(), a.clone(), 0.3, 1.0));
    assert!(same.abs() < 1e-5, "KL(Q|Q) = {same}");
    let mut last = -1.0;
    for shift in [0.0, 0.5, 1.0, 2.0, 4.0] {
        let b = samples_tensor(&gaussian(400, 2, shift, 2), &device);
        let kl = scalar(&kernel_kl(a.clone(), b, 0.3, 1.0));
        assert!(
            kl > last,
            "KL must grow with separation: {kl} after {last} at shift {shift}"
        );
        last = kl;
    }
    // For N(0, I) vs N(4 e1, I) the true KL is 4^2 / 2 = 8; with a bandwidth
    // well below the spread the kernel estimate overshoots it (26 here) but
    // stays finite and of that order.
    assert!(last > 4.0 && last < 50.0, "KL at shift 4 = {last}");
}

/// `self_weight` w scales each sample's own term: for samples far apart
/// (no neighbour within the kernel) compared with themselves the self sum
/// is w and the cross sum 1, so the estimate is ln w; for a dense set it
/// moves by less, since the neighbours' terms do not change.
#[test]
fn kernel_kl_self_weight_scales_each_samples_own_term() {
    let device = Device::flex();
    let lattice = Samples {
        dim: 2,
        data: (0..50).flat_map(|i| [i as f64 * 10.0, 0.0]).collect(),
    };
    let far = samples_tensor(&lattice, &device);
    for w in [1.0, 0.5, 0.25] {
        let kl = scalar(&kernel_kl(far.clone(), far.clone(), 0.3, w));
        assert!((kl - w.ln()).abs() < 1e-5, "w = {w}: {kl}");
    }
    let dense = samples_tensor(&gaussian(400, 2, 0.0, 1), &device);
    let kl = scalar(&kernel_kl(dense.clone(), dense, 0.3, 0.25));
    assert!(
        kl < 0.0 && kl > 0.25f64.ln() / 2.0,
        "dense set at w = 0.25: {kl}"
    );
}

#[test]
fn unicycle_step_matches_the_analytic_model() {
    let device = Device::flex();
    let x: [f64; 3] = [0.3, -1.2, 0.7];
    let u: [f64; 2] = [0.8, -0.4];
    let dt = 0.05;
    let xt = Tensor::<2>::from_data(
        TensorData::new(x.map(|v| v as f32).to_vec(), [1, 3]),
        &device,
    );
    let ut = Tensor::<2>::from_data(
        TensorData::new(u.map(|v| v as f32).to_vec(), [1, 2]),
        &device,
    );
    let next: Vec<f32> = (xt
        + Unicycle
            .velocity(
                Tensor::<2>::from_data(
                    TensorData::new(x.map(|v| v as f32).to_vec(), [1, 3]),
                    &device,
                ),
                ut,
            )
            .mul_scalar(dt))
    .into_data()
    .try_into_vec()
    .unwrap();
    let expected = [
        x[0] + u[0] * x[2].cos() * dt,
        x[1] + u[0] * x[2].sin() * dt,
        x[2] + u[1] * dt,
    ];
    let mut xdot = [0.0; 3];
    Unicycle.velocity_one(&x, &u, &mut xdot);
    for i in 0..3 {
        assert!(
            (next[i] as f64 - expected[i]).abs() < 1e-6,
            "tensor path coord {i}"
        );
        assert!(
            (x[i] + xdot[i] * dt - expected[i]).abs() < 1e-12,
            "scalar path coord {i}"
        );
    }
    // Tensor and scalar paths agree for every system.
    for name in husky_sim::control::system::NAMES {
        let sys = by_name(name).unwrap();
        let d = sys.state_dim();
        let xs: Vec<f64> = (0..d).map(|i| 0.3 * i as f64 - 0.5).collect();
        let us = [0.7, -0.2];
        let mut want = vec![0.0; d];
        sys.velocity_one(&xs, &us, &mut want);
        let got: Vec<f32> = sys
            .velocity(
                Tensor::from_data(
                    TensorData::new(xs.iter().map(|&v| v as f32).collect(), [1, d]),
                    &device,
                ),
                Tensor::from_data(
                    TensorData::new(us.map(|v| v as f32).to_vec(), [1, 2]),
                    &device,
                ),
            )
            .into_data()
            .try_into_vec()
            .unwrap();
        for i in 0..d {
            assert!((got[i] as f64 - want[i]).abs() < 1e-6, "{name} coord {i}");
        }
    }
}

/// The notebook task shrunk, with two obstacles in the way.
fn small() -> TrainConfig {
    let mut c = TrainConfig::notebook_unicycle("small", 300, &[16, 8], 5);
    c.seed = 3;
    c.obstacles = vec![
        ObstacleSpec::Ball {
            center: [-1.5, -1.5],
            radius: 0.5,
        },
        ObstacleSpec::Cuboid {
            center: [1.5, 1.0],
            half_extents: [0.4, 0.8],
            yaw: 0.5,
        },
    ];
    c.cost.instances = 5;
    c.optim.learning_rate = 0.005;
    c.checked(Path::new("small.toml")).unwrap()
}

#[test]
fn forward_samples_stay_in_the_domain_and_out_of_obstacles() {
    let config = small();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let start = sample_target(&config, &mut rng, 300);
    let keep: Vec<usize> = (0..=config.steps()).collect();
    let snaps = run_forward(&config, &mut rng, &start, &keep);
    let region = Region::new(&config);
    for (k, s) in snaps.iter().enumerate() {
        for i in 0..s.len() {
            assert!(
                region.admits(s.row(i)),
                "step {k} sample {i} left the free space: {:?}",
                s.row(i)
            );
        }
    }
    // The forward process mixes: at T = 5 with sigma = 1 the x spread is far
    // wider than the target's 0.3.
    let last = snaps.last().unwrap();
    let var_x: f64 =
        (0..last.len()).map(|i| last.row(i)[0].powi(2)).sum::<f64>() / last.len() as f64;
    assert!(
        var_x.sqrt() > 1.2,
        "forward process did not spread: std_x = {}",
        var_x.sqrt()
    );
}

#[test]
fn forward_samples_keep_the_obstacle_margin() {
    let mut config = small();
    config.forward.obstacle_margin = 0.3;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let start = sample_target(&config, &mut rng, 300);
    let keep: Vec<usize> = (0..=config.steps()).collect();
    let snaps = run_forward(&config, &mut rng, &start, &keep);
    use husky_sim::geom::obstacles::ObstacleField;
    let grown = ObstacleField::grown(&config.obstacles, 0.3).unwrap();
    // Within 0.1 of the margin's edge: the cloud still reaches it.
    let edge = ObstacleField::grown(&config.obstacles, 0.4).unwrap();
    let mut near = 0;
    for s in &snaps {
        for i in 0..s.len() {
            let (x, y) = (s.row(i)[0], s.row(i)[1]);
            assert!(
                !grown.blocked(x, y),
                "a forward sample within the margin: ({x}, {y})"
            );
            near += usize::from(edge.blocked(x, y));
        }
    }
    assert!(
        near > 100,
        "only {near} forward states came near the margin"
    );
}

#[test]
fn rollout_gradient_matches_finite_differences() {
    let mut config = small();
    config.forward.samples = 60;
    config.forward.horizon_s = 0.5;
    config.cost.instances = 2;
    config.cost.bandwidth = 0.8;
    config.obstacles.clear();
    config.policy.control_bounds = Some(vec![1.5, 2.0]);
    let problem = Problem::new(&config).unwrap();
    let device = Device::flex().autodiff();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let widths = [4, 16, 8, 2];
    let net = Mlp::init(&widths, &mut rng, &device);
    let start = samples_tensor(&problem.forward_final, &device);
    let forward: Vec<Tensor<2>> = problem
        .forward_at_instances
        .iter()
        .map(|s| samples_tensor(s, &device))
        .collect();
    let (cost, _, _) = problem.cost(&net, start.clone(), &forward);
    // Gradient with respect to the first layer's weights via autodiff.
    let weights = net.to_weights();
    let grads = cost.backward();
    let analytic: Vec<f32> = {
        use burn::module::Module;
        let mut out = Vec::new();
        net.visit(&mut GradGrab {
            grads: &grads,
            out: &mut out,
        });
        out
    };
    let plain = Device::flex();
    let eval_cost = |w: &husky_sim::control::policy::MlpWeights| {
        let n = Mlp::from_weights(w, &plain);
        let fwd: Vec<Tensor<2>> = problem
            .forward_at_instances
            .iter()
            .map(|s| samples_tensor(s, &plain))
            .collect();
        let (c, _, _) = problem.cost(&n, samples_tensor(&problem.forward_final, &plain), &fwd);
        scalar(&c)
    };
    // Compare on a handful of first-layer weights and last-layer biases.
    let mut checked = 0;
    for (layer, index) in [(0usize, 0usize), (0, 5), (0, 17), (1, 3), (2, 1), (2, 9)] {
        let mut plus = weights.clone();
        let mut minus = weights.clone();
        let h = 1e-2f32;
        plus.layers[layer].weight[index] += h;
        minus.layers[layer].weight[index] -= h;
        let fd = (eval_cost(&plus) - eval_cost(&minus)) / (2.0 * h as f64);
        let offset: usize = weights.layers[..layer]
            .iter()
            .map(|l| l.weight.len() + l.bias.len())
            .sum();
        let ad = analytic[offset + index] as f64;
        let scale = fd.abs().max(ad.abs()).max(1e-3);
        assert!(
            (fd - ad).abs() / scale < 0.05,
            "layer {layer} weight {index}: autodiff {ad} vs finite difference {fd}"
        );
        checked += 1;
    }
    assert_eq!(checked, 6);
}

/// Collects the gradient of every float parameter, in visit order (weight, bias per layer).
struct GradGrab<'a> {
    grads: &'a burn::tensor::Gradients,
    out: &'a mut Vec<f32>,
}

impl burn::module::ModuleVisitor for GradGrab<'_> {
    fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
        let g = param
            .val()
            .grad(self.grads)
            .expect("gradient of a parameter");
        self.out
            .extend(g.into_data().try_into_vec::<f32>().unwrap());
    }
}

/// A network whose output is the constant `u` (all weights 0).
fn constant_net(widths: &[usize], u: &[f32], device: &Device) -> Mlp {
    use husky_sim::control::policy::{DenseLayer, MlpWeights};
    let last = widths.len() - 2;
    let layers = widths
        .windows(2)
        .enumerate()
        .map(|(k, w)| DenseLayer {
            inputs: w[0],
            outputs: w[1],
            weight: vec![0.0; w[0] * w[1]],
            bias: if k == last {
                u.to_vec()
            } else {
                vec![0.0; w[1]]
            },
        })
        .collect();
    Mlp::from_weights(&MlpWeights::from_layers(layers), device)
}

/// The disc of radius 0.5 moved to (-1.2, -0.3), raw (unscaled) policy
/// inputs, a constant control `u` and two starts heading along +x: one
/// straight at the disc's upper half from (-2.5, 0), one clear of it from
/// (-2.5, 1.5). Returns the run over 3 s (60 steps) and the obstacle field.
fn constant_control_past_a_disc(
    contact: husky_sim::config::train::ObstacleContact,
    u: &[f32],
) -> (
    husky_sim::control::rollout::Trajectories,
    husky_sim::geom::obstacles::ObstacleField,
) {
    let mut config = small();
    config.obstacles.truncate(1);
    if let husky_sim::geom::obstacles::ObstacleSpec::Ball { center, .. } = &mut config.obstacles[0]
    {
        *center = [-1.2, -0.3];
    }
    config.policy.input_scaling = husky_sim::config::train::InputScaling::None;
    config.cost.obstacle_contact = contact;
    let problem = Problem::new(&config).unwrap();
    let device = Device::flex();
    let net = constant_net(&[4, 16, 8, 2], u, &device);
    let x0 = Tensor::<2>::from_data(
        TensorData::new(vec![-2.5f32, 0.0, 0.0, -2.5, 1.5, 0.0], [2, 3]),
        &device,
    );
    let mut rollout = problem.rollout();
    rollout.steps = 60; // 3 s
    let keep: Vec<usize> = (0..=60).collect();
    let run = rollout.run_full(&net, x0, &keep);
    let field = husky_sim::geom::obstacles::ObstacleField::new(&config.obstacles);
    (run, field)
}

fn values(x: &Tensor<2>) -> Vec<f32> {
    x.clone().into_data().try_into_vec().unwrap()
}

#[test]
fn reverse_rollout_slides_round_an_obstacle_and_reports_the_intrusion() {
    let (run, field) = constant_control_past_a_disc(
        husky_sim::config::train::ObstacleContact::Slide,
        &[1.0, 0.0],
    );
    for (k, x) in run.states.iter().enumerate() {
        let v = values(x);
        assert!(
            !field.blocked(v[0] as f64, v[1] as f64),
            "step {k}: inside the obstacle at ({}, {})",
            v[0],
            v[1]
        );
    }
    let end = values(&run.states[60]);
    // The first sample slid over the top of the disc and went on: it ends
    // past it (x > -0.7), above its top (y > 0.2), 3 s of travel cut by the detour.
    assert!(end[0] > -0.7 && end[0] < 0.5, "x after sliding: {}", end[0]);
    assert!(end[1] > 0.2 - 1e-3, "y after sliding: {}", end[1]);
    // The second one never came near it: exactly 3 units straight ahead.
    assert!((end[3] - 0.5).abs() < 1e-4 && (end[4] - 1.5).abs() < 1e-6);
    assert_eq!(run.blocked, vec![true, false]);
    let intrusion = scalar(&run.intrusion);
    assert!(
        intrusion > 1e-3 && intrusion < 0.5,
        "intrusion {intrusion} (mean over the two samples of depth × dt)"
    );
}

#[test]
fn a_stopped_step_keeps_the_position_but_the_heading_turns() {
    // v = 1, ω = -1: the first sample turns right, on a unit circle round
    // (-2.5, -1), into the disc after about 0.8 s, and is held there while its
    // heading keeps turning, until it points past the disc and drives off.
    let (run, field) = constant_control_past_a_disc(
        husky_sim::config::train::ObstacleContact::Stop,
        &[1.0, -1.0],
    );
    assert_eq!(run.blocked, vec![true, false]);
    let mut held = 0;
    for k in 1..=60 {
        let (a, b) = (values(&run.states[k - 1]), values(&run.states[k]));
        assert!(!field.blocked(b[0] as f64, b[1] as f64), "step {k} inside");
        // The heading turns by ω dt every step, blocked or not.
        assert!(
            ((b[2] - a[2]) + 0.05).abs() < 1e-5,
            "step {k}: dθ {}",
            b[2] - a[2]
        );
        if a[0] == b[0] && a[1] == b[1] {
            held += 1;
        }
    }
    assert!(held >= 3, "the blocked sample was held for {held} steps");
    // It left again: the last steps moved it.
    let (a, b) = (values(&run.states[59]), values(&run.states[60]));
    assert!(
        (b[0] - a[0]).hypot(b[1] - a[1]) > 0.04,
        "still held at the end"
    );
}

#[test]
fn a_passing_step_enters_the_obstacle_and_pays_for_every_step_inside() {
    let contact = husky_sim::config::train::ObstacleContact::Pass;
    let (run, field) = constant_control_past_a_disc(contact, &[1.0, 0.0]);
    assert_eq!(run.blocked, vec![true, false]);
    // Straight through: x = -2.5 + t, y = 0 for the whole 3 s.
    let end = values(&run.states[60]);
    assert!(
        (end[0] - 0.5).abs() < 1e-4 && end[1].abs() < 1e-6,
        "{end:?}"
    );
    let inside = run
        .states
        .iter()
        .filter(|x| {
            let v = values(x);
            field.blocked(v[0] as f64, v[1] as f64)
        })
        .count();
    // The chord through the disc at 0.3 from its centre is 2 √(0.25 − 0.09) = 0.8 long: 16 steps.
    assert!((15..=17).contains(&inside), "{inside} states inside");
    // Depth integrated along the chord, halved by the mean over the two
    // samples: ∫ (0.5 − √(0.09 + s²)) ds over |s| ≤ 0.4 ≈ 0.101, / 2.
    let intrusion = scalar(&run.intrusion);
    assert!((intrusion - 0.0506).abs() < 0.005, "intrusion {intrusion}");
    let (slide, _) = constant_control_past_a_disc(
        husky_sim::config::train::ObstacleContact::Slide,
        &[1.0, 0.0],
    );
    assert!(
        intrusion > 5.0 * scalar(&slide.intrusion),
        "passing costs more than sliding"
    );
}

/// The target-frame inputs: the target straight ahead is (p > 0, q = 0),
/// on the right (0, q < 0), the box radius is max(|x̂|, |ŷ|), and a start
/// turned by a quarter turn about the centre (position and heading
/// together) gets the same inputs, so any network commands the same
/// controls there and drives the turned path.
#[test]
fn target_frame_inputs_turn_with_the_robot_about_the_target() {
    use husky_sim::bench::physics::unicycle_meta;
    use husky_sim::control::features::{box_radius, network_inputs, target_in_robot_frame};
    use husky_sim::control::policy::{MlpWeights, Policy, PolicyFile};
    let mut meta = unicycle_meta(20.0, 20.0, 44.0);
    meta.target_frame = true;
    meta.target_mean = vec![1.0, -2.0, 0.0];
    // At (1, -12) facing +y the target is 10 m ahead; facing -x it is 10 m
    // to the right (q < 0).
    let ahead = target_in_robot_frame(&[1.0, -12.0, std::f64::consts::FRAC_PI_2], &meta);
    assert!(
        (ahead[0] - 0.5).abs() < 1e-12 && ahead[1].abs() < 1e-12,
        "{ahead:?}"
    );
    let right = target_in_robot_frame(&[1.0, -12.0, std::f64::consts::PI], &meta);
    assert!(
        right[0].abs() < 1e-12 && (right[1] + 0.5).abs() < 1e-12,
        "{right:?}"
    );
    assert!((box_radius(&[1.0, -12.0, 0.3], &meta) - 0.6).abs() < 1e-12);
    let mut inputs = [0f32; 3];
    network_inputs(&[1.0, -12.0, std::f64::consts::PI], &meta, &mut inputs);
    for (got, want) in inputs.iter().zip([0.0, -0.5, 0.6]) {
        assert!((got - want).abs() < 1e-6, "{inputs:?}");
    }
    // A random network of the input width 3 + time, the target at the centre.
    meta.target_mean = vec![0.0; 3];
    let device = Device::flex();
    let net = Mlp::init(&[4, 16, 2], &mut ChaCha8Rng::seed_from_u64(5), &device).to_weights();
    let policy = Policy::from_file(
        PolicyFile::new(meta.clone(), MlpWeights::clone(&net)),
        Path::new("<test>"),
    )
    .unwrap();
    let (x, y, th) = (7.0, 3.0, 0.4);
    let mut u = [0.0; 2];
    policy.act_batch(&[x, y, th], 10.0, &mut u);
    for quarter in [1.0f64, 2.0, -1.0] {
        let turn = quarter * std::f64::consts::FRAC_PI_2;
        let (s, c) = turn.sin_cos();
        let turned = [c * x - s * y, s * x + c * y, th + turn];
        let mut v = [0.0; 2];
        policy.act_batch(&turned, 10.0, &mut v);
        assert!(
            (u[0] - v[0]).abs() < 1e-5 && (u[1] - v[1]).abs() < 1e-5,
            "turned by {turn}: {v:?} against {u:?}"
        );
    }
    // A target that is not round: its axis as seen from the robot comes
    // in too, so only a half turn about the centre (which maps the target
    // onto itself) leaves the controls the same.
    let mut oval = meta.clone();
    oval.target_axis_rad = Some(0.4);
    let mut inputs = [0f32; 5];
    network_inputs(&[7.0, 3.0, 1.1], &oval, &mut inputs);
    let (s2, c2) = (2.0f64 * (0.4 - 1.1)).sin_cos();
    assert!((inputs[3] as f64 - c2).abs() < 1e-6 && (inputs[4] as f64 - s2).abs() < 1e-6);
    let net6 = Mlp::init(&[6, 16, 2], &mut ChaCha8Rng::seed_from_u64(6), &device).to_weights();
    let oval_policy = Policy::from_file(
        PolicyFile::new(oval.clone(), net6.clone()),
        Path::new("<test>"),
    )
    .unwrap();
    let controls = |pose: [f64; 3]| {
        let mut u = [0.0; 2];
        oval_policy.act_batch(&pose, 10.0, &mut u);
        u
    };
    let u = controls([x, y, th]);
    let half = controls([-x, -y, th + std::f64::consts::PI]);
    let quarter = controls([-y, x, th + std::f64::consts::FRAC_PI_2]);
    assert!(
        (u[0] - half[0]).abs() < 1e-5 && (u[1] - half[1]).abs() < 1e-5,
        "{half:?} vs {u:?}"
    );
    assert!(
        (u[0] - quarter[0]).abs() + (u[1] - quarter[1]).abs() > 1e-3,
        "{quarter:?} vs {u:?}"
    );
    // Its network must take the two inputs, and the axis needs the target frame.
    assert!(Policy::from_file(
        PolicyFile::new(oval.clone(), net.clone()),
        Path::new("<test>")
    )
    .is_err());
    oval.target_frame = false;
    let Err(refused) = Policy::from_file(PolicyFile::new(oval, net6), Path::new("<test>")) else {
        panic!("a target axis without the target frame is refused");
    };
    assert!(refused.to_string().contains("target_axis_rad"), "{refused}");
    // A policy file that claims target-frame inputs for another state is refused.
    let mut bad = meta;
    bad.angle_dims = vec![];
    assert!(Policy::from_file(PolicyFile::new(bad, net), Path::new("<test>")).is_err());
}

/// p_target with `target.correlation_xy`: x and y keep their stds and take
/// the correlation (20000 samples: the sample correlation's standard error
/// is about 0.003); the other coordinates stay independent of both.
#[test]
fn target_samples_take_the_xy_correlation() {
    let mut config = TrainConfig::load(
        &std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/train_notebook.toml"),
    )
    .unwrap();
    config.target.correlation_xy = -0.6;
    config.target.std = vec![0.3, 0.2, 0.25];
    let s = sample_target(&config, &mut ChaCha8Rng::seed_from_u64(11), 20_000);
    let n = s.len() as f64;
    let mean = |k: usize| (0..s.len()).map(|i| s.row(i)[k]).sum::<f64>() / n;
    let cov = |a: usize, b: usize| {
        let (ma, mb) = (mean(a), mean(b));
        (0..s.len())
            .map(|i| (s.row(i)[a] - ma) * (s.row(i)[b] - mb))
            .sum::<f64>()
            / n
    };
    let corr = |a: usize, b: usize| cov(a, b) / (cov(a, a) * cov(b, b)).sqrt();
    for (k, want) in [0.3, 0.2, 0.25].into_iter().enumerate() {
        let got = cov(k, k).sqrt();
        assert!((got - want).abs() < 0.01 * want * 3.0, "std {k}: {got}");
    }
    assert!((corr(0, 1) + 0.6).abs() < 0.015, "{}", corr(0, 1));
    assert!(corr(0, 2).abs() < 0.015 && corr(1, 2).abs() < 0.015);
}
