//! Re-entry into the policy's schedule after a delay.
//!
//! The policy's field is time-varying and close to linear in the distance:
//! a robot that is k times farther out than the trained cloud at its clock
//! ends about k times farther out than a typical robot. A robot the obstacle
//! avoidance delayed (its clock held while it followed a boundary, or its
//! command bent on its way round) falls behind the cloud, and the field of
//! the schedule's end, trained to keep p_target where it is, leaves it in
//! p_target's tail (layout2 of docs/obstacles.md: 1.0-1.3 m out). So at the
//! first free tick after a delay, a robot farther out than the schedule's
//! mean at its clock has the clock set back to where the schedule has its
//! robots that far out, no earlier than the run's end leaves time for the
//! rest of the drive; again after every later delay.

use crate::config::train::TrainConfig;
use crate::control::diffusion::{run_forward, sample_target};
use crate::control::policy::Policy;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// Least time a robot must have been delayed before its clock is checked, s.
pub const MIN_DELAY_S: f64 = 1.0;

/// Forward samples drawn to measure a schedule, and their seed: the
/// schedule is the same at every run.
const SCHEDULE_SAMPLES: usize = 1000;
const SCHEDULE_SEED: u64 = 0;

/// Where a policy's trained cloud is, on average, at each clock (run units).
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// The policy's target mean (m).
    pub target_xy: [f64; 2],
    /// The forward cloud's mean distance from the target (m) after each
    /// forward step k = 0..=K (the reverse process's clock T − k dt),
    /// non-decreasing.
    pub mean_distance_m: Vec<f64>,
    /// One step (s).
    pub dt_s: f64,
    /// The horizon T (s).
    pub horizon_s: f64,
    /// The clock at which the schedule's robots have arrived: T less the
    /// final hold at p_target (s).
    pub arrival_s: f64,
}

impl Schedule {
    /// The schedule of the training that wrote `policy`, measured on its own
    /// forward process (its noise schedule, hold, drift and walls), with the
    /// run's `position_scale` (m per policy unit) and `time_scale` (policy s
    /// per run s). `None` if the file's training config cannot be read or
    /// its cost is not on (x, y).
    pub fn of_policy(policy: &Policy, position_scale: f64, time_scale: f64) -> Option<Self> {
        let meta = &policy.meta;
        let config = TrainConfig::from_toml_str(
            &meta.train_config_toml,
            Path::new("meta.train_config_toml"),
        )
        .ok()?;
        if meta.cost_dims != [0, 1] || config.steps() == 0 {
            return None;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(SCHEDULE_SEED);
        let start = sample_target(&config, &mut rng, SCHEDULE_SAMPLES);
        let keep: Vec<usize> = (0..=config.steps()).collect();
        let (mx, my) = (meta.target_mean[0], meta.target_mean[1]);
        let mut farthest = 0.0f64;
        let mean_distance_m = run_forward(&config, &mut rng, &start, &keep)
            .iter()
            .map(|cloud| {
                let sum: f64 = (0..cloud.len())
                    .map(|i| (cloud.row(i)[0] - mx).hypot(cloud.row(i)[1] - my))
                    .sum();
                // The running maximum: the sample mean wobbles where the
                // cloud stands still (the hold).
                farthest = farthest.max(sum / cloud.len() as f64 * position_scale);
                farthest
            })
            .collect();
        let f = &config.forward;
        Some(Self {
            target_xy: [mx * position_scale, my * position_scale],
            mean_distance_m,
            dt_s: f.dt_s / time_scale,
            horizon_s: f.horizon_s / time_scale,
            arrival_s: (f.horizon_s - f.hold_s).max(0.0) / time_scale,
        })
    }

    /// The clock at which the schedule's robots are on average as far from
    /// the target as `xy` (the horizon for a robot nearer than p_target's
    /// own mean distance, 0 for one farther out than the start).
    pub fn clock_at(&self, xy: [f64; 2]) -> f64 {
        let d = (xy[0] - self.target_xy[0]).hypot(xy[1] - self.target_xy[1]);
        let last = self.mean_distance_m.len() - 1;
        let k = self
            .mean_distance_m
            .iter()
            .position(|&m| m >= d)
            .unwrap_or(last);
        (self.horizon_s - k as f64 * self.dt_s).max(0.0)
    }
}

/// Per row: the time the avoidance delayed it since its clock was last checked.
#[derive(Debug, Clone)]
pub struct ScheduleReentry {
    schedule: Schedule,
    period_s: f64,
    delayed_s: Vec<f64>,
}

/// One robot's clock set back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reentry {
    /// The clock before (run seconds).
    pub from_s: f64,
    /// The clock it was set back to.
    pub to_s: f64,
}

