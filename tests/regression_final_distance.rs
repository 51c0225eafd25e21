//! Guards the headline result: the final distance of every robot to the
//! target in the shipped scenarios, at fixed seeds, against golden files in
//! `tests/golden/`. A robot farther than the bar fails; so does any change of
//! more than the tolerance in either direction, so that an improvement is
//! recorded on purpose. To record a deliberate change:
//!
//! ```sh
//! HUSKY_SIM_UPDATE_GOLDEN=1 cargo test --release --test regression_final_distance
//! ```
//!
//! then review and commit the golden files (the bars are kept; only the
//! recorded distances change).

use husky_sim::config::train::TrainConfig;
use husky_sim::control::policy::PolicyFile;
use husky_sim::control::train::{train, TrainObserver};
use husky_sim::sweep::{final_distances, scenario_with, Assignment, DistanceStats, DriveStats};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Golden {
    /// Scenario, relative to the crate root.
    scenario: String,
    /// What a user relies on, as statistics over all robots of all seeds; a
    /// run that misses it fails whatever the golden values.
    bar: Bar,
    /// How the bar was chosen: the baseline it was measured on (other
    /// seeds than these) and the command.
    calibration: String,
    /// Allowed change of any robot's final distance from its golden value (m).
    tolerance_m: f64,
    /// Recorded runs.
    runs: Vec<GoldenRun>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Bar {
    /// Fraction of robots within the success radius, over all seeds.
    min_success_fraction: f64,
    /// The 95th percentile (nearest rank) of the final distance (m); none
    /// where the tail is a cliff (robots held short of an obstacle end ~20 m
    /// out, and whether 5 % of them do is a coin toss: the success bar
    /// counts them instead).
    max_p95_final_distance_m: Option<f64>,
    /// The mean final distance, over all seeds (m).
    max_mean_final_distance_m: f64,
    /// Robots that may touch an obstacle, over all seeds.
    max_robots_touching_obstacles: usize,
    /// Robots that may ever be stuck (held near one spot by the safety
    /// layers for `STUCK_AFTER_S`), over all seeds (none: not checked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    max_robots_stuck: Option<usize>,
    /// How the robots may drive, over all seeds (none: not checked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    drive: Option<DriveBar>,
}

/// Bars on the drive-quality medians (`report.fleet.drive`).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DriveBar {
    /// Median reversals of the commanded speed per robot.
    max_median_speed_reversals: f64,
    /// Median fraction of ticks driven backwards.
    max_median_backward_fraction: f64,
    /// Median path length over the start–end chord.
    max_median_path_ratio: f64,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GoldenRun {
    seed: u64,
    final_distance_m: Vec<f64>,
}

struct Quiet;
impl TrainObserver for Quiet {}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Run the golden file's scenario (with `assignment` applied, as `sweep
/// --set` does) at its seeds; the list of everything that misses the bar or
/// moved by more than the tolerance. With `update`, record the distances.
fn compare(golden_name: &str, assignment: &Assignment, update: bool) -> Vec<String> {
    let golden_path = root().join("tests/golden").join(golden_name);
    let text = std::fs::read_to_string(&golden_path).unwrap();
    let mut golden: Golden = serde_json::from_str(&text).unwrap();
    let scenario = scenario_with(&root().join(&golden.scenario), assignment).unwrap();
    let mut all = Vec::new();
    let mut radius = 0.0;
    let mut failures = Vec::new();
    let mut touching = Vec::new();
    let mut drive = Vec::new();
    for run in &mut golden.runs {
        let run_result = final_distances(&scenario, run.seed).unwrap();
        radius = run_result.success_radius_m;
        for (i, &c) in run_result.obstacle_contacts.iter().enumerate() {
            if c > 0 {
                touching.push(format!("seed {} robot {i} ({c} contacts)", run.seed));
            }
        }
        drive.extend(run_result.drive.iter().copied());
        let physics = run_result.physics_m;
        if !update {
            assert_eq!(
                physics.len(),
                run.final_distance_m.len(),
                "seed {}: fleet size changed",
                run.seed
            );
            for (i, (now, was)) in physics.iter().zip(&run.final_distance_m).enumerate() {
                if (now - was).abs() > golden.tolerance_m {
                    failures.push(format!(
                        "seed {} robot {i}: final distance {now:.3} m, golden {was:.3} m (tolerance {} m)",
                        run.seed, golden.tolerance_m
                    ));
                }
            }
        }
        all.extend(physics.iter().copied());
        run.final_distance_m = physics;
    }
    let stats = DistanceStats::of(&all, radius);
    let (mean, success) = (stats.mean_m, stats.success_fraction);
    eprintln!(
        "{golden_name} {assignment:?}: {} robots, success {success:.3}, p95 {:.3} m, mean {mean:.3} m",
        all.len(),
        stats.p95_m
    );
    if mean > golden.bar.max_mean_final_distance_m {
        failures.push(format!(
            "mean final distance {mean:.3} m is beyond the bar of {} m",
            golden.bar.max_mean_final_distance_m
        ));
    }
    if let Some(bar) = golden.bar.max_p95_final_distance_m {
        if stats.p95_m > bar {
            failures.push(format!(
                "p95 final distance {:.3} m is beyond the bar of {bar} m",
                stats.p95_m
            ));
        }
    }
    if success < golden.bar.min_success_fraction {
        failures.push(format!(
            "success fraction {success:.3} is below the bar of {}",
            golden.bar.min_success_fraction
        ));
    }
    if let Some(bar) = &golden.bar.drive {
        let d = DriveStats::of(&drive);
        let median = |s: Option<husky_sim::report::Spread>| s.map_or(f64::NAN, |s| s.median);
        let (rev, back, path) = (
            median(d.speed_reversals),
            median(d.backward_fraction),
            median(d.path_ratio),
        );
        eprintln!(
            "{golden_name} {assignment:?}: drive medians: reversals {rev}, backwards {back:.3}, path ratio {path:.3}"
        );
        for (what, value, max) in [
            (
                "median speed reversals",
                rev,
                bar.max_median_speed_reversals,
            ),
            (
                "median backward fraction",
                back,
                bar.max_median_backward_fraction,
            ),
            ("median path ratio", path, bar.max_median_path_ratio),
        ] {
            // NaN (no robot has the figure) fails too.
            if value.is_nan() || value > max {
                failures.push(format!("{what} {value:.3} is beyond the bar of {max}"));
            }
        }
    }
    if let Some(bar) = golden.bar.max_robots_stuck {
        let stuck = DriveStats::of(&drive).robots_stuck;
        if stuck > bar {
            failures.push(format!("{stuck} robots were stuck, the bar allows {bar}"));
        }
    }
    if touching.len() > golden.bar.max_robots_touching_obstacles {
        failures.push(format!(
            "{} robots touched an obstacle, the bar allows {}: {}",
            touching.len(),
            golden.bar.max_robots_touching_obstacles,
            touching.join(", ")
        ));
    }
    if update {
        let json = serde_json::to_string_pretty(&golden).unwrap() + "\n";
        std::fs::write(&golden_path, json).unwrap();
        eprintln!("updated {}", golden_path.display());
    }
    failures
}

/// Whether to record new golden values: `HUSKY_SIM_UPDATE_GOLDEN=1` only (a
/// stray `=0` or empty value must not rewrite them).
fn update_requested() -> bool {
    update_requested_by(std::env::var("HUSKY_SIM_UPDATE_GOLDEN").ok().as_deref())
}

fn update_requested_by(value: Option<&str>) -> bool {
    value == Some("1")
}

#[test]
fn golden_files_are_only_rewritten_when_asked_with_1() {
    assert!(update_requested_by(Some("1")));
    for other in [None, Some(""), Some("0"), Some("true"), Some("yes")] {
        assert!(!update_requested_by(other), "{other:?}");
    }
}

#[test]
fn golden_files_parse_strictly() {
    for name in ["four_husky.json", "obstacles.json"] {
        let path = root().join("tests/golden").join(name);
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let golden: Golden = serde_json::from_value(v.clone()).unwrap();
        assert!(
            golden.runs.len() >= 8,
            "{name}: {} seeds",
            golden.runs.len()
        );
        assert!(golden.runs.iter().all(|r| !r.final_distance_m.is_empty()));
        // A misspelt bar would otherwise be ignored and the default used.
        v["bar"]["min_sucess_fraction"] = serde_json::json!(0.99);
        assert!(
            serde_json::from_value::<Golden>(v.clone()).is_err(),
            "{name}: unknown bar field accepted"
        );
        v["bar"]
            .as_object_mut()
            .unwrap()
            .remove("min_sucess_fraction");
        v["extra"] = serde_json::json!(1);
        assert!(
            serde_json::from_value::<Golden>(v).is_err(),
            "{name}: unknown field accepted"
        );
    }
}

fn check(golden_name: &str) {
    let update = update_requested();
    let failures = compare(golden_name, &Vec::new(), update);
    assert!(
        failures.is_empty(),
        "tests/golden/{golden_name}:\n{}",
        failures.join("\n")
    );
}

/// A deliberate regression of four_husky.toml must miss the bar itself, not
/// only move a robot by more than the tolerance.
fn assert_misses_the_bar(what: &str, assignment: Assignment) {
    assert_misses_the_bar_of("four_husky.json", what, assignment);
}

fn assert_misses_the_bar_of(golden_name: &str, what: &str, assignment: Assignment) {
    let failures = compare(golden_name, &assignment, false);
    let bar: Vec<&String> = failures.iter().filter(|f| f.contains("the bar")).collect();
    assert!(
        !bar.is_empty(),
        "{what}: the regression suite should fail on the bar, it reported: {failures:#?}"
    );
    eprintln!(
        "{what}: caught by {} bar failures, e.g. {}",
        bar.len(),
        bar[0]
    );
}

fn set(field: &str, value: toml::Value) -> Assignment {
    vec![(field.to_string(), value)]
}

/// The skid-steer calibration scales turns only, and the policy turns once
/// and then drives straight (issue 14): a track factor 23 % below the
/// contact wheels' 2.07 (turns 1.3x too fast) still meets every bar. The
/// URDF track without the factor (2x too fast) does not since the
/// target-frame policy (success 0.83 on these seeds; the world-input policy
/// before it kept 0.93; docs/regression.md), nor did the spinning policies
/// at 1.3.
#[test]
fn a_miscalibrated_effective_track_still_meets_the_bar() {
    let failures = compare(
        "four_husky.json",
        &set("robot.effective_track_factor", toml::Value::Float(1.6)),
        false,
    );
    let bar: Vec<&String> = failures.iter().filter(|f| f.contains("the bar")).collect();
    assert!(bar.is_empty(), "effective_track_factor 1.6: {bar:#?}");
}

/// The joint wheel model (`robot.wheel_model = "joints"`: motorised wheel
/// joints, with its own track calibration, which the scenarios leave to the
/// model) meets every bar of the default contact model's scenarios: the
/// policy transfers to both (measured over seeds 1001-1032 of four_husky:
/// median 0.584 m against 0.606, success 0.922 against 0.906;
/// docs/regression.md).
#[test]
fn the_joint_wheel_model_meets_the_bar() {
    let joints = set("robot.wheel_model", toml::Value::String("joints".into()));
    let mut moved = Vec::new();
    for golden in ["four_husky.json", "obstacles.json"] {
        let failures = compare(golden, &joints, false);
        let bar: Vec<&String> = failures.iter().filter(|f| f.contains("the bar")).collect();
        assert!(bar.is_empty(), "{golden}, joint wheels: {bar:#?}");
        if !failures.is_empty() {
            moved.push(golden);
        }
    }
    // Not vacuous: the joints drive other trajectories. (On four_husky the
    // target-frame policy steers every robot to within the 0.05 m
    // tolerance of its contact-wheel end, so only obstacles.toml shows it.)
    assert!(
        moved.contains(&"obstacles.json"),
        "the joints should end some robot of obstacles.toml elsewhere than the golden contact wheels"
    );
}

/// A motor too weak for the Husky (10 N m instead of 100) misses the bar.
/// Setting the torque selects the joint wheels, the only model with motors;
/// the default contact wheels are friction-limited and have no motor to
/// weaken.
#[test]
fn a_weak_motor_fails_the_bar() {
    assert_misses_the_bar(
        "motor_max_torque_nm 10",
        set("robot.motor_max_torque_nm", toml::Value::Float(10.0)),
    );
}

// Wheel friction 0.2 is not among the deliberate regressions: over seeds
// 1001-1032 the shipped policy does as well with it as with 1.0 (success 1.0,
// p95 0.715 m against 0.724 m; docs/regression.md), so no honest bar tells
// the two apart.

/// A copy of the shipped policy file with `edit` applied to it; returns the
/// temporary directory (kept alive by the caller) and the file.
fn edited_policy(edit: impl FnOnce(&mut PolicyFile)) -> (tempfile::TempDir, PathBuf) {
    let path = root().join("assets/policies/husky.json");
    let mut file: PolicyFile =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    edit(&mut file);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("policy.json");
    std::fs::write(&out, serde_json::to_string(&file).unwrap()).unwrap();
    (dir, out)
}

#[test]
fn a_flipped_yaw_rate_sign_fails_the_bar() {
    // Negate the network's ω output (last layer's second column and bias):
    // with tanh bounds the commanded ω is exactly −ω, i.e. the unicycle
    // mapping with the sign of ω flipped.
    let (_dir, policy) = edited_policy(|file| {
        let last = file.network.layers.last_mut().unwrap();
        let outputs = last.outputs;
        for (k, w) in last.weight.iter_mut().enumerate() {
            if k % outputs == 1 {
                *w = -*w;
            }
        }
        last.bias[1] = -last.bias[1];
    });
    assert_misses_the_bar(
        "ω sign flipped",
        set(
            "policy.file",
            toml::Value::String(policy.display().to_string()),
        ),
    );
}

#[test]
fn the_spinning_policy_of_the_first_recipe_fails_the_drive_bar() {
    // husky_wrapped.json spins at its yaw limit and flips v with the
    // heading. On the joints it reaches the target as well (success 1.0) and
    // only the drive bars tell it from the shipped policy; on the contact
    // wheels it also misses the success bar (0.805 on seeds 1001-1032), and
    // its median of reversals sits at the bar (3 here, 4.5 there), so the
    // backward driving is the drive bar that must catch it on both.
    let policy = root().join("assets/policies/husky_wrapped.json");
    let wrapped = (
        "policy.file".to_string(),
        toml::Value::String(policy.display().to_string()),
    );
    for (model, drive_bars) in [("contact", 1), ("joints", 2)] {
        let assignment = vec![
            wrapped.clone(),
            (
                "robot.wheel_model".to_string(),
                toml::Value::String(model.into()),
            ),
        ];
        let failures = compare("four_husky.json", &assignment, false);
        let drive: Vec<&String> = failures
            .iter()
            .filter(|f| f.starts_with("median") && f.contains("the bar"))
            .collect();
        assert!(
            drive.len() >= drive_bars
                && drive
                    .iter()
                    .any(|f| f.starts_with("median backward fraction")),
            "{model}: backward driving (and on the joints reversals too) should miss the bar: \
             {failures:#?}"
        );
    }
}

/// The shipped config trained for `epochs` instead of its own, as a policy file.
fn undertrained(epochs: usize) -> (tempfile::TempDir, PathBuf) {
    let mut config = TrainConfig::load(&root().join("scenarios/train_husky.toml")).unwrap();
    config.optim.epochs = epochs;
    let outcome = train(&config, &mut Quiet).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let policy = dir.path().join(format!("{epochs}_epochs.json"));
    std::fs::write(&policy, serde_json::to_string(&outcome.policy).unwrap()).unwrap();
    (dir, policy)
}

#[test]
fn a_policy_trained_for_a_few_epochs_fails_the_bar() {
    let (_dir, policy) = undertrained(5);
    assert_misses_the_bar(
        "5-epoch policy",
        set(
            "policy.file",
            toml::Value::String(policy.display().to_string()),
        ),
    );
}

/// A twelfth of the shipped config's 600 epochs. (The target-frame recipe
/// learns fast: after 75 epochs its policy meets the bar, success 0.969 on
/// these seeds; after 50 it ends at 0.750.)
#[test]
fn a_policy_trained_for_a_twelfth_of_its_epochs_fails_the_bar() {
    let (_dir, policy) = undertrained(50);
    assert_misses_the_bar(
        "50-epoch policy",
        set(
            "policy.file",
            toml::Value::String(policy.display().to_string()),
        ),
    );
}

#[test]
fn four_husky_final_distances_match_golden() {
    check("four_husky.json");
}

/// obstacles.toml's bar is the issue's goal: success >= 0.9, no robot
/// touching an obstacle and none stuck (seeds 1-8, 128 robots), with the
/// obstacle avoidance and the obstacle-free policy.
#[test]
fn obstacles_final_distances_match_golden() {
    check("obstacles.json");
}

/// The avoidance alone meets the bar: the slide filter behind it is only
/// the last resort.
#[test]
fn obstacles_without_the_slide_filter_still_meet_the_bar() {
    let failures = compare(
        "obstacles.json",
        &set("safety.slide_filter", toml::Value::Boolean(false)),
        false,
    );
    let bar: Vec<&String> = failures.iter().filter(|f| f.contains("the bar")).collect();
    assert!(bar.is_empty(), "slide filter off: {bar:#?}");
}

/// Without the avoidance the obstacle-free policy drives into the
/// obstacles: the slide filter keeps robots off them but holds some there.
#[test]
fn obstacles_without_the_avoidance_fail_the_bar() {
    assert_misses_the_bar_of(
        "obstacles.json",
        "avoidance off",
        set("avoidance.enabled", toml::Value::Boolean(false)),
    );
}

#[test]
fn same_inputs_give_identical_reports() {
    let path = root().join("scenarios/four_husky.toml");
    let a = husky_sim::sim::runner::run_scenario(&path, Some(7), &mut []).unwrap();
    let b = husky_sim::sim::runner::run_scenario(&path, Some(7), &mut []).unwrap();
    let strip = |r: &husky_sim::report::RunReport| {
        let mut v = serde_json::to_value(r).unwrap();
        v.as_object_mut().unwrap().remove("timing");
        v
    };
    assert_eq!(strip(&a.report), strip(&b.report));
}
