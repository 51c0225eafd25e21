//! Fleets: robots that can meet each other, and physics split over worlds.
//!
//! - fleet16.toml / fleet64.toml (robot collisions on, the separation layer
//!   on, the paper's target, far too small for the fleet): no robot tips
//!   over or touches another, the fleet packs around the target;
//! - with the separation layer off, the same robots do collide (the layer is
//!   what keeps them apart);
//! - a fleet that can collide queues along a wall and drives round it;
//! - a fleet from one side packs about the target, not beside it (the
//!   slots, `policy.after_horizon = "pack"`, and the re-centring after
//!   the horizon, `"recentre"`);
//! - robots that cannot touch are split over several rapier worlds and
//!   stepped in parallel: results are the same on 1 and 2 threads, and (on
//!   the joint wheels) a robot's run does not depend on the other robots of
//!   its world.

mod support;

use husky_sim::config::scenario::{AfterHorizon, Scenario};
use husky_sim::record::{open_run_recorder, RecordTarget};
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
        // The robots met each other (the layer acted on most of them) ...
        assert!(i.robots_separated >= 12, "seed {seed}: {i:?}");
        // ... and packed into their slots about the target (a hexagonal
        // lattice of 1.40 m, the 16 slots within 2.75 m; docs/fleets.md):
        // over seeds 1-8, 101-116, 201-216 and 301-340 the farthest robot
        // ends within the 3 m at 79 of 80 seeds, at worst 3.1 m
        // (loose and jammed before the slots: 66 of 80, at worst 3.4 m).
        let p = i.packing.expect("fleet16's target is far too small: slots");
        assert_eq!(p.slots, 16);
        assert!(p.farthest_slot_m <= 2.8, "{p:?}");
        assert!(p.robots_on_slot >= 10, "seed {seed}: {p:?}");
        assert!(max_distance(&r) <= 3.5, "seed {seed}: {}", max_distance(&r));
        let within = r
            .robots
            .iter()
            .filter(|x| x.final_distance_m <= 3.0)
            .count();
        assert!(within >= 15, "seed {seed}: {within} of 16 within 3 m");
        assert!(r.fleet.physics.median_m <= 2.4, "seed {seed}");
        assert!(
            centroid_offset(&r) <= 0.3,
            "seed {seed}: {}",
            centroid_offset(&r)
        );
        // Calmly: the robots drive to their own part of the pack instead of
        // jamming at its centre (a median of 6.5-19 speed reversals per
        // robot over the 80 seeds before the slots, 1-8.5 with them).
        let reversals = r.fleet.drive.speed_reversals.unwrap().median;
        assert!(reversals <= 10.0, "seed {seed}: {reversals} reversals");
        // Far too many robots for the target: the distribution match tells
        // (seeds 1-3: 0.42-0.54 m against floor p95s of 0.08-0.13 m for
        // 16 samples of p_target).
        let m = i.distribution.unwrap();
        assert!(m.energy_distance_m > 2.5 * m.floor_p95_m, "{m:?}");
    }
}

#[test]
fn the_recording_shows_the_slots_of_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("fleet16.rrd");
    let scenario = with("fleet16.toml", &[("duration_s", 2.0.into())]);
    let (mut setup, mut commander) = runner::prepare(&scenario, Some(1)).unwrap();
    let mut rec = open_run_recorder(&RecordTarget::File(rrd.clone()), &scenario.name)
        .unwrap()
        .unwrap();
    let r = runner::run_loop(
        &mut setup,
        &mut commander,
        &mut [&mut rec],
        RunOptions::default(),
    )
    .unwrap()
    .report;
    let p = r.fleet.interaction.packing.unwrap();
    let rows = support::rrd::Recording::read(&rrd)
        .static_rows("/world/target/slots", "Points3D:positions");
    assert_eq!(rows.len(), 1, "one static row of slots");
    let slots: Vec<[f64; 2]> = rows[0]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| [q[0].as_f64().unwrap(), q[1].as_f64().unwrap()])
        .collect();
    assert_eq!(slots.len(), p.slots);
    // f32 in the recording: the farthest slot and the spacing as reported.
    let [mx, my] = r.target.mean_m;
    let farthest = slots
        .iter()
        .map(|s| (s[0] - mx).hypot(s[1] - my))
        .fold(0.0, f64::max);
    assert!(
        (farthest - p.farthest_slot_m).abs() < 1e-5,
        "{farthest} {p:?}"
    );
    let mut closest = f64::INFINITY;
    for (i, a) in slots.iter().enumerate() {
        for b in &slots[i + 1..] {
            closest = closest.min((a[0] - b[0]).hypot(a[1] - b[1]));
        }
    }
    assert!((closest - p.spacing_m).abs() < 1e-5, "{closest} {p:?}");
}

