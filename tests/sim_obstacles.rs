//! Robots never pass through obstacles: a Husky driven flat out into a wall, a
//! pillar, a wedge (convex prism) and a boulder stops at the surface, the
//! parry distance never goes deeper than a couple of centimetres, and the
//! report counts the contact.

use husky_sim::bench::physics::flat_scenario;
use husky_sim::config::scenario::{ObstacleConfig, ObstacleShape, Scenario};
use husky_sim::sim::observe::{RunObserver, TickFrame};
use husky_sim::sim::runner::{self, ConstantCommander, RunOptions, RunOutcome};
use std::path::Path;

/// Half length of the chassis box (m).
const FRONT: f64 = 0.9874 / 2.0;

fn obstacle(shape: ObstacleShape) -> (ObstacleConfig, f64) {
    let mut o = ObstacleConfig {
        name: Some(format!("{shape:?}")),
        shape,
        half_extents_m: None,
        radius_m: None,
        half_height_m: None,
        points_m: None,
        position_m: [0.0, 0.0, 0.5],
        yaw_rad: 0.0,
        friction: 0.5,
    };
    // Returns the obstacle and the x of its face towards the robot.
    let face = 3.0;
    match shape {
        ObstacleShape::Cuboid => {
            o.half_extents_m = Some([0.25, 3.0, 0.5]);
            o.position_m = [face + 0.25, 0.0, 0.5];
        }
        ObstacleShape::Cylinder => {
            o.radius_m = Some(0.6);
            o.half_height_m = Some(1.0);
            o.position_m = [face + 0.6, 0.0, 1.0];
        }
        ObstacleShape::Ball => {
            o.radius_m = Some(0.8);
            // Centre at chassis height, so its equator is what the chassis meets.
            o.position_m = [face + 0.8, 0.0, 0.25];
        }
        ObstacleShape::Prism => {
            // A wedge whose flat face x = 0 (local) looks at the robot.
            o.points_m = Some(vec![[0.0, -2.0], [1.5, 0.0], [0.0, 2.0]]);
            o.half_height_m = Some(0.5);
            o.position_m = [face, 0.0, 0.5];
        }
    }
    (o, face)
}

#[derive(Default)]
struct MaxX(f64);
impl RunObserver for MaxX {
    fn on_tick(&mut self, f: &TickFrame<'_>) -> husky_sim::Result<()> {
        self.0 = self.0.max(f.robots[0].base.translation[0]);
        Ok(())
    }
}

/// One robot at the origin heading +x, and the obstacle `o`, for 8 s.
fn scenario(o: ObstacleConfig) -> Scenario {
    scenario_with(vec![[0.0, 0.0, 0.0]], vec![o])
}

/// Robots at `poses` (x, y, yaw) among `obstacles`, for 8 s.
fn scenario_with(poses: Vec<[f64; 3]>, obstacles: Vec<ObstacleConfig>) -> Scenario {
    let mut file = flat_scenario(poses.len(), 8.0).unwrap().file;
    file.fleet.uniform = None;
    file.fleet.poses = Some(poses);
    file.obstacles = obstacles;
    // These tests drive into obstacles on purpose: no avoidance.
    file.avoidance.enabled = Some(false);
    Scenario::from_file(file, Path::new("<test>")).unwrap()
}

/// Run `sc` with every robot driven straight ahead at 1 m/s.
fn drive_straight(sc: &Scenario, observers: &mut [&mut dyn RunObserver]) -> RunOutcome {
    let mut setup = runner::build(sc, 1).unwrap();
    let mut cmd = ConstantCommander { v: 1.0, omega: 0.0 };
    runner::run_loop(&mut setup, &mut cmd, observers, RunOptions::default()).unwrap()
}

