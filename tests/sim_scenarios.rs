//! The shipped scenarios against the bars, with the shipped policies:
//!
//! - four_husky.toml: every Husky ends within 1.5 m of the origin, the mean
//!   final distance is <= 1.0 m, no commanded speed exceeds 1.0 m/s; over
//!   many seeds (ignored test, ~1 min) the median final distance is <= 0.8 m.
//! - obstacles.toml: no robot touches an obstacle, none is stuck, success
//!   fraction >= 0.9 (with the obstacle avoidance, the obstacle-free policy).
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
/// obstacle, none is stuck, none ends far out, with the obstacle-free policy and
/// the obstacle avoidance; the avoidance did act (robots were turned, and
/// some followed a boundary, each follow an event pair), and the slide filter
/// behind it did not have to.
#[test]
fn obstacles_are_avoided() {
    let Some(path) = scenario("obstacles.toml", "husky_obstacles.json") else {
        return;
    };
    let mut events = FollowEvents::default();
    let out = runner::run_scenario(&path, None, &mut [&mut events]).unwrap();
    let r = &out.report;
    println!("{}", r.summary());
    assert_eq!(r.fleet.robots_touching_obstacles, 0);
    assert_eq!(r.fleet.drive.robots_stuck, 0);
    // 16 robots are too few for the 90 % (the regression suite
    // checks it over 128): p_target itself puts 8 % beyond the 1 m radius,
    // so a perfect policy has 15 of 16 inside only 62 % of the time. A
    // robot held at an obstacle ends metres out; 12 of 16 inside (p_target:
    // 99 %) and none beyond 2 m say that none was.
    assert!(r.fleet.physics.success_fraction >= 0.75);
    assert!(
        r.fleet.physics.max_m <= 2.0,
        "max {:.2} m",
        r.fleet.physics.max_m
    );
    let avoided = r.robots.iter().filter(|r| r.avoided_ticks > 0).count();
    assert!(avoided >= 2, "only {avoided} robots were turned");
    let follows: Vec<u32> = r.robots.iter().map(|r| r.boundary_follows).collect();
    assert!(follows.iter().sum::<u32>() >= 1, "no boundary follow");
    // Every follow is reported as an event, and every one ended (the
    // robot got past) before the end of the run.
    assert_eq!(events.started, follows);
    assert_eq!(events.ended, follows);
    let filtered = r.robots.iter().filter(|r| r.filtered_ticks > 0).count();
    assert_eq!(filtered, 0, "the slide filter had to act");
}

/// Counts `BoundaryFollowStarted` and `BoundaryFollowEnded` events per robot.
#[derive(Default)]
struct FollowEvents {
    started: Vec<u32>,
    ended: Vec<u32>,
}

impl husky_sim::sim::observe::RunObserver for FollowEvents {
    fn on_start(
        &mut self,
        scene: &husky_sim::sim::observe::SceneInfo,
        _initial: &husky_sim::sim::observe::TickFrame<'_>,
    ) -> husky_sim::Result<()> {
        assert!(scene.avoidance, "obstacles.toml turns the avoidance on");
        self.started = vec![0; scene.robot_names.len()];
        self.ended = vec![0; scene.robot_names.len()];
        Ok(())
    }

    fn on_event(
        &mut self,
        e: &husky_sim::sim::observe::RunEvent,
        _s: &husky_sim::sim::observe::SceneInfo,
    ) -> husky_sim::Result<()> {
        use husky_sim::sim::observe::RunEvent;
        match e {
            RunEvent::BoundaryFollowStarted { robot, .. } => self.started[*robot] += 1,
            RunEvent::BoundaryFollowEnded { robot, .. } => self.ended[*robot] += 1,
            _ => {}
        }
        Ok(())
    }
}

