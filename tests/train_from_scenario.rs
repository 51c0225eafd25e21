//! `husky-sim train --scenario`: the training task derived from a run
//! scenario (domain, target, bounds, schedule, horizon, obstacles), printed
//! with `--print-config` as valid training input, and bad scenarios refused
//! with exit 2 and the field that makes them impossible. Runs the binary.

use husky_sim::config::scenario::Scenario;
use husky_sim::config::train::{TrainConfig, RECIPE};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn husky_sim(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .current_dir(root())
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `four_husky.toml` with `edits` (from, to) applied, in `dir`, its URDF
/// and policy paths made absolute.
fn edited_four_husky(dir: &Path, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(root().join("scenarios/four_husky.toml")).unwrap();
    let urdf = root().join("assets/husky/husky.urdf");
    let policy = dir.join("policy.json");
    let mut all = vec![
        (
            "urdf = \"../assets/husky/husky.urdf\"",
            format!("urdf = \"{}\"", urdf.display()),
        ),
        (
            "file = \"../assets/policies/husky.json\"",
            format!("file = \"{}\"", policy.display()),
        ),
    ];
    all.extend(edits.iter().map(|(a, b)| (*a, b.to_string())));
    for (from, to) in all {
        assert!(text.contains(from), "fixture edit {from:?}");
        text = text.replacen(from, &to, 1);
    }
    let path = dir.join("scenario.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn derived(path: &Path) -> TrainConfig {
    let (code, out, err) = husky_sim(&[
        "train",
        "--scenario",
        path.to_str().unwrap(),
        "--print-config",
    ]);
    assert_eq!(code, 0, "{err}");
    TrainConfig::from_toml_str(&out, Path::new("printed.toml")).expect("valid training input")
}

#[test]
fn four_husky_derives_the_shipped_husky_recipe() {
    let config = derived(&root().join("scenarios/four_husky.toml"));
    let shipped = TrainConfig::load(&root().join("scenarios/train_husky.toml")).unwrap();
    // The start box (-20, 20)² grown by 1 m; the heading wraps.
    assert_eq!(config.domain.low, vec![-21.0, -21.0, -std::f64::consts::PI]);
    assert_eq!(config.domain.high, vec![21.0, 21.0, std::f64::consts::PI]);
    assert_eq!(config.target.mean, vec![0.0; 3]);
    for d in 0..2 {
        assert!((config.target.std[d] - 0.2f64.sqrt()).abs() < 1e-12);
    }
    assert_eq!(config.policy.control_bounds, Some(vec![1.0, 2.0]));
    // The 42 m box instead of the shipped 40 m: the schedule is a few per
    // cent slower (37.7 s of driving instead of 36 s), on as many steps.
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    assert!(rel(config.forward.horizon_s, shipped.forward.horizon_s) < 0.05);
    assert_eq!(config.steps(), shipped.steps());
    assert_eq!(config.forward.hold_s, shipped.forward.hold_s);
    assert!(rel(config.forward.alpha, shipped.forward.alpha) < 0.03);
    assert!(rel(config.forward.std_rate, shipped.forward.std_rate) < 0.03);
    assert!(rel(config.forward.sigma, shipped.forward.sigma) < 0.03);
    assert_eq!(config.forward.sigma_min, shipped.forward.sigma_min);
    assert_eq!(config.optim.epochs, shipped.optim.epochs);
    assert_eq!(
        config.optim.final_learning_rate,
        shipped.optim.final_learning_rate
    );
    // The rest is the recipe, which is the shipped file's: without obstacles
    // and with an isotropic target, the target-frame inputs, the rollback
    // and the restarts too.
    assert_eq!(config.cost, shipped.cost);
    assert_eq!(config.policy, shipped.policy);
    assert_eq!(
        (config.optim.spike_rollback, config.optim.restarts),
        (shipped.optim.spike_rollback, shipped.optim.restarts)
    );
    assert_eq!(config.forward.samples, RECIPE.samples);
    assert_eq!(
        config.forward.resample_every,
        shipped.forward.resample_every
    );
    assert_eq!(config.optim.validate_every, shipped.optim.validate_every);
    assert!(config.obstacles.is_empty());
    // The policy goes where the scenario reads it.
    assert_eq!(
        config.output.policy,
        Some(root().join("scenarios/../assets/policies/husky.json"))
    );
}

/// four_husky in slower time units (both limits halved, the run twice as
/// long) is the same discrete task: as many steps of twice the length, the
/// schedule's rates halved, the hold doubled, the drive prices halved (their
/// integrals run twice as long); in space nothing changes.
#[test]
fn a_slower_robot_takes_the_recipe_in_its_own_time_units() {
    let dir = tempfile::tempdir().unwrap();
    let husky = derived(&root().join("scenarios/four_husky.toml"));
    let path = edited_four_husky(
        dir.path(),
        &[
            ("duration_s = 80.0", "duration_s = 160.0"),
            ("max_speed_mps = 1.0", "max_speed_mps = 0.5"),
            ("max_yaw_rate_rps = 2.0", "max_yaw_rate_rps = 1.0"),
        ],
    );
    let slow = derived(&path);
    let steps = |c: &TrainConfig| (c.forward.horizon_s / c.forward.dt_s).round() as usize;
    assert_eq!(steps(&slow), steps(&husky));
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1.0);
    for (what, slow, husky, factor) in [
        ("dt_s", slow.forward.dt_s, husky.forward.dt_s, 2.0),
        ("hold_s", slow.forward.hold_s, husky.forward.hold_s, 2.0),
        (
            "horizon_s",
            slow.forward.horizon_s,
            husky.forward.horizon_s,
            2.0,
        ),
        (
            "std_rate",
            slow.forward.std_rate,
            husky.forward.std_rate,
            0.5,
        ),
        ("alpha", slow.forward.alpha, husky.forward.alpha, 0.5),
        (
            "sigma",
            slow.forward.sigma,
            husky.forward.sigma,
            0.5f64.sqrt(),
        ),
        (
            "effort_weight",
            slow.cost.effort_weight,
            husky.cost.effort_weight,
            0.5,
        ),
        (
            "turn_weight",
            slow.cost.turn_weight,
            husky.cost.turn_weight,
            0.5,
        ),
        (
            "path_weight",
            slow.cost.path_weight,
            husky.cost.path_weight,
            0.5,
        ),
        (
            "reverse_weight",
            slow.cost.reverse_weight,
            husky.cost.reverse_weight,
            1.0,
        ),
    ] {
        assert!(
            close(slow, factor * husky),
            "{what}: {slow} against {factor} x {husky}"
        );
    }
    assert_eq!(slow.policy.control_bounds, Some(vec![0.5, 1.0]));
    assert_eq!(slow.domain.low, husky.domain.low);
    assert_eq!(slow.target.std, husky.target.std);
    // A robot faster than the Husky keeps the recipe's step.
    let path = edited_four_husky(
        dir.path(),
        &[
            ("max_speed_mps = 1.0", "max_speed_mps = 2.0"),
            ("max_yaw_rate_rps = 2.0", "max_yaw_rate_rps = 4.0"),
        ],
    );
    let fast = derived(&path);
    assert_eq!(fast.forward.hold_s, husky.forward.hold_s);
    assert!(
        (0.2..=0.3).contains(&fast.forward.dt_s),
        "{}",
        fast.forward.dt_s
    );
}

#[test]
fn the_schedule_follows_the_start_region_the_target_and_the_limits() {
    let dir = tempfile::tempdir().unwrap();
    let path = edited_four_husky(
        dir.path(),
        &[
            ("duration_s = 80.0", "duration_s = 60.0"),
            (
                "uniform = { x_m = [-20.0, 20.0], y_m = [-20.0, 20.0], yaw_rad = [-3.141592653589793, 3.141592653589793] }",
                "uniform = { x_m = [-6.0, 6.0], y_m = [-6.0, 6.0] }",
            ),
            ("mean_m = [0.0, 0.0]", "mean_m = [1.0, 1.0]"),
            (
                "covariance_m2 = [[0.2, 0.0], [0.0, 0.2]]",
                "covariance_m2 = [[0.05, 0.0], [0.0, 0.05]]",
            ),
            ("max_speed_mps = 1.0", "max_speed_mps = 0.5"),
            ("max_yaw_rate_rps = 2.0", "max_yaw_rate_rps = 1.0"),
        ],
    );
    let c = derived(&path);
    assert_eq!(c.domain.low[..2], [-7.0, -7.0]);
    assert_eq!(c.domain.high[..2], [7.0, 7.0]);
    assert_eq!(c.target.mean[..2], [1.0, 1.0]);
    assert_eq!(c.policy.control_bounds, Some(vec![0.5, 1.0]));
    // The cloud's spread grows from s0 = √0.05 m geometrically to 5.5 s0,
    // then linearly to S = √(14²/12 + 1) m, the 14 m box's about the target,
    // at c: a sample at the farthest corner (8√2 m away) then reverses at
    // c · 8√2 / S = 0.9 × 0.5 m/s, and the drive takes
    // [s_c ln 5.5 + S − s_c] / c = 30.4 s, then 16 s at the target: the
    // robot is half the Husky in both limits, so its hold and step are
    // twice the recipe's.
    let (s0, spread) = (0.05f64.sqrt(), (14.0f64 * 14.0 / 12.0 + 1.0).sqrt());
    let s_c = 5.5 * s0;
    let rate = 0.9 * 0.5 * spread / (8.0 * 2f64.sqrt());
    assert!((c.forward.std_rate - rate).abs() < 1e-12);
    assert!((c.forward.alpha - 2.0 * rate / s_c).abs() < 1e-12);
    let moving = (s_c * 5.5f64.ln() + spread - s_c) / rate;
    assert!((moving - 30.4).abs() < 0.05, "{moving}");
    assert!((c.forward.horizon_s - moving - 16.0).abs() < 1e-9);
    assert_eq!(c.forward.hold_s, 16.0);
    assert!((c.forward.sigma - c.forward.alpha.sqrt() * s0).abs() < 1e-12);
    let steps = (c.forward.horizon_s / c.forward.dt_s).round() as usize;
    assert_eq!(steps % 16, 0, "the instances fall on steps");
    assert!(
        (0.45..=0.55).contains(&c.forward.dt_s),
        "{}",
        c.forward.dt_s
    );
    // The drive weights are priced for the task's drive-time scale S / v_max
    // against four_husky's, √(42²/12) m at 1 m/s: this task's 14 m box at
    // 0.5 m/s pays 1.46× for effort, turns and path; reversing keeps its price.
    let price = (42.0f64 * 42.0 / 12.0).sqrt() / (spread / 0.5);
    assert!((price - 1.456).abs() < 0.001, "{price}");
    for (got, recipe) in [
        (c.cost.effort_weight, RECIPE.effort_weight),
        (c.cost.turn_weight, RECIPE.turn_weight),
        (c.cost.path_weight, RECIPE.path_weight),
    ] {
        assert!((got - price * recipe).abs() < 1e-12, "{got} vs {recipe}");
    }
    // Unpriced; the target-frame recipe's (no obstacles, isotropic target).
    assert!(c.policy.target_frame);
    assert_eq!(c.cost.reverse_weight, RECIPE.target_frame.reverse_weight);
}

#[test]
fn listed_poses_and_obstacles_give_the_domain_and_the_grown_footprints() {
    let scenario = Scenario::load(&root().join("scenarios/obstacles.toml")).unwrap();
    let radius = husky_sim::sim::setup::footprint_radius(&scenario).unwrap();
    // The Husky's colliders: 0.99 × 0.69 m about a centred base.
    assert!((radius - 0.495f64.hypot(0.345)).abs() < 0.02, "{radius}");
    // With the scenario's obstacle avoidance on (its default), the policy is
    // trained on the free task: the avoidance steers it round at run time.
    let free = TrainConfig::from_scenario(&scenario, radius).unwrap();
    assert!(free.obstacles.is_empty() && free.cost.obstacle_weight == 0.0);
    // With it off, round the grown footprints.
    let mut scenario = scenario;
    scenario.file.avoidance.enabled = Some(false);
    let c = TrainConfig::from_scenario(&scenario, radius).unwrap();
    assert_eq!(c.obstacles.len(), scenario.file.obstacles.len());
    for (o, spec) in scenario.file.obstacles.iter().zip(&c.obstacles) {
        let grown = o.grown_footprint(radius + RECIPE.obstacle_margin_m);
        assert_eq!(&grown, spec);
    }
    assert!(c.cost.obstacle_weight > 0.0 && c.forward.resample_every == 1);
    // With obstacles the world-input recipe (the target frame knows none).
    assert!(!c.policy.target_frame);
    assert_eq!(
        (
            c.cost.reverse_weight,
            c.optim.spike_rollback,
            c.optim.restarts
        ),
        (RECIPE.reverse_weight, 0.0, 1)
    );

    let dir = tempfile::tempdir().unwrap();
    let path = edited_four_husky(
        dir.path(),
        &[(
            "uniform = { x_m = [-20.0, 20.0], y_m = [-20.0, 20.0], yaw_rad = [-3.141592653589793, 3.141592653589793] }",
            "poses = [[-10.0, 2.0, 0.0], [-4.0, 8.0, 1.0], [5.0, -3.0, 2.0], [-8.0, -6.0, 0.0]]",
        )],
    );
    let c = derived(&path);
    // The poses' bounding box (the target's ±3σ = ±1.34 m is inside) grown by 1 m.
    assert_eq!(c.domain.low[..2], [-11.0, -7.0]);
    assert_eq!(c.domain.high[..2], [6.0, 9.0]);
}

/// A correlated target (until 2026-12-24 refused) is trained as it is:
/// the derived config's marginal stds and x-y correlation give back the
/// scenario's covariance, and the task takes the target-frame recipe, whose
/// network sees the target's major axis from the robot (since session 31;
/// before, such targets took the world-input recipe).
#[test]
fn a_correlated_target_derives_its_covariance() {
    use husky_sim::control::features::major_axis;
    use husky_sim::control::problem::Problem;
    let dir = tempfile::tempdir().unwrap();
    for (covariance, want) in [
        ("[[0.3, -0.12], [-0.12, 0.2]]", [0.3, -0.12, 0.2]),
        // Nearly round: trained as it is too (until session 31 as N(mean, 0.205 I)).
        ("[[0.2, 0.01], [0.01, 0.21]]", [0.2, 0.01, 0.21]),
    ] {
        let c = derived(&edited_four_husky(
            dir.path(),
            &[(
                "covariance_m2 = [[0.2, 0.0], [0.0, 0.2]]",
                &format!("covariance_m2 = {covariance}"),
            )],
        ));
        let t = &c.target;
        let cov = [
            t.std[0] * t.std[0],
            t.correlation_xy * t.std[0] * t.std[1],
            t.std[1] * t.std[1],
        ];
        for (got, want) in cov.iter().zip(want) {
            assert!((got - want).abs() < 1e-12, "{cov:?}");
        }
        assert!(c.policy.target_frame);
        assert_eq!(c.cost.reverse_weight, RECIPE.target_frame.reverse_weight);
        let axis = Problem::new(&c).unwrap().meta.target_axis_rad.unwrap();
        let expected = major_axis(want[0], want[2], want[1]).unwrap();
        assert!((axis - expected).abs() < 1e-9, "{axis} vs {expected}");
    }
    // A diagonal target keeps no correlation at all (the field is left
    // out), and a round one no axis.
    let round = derived(&edited_four_husky(dir.path(), &[]));
    assert_eq!(round.target.correlation_xy, 0.0);
    assert!(round.policy.target_frame);
    assert_eq!(Problem::new(&round).unwrap().meta.target_axis_rad, None);
}

/// A thin start region (40 × 4 m) gets a domain whose short side is grown,
/// about its centre, to half the long one: the policy must not learn to
/// lean on walls the robots will not have.
#[test]
fn a_thin_start_region_gets_a_domain_half_as_wide_as_long() {
    let dir = tempfile::tempdir().unwrap();
    let c = derived(&edited_four_husky(
        dir.path(),
        &[("y_m = [-20.0, 20.0]", "y_m = [-2.0, 2.0]")],
    ));
    let side = |d: usize| c.domain.high[d] - c.domain.low[d];
    // x: the box grown by 1 m; y: half of that, centred on 0.
    assert!((side(0) - 42.0).abs() < 1e-9, "{:?}", c.domain);
    assert!((side(1) - 21.0).abs() < 1e-9, "{:?}", c.domain);
    assert!((c.domain.low[1] + 10.5).abs() < 1e-9, "{:?}", c.domain);
}

#[test]
fn impossible_scenarios_are_refused_with_the_field_that_makes_them_so() {
    let cases: &[(&str, &str, &str)] = &[
        ("duration_s = 80.0", "duration_s = 30.0", "duration_s"),
        (
            "position_scale = 1.0",
            "position_scale = 2.0",
            "policy.position_scale",
        ),
        (
            "max_speed_mps = 1.0",
            "max_speed_mps = 0.0",
            "robot.max_speed_mps",
        ),
        (
            "# The pole at the origin",
            "[[obstacles]]\nshape = \"cylinder\"\nradius_m = 0.5\nhalf_height_m = 0.5\nposition_m = [0.5, 0.0, 0.5]\n# The pole",
            "target.mean_m",
        ),
        // A valid run target, but one the recipe cannot be set in (it was
        // an internal error: the derived config's std was below f32's).
        (
            "covariance_m2 = [[0.2, 0.0], [0.0, 0.2]]",
            "covariance_m2 = [[1e-20, 0.0], [0.0, 1e-20]]",
            "target.covariance_m2",
        ),
        // Wide, but thin across its minor axis (correlation 0.99999).
        (
            "covariance_m2 = [[0.2, 0.0], [0.0, 0.2]]",
            "covariance_m2 = [[0.2, 0.199998], [0.199998, 0.2]]",
            "target.covariance_m2",
        ),
    ];
    for (from, to, field) in cases {
        let dir = tempfile::tempdir().unwrap();
        let path = edited_four_husky(dir.path(), &[(from, to)]);
        let policy = dir.path().join("policy.json");
        let (code, out, err) = husky_sim(&["train", "--scenario", path.to_str().unwrap()]);
        assert_eq!(code, 2, "{field}: exit 2, got {code}: {err}");
        assert!(
            err.contains(field) && err.contains("scenario.toml"),
            "{field}: the message names the file and the field: {err}"
        );
        assert!(out.is_empty(), "{field}: nothing on stdout: {out}");
        assert!(!policy.exists(), "{field}: no policy may be written");
    }
    // A config and --scenario at once, or neither, is a usage error.
    let (code, _, err) = husky_sim(&[
        "train",
        "scenarios/train_husky.toml",
        "--scenario",
        "scenarios/four_husky.toml",
    ]);
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = husky_sim(&["train"]);
    assert_eq!(code, 2, "{err}");
}

/// `train --scenario` on four_husky.toml with `edits` alone, then runs of
/// it at seeds other than the training seed: the median final distance and
/// the share of robots within `radius_m`.
fn trained_and_run(edits: &[(&str, &str)], radius_m: f64) -> (f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let path = edited_four_husky(dir.path(), edits);
    let out = dir.path().join("train");
    let (code, stdout, err) = husky_sim(&[
        "train",
        "--scenario",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("trained"), "{stdout}");
    assert!(
        dir.path().join("policy.json").is_file(),
        "the policy goes to the scenario's policy.file"
    );
    let mut distances = Vec::new();
    let mut successes = 0usize;
    for seed in ["11", "12", "13"] {
        let run_dir = dir.path().join(format!("run{seed}"));
        let (code, _, err) = husky_sim(&[
            "run",
            path.to_str().unwrap(),
            "--seed",
            seed,
            "--no-record",
            "--quiet",
            "--out",
            run_dir.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run_dir.join("report.json")).unwrap())
                .unwrap();
        for r in report["robots"].as_array().unwrap() {
            let d = r["final_distance_m"].as_f64().unwrap();
            distances.push(d);
            successes += usize::from(d <= radius_m);
        }
    }
    distances.sort_by(f64::total_cmp);
    let median = distances[distances.len() / 2];
    (median, successes as f64 / distances.len() as f64)
}

/// The whole path a user takes: a scenario of their own (another start
/// region, target and speed limits), `train --scenario` alone, then runs of
/// that scenario at seeds other than the training seed.
#[test]
fn a_policy_trained_from_a_scenario_drives_its_robots_to_the_target() {
    let (median, success) = trained_and_run(
        &[
            ("duration_s = 80.0", "duration_s = 60.0"),
            ("count = 4", "count = 8"),
            (
                "uniform = { x_m = [-20.0, 20.0], y_m = [-20.0, 20.0], yaw_rad = [-3.141592653589793, 3.141592653589793] }",
                "uniform = { x_m = [-6.0, 6.0], y_m = [-6.0, 6.0] }",
            ),
            ("mean_m = [0.0, 0.0]", "mean_m = [1.0, 1.0]"),
            (
                "covariance_m2 = [[0.2, 0.0], [0.0, 0.2]]",
                "covariance_m2 = [[0.05, 0.0], [0.0, 0.05]]",
            ),
            ("success_radius_m = 1.0", "success_radius_m = 0.6"),
            ("max_speed_mps = 1.0", "max_speed_mps = 0.5"),
            ("max_yaw_rate_rps = 2.0", "max_yaw_rate_rps = 1.0"),
        ],
        0.6,
    );
    // The target N((1, 1), 0.05 I) itself has a median distance of 0.26 m
    // and 0.6 m of radius holds 97 % of it.
    assert!(median <= 0.5, "median final distance {median:.3} m");
    assert!(success >= 0.75, "success {success:.3} (radius 0.6 m)");
}

/// A one-sided task: 16 starts uniform 20-35 m to one side of a target at
/// the domain's edge. With the drive weights at four_husky's prices this
/// training stood still (9 % learned, refused); priced for its scale it
/// arrives (docs/train_from_scenario.md). 48 robots, not the six listed
/// poses of before: six fixed starts are six draws of the final cloud,
/// and their median moved by 0.15 m between policies of equal eval figures.
#[test]
fn a_one_sided_scenario_far_from_its_target_trains_and_arrives() {
    let (median, success) = trained_and_run(
        &[
            ("count = 4", "count = 16"),
            (
                "uniform = { x_m = [-20.0, 20.0], y_m = [-20.0, 20.0], yaw_rad = [-3.141592653589793, 3.141592653589793] }",
                "uniform = { x_m = [-25.0, -10.0], y_m = [-8.0, 8.0], yaw_rad = [-3.141592653589793, 3.141592653589793] }",
            ),
            ("mean_m = [0.0, 0.0]", "mean_m = [10.0, 0.0]"),
            (
                "covariance_m2 = [[0.2, 0.0], [0.0, 0.2]]",
                "covariance_m2 = [[0.3, 0.0], [0.0, 0.3]]",
            ),
            ("success_radius_m = 1.0", "success_radius_m = 1.2"),
        ],
        1.2,
    );
    // The bar for scenarios of one's own; N((10, 0), 0.3 I) itself
    // has a median distance of 0.64 m and 1.2 m of radius holds 91 % of it.
    assert!(median <= 0.8, "median final distance {median:.3} m");
    assert!(success >= 0.75, "success {success:.3} (radius 1.2 m)");
}
