//! The drive: commanded (v, ω) through the diff-drive mapping, wheel motors
//! and skid-steer contact give the commanded straight speed and turn rates
//! within 5 %, on flat ground, whatever the heading. Turning goes through the
//! calibrated effective track (factor 1.75 by default), for both wheel
//! models (`robot.wheel_model`: motorised joints, contact tangent velocity).

use husky_sim::bench::physics::flat_scenario;
use husky_sim::config::scenario::{Scenario, WheelModel};
use husky_sim::sim::observe::{RunObserver, TickFrame};
use husky_sim::sim::runner::{self, ConstantCommander, RunOptions};
use std::path::Path;

#[derive(Default)]
struct Track {
    /// (t, x, y, yaw)
    samples: Vec<(f64, f64, f64, f64)>,
    /// Per tick: the first wheel's angle about its axle (rad), as recorded.
    wheel: Vec<f64>,
}

impl RunObserver for Track {
    fn on_tick(&mut self, f: &TickFrame<'_>) -> husky_sim::Result<()> {
        let b = f.robots[0].base;
        let [x, y, z, w] = b.rotation_xyzw;
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        self.samples
            .push((f.time_s, b.translation[0], b.translation[1], yaw));
        self.wheel.push(f.robots[0].wheel_angles[0]);
        Ok(())
    }
}

/// The angle change from `a` to `b` in (−π, π].
fn wrapped(a: f64, b: f64) -> f64 {
    husky_sim::geom::wrap_angle(b - a)
}

const MODELS: [WheelModel; 2] = [WheelModel::Joints, WheelModel::Contact];

fn one_robot(model: WheelModel, yaw: f64, duration_s: f64, factor: Option<f64>) -> Scenario {
    let mut file = flat_scenario(1, duration_s).unwrap().file;
    file.robot.wheel_model = Some(model);
    file.fleet.uniform = None;
    file.fleet.poses = Some(vec![[0.0, 0.0, yaw]]);
    if let Some(f) = factor {
        file.robot.effective_track_factor = Some(f);
    }
    Scenario::from_file(file, Path::new("<test>")).unwrap()
}

/// Mean forward speed and yaw rate over [t0, end] under a constant command.
fn measure(model: WheelModel, yaw0: f64, v: f64, omega: f64, factor: Option<f64>) -> (f64, f64) {
    let (v, w, _) = measure_rolling(model, yaw0, v, omega, factor);
    (v, w)
}

/// [`measure`], and the first wheel's rolling distance over the same time
/// (the recorded wheel angle turned × the wheel radius) over the distance
/// the base covered.
fn measure_rolling(
    model: WheelModel,
    yaw0: f64,
    v: f64,
    omega: f64,
    factor: Option<f64>,
) -> (f64, f64, f64) {
    let sc = one_robot(model, yaw0, 8.0, factor);
    let mut setup = runner::build(&sc, 1).unwrap();
    let mut track = Track::default();
    let mut cmd = ConstantCommander { v, omega };
    runner::run_loop(
        &mut setup,
        &mut cmd,
        &mut [&mut track],
        RunOptions::default(),
    )
    .unwrap();
    let s = &track.samples;
    let start = s.iter().position(|p| p.0 >= 2.0).unwrap();
    let mut dist = 0.0;
    let mut dyaw = 0.0;
    for w in s[start..].windows(2) {
        dist += (w[1].1 - w[0].1).hypot(w[1].2 - w[0].2);
        dyaw += wrapped(w[0].3, w[1].3);
    }
    let t = s.last().unwrap().0 - s[start].0;
    let turned: f64 = track.wheel[start..]
        .windows(2)
        .map(|w| wrapped(w[0], w[1]))
        .sum();
    let rolled = turned.abs() * setup.world.model.wheel_radius_m / dist;
    (dist / t, dyaw / t, rolled)
}

fn within(found: f64, want: f64, rel: f64) -> bool {
    (found - want).abs() <= rel * want.abs()
}