impl ScheduleReentry {
    /// For `rows` rows on `schedule`, a tick every `period_s`.
    pub fn new(schedule: Schedule, rows: usize, period_s: f64) -> Self {
        Self {
            schedule,
            period_s,
            delayed_s: vec![0.0; rows],
        }
    }

    /// After a tick of `row`: `intervened` if the avoidance changed its
    /// command or held its clock. At the first free tick after at least
    /// [`MIN_DELAY_S`] of delay the clock is checked (and the delay reset):
    /// a robot at `xy` farther out than the schedule's mean at its clock has
    /// the clock set back to [`Schedule::clock_at`], but no earlier than
    /// `time_left_s` before the schedule's arrival (the rest of the drive
    /// must fit the run).
    pub fn after_tick(
        &mut self,
        row: usize,
        intervened: bool,
        clock: &mut f64,
        xy: [f64; 2],
        time_left_s: f64,
    ) -> Option<Reentry> {
        if intervened {
            self.delayed_s[row] += self.period_s;
            return None;
        }
        if self.delayed_s[row] < MIN_DELAY_S - 1e-9 {
            return None;
        }
        self.delayed_s[row] = 0.0;
        let s = &self.schedule;
        let to_s = s.clock_at(xy).max(s.arrival_s - time_left_s);
        // `clock_at` gives the horizon to a robot as near as p_target's own
        // robots: nothing to redo there, even for a clock past the horizon.
        (to_s < *clock - 1e-9 && to_s < s.horizon_s - 1e-9).then(|| {
            let from_s = std::mem::replace(clock, to_s);
            Reentry { from_s, to_s }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A schedule with a 40 s horizon and a 4 s hold whose robots are on
    /// average 0.5 m out at its end and 0.1 m farther for each second before it.
    fn linear() -> Schedule {
        Schedule {
            target_xy: [0.0, 0.0],
            mean_distance_m: (0..=40).map(|k| 0.5 + 0.1 * k as f64).collect(),
            dt_s: 1.0,
            horizon_s: 40.0,
            arrival_s: 36.0,
        }
    }

    /// `ticks` delayed ticks of 0.05 s, then one free tick at `clock`, `d` m out.
    fn after_delay(ticks: usize, clock: f64, d: f64, time_left: f64) -> (Option<Reentry>, f64) {
        let mut r = ScheduleReentry::new(linear(), 1, 0.05);
        let mut c = clock;
        for _ in 0..ticks {
            assert_eq!(r.after_tick(0, true, &mut c, [0.0, d], time_left), None);
        }
        (r.after_tick(0, false, &mut c, [0.0, d], time_left), c)
    }

    #[test]
    fn a_delayed_robot_behind_the_schedule_re_enters_at_its_distance() {
        // 2 m out at clock 30: the schedule has robots that far out at 25.
        let (back, clock) = after_delay(40, 30.0, 2.0, 60.0);
        assert_eq!(
            back,
            Some(Reentry {
                from_s: 30.0,
                to_s: 25.0
            })
        );
        assert_eq!(clock, 25.0);
        // At or past the horizon too.
        assert_eq!(after_delay(40, 41.0, 2.0, 60.0).1, 25.0);
    }

    #[test]
    fn the_rest_of_the_drive_must_fit_the_run() {
        // 10 s left: no earlier than 10 s before the arrival at 36.
        assert_eq!(after_delay(40, 38.0, 2.0, 10.0).1, 26.0);
        // 1 s left: the last second of the drive, from 35.
        assert_eq!(after_delay(40, 38.0, 2.0, 1.0).1, 35.0);
        // ... which from clock 30 would move the clock forward.
        assert_eq!(after_delay(40, 30.0, 2.0, 1.0).0, None);
    }

    #[test]
    fn robots_on_schedule_or_hardly_delayed_keep_their_clock() {
        // Ahead of the schedule (1 m out at clock 25: the schedule is at 2 m).
        assert_eq!(after_delay(40, 25.0, 1.0, 60.0).0, None);
        // Near the target at the horizon: the schedule's end, nothing to redo.
        assert_eq!(after_delay(40, 40.0, 0.3, 60.0).0, None);
        // Delayed for less than a second.
        assert_eq!(after_delay(10, 30.0, 2.0, 60.0).0, None);
        // Never delayed.
        assert_eq!(after_delay(0, 30.0, 2.0, 60.0).0, None);
    }

    #[test]
    fn a_check_uses_up_the_delay() {
        let mut r = ScheduleReentry::new(linear(), 2, 0.05);
        let mut c = 30.0;
        for _ in 0..40 {
            r.after_tick(0, true, &mut c, [2.0, 0.0], 60.0);
        }
        assert!(r.after_tick(0, false, &mut c, [2.0, 0.0], 60.0).is_some());
        // The next free tick, 2.5 m out at clock 25: no second re-entry
        // without a new delay; the other row was never delayed.
        assert_eq!(r.after_tick(0, false, &mut c, [2.5, 0.0], 60.0), None);
        let mut other = 30.0;
        assert_eq!(r.after_tick(1, false, &mut other, [2.0, 0.0], 60.0), None);
        // A delayed robot found on schedule has its delay used up too: it
        // is not set back when it falls behind later without a new delay.
        let mut on_time = 25.0;
        for _ in 0..40 {
            r.after_tick(1, true, &mut on_time, [1.0, 0.0], 60.0);
        }
        assert_eq!(r.after_tick(1, false, &mut on_time, [1.0, 0.0], 60.0), None);
        assert_eq!(r.after_tick(1, false, &mut on_time, [3.0, 0.0], 60.0), None);
    }

    /// The shipped husky_obstacles.json: its schedule is the recipe's (the
    /// cloud's spread s0 e^{αt/2} after the 8 s hold, a planar Gaussian's
    /// mean distance s √(π/2)), measured from the policy's own target, and
    /// the run's scales map it.
    #[test]
    fn a_policy_schedule_is_its_training_forward_process_in_run_units() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let policy = Policy::load(&root.join("assets/policies/husky_obstacles.json")).unwrap();
        let f = TrainConfig::from_toml_str(&policy.meta.train_config_toml, Path::new("p"))
            .unwrap()
            .forward;
        let s = Schedule::of_policy(&policy, 1.0, 1.0).unwrap();
        assert_eq!(s.horizon_s, f.horizon_s);
        assert!((s.arrival_s - (f.horizon_s - 8.0)).abs() < 1e-9);
        let mean_distance = |t: f64| {
            let s0 = 0.4472;
            s0 * (0.5 * f.alpha * t).exp() * std::f64::consts::FRAC_PI_2.sqrt()
        };
        // 1000 samples: the mean's own noise is about 1.7 %.
        for t in [0.0, 3.0, 6.0] {
            let k = ((f.hold_s + t) / f.dt_s).round() as usize;
            let (got, want) = (s.mean_distance_m[k], mean_distance(t));
            assert!((got / want - 1.0).abs() < 0.06, "t = {t}: {got} vs {want}");
            // A robot that far out is put at that step's clock.
            let clock = s.clock_at([want * 1.03, 0.0]);
            assert!(
                (clock - (f.horizon_s - k as f64 * f.dt_s)).abs() <= 3.0 * f.dt_s,
                "t = {t}: {clock}"
            );
        }
        assert_eq!(s.clock_at([0.1, -0.2]), s.horizon_s);
        assert_eq!(s.clock_at([40.0, 40.0]), 0.0);
        // Twice the metres per policy unit, half the policy seconds per run
        // second: distances double, clocks double.
        let scaled = Schedule::of_policy(&policy, 2.0, 0.5).unwrap();
        assert_eq!(scaled.horizon_s, 2.0 * s.horizon_s);
        for (a, b) in scaled.mean_distance_m.iter().zip(&s.mean_distance_m) {
            assert!((a - 2.0 * b).abs() < 1e-9);
        }
        assert_eq!(scaled.clock_at([3.0, 1.0]), 2.0 * s.clock_at([1.5, 0.5]));
    }
}
