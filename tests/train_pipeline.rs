//! Guards the training pipeline end to end: a short run cuts the cost, the
//! same seed gives the same policy file, a saved and reloaded policy gives
//! identical actions, and bad configs fail with a clear message.

mod support;

use burn::tensor::{Device, Tensor, TensorData};
use husky_sim::config::train::TrainConfig;
use husky_sim::control::network::Mlp;
use husky_sim::control::policy::Policy;
use husky_sim::control::problem::Problem;
use husky_sim::control::rollout::Rollout;
use husky_sim::control::train::{train, TrainObserver};
use std::path::Path;
use std::process::Command;

use support::train::{short, short_toml};

struct Quiet;
impl TrainObserver for Quiet {}

#[test]
fn short_training_cuts_the_cost_by_a_third_and_is_repeatable() {
    let config = short();
    let a = train(&config, &mut Quiet).unwrap();
    let first = a.log.first().unwrap().cost;
    let last = a.log.last().unwrap().cost;
    assert!(
        last < 0.67 * first,
        "40 epochs should cut the cost by at least a third: {first} -> {last}"
    );
    // The policy pulls fresh uniform test states towards the target.
    let s = &a.eval.summary;
    assert!(
        s.mean_xy_distance < 1.6,
        "mean distance {}",
        s.mean_xy_distance
    );
    assert!(
        s.max_abs_control.iter().all(|&u| u <= 3.0),
        "bounds violated: {:?}",
        s.max_abs_control
    );
    // Same config and seed: the same policy, bit for bit.
    let b = train(&config, &mut Quiet).unwrap();
    assert_eq!(
        serde_json::to_string(&a.policy).unwrap(),
        serde_json::to_string(&b.policy).unwrap()
    );
}

/// At a learning rate of 0.2 the first Adam steps saturate the short
/// config's network: the cost jumps from 6.3 to 26 and stays there. With
/// `optim.spike_rollback` training goes back to the network before the
/// jump and on at half the rate, and trains as a normal run does.
#[test]
fn a_cost_spike_is_rolled_back_and_training_recovers() {
    let mut config = short();
    config.optim.learning_rate = 0.2;
    let stuck = train(&config, &mut Quiet).unwrap();
    let first = stuck.log.first().unwrap().cost;
    let stuck_last = stuck.log.last().unwrap().cost;
    assert!(
        stuck_last > 2.0 * first,
        "the premise: {first} -> {stuck_last}"
    );
    assert!(stuck.rollbacks.is_empty());
    config.optim.spike_rollback = 0.25;
    let recovered = train(&config, &mut Quiet).unwrap();
    let last = recovered.log.last().unwrap().cost;
    assert!(
        !recovered.rollbacks.is_empty() && recovered.rollbacks[0] <= 5,
        "rollbacks after epochs {:?}",
        recovered.rollbacks
    );
    assert!(last < 0.67 * first, "{first} -> {last}");
    assert_eq!(
        recovered.policy.meta.metrics["rollbacks"],
        serde_json::json!(recovered.rollbacks)
    );
}

/// Three runs from their own initial networks and draws; the first is the
/// run without restarts, and the one kept is the best on the validation
/// draw, whose divergences the metadata lists.
#[test]
fn restarts_keep_the_run_that_does_best_on_the_validation_draw() {
    let mut config = short();
    config.optim.validate_every = 10;
    let single = train(&config, &mut Quiet).unwrap();
    config.optim.restarts = 3;
    let multi = train(&config, &mut Quiet).unwrap();
    let runs = &multi.policy.meta.metrics["restarts"];
    let scores: Vec<f64> = serde_json::from_value(runs["validation_divergences"].clone()).unwrap();
    assert_eq!(scores.len(), 3);
    let validated = |o: &husky_sim::control::train::TrainOutcome| {
        o.policy.meta.metrics["validation"]["divergence"]
            .as_f64()
            .unwrap()
    };
    assert_eq!(
        scores[0],
        validated(&single),
        "run 0 is the run without restarts"
    );
    assert!(
        scores[1] != scores[0] && scores[2] != scores[1],
        "{scores:?}"
    );
    let best = (0..3)
        .min_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .unwrap();
    assert_eq!(multi.restart, best);
    assert_eq!(runs["chosen"], best);
    assert_eq!(validated(&multi), scores[best]);
    if best == 0 {
        assert_eq!(multi.policy.network, single.policy.network);
    } else {
        assert!(scores[best] < scores[0]);
    }
    assert!(single.policy.meta.metrics.get("restarts").is_none());
}