#[test]
fn straight_run_holds_half_a_metre_per_second() {
    for model in MODELS {
        for yaw in [0.0, 1.0, -2.5] {
            let (v, w) = measure(model, yaw, 0.5, 0.0, None);
            assert!(
                within(v, 0.5, 0.05),
                "{model:?}, heading {yaw}: speed {v} m/s, want 0.5 ± 5 %"
            );
            assert!(
                w.abs() < 0.01,
                "{model:?}, heading {yaw}: drifting yaw rate {w} rad/s"
            );
        }
    }
}

/// The wheels drawn in the recording turn as the robot rolls: on a
/// straight run the wheel angle turned × radius is the distance covered,
/// on both models (the joints' measured wheel, the contact model's
/// integrated commanded rate).
#[test]
fn the_recorded_wheels_turn_as_the_robot_rolls() {
    for model in MODELS {
        let (_, _, rolled) = measure_rolling(model, 0.4, 0.5, 0.0, None);
        assert!(
            within(rolled, 1.0, 0.05),
            "{model:?}: the wheel rolled {rolled} x the distance covered"
        );
    }
}

#[test]
fn turn_in_place_meets_the_commanded_rate() {
    for model in MODELS {
        for (yaw, omega) in [(0.0, 1.0), (0.8, -1.0), (2.0, 0.5), (-1.0, 2.0)] {
            let (v, w) = measure(model, yaw, 0.0, omega, None);
            assert!(
                within(w, omega, 0.05),
                "{model:?}, heading {yaw}: yaw rate {w} rad/s for {omega} commanded"
            );
            assert!(v < 0.05, "{model:?}: turning in place drifts at {v} m/s");
        }
    }
}

#[test]
fn arc_meets_the_commanded_speed_and_rate() {
    for model in MODELS {
        for (yaw, v_cmd, omega) in [(0.0, 0.5, 0.5), (1.5, 1.0, -0.5), (-0.7, 0.5, 1.0)] {
            let (v, w) = measure(model, yaw, v_cmd, omega, None);
            assert!(
                within(w, omega, 0.05),
                "{model:?}, arc: yaw rate {w} for {omega}"
            );
            // Both models overshoot the speed on tight arcs (skid-steer
            // scrub): at v 0.5, omega 1.0 the joints by 3.7 %, the contact
            // wheels by 6.1 % (at omega 2: 17-19 % and 11-12 %).
            let tolerance = match model {
                WheelModel::Joints => 0.05,
                WheelModel::Contact => 0.07,
            };
            assert!(
                within(v, v_cmd, tolerance),
                "{model:?}, arc: speed {v} for {v_cmd}"
            );
        }
    }
}

#[test]
fn geometric_track_under_turns() {
    // Without the effective track the robot turns far slower than commanded:
    // the factor is needed, and the test above can fail.
    for model in MODELS {
        let (_, w) = measure(model, 0.0, 0.0, 1.0, Some(1.0));
        assert!(
            w < 0.85,
            "{model:?}: geometric track already gives {w} rad/s of 1.0"
        );
    }
}

/// Prints achieved/commanded yaw rate for a range of factors, per wheel model.
/// `cargo test --release --test sim_drive calibrate -- --ignored --nocapture`
#[test]
#[ignore]
fn calibrate_effective_track_factor() {
    for model in MODELS {
        for f in [1.0, 1.5, 1.6, 1.65, 1.7, 1.75, 1.8, 1.9, 2.0, 2.2, 2.4, 2.6] {
            let rows: Vec<String> = [(0.0, 0.5), (0.0, 1.0), (0.0, 2.0), (0.5, 0.5), (1.0, 1.0)]
                .iter()
                .map(|&(v, om)| {
                    let (vv, w) = measure(model, 0.3, v, om, Some(f));
                    format!("v={v} w={om}: {:.3} ({vv:.3} m/s)", w / om)
                })
                .collect();
            println!("{model:?}, factor {f}: {}", rows.join(", "));
        }
    }
}
