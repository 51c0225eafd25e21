//! The obstacle avoidance at a gap, in the physics loop: a doorway (two
//! walls in a line with a 3 m gap above the target) that leaves the Husky's
//! centre a corridor exactly twice the follow distance wide. Robots that
//! meet the wall beside the gap follow it into the gap and leave there,
//! instead of following the wall round its far end (docs/obstacles.md,
//! "Leaving a follow at a gap"). Where the robots cannot collide, each
//! one's way is the avoidance's alone; where they can, they take the gap in
//! turn (`sim::doorways`).

use husky_sim::config::scenario::Scenario;
use husky_sim::sim::runner::{self, RunOptions};

/// The doorway: 16 Huskies from above the walls to N(0, 0.2 I) below them;
/// `extra` is appended (a `[world]` or `[separation]` line).
fn doorway(dir: &std::path::Path, collide: bool, extra: &str) -> Scenario {
    let assets = concat!(env!("CARGO_MANIFEST_DIR"), "/assets");
    let text = format!(
        r#"name = "doorway"
duration_s = 90.0
control_rate_hz = 20.0
seed = 1

[world]
robot_collisions = {collide}

[robot]
urdf = "{assets}/husky/husky.urdf"

[fleet]
count = 16
min_separation_m = 1.5
uniform = {{ x_m = [-8.0, 8.0], y_m = [10.0, 19.0] }}

[policy]
file = "{assets}/policies/husky_obstacles.json"

[target]
mean_m = [0.0, 0.0]
covariance_m2 = [[0.2, 0.0], [0.0, 0.2]]
success_radius_m = 1.0

[[obstacles]]
shape = "cuboid"
half_extents_m = [6.0, 0.4, 0.5]
position_m = [-7.5, 6.0, 0.5]

[[obstacles]]
shape = "cuboid"
half_extents_m = [6.0, 0.4, 0.5]
position_m = [7.5, 6.0, 0.5]
{extra}
"#
    );
    let path = dir.join("doorway.toml");
    std::fs::write(&path, text).unwrap();
    Scenario::load(&path).unwrap()
}

#[test]
fn a_fleet_drives_through_a_doorway_not_round_its_walls() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = doorway(dir.path(), false, "");
    for seed in [1, 2, 3, 4] {
        let (mut setup, mut commander) = runner::prepare(&scenario, Some(seed)).unwrap();
        let r = runner::run_loop(&mut setup, &mut commander, &mut [], RunOptions::default())
            .unwrap()
            .report;
        println!("seed {seed}:\n{}", r.summary());
        let path = r.fleet.drive.path_ratio.expect("robots with a path").median;
        // Round a wall's far end the median path was 2.8 times the straight
        // line (2.7–2.9 at these seeds); through the gap it is 1.1–1.2.
        assert!(
            path < 1.5,
            "seed {seed}: median path {path:.2} x the straight line"
        );
        assert!(
            r.fleet.physics.success_fraction >= 15.0 / 16.0,
            "seed {seed}: success {:.3}",
            r.fleet.physics.success_fraction
        );
        assert_eq!(r.fleet.robots_touching_obstacles, 0, "seed {seed}");
        assert_eq!(r.fleet.drive.robots_stuck, 0, "seed {seed}");
    }
}

/// How many robots of the doorway's run at `seed` are through the gap at
/// the end (the walls stand 6 m from the target; within 5 m of it a robot
/// is past them).
fn through_the_gap(scenario: &Scenario, seed: u64) -> usize {
    let (mut setup, mut commander) = runner::prepare(scenario, Some(seed)).unwrap();
    let r = runner::run_loop(&mut setup, &mut commander, &mut [], RunOptions::default())
        .unwrap()
        .report;
    assert_eq!(r.fleet.robots_tipped_over, 0, "seed {seed}");
    r.robots
        .iter()
        .filter(|robot| robot.final_distance_m < 5.0)
        .count()
}

#[test]
fn a_colliding_fleet_takes_a_doorway_in_turn() {
    let dir = tempfile::tempdir().unwrap();
    let queued = doorway(dir.path(), true, "");
    let crowded = doorway(dir.path(), true, "[separation]\nqueue_at_doorways = false");
    let seeds = [1, 2, 3, 4];
    let with: Vec<usize> = seeds.iter().map(|&s| through_the_gap(&queued, s)).collect();
    let without: Vec<usize> = seeds
        .iter()
        .map(|&s| through_the_gap(&crowded, s))
        .collect();
    println!("through the gap in 90 s, seeds {seeds:?}: {with:?} in turn, {without:?} without");
    // Without turns the fleet jams in the gap's mouth: 11 of 64 through at
    // these seeds (3, 3, 4, 1); in turn, 37 (11, 8, 9, 9).
    let (with, without): (usize, usize) = (with.iter().sum(), without.iter().sum());
    assert!(with >= 32, "{with} of 64 through in turn");
    assert!(
        2 * without <= with,
        "{without} of 64 through without turns, {with} in turn"
    );
}
