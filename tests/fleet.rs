//! Fleets: robots that can meet each other, and physics split over worlds.
//!
//! - fleet16.toml / fleet64.toml (robot collisions on, the separation layer
//!   on, the paper's target, far too small for the fleet): no robot tips
//!   over or touches another, the fleet packs around the target;
//! - with the separation layer off, the same robots do collide (the layer is
//!   what keeps them apart);
//! - a fleet from one side packs about the target, not beside it (the
//!   re-centring after the horizon, `policy.after_horizon = "recentre"`);
//! - robots that cannot touch are split over several rapier worlds and
//!   stepped in parallel: results are the same on 1 and 2 threads, and (on
//!   the joint wheels) a robot's run does not depend on the other robots of
//!   its world.

use husky_sim::config::scenario::{AfterHorizon, Scenario};
use husky_sim::report::RunReport;
use husky_sim::sim::runner::{self, RunOptions};
use husky_sim::sweep::scenario_with;
use std::path::{Path, PathBuf};

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name)
}

fn with(name: &str, fields: &[(&str, toml::Value)]) -> Scenario {
    let assignment = fields
        .iter()
        .map(|(f, v)| (f.to_string(), v.clone()))
        .collect();
    scenario_with(&scenario_path(name), &assignment).unwrap()
}

fn run(scenario: &Scenario, seed: u64) -> RunReport {
    let (mut setup, mut commander) = runner::prepare(scenario, Some(seed)).unwrap();
    runner::run_loop(&mut setup, &mut commander, &mut [], RunOptions::default())
        .unwrap()
        .report
}

fn max_distance(r: &RunReport) -> f64 {
    r.fleet.physics.max_m
}

#[test]
fn sixteen_huskies_pack_around_the_target_without_tipping_or_touching() {
    let scenario = Scenario::load(&scenario_path("fleet16.toml")).unwrap();
    for seed in [1, 2, 3] {
        let r = run(&scenario, seed);
        println!("seed {seed}:\n{}", r.summary());
        let i = &r.fleet.interaction;
        assert_eq!(r.fleet.robots_tipped_over, 0, "seed {seed}");
        assert_eq!(i.robots_touching_robots, 0, "seed {seed}");
        // Every robot met the others (the layer acted on all of them) ...
        assert_eq!(i.robots_separated, 16, "seed {seed}");
        // ... and still packed near the target: a perfect hexagonal packing
        // of 16 footprints (with the margin) has a radius of about 2.1 m;
        // the layer leaves the pack looser: over seeds 1-8, 101-116,
        // 201-216 and 301-340 the farthest robot ends 2.2-3.4 m out,
        // within the 3 m at 66 of 80 seeds (docs/fleets.md; seeds
        // 1-3: 2.5-3.2 m). Without the slide round the crowd these seeds ended
        // up to 4.8 m out.
        assert!(max_distance(&r) <= 3.5, "seed {seed}: {}", max_distance(&r));
        assert!(r.fleet.physics.median_m <= 2.3, "seed {seed}");
        // Calmly: blocked robots slide round the crowd instead of turning
        // and backing off in turn at its edge (a median of 45-50 speed
        // reversals per robot before the slide, 2-8 with it; 6.5-19 over
        // the 80 seeds since robots pinned in a pocket back out of it, two
        // reversals at most every 10 s; seeds 1-3: 8-12).
        let reversals = r.fleet.drive.speed_reversals.unwrap().median;
        assert!(reversals <= 20.0, "seed {seed}: {reversals} reversals");
        // Far too many robots for the target: the distribution match tells
        // (seeds 1-3: 0.42-0.54 m against floor p95s of 0.08-0.13 m for
        // 16 samples of p_target).
        let m = i.distribution.unwrap();
        assert!(m.energy_distance_m > 2.5 * m.floor_p95_m, "{m:?}");
    }
}

#[test]
fn without_the_separation_layer_the_same_robots_collide() {
    let scenario = with("fleet16.toml", &[("separation.enabled", false.into())]);
    let r = run(&scenario, 1);
    println!("{}", r.summary());
    let i = &r.fleet.interaction;
    assert_eq!(i.robots_separated, 0);
    assert!(i.robots_touching_robots >= 8, "{i:?}");
    assert!(i.robot_contacts >= 8, "{i:?}");
}

#[test]
fn sixty_four_huskies_pack_around_the_target_without_tipping() {
    let scenario = Scenario::load(&scenario_path("fleet64.toml")).unwrap();
    let r = run(&scenario, 1);
    println!("{}", r.summary());
    assert_eq!(r.fleet.robots_tipped_over, 0);
    assert_eq!(r.fleet.interaction.robots_touching_robots, 0);
    // Seeds 1-8, 101-108 and 201-216: p95 4.8-6.0 m, median 3.4-3.7 m;
    // the farthest robot within the 6 m at 25 of the 32 seeds, at
    // worst 8.0 m, and none touched another (before robots backed out of
    // pockets: 21 of 32, at worst 11.2 m, two touched; docs/fleets.md).
    // Median reversals per robot 8-14 (seed 1: 8.5).
    assert!(r.fleet.physics.p95_m <= 6.5, "{:?}", r.fleet.physics);
    assert!(r.fleet.physics.median_m <= 4.0, "{:?}", r.fleet.physics);
    let reversals = r.fleet.drive.speed_reversals.unwrap().median;
    assert!(reversals <= 15.0, "{reversals} reversals");
}

