//! Where a run's (v, ω) commands come from: the [`Commander`] trait, the
//! learned policy with the scenario's coordinate and time mapping, and a
//! constant command for tests and calibration.

use crate::config::train::TrainConfig;
use crate::control::diffusion::forward_spread;
use crate::control::policy::Policy;
use std::path::PathBuf;

/// Where the (v, ω) commands come from.
pub trait Commander {
    /// What to write in the report's `policy` field.
    fn describe(&self) -> String;
    /// Fill `controls` (rows of v m/s, ω rad/s, before saturation) for
    /// `states` (rows of x m, y m, θ rad in the world), row r at its own
    /// clock `times_s[r]` (the run's time, except where the obstacle
    /// avoidance held a robot's clock, see [`crate::sim::avoidance`]).
    fn command(&mut self, times_s: &[f64], states: &[f64], controls: &mut [f64]);

    /// The horizon of the field, in run seconds (`None`: no horizon).
    fn horizon_s(&self) -> Option<f64> {
        None
    }

    /// The clock (run seconds) at which a robot `distance_m` from the
    /// target's mean is where the field's trained cloud is on average, so
    /// that from there it arrives as a typical robot does; `None` without a
    /// schedule.
    fn clock_on_schedule(&self, _distance_m: f64) -> Option<f64> {
        None
    }
}

/// A learned policy, with the scenario's coordinate and time mapping:
/// the policy sees `(x / s, y / s, θ)` at time `t · k`; its `(v, ω)` becomes
/// `(v · s · k, ω · k)` in m/s and rad/s.
pub struct PolicyCommander {
    policy: Policy,
    path: PathBuf,
    position_scale: f64,
    time_scale: f64,
    scaled: Vec<f64>,
    times: Vec<f64>,
    /// Rows whose policy time is at or past this (policy seconds) get
    /// (0, 0); `None`: the field of the horizon's end goes on.
    stop_at_s: Option<f64>,
    /// The trained forward cloud's mean distance from the target (policy
    /// units) after each forward step; `None` where the policy's training
    /// config cannot be read or its cost is not planar.
    mean_distance: Option<Vec<f64>>,
}

/// The mean distance from the target after each forward step of the
/// training that wrote `policy`: a planar Gaussian of spread s has mean
/// distance s √(π/2).
fn mean_distance_schedule(policy: &Policy) -> Option<Vec<f64>> {
    let meta = &policy.meta;
    let config: TrainConfig = toml::from_str(&meta.train_config_toml).ok()?;
    if meta.cost_dims.len() != 2 {
        return None;
    }
    let s0 = meta
        .cost_dims
        .iter()
        .map(|&i| meta.target_std.get(i).copied())
        .sum::<Option<f64>>()?
        / 2.0;
    let spread = forward_spread(&config, s0);
    Some(
        spread
            .into_iter()
            .map(|s| s * std::f64::consts::FRAC_PI_2.sqrt())
            .collect(),
    )
}

impl PolicyCommander {
    /// Wrap a policy.
    pub fn new(policy: Policy, path: PathBuf, position_scale: f64, time_scale: f64) -> Self {
        let mean_distance = mean_distance_schedule(&policy);
        Self {
            policy,
            path,
            position_scale,
            time_scale,
            scaled: Vec::new(),
            times: Vec::new(),
            stop_at_s: None,
            mean_distance,
        }
    }

    /// Stop each robot (command (0, 0)) once its policy clock reaches the
    /// policy's horizon: the end of the reverse process it was trained as.
    pub fn stopping_at_horizon(mut self) -> Self {
        self.stop_at_s = Some(self.policy.meta.horizon_s);
        self
    }

    /// The wrapped policy.
    pub fn policy(&self) -> &Policy {
        &self.policy
    }
}

impl Commander for PolicyCommander {
    fn describe(&self) -> String {
        self.path.display().to_string()
    }

    fn command(&mut self, times_s: &[f64], states: &[f64], controls: &mut [f64]) {
        let s = self.position_scale;
        let k = self.time_scale;
        if self.scaled.len() != states.len() {
            self.scaled.resize(states.len(), 0.0);
        }
        for (dst, src) in self.scaled.chunks_exact_mut(3).zip(states.chunks_exact(3)) {
            dst[0] = src[0] / s;
            dst[1] = src[1] / s;
            dst[2] = src[2];
        }
        if self.times.len() != times_s.len() {
            self.times.resize(times_s.len(), 0.0);
        }
        for (dst, t) in self.times.iter_mut().zip(times_s) {
            *dst = t * k;
        }
        self.policy
            .act_batch_at(&self.scaled, &self.times, controls);
        for (u, t) in controls.chunks_exact_mut(2).zip(&self.times) {
            if self.stop_at_s.is_some_and(|end| *t >= end - 1e-9) {
                u.fill(0.0);
            }
            u[0] *= s * k;
            u[1] *= k;
        }
    }

    fn horizon_s(&self) -> Option<f64> {
        Some(self.policy.meta.horizon_s / self.time_scale)
    }

    fn clock_on_schedule(&self, distance_m: f64) -> Option<f64> {
        let mean = self.mean_distance.as_ref()?;
        let d = distance_m / self.position_scale;
        let k = mean.iter().position(|&m| m >= d).unwrap_or(mean.len() - 1);
        let meta = &self.policy.meta;
        let dt = meta.horizon_s / (mean.len() - 1) as f64;
        Some((meta.horizon_s - k as f64 * dt).max(0.0) / self.time_scale)
    }
}

/// The same command for every robot at every tick (tests, calibration, benches).
#[derive(Debug, Clone, Copy)]
pub struct ConstantCommander {
    /// Forward speed (m/s).
    pub v: f64,
    /// Yaw rate (rad/s).
    pub omega: f64,
}

impl Commander for ConstantCommander {
    fn describe(&self) -> String {
        format!("constant v = {} m/s, omega = {} rad/s", self.v, self.omega)
    }
    fn command(&mut self, _times_s: &[f64], _states: &[f64], controls: &mut [f64]) {
        for u in controls.chunks_exact_mut(2) {
            u[0] = self.v;
            u[1] = self.omega;
        }
    }
}