#[test]
fn averaged_weights_are_saved_when_asked_for() {
    let mut config = short();
    config.optim.epochs = 20;
    let plain = train(&config, &mut Quiet).unwrap();
    config.optim.ema_decay = 0.8;
    let averaged = train(&config, &mut Quiet).unwrap();
    assert_eq!(averaged.policy.meta.metrics["saved_network"], "ema");
    assert_eq!(plain.policy.meta.metrics["saved_network"], "best_epoch");
    // The same run (same costs and steps), another network kept.
    assert_eq!(
        plain.log.iter().map(|e| e.cost).collect::<Vec<_>>(),
        averaged.log.iter().map(|e| e.cost).collect::<Vec<_>>()
    );
    assert_ne!(plain.policy.network, averaged.policy.network);
    // As good as the plain run within the spread of a short training (an
    // untrained policy leaves uniform test states about 2.3 from the target).
    let (a, p) = (
        averaged.eval.summary.mean_xy_distance,
        plain.eval.summary.mean_xy_distance,
    );
    assert!(a < p + 0.2 && a < 1.6, "averaged {a:.3}, plain {p:.3}");
}

/// `optim.validate_every`: the network kept is the best of the validated
/// ones on the validation draw. With a constant learning rate a shorter run
/// is a prefix of a longer one, so runs of 4, 8 and 12 epochs that validate
/// only their last network give the candidates of one 12-epoch run that
/// validates every 4.
#[test]
fn the_network_kept_is_the_best_on_the_validation_draw() {
    let mut config = short();
    config.optim.final_learning_rate = None;
    config.optim.plateau_epochs = 0;
    config.optim.validate_every = 1000;
    let candidates: Vec<(usize, f64, _)> = [4, 8, 12]
        .into_iter()
        .map(|epochs| {
            let mut c = config.clone();
            c.optim.epochs = epochs;
            let o = train(&c, &mut Quiet).unwrap();
            let m = &o.policy.meta.metrics;
            assert_eq!(
                m["validation"]["epoch"], epochs,
                "only the last is validated"
            );
            let d = m["validation"]["divergence"].as_f64().unwrap();
            (epochs, d, o.policy.network)
        })
        .collect();
    config.optim.epochs = 12;
    config.optim.validate_every = 4;
    let o = train(&config, &mut Quiet).unwrap();
    let m = &o.policy.meta.metrics;
    assert_eq!(m["saved_network"], "best_validation");
    let best = candidates
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    let scores: Vec<(usize, f64)> = candidates.iter().map(|c| (c.0, c.1)).collect();
    assert_eq!(m["validation"]["epoch"], best.0, "candidates {scores:?}");
    assert_eq!(m["validation"]["divergence"].as_f64().unwrap(), best.1);
    assert_eq!(o.policy.network, best.2, "the best candidate's weights");
    // Training itself is the same run: validation only chooses.
    assert!(
        scores.iter().all(|s| s.1.is_finite() && s.1 > 0.0),
        "{scores:?}"
    );
}

#[test]
fn saved_and_reloaded_policy_gives_identical_actions() {
    // The state inputs, and the target-frame ones for a target that is not
    // round (its axis seen from the robot).
    let mut turned = short();
    turned.policy.target_frame = true;
    turned.domain.angle_dims = vec![2];
    (turned.domain.low[2], turned.domain.high[2]) = (-std::f64::consts::PI, std::f64::consts::PI);
    turned.target.std = vec![0.4, 0.2, turned.target.std[2]];
    turned.target.correlation_xy = 0.3;
    for mut config in [short(), turned.checked(Path::new("turned.toml")).unwrap()] {
        config.optim.epochs = 3;
        saved_policy_acts_as_trained(&config);
    }
}