/// The distance of a fleet's final centroid to the target mean (m).
fn centroid_offset(r: &RunReport) -> f64 {
    let n = r.robots.len() as f64;
    let (x, y) = r.robots.iter().fold((0.0, 0.0), |(x, y), robot| {
        (x + robot.final_pose.x_m / n, y + robot.final_pose.y_m / n)
    });
    let [mx, my] = r.target.mean_m;
    (x - mx).hypot(y - my)
}

#[test]
fn a_fleet_from_one_side_is_recentred_onto_the_target() {
    // fleet16.toml with every start east of the target (x 5-20 m): the
    // first arrivals take the target and the rest pack behind them, on the
    // side they came from. Over seeds 1-16 the final centroid was 0.47-1.36
    // m off the target (mean 0.88) holding the horizon's field, and
    // 0.11-0.81 m (mean 0.42) re-centred, nearer at every seed
    // (docs/fleets.md).
    let mut recentred = Scenario::load(&scenario_path("fleet16.toml")).unwrap();
    let starts = recentred.file.fleet.uniform.as_mut().unwrap();
    (starts.x_m, starts.y_m) = ([5.0, 20.0], [-15.0, 15.0]);
    let mut held = recentred.clone();
    held.file.policy.after_horizon = Some(AfterHorizon::Hold);
    assert_eq!(
        recentred.file.policy.after_horizon_in(true),
        AfterHorizon::Recentre
    );
    let (mut off_recentred, mut off_held) = (0.0, 0.0);
    for seed in [1, 2, 3] {
        let (a, b) = (run(&recentred, seed), run(&held, seed));
        for r in [&a, &b] {
            assert_eq!(r.fleet.robots_tipped_over, 0, "seed {seed}");
            assert_eq!(r.fleet.interaction.robots_touching_robots, 0, "seed {seed}");
        }
        // The servo showed the policy the robots farther east than they
        // were, at most by the radius of the fleet packed (2.4 m for 16
        // Huskies with their margin); held, there is no offset.
        let [ox, oy] = a.fleet.interaction.recentre_offset_m.unwrap();
        println!(
            "seed {seed}: centroid {:.2} m re-centred (offset ({ox:.2}, {oy:.2}) m), {:.2} m held",
            centroid_offset(&a),
            centroid_offset(&b)
        );
        assert!(ox > 0.2 && ox.hypot(oy) <= 2.4, "seed {seed}: ({ox}, {oy})");
        assert_eq!(b.fleet.interaction.recentre_offset_m, None);
        off_recentred += centroid_offset(&a) / 3.0;
        off_held += centroid_offset(&b) / 3.0;
    }
    // Seeds 1-3: 0.47 m re-centred against 0.85 m held.
    assert!(off_recentred <= 0.7, "{off_recentred} m");
    assert!(
        off_recentred <= 0.75 * off_held,
        "{off_recentred} against {off_held} m"
    );
}

/// 40 Huskies that cannot touch, 10 s, on `wheel_model`: two rapier worlds
/// (32 + 8).
fn split_fleet(wheel_model: &str) -> Scenario {
    with(
        "four_husky.toml",
        &[
            ("fleet.count", 40i64.into()),
            ("duration_s", 10.0.into()),
            ("robot.wheel_model", wheel_model.into()),
        ],
    )
}

#[test]
fn a_split_fleet_gives_the_same_results_on_one_and_two_threads() {
    for scenario in [split_fleet("contact"), split_fleet("joints")] {
        let (setup, _) = runner::prepare(&scenario, Some(5)).unwrap();
        assert_eq!(setup.world.world_count(), 2);
        let on = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| run(&scenario, 5))
        };
        let (one, two) = (on(1), on(2));
        assert_eq!(one.robots, two.robots);
        assert_eq!(one.kinematic, two.kinematic);
    }
}

/// On the joint wheels, robot 35 (in the second world, with 7 others) run
/// alone from the same pose ends at the same place to the bit: the worlds
/// are independent. (On the contact wheels, one body with eight ground
/// contacts, a robot's path differs from its path alone by rounding, 4 mm
/// after 10 s here, apparently because rapier orders a body's contacts by
/// the world's contact pairs. Each world is still deterministic, on any
/// thread count: the test above.)
#[test]
fn a_robot_alone_drives_exactly_as_in_a_split_fleet() {
    let scenario = split_fleet("joints");
    let fleet = run(&scenario, 5);
    let (setup, _) = runner::prepare(&scenario, Some(5)).unwrap();
    let [x, y, yaw] = setup.initial[35];
    // A degenerate start box is the pose itself.
    let at = |v: f64| toml::Value::Array(vec![v.into(), v.into()]);
    let alone = with(
        "four_husky.toml",
        &[
            ("fleet.count", 1i64.into()),
            ("duration_s", 10.0.into()),
            ("fleet.uniform.x_m", at(x)),
            ("fleet.uniform.y_m", at(y)),
            ("fleet.uniform.yaw_rad", at(yaw)),
            ("robot.wheel_model", "joints".into()),
        ],
    );
    let single = run(&alone, 5);
    assert_eq!(single.robots[0].initial, fleet.robots[35].initial);
    assert_eq!(single.robots[0].final_pose, fleet.robots[35].final_pose);
}
