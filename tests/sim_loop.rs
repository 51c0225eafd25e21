//! The closed loop with a policy in it: one batched policy call drives the
//! physical fleet and the kinematic unicycles; the kinematic mode is the exact
//! unicycle; physics follows it closely for gentle commands (a small transfer
//! gap); runs are reproducible from the seed; and saturation holds.

mod support;

use husky_sim::config::scenario::Scenario;
use husky_sim::control::policy::Policy;
use husky_sim::sim::runner::{self, PolicyCommander, RunOptions};
use std::path::{Path, PathBuf};

use support::sim::{constant_policy, scenario};

fn run(sc: &Scenario, policy: Policy, seed: u64) -> husky_sim::report::RunReport {
    let mut setup = runner::build(sc, seed).unwrap();
    let mut cmd = PolicyCommander::new(policy, PathBuf::from("<test>"), 1.0, 1.0);
    runner::run_loop(&mut setup, &mut cmd, &mut [], RunOptions::default())
        .unwrap()
        .report
}

#[test]
fn kinematic_mode_is_the_exact_unicycle_and_physics_follows_it() {
    let sc = scenario(3, 10.0);
    let report = run(&sc, constant_policy(0.3, 0.2), 5);
    let v = (0.3f64).tanh();
    let w = 2.0 * (0.2f64).tanh();
    let t = 10.0;
    for (r, k) in report.robots.iter().zip(&report.kinematic) {
        let (x0, y0, th0) = (r.initial.x_m, r.initial.y_m, r.initial.yaw_rad);
        let rad = v / w;
        let x = x0 + rad * ((th0 + w * t).sin() - th0.sin());
        let y = y0 - rad * ((th0 + w * t).cos() - th0.cos());
        let kp = k.final_pose;
        assert!(
            (kp.x_m - x).abs() < 1e-3 && (kp.y_m - y).abs() < 1e-3,
            "kinematic ({}, {}) vs exact ({x}, {y})",
            kp.x_m,
            kp.y_m
        );
        // Commands are what the policy gives, inside the limits.
        assert!(
            (r.max_cmd_speed_mps - v).abs() < 1e-6,
            "{}",
            r.max_cmd_speed_mps
        );
        assert!((r.max_cmd_yaw_rate_rps - w).abs() < 1e-6);
        // Physics follows the arc (the calibrated track keeps the turn rate).
        let gap = (r.final_pose.x_m - kp.x_m).hypot(r.final_pose.y_m - kp.y_m);
        assert!(
            gap < 0.25,
            "physics {gap:.3} m from the unicycle after {t} s"
        );
        assert!(!r.tipped_over);
    }
    let g = report.fleet.transfer_gap.unwrap();
    assert!(g.mean_final_position_gap_m < 0.25);
}

#[test]
fn saturation_caps_the_commands() {
    // A policy without bounds asking for 5 m/s and 4 rad/s.
    let mut p = constant_policy(5.0, 4.0).to_file();
    p.meta.control_bounds = None;
    let p = Policy::from_file(p, Path::new("<test>")).unwrap();
    let sc = scenario(2, 3.0);
    let report = run(&sc, p, 1);
    assert_eq!(report.fleet.max_cmd_speed_mps, 1.0);
    for r in &report.robots {
        assert_eq!(r.max_cmd_yaw_rate_rps, 2.0);
        // Skid steer on the tightest arc (1 m/s, 2 rad/s) runs the base ~20 %
        // faster than commanded: the wheels slip asymmetrically. The
        // commanded speed is what is capped.
        assert!(r.max_ground_speed_mps < 1.3, "{}", r.max_ground_speed_mps);
    }
}

#[test]
fn same_seed_same_report() {
    let sc = scenario(4, 4.0);
    let mut a = run(&sc, constant_policy(0.5, -0.3), 9);
    let mut b = run(&sc, constant_policy(0.5, -0.3), 9);
    let c = run(&sc, constant_policy(0.5, -0.3), 10);
    a.timing = b.timing;
    assert_eq!(a, b);
    b.timing = c.timing;
    assert_ne!(b.robots[0].initial, c.robots[0].initial);
}

/// Drives straight at ±0.6 m/s, flipping the sign every `flip_s` seconds
/// (forwards first).
struct Shuttle {
    flip_s: f64,
}