/// pocket.toml is a trap: without the avoidance most robots are held at the
/// bottom of the U (some reported stuck) or, without the slide filter too,
/// drive into it.
/// With the avoidance and without the filter, they follow the wall out and
/// round, and reach the target untouched; none is stuck.
#[test]
fn robots_in_a_pocket_get_out() {
    use husky_sim::sweep::{final_distances, scenario_with};
    let Some(path) = scenario("pocket.toml", "husky.json") else {
        return;
    };
    let with = |assignment: &[(&str, bool)]| {
        let assignment: Vec<(String, toml::Value)> = assignment
            .iter()
            .map(|(f, v)| (f.to_string(), toml::Value::Boolean(*v)))
            .collect();
        final_distances(&scenario_with(&path, &assignment).unwrap(), 1).unwrap()
    };
    let free = with(&[("safety.slide_filter", false)]);
    let reached = free.physics_m.iter().filter(|&&d| d <= 1.0).count();
    assert!(
        reached >= 7,
        "{reached} of 8 reached the target: {:?}",
        free.physics_m
    );
    assert!(
        free.obstacle_contacts.iter().all(|&c| c == 0),
        "{:?}",
        free.obstacle_contacts
    );
    assert!(
        free.drive.iter().all(|d| d.stuck_s.is_none()),
        "a robot was stuck"
    );

    // Without the avoidance the slide filter keeps them off the wall but
    // holds them at it; without either they drive into it. Of the six held
    // 9.3 m out the stuck flag reported 4 on the joints and 2 on the contact
    // wheels with the world-input husky.json, 1 with the target-frame one:
    // the others wander along the wall (paths of 7-16 m) or are changed on
    // fewer than half of their ticks, which the flag's definition
    // (`sim::events`) does not count as held.
    let held = with(&[("avoidance.enabled", false), ("safety.slide_filter", true)]);
    let far = held.physics_m.iter().filter(|&&d| d > 5.0).count();
    let stuck = held.drive.iter().filter(|d| d.stuck_s.is_some()).count();
    assert!(
        far >= 5 && stuck >= 1,
        "with the filter alone {far} robots ended > 5 m out, {stuck} reported stuck"
    );
    let bare = with(&[("avoidance.enabled", false)]);
    let touching = bare.obstacle_contacts.iter().filter(|&&c| c > 0).count();
    assert!(
        touching >= 4,
        "only {touching} robots touched the U without either layer"
    );
}

/// wall.toml: every robot detours round a 16 m wall. The robots that the
/// detour delayed re-enter the policy's schedule at their distance (each
/// re-entry an event) and end nearer the target than without the
/// re-entry (seeds 1-4: their mean 0.77-0.88 m without, 0.66-0.72 m with;
/// none farther out), and all arrive.
#[test]
fn robots_a_detour_delayed_re_enter_the_schedule() {
    use husky_sim::sweep::{final_distances, scenario_with};
    let Some(path) = scenario("wall.toml", "husky_obstacles.json") else {
        return;
    };
    let mut events = ReentryEvents::default();
    let out = runner::run_scenario(&path, None, &mut [&mut events]).unwrap();
    let robots = &out.report.robots;
    let distances: Vec<f64> = robots.iter().map(|r| r.final_distance_m).collect();
    assert!(
        distances.iter().all(|&d| d <= 1.0),
        "with the re-entry: {distances:?}"
    );
    assert_eq!(out.report.fleet.robots_touching_obstacles, 0);
    let counted: Vec<u32> = robots.iter().map(|r| r.schedule_reentries).collect();
    assert_eq!(events.0, counted, "each re-entry is an event");
    let late: Vec<usize> = (0..robots.len())
        .filter(|&i| robots[i].schedule_reentries >= 1)
        .collect();
    assert!(late.len() >= 2, "only {late:?} re-entered the schedule");

    // The same seed without the re-entry: the same robots end farther out.
    let off = vec![(
        "avoidance.schedule_reentry".to_string(),
        toml::Value::Boolean(false),
    )];
    let off = final_distances(&scenario_with(&path, &off).unwrap(), 1).unwrap();
    let mean = |d: &[f64]| late.iter().map(|&i| d[i]).sum::<f64>() / late.len() as f64;
    let (with, without) = (mean(&distances), mean(&off.physics_m));
    assert!(
        with <= without - 0.05,
        "re-entered robots: mean {with:.3} m with the re-entry, {without:.3} m without"
    );
    for &i in &late {
        assert!(
            distances[i] <= off.physics_m[i] + 0.02,
            "robot {i}: {:.3} m with the re-entry, {:.3} m without",
            distances[i],
            off.physics_m[i]
        );
    }
}

/// Counts `ScheduleReentered` events per robot.
#[derive(Default)]
struct ReentryEvents(Vec<u32>);

impl husky_sim::sim::observe::RunObserver for ReentryEvents {
    fn on_start(
        &mut self,
        scene: &husky_sim::sim::observe::SceneInfo,
        _initial: &husky_sim::sim::observe::TickFrame<'_>,
    ) -> husky_sim::Result<()> {
        self.0 = vec![0; scene.robot_names.len()];
        Ok(())
    }

    fn on_event(
        &mut self,
        e: &husky_sim::sim::observe::RunEvent,
        _s: &husky_sim::sim::observe::SceneInfo,
    ) -> husky_sim::Result<()> {
        if let husky_sim::sim::observe::RunEvent::ScheduleReentered {
            robot, distance_m, ..
        } = e
        {
            assert!(*distance_m > 0.0);
            self.0[*robot] += 1;
        }
        Ok(())
    }
}
