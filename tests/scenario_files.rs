//! The shipped scenarios parse, validate and build: four_husky.toml is the
//! paper's set-up, obstacles.toml a non-convex field whose robots start clear
//! of the obstacles, doorway.toml a single doorway.

use husky_sim::config::scenario::{footprint_distance, Scenario};
use husky_sim::geom::is_strictly_convex;
use husky_sim::sim::avoidance::ObstacleAvoidance;
use husky_sim::sim::doorways::DoorwayQueues;
use husky_sim::sim::runner;
use std::path::{Path, PathBuf};

fn path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name)
}

#[test]
fn four_husky_is_the_papers_setup() {
    let sc = Scenario::load(&path("four_husky.toml")).unwrap();
    let f = &sc.file;
    assert_eq!(sc.name, "four_husky");
    assert_eq!(f.fleet.count, 4);
    let b = f.fleet.uniform.as_ref().unwrap();
    assert_eq!((b.x_m, b.y_m), ([-20.0, 20.0], [-20.0, 20.0]));
    assert_eq!(f.target.covariance_m2, [[0.2, 0.0], [0.0, 0.2]]);
    assert!(f.duration_s >= 80.0);
    assert!((f.world.timestep_s - 1.0 / 240.0).abs() < 1e-12);
    assert_eq!(sc.steps_per_tick, 12);
    assert_eq!(f.robot.max_speed_mps, 1.0);
    assert!(sc.urdf_path.is_file(), "{}", sc.urdf_path.display());
    assert!(sc.policy_path.ends_with("assets/policies/husky.json"));
    assert_eq!(sc.report_path, Path::new("out/four_husky/report.json"));
    let setup = runner::build(&sc, f.seed).unwrap();
    assert_eq!(setup.world.robot_count(), 4);
    for p in &setup.initial {
        assert!(p[0].abs() <= 20.0 && p[1].abs() <= 20.0);
    }
}

#[test]
fn obstacles_scenario_starts_clear() {
    let sc = Scenario::load(&path("obstacles.toml")).unwrap();
    assert!(sc.file.obstacles.len() >= 4);
    for seed in 0..20 {
        let poses = runner::initial_poses(&sc, seed).unwrap();
        for p in &poses {
            for o in &sc.file.obstacles {
                assert!(
                    footprint_distance(o, p[0], p[1]) >= 0.9,
                    "{p:?} near {:?}",
                    o.name
                );
            }
        }
    }
    let setup = runner::build(&sc, sc.file.seed).unwrap();
    assert_eq!(setup.scene.obstacles.len(), sc.file.obstacles.len());
    // Nobody touches anything at rest.
    for i in 0..setup.world.robot_count() {
        for k in 0..setup.world.obstacle_count() {
            assert!(setup.world.obstacle_distance(i, k) > 0.2);
        }
    }
}

#[test]
fn seed_override_changes_the_draw() {
    let sc = Scenario::load(&path("four_husky.toml")).unwrap();
    let a = runner::initial_poses(&sc, 1).unwrap();
    let b = runner::initial_poses(&sc, 1).unwrap();
    let c = runner::initial_poses(&sc, 2).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn convexity_check() {
    assert!(is_strictly_convex(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]));
    assert!(is_strictly_convex(&[[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]]));
    assert!(!is_strictly_convex(&[
        [0.0, 0.0],
        [2.0, 0.0],
        [1.0, 0.5],
        [2.0, 2.0],
        [0.0, 2.0]
    ]));
    // A pentagram's vertices in star order turn twice.
    let star: Vec<[f64; 2]> = (0..5)
        .map(|k| {
            let a = k as f64 * 4.0 * std::f64::consts::PI / 5.0;
            [a.cos(), a.sin()]
        })
        .collect();
    assert!(!is_strictly_convex(&star));
}

#[test]
fn footprint_distances() {
    let sc = Scenario::load(&path("obstacles.toml")).unwrap();
    let wall = &sc.file.obstacles[0]; // cuboid, half (3.5, 0.5), at (-10, 13.5)
    assert!((footprint_distance(wall, -10.0, 15.5) - 1.5).abs() < 1e-12);
    assert!((footprint_distance(wall, -10.0, 13.5) + 0.5).abs() < 1e-12);
    assert!((footprint_distance(wall, -15.5, 13.5) - 2.0).abs() < 1e-12);
}

/// doorway.toml's two walls leave one doorway, in the gap's middle: 3 m
/// less the band on each side (the Husky's half diagonal and the
/// avoidance's margin) for the robot's centre, its way through along y.
/// obstacles.toml has none (its gaps are wider than three reaches).
#[test]
fn doorway_has_one_doorway_and_obstacles_none() {
    let doors = |name: &str| {
        let scenario = Scenario::load(&path(name)).unwrap();
        let (setup, _) = runner::prepare(&scenario, None).unwrap();
        let reach = setup.world.footprint(0).reach();
        let file = &scenario.file;
        let avoidance = ObstacleAvoidance::new(
            &file.avoidance,
            &file.obstacles,
            reach,
            file.target.mean_m,
            1.0,
            file.fleet.count,
        )
        .unwrap();
        let queues = DoorwayQueues::new(&avoidance, reach, [1.0, 2.0], 0.05, 16);
        (
            queues.map(|q| q.doors().to_vec()).unwrap_or_default(),
            reach,
            file.avoidance.margin_m,
        )
    };
    let (found, reach, margin) = doors("doorway.toml");
    assert_eq!(found.len(), 1, "{found:?}");
    let door = found[0];
    assert!(
        (door.width_m - (3.0 - 2.0 * (reach + margin))).abs() < 1e-3,
        "{door:?}"
    );
    assert!(
        door.centre[0].abs() < 1e-3 && (door.centre[1] - 6.0).abs() < 1e-3,
        "{door:?}"
    );
    assert!((door.through[1].abs() - 1.0).abs() < 1e-6, "{door:?}");
    assert!(doors("obstacles.toml").0.is_empty());
}