/// Train `config` briefly, save and reload its policy: the burn network
/// gives bit-identical controls before and after, and the simulator's
/// plain-Rust inference agrees with burn to f32 precision.
fn saved_policy_acts_as_trained(config: &TrainConfig) {
    let outcome = train(config, &mut Quiet).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&outcome.policy).unwrap(),
    )
    .unwrap();
    let loaded = Policy::load(&path).unwrap();
    assert_eq!(
        loaded.to_file(),
        outcome.policy,
        "the file round-trips exactly"
    );
    let device = Device::flex();
    let problem = Problem::new(config).unwrap();
    let before = Mlp::from_weights(&outcome.policy.network, &device);
    let after = Mlp::from_weights(loaded.network(), &device);
    let rollout: Rollout<'_> = problem.rollout();
    let states: Vec<f32> = problem.forward_final.to_f32();
    let n = problem.forward_final.len();
    let x = Tensor::<2>::from_data(TensorData::new(states.clone(), [n, 3]), &device);
    let ua: Vec<f32> = rollout
        .controls(&before, x.clone(), 1.25, &device)
        .into_data()
        .try_into_vec()
        .unwrap();
    let ub: Vec<f32> = rollout
        .controls(&after, x, 1.25, &device)
        .into_data()
        .try_into_vec()
        .unwrap();
    assert_eq!(ua, ub);
    let xs: Vec<f64> = states.iter().map(|&v| v as f64).collect();
    let mut uc = vec![0.0; n * 2];
    loaded.act_batch(&xs, 1.25, &mut uc);
    for (i, (a, c)) in ua.iter().zip(&uc).enumerate() {
        assert!(
            (*a as f64 - c).abs() < 1e-4,
            "{}: sample {i}: burn {a} vs plain {c}",
            config.name
        );
    }
}

fn husky_sim(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn bad_config(edit: &str, from: &str, to: &str) -> (i32, String) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("{edit}.toml"));
    let text = short_toml();
    assert!(text.contains(from), "fixture edit {edit}: {text}");
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    let policy = dir.path().join("policy.json");
    let r = husky_sim(&[
        "train",
        path.to_str().unwrap(),
        "--policy",
        policy.to_str().unwrap(),
    ]);
    assert!(!policy.exists(), "{edit}: no policy may be written");
    r
}