#[test]
fn robots_stop_at_every_obstacle_shape() {
    for shape in [
        ObstacleShape::Cuboid,
        ObstacleShape::Cylinder,
        ObstacleShape::Prism,
        ObstacleShape::Ball,
    ] {
        let (o, face) = obstacle(shape);
        let sc = scenario(o);

        // Through the runner: the report sees the contact, the robot stays out.
        let mut max_x = MaxX::default();
        let out = drive_straight(&sc, &mut [&mut max_x]);
        let r = &out.report.robots[0];
        assert!(
            r.touched_obstacle && r.obstacle_contacts >= 1,
            "{shape:?}: contact not reported"
        );
        assert!(
            max_x.0 + FRONT <= face + 0.03,
            "{shape:?}: chassis front reached x = {:.3}, face at {face}",
            max_x.0 + FRONT
        );
        assert!(!r.tipped_over, "{shape:?}: tipped over");
        assert_eq!(out.report.fleet.robots_touching_obstacles, 1);
        // The kinematic unicycle beside it has no contacts: it drives on
        // through, and the report says so.
        assert!(
            out.report.kinematic[0].passed_through_obstacle,
            "{shape:?}: the kinematic unicycle should drive through"
        );
        assert_eq!(out.report.fleet.kinematic_through_obstacles, 1);

        // Step by step: the exact distance never goes deeper than 2 cm.
        let mut setup = runner::build(&sc, 1).unwrap();
        setup.world.set_command(0, 1.0, 0.0);
        let mut deepest = f64::INFINITY;
        for _ in 0..(6 * 240) {
            setup.world.step();
            deepest = deepest.min(setup.world.obstacle_distance(0, 0));
        }
        assert!(deepest > -0.02, "{shape:?}: penetrated {deepest:.4} m");
        assert!(
            deepest < 0.01,
            "{shape:?}: never reached the obstacle ({deepest:.3} m)"
        );
    }
}

#[test]
fn a_robot_beside_an_obstacle_does_not_touch_it() {
    let (mut o, _) = obstacle(ObstacleShape::Cuboid);
    // Move the wall 2 m to the side of the robot's straight path.
    o.position_m = [3.25, 5.5, 0.5];
    let out = drive_straight(&scenario(o), &mut []);
    assert!(!out.report.robots[0].touched_obstacle);
    assert!(out.report.robots[0].final_pose.x_m > 6.0);
    assert!(!out.report.kinematic[0].passed_through_obstacle);
    assert_eq!(out.report.fleet.kinematic_through_obstacles, 0);
}

#[derive(Default)]
struct KinematicEntries(Vec<(usize, String)>);
impl RunObserver for KinematicEntries {
    fn on_event(
        &mut self,
        e: &husky_sim::sim::observe::RunEvent,
        _scene: &husky_sim::sim::observe::SceneInfo,
    ) -> husky_sim::Result<()> {
        if let husky_sim::sim::observe::RunEvent::KinematicInsideObstacle {
            robot, obstacle, ..
        } = e
        {
            self.0.push((*robot, obstacle.clone()));
        }
        Ok(())
    }
}

#[test]
fn the_report_names_the_kinematic_unicycle_and_the_obstacle_it_drove_into() {
    // Robot 0 drives along y = 0, where wall A is out of its reach (x = 30);
    // robot 1 along y = 10, into wall B.
    let (mut a, _) = obstacle(ObstacleShape::Cuboid);
    a.name = Some("A".into());
    a.position_m = [30.0, 0.0, 0.5];
    let (mut b, _) = obstacle(ObstacleShape::Cuboid);
    b.name = Some("B".into());
    b.position_m = [3.25, 10.0, 0.5];
    let sc = scenario_with(vec![[0.0, 0.0, 0.0], [0.0, 10.0, 0.0]], vec![a, b]);
    let mut entries = KinematicEntries::default();
    let out = drive_straight(&sc, &mut [&mut entries]);
    assert_eq!(entries.0, vec![(1, "B".to_owned())]);
    let k = &out.report.kinematic;
    assert!(!k[0].passed_through_obstacle && k[1].passed_through_obstacle);
    assert_eq!(out.report.fleet.kinematic_through_obstacles, 1);
    assert!(!out.report.robots[0].touched_obstacle && out.report.robots[1].touched_obstacle);
}
