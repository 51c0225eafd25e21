//! Where a run's (v, ω) commands come from: the [`Commander`] trait, the
//! learned policy with the scenario's coordinate and time mapping, and a
//! constant command for tests and calibration.

use crate::control::policy::Policy;
use crate::sim::reentry::Schedule;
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

    /// Where the field's trained cloud is at each clock, for the
    /// avoidance's schedule re-entry (`None`: a field without a schedule).
    fn schedule(&self) -> Option<&Schedule> {
        None
    }

    /// The clock (run s) at which the field's trained schedule ends
    /// (`None`: a field without a horizon).
    fn horizon_s(&self) -> Option<f64> {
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
    /// The policy's schedule in run units ([`Schedule::of_policy`]).
    schedule: Option<Schedule>,
}

impl PolicyCommander {
    /// Wrap a policy.
    pub fn new(policy: Policy, path: PathBuf, position_scale: f64, time_scale: f64) -> Self {
        let schedule = Schedule::of_policy(&policy, position_scale, time_scale);
        Self {
            policy,
            path,
            position_scale,
            time_scale,
            scaled: Vec::new(),
            times: Vec::new(),
            stop_at_s: None,
            schedule,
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

    fn schedule(&self) -> Option<&Schedule> {
        self.schedule.as_ref()
    }

    fn horizon_s(&self) -> Option<f64> {
        Some(self.policy.meta.horizon_s / self.time_scale)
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