impl runner::Commander for Shuttle {
    fn describe(&self) -> String {
        "shuttle".into()
    }
    fn command(&mut self, times_s: &[f64], _states: &[f64], controls: &mut [f64]) {
        for (c, t_s) in controls.chunks_exact_mut(2).zip(times_s) {
            let forwards = ((t_s / self.flip_s).floor() as i64) % 2 == 0;
            c[0] = if forwards { 0.6 } else { -0.6 };
            c[1] = 0.0;
        }
    }
}

/// The report of a [`Shuttle`] run at seed 3.
fn shuttle(sc: &Scenario, flip_s: f64) -> husky_sim::report::RunReport {
    let mut setup = runner::build(sc, 3).unwrap();
    runner::run_loop(
        &mut setup,
        &mut Shuttle { flip_s },
        &mut [],
        RunOptions::default(),
    )
    .unwrap()
    .report
}

#[test]
fn drive_quality_figures_of_known_motions() {
    let sc = scenario(2, 12.0);
    // Straight ahead: no reversal, never backwards, a path as long as the chord.
    let r = shuttle(&sc, 1e9);
    for robot in &r.robots {
        let d = &robot.drive;
        assert_eq!(d.speed_reversals, 0, "{}", robot.name);
        assert_eq!(d.backward_fraction, 0.0);
        let ratio = d.path_ratio.expect("7 m driven");
        assert!((1.0..1.02).contains(&ratio), "straight path ratio {ratio}");
    }
    // Flipping every 3 s over 12 s: three reversals, half the ticks backwards,
    // and back where it started (no chord, so no path ratio).
    let r = shuttle(&sc, 3.0);
    for robot in &r.robots {
        let d = &robot.drive;
        assert_eq!(d.speed_reversals, 3, "{}", robot.name);
        assert!(
            (d.backward_fraction - 0.5).abs() < 0.01,
            "{}",
            d.backward_fraction
        );
        assert_eq!(d.path_ratio, None, "a shuttle ends where it began");
    }
    let fleet = &r.fleet.drive;
    let reversals = fleet.speed_reversals.unwrap();
    assert_eq!((reversals.median, reversals.of), (3.0, 2));
    assert_eq!(fleet.robots_stuck, 0);
}

/// `after_horizon = "stop"`: a robot's command is (0, 0) from the policy's
/// horizon on (here 20 s), the policy's own before it.
#[test]
fn robots_stop_at_the_policy_horizon() {
    use husky_sim::bench::physics::constant_policy_file;
    use husky_sim::sim::runner::Commander;
    let constant_policy = |bv: f32, bw: f32| {
        let mut file = constant_policy_file(bv, bw, 20.0);
        (file.meta.horizon_s, file.meta.time_scale_s) = (20.0, 20.0);
        Policy::from_file(file, Path::new("<test>")).unwrap()
    };
    let v = (0.3f64).tanh();
    let mut cmd = PolicyCommander::new(constant_policy(0.3, 0.0), PathBuf::from("<t>"), 1.0, 1.0)
        .stopping_at_horizon();
    let states = [0.0, 0.0, 0.0, 5.0, 5.0, 1.0];
    let mut controls = [9.0; 4];
    cmd.command(&[19.95, 20.0], &states, &mut controls);
    assert!((controls[0] - v).abs() < 1e-6, "{controls:?}");
    assert_eq!(&controls[2..], &[0.0, 0.0]);
    // Without the stop the field of the horizon's end goes on.
    let mut hold = PolicyCommander::new(constant_policy(0.3, 0.0), PathBuf::from("<t>"), 1.0, 1.0);
    hold.command(&[25.0, 40.0], &states, &mut controls);
    assert!((controls[0] - v).abs() < 1e-6 && (controls[2] - v).abs() < 1e-6);

    // In a run: 30 s, the robots drive for 20 s and then stand (the
    // scenario says so too: its robots collide, whose default is "pack").
    let mut sc = scenario(2, 30.0);
    sc.file.policy.after_horizon = Some(husky_sim::config::scenario::AfterHorizon::Stop);
    let mut setup = runner::build(&sc, 3).unwrap();
    let mut cmd = PolicyCommander::new(constant_policy(0.3, 0.0), PathBuf::from("<t>"), 1.0, 1.0)
        .stopping_at_horizon();
    let report = runner::run_loop(&mut setup, &mut cmd, &mut [], RunOptions::default())
        .unwrap()
        .report;
    for k in &report.kinematic {
        let travelled = k.path_length_m;
        assert!((travelled - 20.0 * v).abs() < 0.02, "{travelled} m");
    }
}
