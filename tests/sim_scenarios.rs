//! The shipped scenarios against the bars, with the shipped policies:
//!
//! - four_husky.toml: every Husky ends within 1.5 m of the origin, the mean
//!   final distance is <= 1.0 m, no commanded speed exceeds 1.0 m/s; over
//!   many seeds (ignored test, ~1 min) the median final distance is <= 0.8 m.
//! - obstacles.toml: no robot touches an obstacle, success fraction >= 0.9
//!   (with the scenario's slide filter).
//!
//! A scenario whose policy file is not in the tree yet is skipped with a note
//! (the policies come from `husky-sim train`); once it is there these fail
//! when the bars are missed.

use husky_sim::sim::runner;
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn scenario(name: &str, policy: &str) -> Option<PathBuf> {
    if !root().join("assets/policies").join(policy).is_file() {
        eprintln!("skipped: assets/policies/{policy} is not there yet");
        return None;
    }
    Some(root().join("scenarios").join(name))
}

#[test]
fn four_husky_reaches_the_target() {
    let Some(path) = scenario("four_husky.toml", "husky.json") else {
        return;
    };
    let out = runner::run_scenario(&path, None, &mut []).unwrap();
    let r = &out.report;
    println!("{}", r.summary());
    for robot in &r.robots {
        assert!(
            robot.final_distance_m <= 1.5,
            "{} ended {:.3} m from the target",
            robot.name,
            robot.final_distance_m
        );
        assert!(!robot.tipped_over, "{} tipped over", robot.name);
    }
    assert!(r.fleet.physics.mean_m <= 1.0);
    assert!(r.fleet.max_cmd_speed_mps <= 1.0);
}

/// `cargo test --release --test sim_scenarios -- --ignored --nocapture`
#[test]
#[ignore]
fn four_husky_over_many_seeds() {
    let Some(path) = scenario("four_husky.toml", "husky.json") else {
        return;
    };
    let mut finals = Vec::new();
    let mut kin = Vec::new();
    for seed in 0..25u64 {
        let out = runner::run_scenario(&path, Some(seed), &mut []).unwrap();
        finals.extend(out.report.robots.iter().map(|r| r.final_distance_m));
        kin.extend(out.report.kinematic.iter().map(|k| k.final_distance_m));
        assert!(out.report.fleet.max_cmd_speed_mps <= 1.0);
    }
    let med = husky_sim::report::median(&finals);
    let kmed = husky_sim::report::median(&kin);
    println!(
        "{} robots over 25 seeds: median final distance {med:.3} m (kinematic {kmed:.3} m)",
        finals.len()
    );
    assert!(med <= 0.8, "median final distance {med:.3} m > 0.8 m");
}

/// The goal at the scenario's own seed: no robot touches an
/// obstacle, 90 % succeed (the slide filter is on in obstacles.toml), and the
/// filter did act: at least two robots met a footprint and were turned along it.
#[test]
fn obstacles_are_avoided() {
    let Some(path) = scenario("obstacles.toml", "husky_obstacles.json") else {
        return;
    };
    let mut events = FilterEvents::default();
    let out = runner::run_scenario(&path, None, &mut [&mut events]).unwrap();
    let r = &out.report;
    println!("{}", r.summary());
    assert_eq!(r.fleet.robots_touching_obstacles, 0);
    assert!(r.fleet.physics.success_fraction >= 0.9);
    let filtered: Vec<usize> = (0..r.robots.len())
        .filter(|&i| r.robots[i].filtered_ticks > 0)
        .collect();
    assert!(filtered.len() >= 2, "only {filtered:?} met a footprint");
    // One event per robot the filter acted on, at its first action.
    assert_eq!(events.robots, filtered);
}

/// Collects the robots of `SlideFilterEngaged` events, in order of robot.
#[derive(Default)]
struct FilterEvents {
    robots: Vec<usize>,
}

impl husky_sim::sim::observe::RunObserver for FilterEvents {
    fn on_event(
        &mut self,
        e: &husky_sim::sim::observe::RunEvent,
        _s: &husky_sim::sim::observe::SceneInfo,
    ) -> husky_sim::Result<()> {
        if let husky_sim::sim::observe::RunEvent::SlideFilterEngaged { robot, .. } = e {
            assert!(!self.robots.contains(robot), "robot {robot} reported twice");
            self.robots.push(*robot);
            self.robots.sort();
        }
        Ok(())
    }
}
