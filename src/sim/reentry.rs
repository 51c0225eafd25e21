//! Re-entry into the policy's schedule after a delay.
//!
//! The policy's field is time-varying and close to linear in the distance:
//! a robot that is k times farther out than the trained cloud at its clock
//! ends about k times farther out than a typical robot. A robot the obstacle
//! avoidance delayed (its clock held while it followed a boundary, or its
//! command bent on its way round) reaches the policy's horizon behind the
//! cloud, and the field there, trained to keep p_target where it is, leaves
//! it in p_target's tail (layout2 of docs/obstacles.md: 1.0–1.3 m out). At
//! its horizon such a robot's clock is set back once to where the schedule
//! has robots that far out, no earlier than the run's end leaves time for.

use crate::sim::commander::Commander;

/// Least time a robot must have been delayed since its last re-entry, s.
pub const MIN_DELAY_S: f64 = 1.0;

/// Per row: the time the avoidance delayed it since its last re-entry.
#[derive(Debug, Clone)]
pub struct ScheduleReentry {
    horizon_s: f64,
    period_s: f64,
    delayed_s: Vec<f64>,
}

/// One robot's clock set back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reentry {
    /// The clock at the horizon (run seconds).
    pub from_s: f64,
    /// The clock it was set back to.
    pub to_s: f64,
}

impl ScheduleReentry {
    /// For `rows` rows driven by `commander` every `period_s`; `None` if
    /// its field has no horizon or no schedule.
    pub fn new(commander: &dyn Commander, rows: usize, period_s: f64) -> Option<Self> {
        let horizon_s = commander.horizon_s()?;
        commander.clock_on_schedule(0.0)?;
        Some(Self {
            horizon_s,
            period_s,
            delayed_s: vec![0.0; rows],
        })
    }

    /// After a tick of `row`: `intervened` if the avoidance changed its
    /// command or held its clock. At the first free tick after at least
    /// [`MIN_DELAY_S`] of delay, a robot farther out than the schedule's
    /// mean at its clock has the clock set back to the schedule's clock for
    /// `distance_m`, but no earlier than `time_left_s` before the horizon
    /// (the rest of the schedule must fit the run).
    pub fn after_tick(
        &mut self,
        commander: &dyn Commander,
        row: usize,
        intervened: bool,
        clock: &mut f64,
        distance_m: f64,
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
        let to_s = commander
            .clock_on_schedule(distance_m)?
            .max(self.horizon_s - time_left_s);
        (to_s < *clock - 1e-9 && to_s < self.horizon_s - 1e-9).then(|| {
            let from_s = std::mem::replace(clock, to_s);
            Reentry { from_s, to_s }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A field with a 40 s horizon whose schedule's robots are on average
    /// 0.5 m out at its end and 0.1 m farther for each second before it.
    struct Linear;

    impl Commander for Linear {
        fn describe(&self) -> String {
            "linear".into()
        }
        fn command(&mut self, _: &[f64], _: &[f64], _: &mut [f64]) {}
        fn horizon_s(&self) -> Option<f64> {
            Some(40.0)
        }
        fn clock_on_schedule(&self, d: f64) -> Option<f64> {
            Some((40.0 - 10.0 * (d - 0.5).max(0.0)).max(0.0))
        }
    }

    /// `ticks` delayed ticks of 0.05 s, then one free tick at `clock`, `d` m out.
    fn after_delay(ticks: usize, clock: f64, d: f64, time_left: f64) -> (Option<Reentry>, f64) {
        let mut r = ScheduleReentry::new(&Linear, 1, 0.05).unwrap();
        let mut c = clock;
        for _ in 0..ticks {
            assert_eq!(r.after_tick(&Linear, 0, true, &mut c, d, time_left), None);
        }
        (r.after_tick(&Linear, 0, false, &mut c, d, time_left), c)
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
    fn the_rest_of_the_schedule_must_fit_the_run() {
        // 10 s left: no earlier than clock 30.
        assert_eq!(after_delay(40, 38.0, 2.0, 10.0).1, 30.0);
        // 1 s left at clock 38: setting it back to 39 would move it forward.
        assert_eq!(after_delay(40, 38.0, 2.0, 1.0).0, None);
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
    fn the_delay_counts_again_after_a_re_entry() {
        let mut r = ScheduleReentry::new(&Linear, 2, 0.05).unwrap();
        let mut c = 30.0;
        for _ in 0..40 {
            r.after_tick(&Linear, 0, true, &mut c, 2.0, 60.0);
        }
        assert!(r.after_tick(&Linear, 0, false, &mut c, 2.0, 60.0).is_some());
        // The next free tick, still 2 m out at clock 25: no second re-entry
        // without a new delay, and the other row was never delayed.
        c = 25.0;
        assert_eq!(r.after_tick(&Linear, 0, false, &mut c, 2.5, 60.0), None);
        let mut other = 30.0;
        assert_eq!(r.after_tick(&Linear, 1, false, &mut other, 2.0, 60.0), None);
    }
}
