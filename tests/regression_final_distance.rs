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

use husky_sim::sweep::{final_distances, scenario_with};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Serialize, Deserialize)]
struct Golden {
    /// Scenario, relative to the crate root.
    scenario: String,
    /// What a user relies on; a run that misses it fails whatever the golden values.
    bar: Bar,
    /// Allowed change of any robot's final distance from its golden value (m).
    tolerance_m: f64,
    /// Recorded runs.
    runs: Vec<GoldenRun>,
}

#[derive(Debug, Serialize, Deserialize)]
struct Bar {
    /// Every robot ends within this distance of the target mean (m).
    max_final_distance_m: f64,
    /// The fleet's mean final distance, over all seeds (m).
    mean_final_distance_m: f64,
    /// Fraction of robots within the success radius, over all seeds.
    min_success_fraction: f64,
}

#[derive(Debug, Serialize, Deserialize)]
struct GoldenRun {
    seed: u64,
    final_distance_m: Vec<f64>,
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn check(golden_name: &str) {
    let golden_path = root().join("tests/golden").join(golden_name);
    let text = std::fs::read_to_string(&golden_path).unwrap();
    let mut golden: Golden = serde_json::from_str(&text).unwrap();
    let scenario = scenario_with(&root().join(&golden.scenario), &Vec::new()).unwrap();
    let update = std::env::var_os("HUSKY_SIM_UPDATE_GOLDEN").is_some();
    let mut all = Vec::new();
    let mut radius = 0.0;
    let mut failures = Vec::new();
    for run in &mut golden.runs {
        let (physics, _kinematic, r) = final_distances(&scenario, run.seed).unwrap();
        radius = r;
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
        for (i, d) in physics.iter().enumerate() {
            if *d > golden.bar.max_final_distance_m {
                failures.push(format!(
                    "seed {} robot {i}: final distance {d:.3} m is beyond the bar of {} m",
                    run.seed, golden.bar.max_final_distance_m
                ));
            }
        }
        all.extend(physics.iter().copied());
        run.final_distance_m = physics;
    }
    let mean = all.iter().sum::<f64>() / all.len() as f64;
    let success = all.iter().filter(|&&d| d <= radius).count() as f64 / all.len() as f64;
    if mean > golden.bar.mean_final_distance_m {
        failures.push(format!(
            "mean final distance {mean:.3} m is beyond the bar of {} m",
            golden.bar.mean_final_distance_m
        ));
    }
    if success < golden.bar.min_success_fraction {
        failures.push(format!(
            "success fraction {success:.3} is below the bar of {}",
            golden.bar.min_success_fraction
        ));
    }
    if update {
        let json = serde_json::to_string_pretty(&golden).unwrap() + "\n";
        std::fs::write(&golden_path, json).unwrap();
        eprintln!("updated {}", golden_path.display());
    }
    assert!(
        failures.is_empty(),
        "{}:\n{}",
        golden_path.display(),
        failures.join("\n")
    );
}

#[test]
fn four_husky_final_distances_match_golden() {
    check("four_husky.json");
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
