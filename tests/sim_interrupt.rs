//! An interrupt (what Ctrl-C does) stops a run at the next control tick,
//! finalises the observers and marks the report partial. Alone in its test
//! binary because the stop flag is process-wide.

mod support;

use husky_sim::sim::runner::{self, PolicyCommander, RunOptions};
use std::path::PathBuf;

use support::sim::{constant_policy, scenario};

use husky_sim::interrupt;
use husky_sim::sim::observe::{RunEvent, RunObserver, SceneInfo, TickFrame};

/// Counts calls; requests an interrupt at tick 10.
#[derive(Default)]
struct Interrupter {
    starts: usize,
    ticks: u64,
    finishes: usize,
}

impl RunObserver for Interrupter {
    fn on_start(&mut self, _s: &SceneInfo, f: &TickFrame<'_>) -> husky_sim::Result<()> {
        assert_eq!(f.tick, 0);
        self.starts += 1;
        Ok(())
    }
    fn on_tick(&mut self, f: &TickFrame<'_>) -> husky_sim::Result<()> {
        self.ticks = f.tick;
        if f.tick == 10 {
            interrupt::request();
        }
        Ok(())
    }
    fn on_event(&mut self, _e: &RunEvent, _s: &SceneInfo) -> husky_sim::Result<()> {
        Ok(())
    }
    fn on_finish(&mut self) -> husky_sim::Result<()> {
        self.finishes += 1;
        Ok(())
    }
}

#[test]
fn interrupt_stops_at_the_next_tick_and_finalises() {
    interrupt::reset();
    let sc = scenario(2, 5.0);
    let mut setup = runner::build(&sc, 1).unwrap();
    let mut cmd = PolicyCommander::new(constant_policy(0.2, 0.0), PathBuf::from("<t>"), 1.0, 1.0);
    let mut obs = Interrupter::default();
    let out =
        runner::run_loop(&mut setup, &mut cmd, &mut [&mut obs], RunOptions::default()).unwrap();
    interrupt::reset();
    assert!(out.interrupted);
    assert!(!out.report.completed);
    assert_eq!(obs.ticks, 10);
    assert_eq!((obs.starts, obs.finishes), (1, 1));
    assert!((out.report.simulated_s - 0.5).abs() < 1e-9);
}
