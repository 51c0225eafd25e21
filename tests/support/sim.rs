//! Shared fixtures of the closed-loop tests: a hand-built constant policy and
//! a flat scenario whose robots start anywhere in a 20 m box.

use husky_sim::bench::physics::{constant_policy_file, flat_scenario};
use husky_sim::config::scenario::Scenario;
use husky_sim::control::policy::Policy;
use std::path::Path;

/// A policy that always commands the raw outputs (bv, bw) (a 60 s horizon).
pub fn constant_policy(bv: f32, bw: f32) -> Policy {
    Policy::from_file(constant_policy_file(bv, bw, 20.0), Path::new("<test>")).unwrap()
}

/// `n` robots for `duration` s on flat ground, uniform in (-10, 10)² m with
/// yaw in (-3, 3).
pub fn scenario(n: usize, duration: f64) -> Scenario {
    let mut file = flat_scenario(n, duration).unwrap().file;
    file.fleet.uniform = Some(husky_sim::config::scenario::UniformBox {
        x_m: [-10.0, 10.0],
        y_m: [-10.0, 10.0],
        yaw_rad: [-3.0, 3.0],
    });
    Scenario::from_file(file, Path::new("<test>")).unwrap()
}