/// A sweep's run list carries the report's packing, so a fleet sweep can be
/// judged on its slots too.
#[test]
fn a_sweeps_run_list_carries_the_packing_of_the_report() {
    let scenario = with("fleet16.toml", &[("duration_s", 2.0.into())]);
    let swept = husky_sim::sweep::final_distances(&scenario, 1).unwrap();
    let report = run(&scenario, 1);
    let packing = report.fleet.interaction.packing.expect("slots");
    assert_eq!(swept.packing, Some(packing));
    assert_eq!(packing.slots, 16);
    assert_eq!(swept.recentre_offset_m, None);
}

#[test]
fn without_the_separation_layer_the_same_robots_collide() {
    // The policy alone (held past the horizon, no slots), and with the
    // slots: both need the layer to keep the robots apart.
    for (after, touching) in [("hold", 8), ("pack", 1)] {
        let scenario = with(
            "fleet16.toml",
            &[
                ("separation.enabled", false.into()),
                ("policy.after_horizon", after.into()),
            ],
        );
        let r = run(&scenario, 1);
        println!("{after}: {}", r.summary());
        let i = &r.fleet.interaction;
        assert_eq!(i.robots_separated, 0);
        assert!(i.robots_touching_robots >= touching, "{after}: {i:?}");
        assert!(i.robot_contacts >= touching as u32, "{after}: {i:?}");
    }
}

#[test]
fn sixty_four_huskies_pack_around_the_target_without_tipping() {
    let scenario = Scenario::load(&scenario_path("fleet64.toml")).unwrap();
    let r = run(&scenario, 1);
    println!("{}", r.summary());
    assert_eq!(r.fleet.robots_tipped_over, 0);
    assert_eq!(r.fleet.interaction.robots_touching_robots, 0);
    // Packed into 64 slots within 5.75 m: over seeds 1-8, 101-108 and
    // 201-216 the farthest robot ends within the 6 m at 30 of 32
    // seeds, at worst 6.4 m, medians 4.2-4.3 m, none touching (loose and
    // jammed before the slots: 25 of 32, at worst 8.0 m; docs/fleets.md).
    let p = r.fleet.interaction.packing.expect("slots");
    assert_eq!(p.slots, 64);
    assert!(p.farthest_slot_m <= 5.8, "{p:?}");
    let within = r
        .robots
        .iter()
        .filter(|x| x.final_distance_m <= 6.0)
        .count();
    assert!(within >= 63, "{within} of 64 within 6 m");
    assert!(r.fleet.physics.p95_m <= 6.0, "{:?}", r.fleet.physics);
    assert!(r.fleet.physics.median_m <= 4.4, "{:?}", r.fleet.physics);
    assert!(centroid_offset(&r) <= 0.3, "{}", centroid_offset(&r));
    let reversals = r.fleet.drive.speed_reversals.unwrap().median;
    assert!(reversals <= 10.0, "{reversals} reversals");
}

/// fleet64.toml among obstacles.toml's obstacles, with its avoidance and
/// slide filter and the policy trained for them: the robots go round the
/// obstacles towards their own slots, and none is set back onto the
/// policy's schedule (where the learned field, at a state it never saw,
/// can leave a robot standing for good: before, over seeds 501-516, a
/// robot ended 8-9.5 m out beside the boulder at 5; since, the farthest at
/// 6.6 m; docs/fleets.md).
#[test]
fn a_packed_fleet_goes_round_obstacles_to_its_slots() {
    let obstacles: toml::Table =
        toml::from_str(&std::fs::read_to_string(scenario_path("obstacles.toml")).unwrap()).unwrap();
    let fields: Vec<(&str, toml::Value)> = vec![
        (
            "policy.file",
            "../assets/policies/husky_obstacles.json".into(),
        ),
        ("obstacles", obstacles["obstacles"].clone()),
        ("avoidance", obstacles["avoidance"].clone()),
        ("safety", obstacles["safety"].clone()),
    ];
    let scenario = with("fleet64.toml", &fields);
    let r = run(&scenario, 1);
    println!("{}", r.summary());
    assert_eq!(r.fleet.robots_tipped_over, 0);
    assert_eq!(r.fleet.interaction.robots_touching_robots, 0);
    assert!(r.robots.iter().all(|x| !x.touched_obstacle));
    let p = r.fleet.interaction.packing.expect("slots");
    assert_eq!(p.slots, 64);
    // The avoidance acted, and no robot re-entered the schedule.
    assert!(r.robots.iter().filter(|x| x.avoided_ticks > 0).count() >= 10);
    assert!(r.robots.iter().all(|x| x.schedule_reentries == 0));
    assert!(max_distance(&r) <= 7.0, "{:?}", r.fleet.physics);
    assert!(r.fleet.physics.median_m <= 4.5, "{:?}", r.fleet.physics);
}