#[test]
fn bad_configs_fail_with_a_clear_message() {
    for (edit, from, to, needle) in [
        ("unknown_field", "seed = 5", "seed = 5\nsede = 4", "sede"),
        (
            "negative_sigma",
            "sigma = 1.0",
            "sigma = -1.0",
            "forward.sigma",
        ),
        (
            "zero_samples",
            "samples = 200",
            "samples = 0",
            "forward.samples",
        ),
        (
            "nan",
            "horizon_s = 5.0",
            "horizon_s = nan",
            "forward.horizon_s",
        ),
        ("bad_system", "\"unicycle\"", "\"bicycle\"", "system"),
        (
            "ema_of_one",
            "learning_rate = 0.01",
            "learning_rate = 0.01\nema_decay = 1.0",
            "optim.ema_decay",
        ),
        (
            "negative_spike_rollback",
            "learning_rate = 0.01",
            "learning_rate = 0.01\nspike_rollback = -0.25",
            "optim.spike_rollback",
        ),
        (
            "restarts_without_validation",
            "learning_rate = 0.01",
            "learning_rate = 0.01\nrestarts = 3",
            "optim.validate_every > 0",
        ),
        (
            "zero_restarts",
            "learning_rate = 0.01",
            "learning_rate = 0.01\nrestarts = 0",
            "optim.restarts",
        ),
        (
            "beta2_of_one",
            "learning_rate = 0.01",
            "learning_rate = 0.01\nadam_beta2 = 1.0",
            "optim.adam_beta2",
        ),
        (
            "negative_margin",
            "obstacle_margin = 0.0",
            "obstacle_margin = -0.2",
            "forward.obstacle_margin",
        ),
        (
            "drift_center_without_drift",
            "horizon_s = 5.0",
            "horizon_s = 5.0\ndrift_center = [0.0, 0.0, 0.0]",
            "forward.drift_center",
        ),
        (
            "drift_center_of_two",
            "drift_k = 0.0",
            "drift_k = 1.0\ndrift_center = [0.0, 0.0]",
            "forward.drift_center",
        ),
    ] {
        let (code, stderr) = bad_config(edit, from, to);
        assert_eq!(code, 2, "{edit}: exit code, stderr: {stderr}");
        assert!(
            stderr.contains(needle),
            "{edit}: message should name `{needle}`: {stderr}"
        );
        assert!(
            stderr.contains(&format!("{edit}.toml")),
            "{edit}: message should name the file: {stderr}"
        );
    }
    let (code, stderr) = husky_sim(&["train", "/nonexistent/config.toml"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("/nonexistent/config.toml"), "{stderr}");
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt.json");
    std::fs::write(
        &corrupt,
        "{\"format\": \"husky-sim-policy\", \"format_version\": 1, \"meta\": {",
    )
    .unwrap();
    let (code, stderr) = husky_sim(&[
        "eval",
        corrupt.to_str().unwrap(),
        "--out",
        dir.path().join("e").to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("corrupt.json") && stderr.contains("not a valid policy file"),
        "{stderr}"
    );
}

#[test]
fn cosine_learning_rate_runs_from_the_first_to_the_final_value() {
    let mut config = short();
    config.optim.epochs = 101;
    assert_eq!(
        config.learning_rate_at(1),
        0.01,
        "constant without a final rate"
    );
    assert_eq!(config.learning_rate_at(101), 0.01);
    config.optim.final_learning_rate = Some(0.001);
    assert!((config.learning_rate_at(1) - 0.01).abs() < 1e-12);
    assert!(
        (config.learning_rate_at(51) - 0.0055).abs() < 1e-12,
        "halfway: the mean"
    );
    assert!((config.learning_rate_at(101) - 0.001).abs() < 1e-12);
    let rates: Vec<f64> = (1..=101).map(|e| config.learning_rate_at(e)).collect();
    assert!(
        rates.windows(2).all(|w| w[1] < w[0]),
        "decays monotonically"
    );
}

#[test]
fn resampled_training_is_repeatable_and_differs_from_a_fixed_forward_set() {
    let mut config = short();
    config.optim.epochs = 6;
    config.forward.resample_every = 2;
    let a = train(&config, &mut Quiet).unwrap();
    let b = train(&config, &mut Quiet).unwrap();
    assert_eq!(a.policy.network, b.policy.network, "same seed, same policy");
    let costs = |o: &husky_sim::control::train::TrainOutcome| -> Vec<f64> {
        o.log.iter().map(|l| l.cost).collect()
    };
    config.forward.resample_every = 0;
    let fixed = train(&config, &mut Quiet).unwrap();
    // Epochs 1-2 see the same clouds either way; epoch 3 sees new ones.
    assert_eq!(costs(&a)[..2], costs(&fixed)[..2]);
    assert_ne!(costs(&a)[2], costs(&fixed)[2]);
}

#[test]
fn eval_reports_the_spread_over_independent_draws() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let policy = root.join("assets/policies/notebook.json");
    let out = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .args([
            "eval",
            policy.to_str().unwrap(),
            "--samples",
            "400",
            "--draws",
            "3",
        ])
        .args(["--seed", "7", "--out", dir.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("over 3 draws (seeds 7–9)"), "{stdout}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("eval.json")).unwrap())
            .unwrap();
    let d = &v["draws"];
    assert_eq!(d["seeds"], serde_json::json!([7, 8, 9]));
    let dist: Vec<f64> = serde_json::from_value(d["mean_xy_distance"].clone()).unwrap();
    // The first draw is the report's own figure; the others are other draws.
    assert_eq!(dist[0], v["mean_xy_distance"].as_f64().unwrap());
    assert!(dist[1] != dist[0] && dist[2] != dist[1], "{dist:?}");
    // Three draws of 400 states of the notebook policy: all near 0.33.
    assert!(dist.iter().all(|x| (0.25..0.45).contains(x)), "{dist:?}");
    let spread = &d["mean_xy_distance_spread"];
    assert_eq!(spread["of"], 3);
    let max = dist.iter().copied().fold(f64::MIN, f64::max);
    assert_eq!(spread["max"].as_f64().unwrap(), max);
    let (code, stderr) = husky_sim(&["eval", policy.to_str().unwrap(), "--draws", "0"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--draws"), "{stderr}");
}

/// A recipe that cannot learn (a learning rate of 1e-9) stops on its cost
/// plateau after `optim.plateau_epochs`, and `train` refuses to ship the
/// policy: exit 1, the reason, no file at the policy path, and the policy,
/// log and plots kept in the output directory.
#[test]
fn a_stuck_recipe_stops_on_its_plateau_and_is_not_shipped() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("stuck.toml");
    let text = short_toml();
    assert!(text.contains("learning_rate = 0.01"));
    let text = text.replacen(
        "learning_rate = 0.01",
        "learning_rate = 1e-9\nplateau_epochs = 5",
        1,
    );
    std::fs::write(&path, text).unwrap();
    let policy = dir.path().join("policy.json");
    let out = dir.path().join("out");
    let run = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .args(["train", path.to_str().unwrap(), "--policy"])
        .arg(&policy)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{err}");
    assert!(
        err.contains("did not reach p_target") && err.contains("at epoch 6 of 40"),
        "{err}"
    );
    // Off a terminal, progress comes as a line at every tenth of the epochs.
    let progress: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("training: "))
        .collect();
    assert_eq!(progress.len(), 1, "{err}");
    assert!(
        progress[0].starts_with("training: epoch 4 of 40 (run 1 of 1), cost "),
        "{err}"
    );
    assert!(!policy.exists(), "a stuck policy must not be shipped");
    assert!(out.join("rejected_policy.json").is_file());
    // The log goes under its rejected name (an earlier training's stays).
    assert!(!out.join("training_log.csv").exists());
    let log = std::fs::read_to_string(out.join("training_log.rejected.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + 6, "header and epochs 1-6:\n{log}");
    let kept = Policy::load(&out.join("rejected_policy.json")).unwrap();
    assert_eq!(kept.meta.metrics["epochs"], 6);
}

/// Every shipped training config loads, validates and suits its engine.
#[test]
fn every_shipped_training_config_loads() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if name.starts_with("train_") && name.ends_with(".toml") {
            let config = husky_sim::config::train::TrainConfig::load(&path)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            husky_sim::control::train::check_engine(&config, &path)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            names.push(name);
        }
    }
    names.sort();
    for expected in [
        "train_brockett.toml",
        "train_five_d.toml",
        "train_husky.toml",
        "train_notebook.toml",
        "train_unicycle_gaussians.toml",
    ] {
        assert!(
            names.iter().any(|n| n == expected),
            "{expected} in {names:?}"
        );
    }
}

/// The lean final divergence (validation, figure curves) is the full
/// evaluation's, on the same draw, and so is the draw's floor.
#[test]
fn the_lean_final_divergence_is_the_evaluations() {
    use husky_sim::control::eval::{evaluate, final_divergence, TestDraw};
    let mut config = short();
    config.optim.epochs = 3;
    let outcome = train(&config, &mut Quiet).unwrap();
    let policy = Policy::from_file(outcome.policy, std::path::Path::new("p")).unwrap();
    let full = evaluate(&policy, &config, 500, 7).unwrap().summary;
    let draw = TestDraw::new(&config, 500, 7);
    assert_eq!(
        final_divergence(&policy, &config, &draw).unwrap(),
        full.final_divergence
    );
    assert_eq!(draw.floor(&config), full.target_floor_divergence);
}

/// Issue 13: the Brockett integrator's shipped config ends within 1.5x of
/// the kernel KL's own floor (p_target against p_target) on the final
/// evaluation's fresh test states, with the target's spread in every
/// coordinate (a cloud too narrow can still score a low divergence against
/// a wide kernel). Seeds 1-8 end at 1.17-1.35x (docs/figures.md).
#[test]
fn the_brockett_config_ends_within_one_and_a_half_times_the_floor() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/train_brockett.toml");
    let config = husky_sim::config::train::TrainConfig::load(&path).unwrap();
    let outcome = train(&config, &mut Quiet).unwrap();
    let s = &outcome.eval.summary;
    let ratio = s.final_divergence / s.target_floor_divergence;
    assert!(
        ratio <= 1.5,
        "final KL {} against a floor of {} ({ratio:.2}x)",
        s.final_divergence,
        s.target_floor_divergence
    );
    for (k, (&m, &sd)) in s.final_mean.iter().zip(&s.final_std).enumerate() {
        assert!(m.abs() <= 0.05, "x{}: mean {m}", k + 1);
        assert!(
            (sd - 0.3).abs() <= 0.045,
            "x{}: std {sd} against 0.3",
            k + 1
        );
    }
}