/// wall.toml with robot collisions on (the default, and with it the
/// separation layer): 16 robots queue along the wall to drive round its
/// ends. Over seeds 1-4, 3 of 64 robots ended more than 5 m out, none
/// touching another; when the later robot in fleet order always gave way,
/// the leader of a queue backed off into the robots behind it and 26 of 64
/// were left behind the wall, 4 robots touching (seeds 1-8: 11 of 128
/// against 43; docs/fleets.md).
#[test]
fn a_fleet_with_collisions_queues_round_a_wall() {
    let scenario = with("wall.toml", &[("world.robot_collisions", true.into())]);
    let mut left_behind = 0;
    for seed in 1..=4 {
        let r = run(&scenario, seed);
        println!("seed {seed}: {}", r.summary());
        assert_eq!(r.fleet.robots_tipped_over, 0, "seed {seed}");
        assert_eq!(r.fleet.interaction.robots_touching_robots, 0, "seed {seed}");
        assert!(r.fleet.interaction.robots_separated > 0, "seed {seed}");
        left_behind += r.robots.iter().filter(|x| x.final_distance_m > 5.0).count();
    }
    assert!(
        left_behind <= 8,
        "{left_behind} of 64 robots ended over 5 m out"
    );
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
fn a_fleet_from_one_side_packs_about_the_target() {
    // fleet16.toml with every start east of the target (x 5-20 m): the
    // first arrivals take the target and the rest pack behind them, on the
    // side they came from. Over seeds 1-16 the final centroid was 0.47-1.36
    // m off the target (mean 0.88) holding the horizon's field, 0.11-0.81
    // m (mean 0.42) re-centred, and at most 0.08 m with the slots, whose
    // farthest robot ended within 3 m at 15 of 16 seeds (held: 3 of 16;
    // docs/fleets.md).
    let mut packed = Scenario::load(&scenario_path("fleet16.toml")).unwrap();
    let starts = packed.file.fleet.uniform.as_mut().unwrap();
    (starts.x_m, starts.y_m) = ([5.0, 20.0], [-15.0, 15.0]);
    packed.file.policy.after_horizon = None;
    assert_eq!(
        packed.file.policy.after_horizon_in(true),
        AfterHorizon::Pack
    );
    let mut recentred = packed.clone();
    recentred.file.policy.after_horizon = Some(AfterHorizon::Recentre);
    let mut held = packed.clone();
    held.file.policy.after_horizon = Some(AfterHorizon::Hold);
    let (mut off_packed, mut off_recentred, mut off_held) = (0.0, 0.0, 0.0);
    for seed in [1, 2, 3] {
        let (a, b, c) = (run(&packed, seed), run(&recentred, seed), run(&held, seed));
        for r in [&a, &b, &c] {
            assert_eq!(r.fleet.robots_tipped_over, 0, "seed {seed}");
            assert_eq!(r.fleet.interaction.robots_touching_robots, 0, "seed {seed}");
        }
        // The servo showed the policy the robots farther east than they
        // were, at most by the radius of the fleet packed (2.4 m for 16
        // Huskies with their margin); held or packed, there is no offset.
        let [ox, oy] = b.fleet.interaction.recentre_offset_m.unwrap();
        println!(
            "seed {seed}: centroid {:.2} m packed (farthest {:.2} m), {:.2} m re-centred \
             (offset ({ox:.2}, {oy:.2}) m), {:.2} m held",
            centroid_offset(&a),
            max_distance(&a),
            centroid_offset(&b),
            centroid_offset(&c)
        );
        assert!(ox > 0.2 && ox.hypot(oy) <= 2.4, "seed {seed}: ({ox}, {oy})");
        for r in [&a, &c] {
            assert_eq!(r.fleet.interaction.recentre_offset_m, None);
        }
        assert!(max_distance(&a) <= 3.5, "seed {seed}: {}", max_distance(&a));
        off_packed += centroid_offset(&a) / 3.0;
        off_recentred += centroid_offset(&b) / 3.0;
        off_held += centroid_offset(&c) / 3.0;
    }
    // Seeds 1-3: 0.54 m re-centred against 0.72 m held (the world-input
    // policy before the target-frame one: 0.47 against 0.85).
    assert!(off_packed <= 0.15, "{off_packed} m");
    assert!(off_recentred <= 0.7, "{off_recentred} m");
    assert!(
        off_recentred <= 0.8 * off_held,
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
