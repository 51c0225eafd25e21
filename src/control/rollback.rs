//! Recovery from a cost spike (`optim.spike_rollback`).
//!
//! Back-propagation through a long closed-loop rollout can take a step into
//! a region where the late instances' divergences explode (0.5 → 500 within
//! twenty epochs on the Husky task with the target-frame inputs). With
//! `cost.log_divergence` each instance weighs `ln(1 + KL)`, whose gradient
//! falls as `1 / (1 + KL)`, so the pull back out is a hundred times weaker
//! than the pull in, and the run never returns to its basin. The watch
//! smooths the epoch cost, keeps the network of its lowest value, and on a
//! rise past the tolerance hands that network back: training goes on from
//! it with a fresh Adam state and half the learning rate.

/// Decay of the exponential average of the epoch cost: a memory of about
/// five epochs, long enough to ignore one unlucky forward draw (the epoch
/// cost moves ±10 % between draws) and short enough to catch a spike while
/// it grows.
const SMOOTHING: f64 = 0.8;

/// Watches the smoothed epoch cost for a spike; holds the network to go
/// back to.
pub(super) struct SpikeWatch<N> {
    /// The tolerated rise above the lowest smoothed cost, as a fraction of
    /// its magnitude (0 = never roll back).
    tolerance: f64,
    smoothed: Option<f64>,
    lowest: f64,
    /// The network whose epoch gave the lowest smoothed cost.
    snapshot: Option<N>,
    /// Epochs after which training went back to the snapshot.
    pub rollbacks: Vec<usize>,
}

impl<N: Clone> SpikeWatch<N> {
    pub(super) fn new(tolerance: f64) -> Self {
        Self {
            tolerance,
            smoothed: None,
            lowest: f64::INFINITY,
            snapshot: None,
            rollbacks: Vec::new(),
        }
    }

    /// Record the cost of `epoch`, whose network was `net` (before its
    /// update). `Some(snapshot)` when the smoothed cost has risen past the
    /// tolerance: training should continue from the snapshot.
    pub(super) fn observe(&mut self, epoch: usize, cost: f64, net: &N) -> Option<N> {
        if self.tolerance <= 0.0 || !cost.is_finite() {
            return None;
        }
        let s = match self.smoothed {
            None => cost,
            Some(prev) => SMOOTHING * prev + (1.0 - SMOOTHING) * cost,
        };
        self.smoothed = Some(s);
        if s < self.lowest {
            self.lowest = s;
            self.snapshot = Some(net.clone());
            return None;
        }
        // The cost may be negative (a KL estimate below its floor): the rise
        // is measured against the lowest value's magnitude.
        if s > self.lowest + self.tolerance * self.lowest.abs() {
            self.rollbacks.push(epoch);
            // Start the average again at the level of the network handed back.
            self.smoothed = Some(self.lowest);
            return self.snapshot.clone();
        }
        None
    }

    /// The factor on the learning rate: halved at each rollback.
    pub(super) fn learning_rate_factor(&self) -> f64 {
        0.5f64.powi(self.rollbacks.len() as i32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rise of the smoothed cost past the tolerance hands back the network
    /// of its lowest value; a single costly epoch within it does not.
    #[test]
    fn a_spike_hands_back_the_network_of_the_lowest_smoothed_cost() {
        let mut w = SpikeWatch::new(0.25);
        // Smoothed: 4, 3.8, 3.24, 3.032, 2.786: each a new lowest.
        for (epoch, cost, net) in [
            (1, 4.0, "a"),
            (2, 3.0, "b"),
            (3, 1.0, "c"),
            (4, 2.2, "d"),
            (5, 1.8, "e"),
        ] {
            assert_eq!(w.observe(epoch, cost, &net), None, "epoch {epoch}");
        }
        // 0.8 * 2.786 + 0.2 * 6 = 3.43 is within 2.786 * 1.25 = 3.48; the
        // next 6.0 takes it to 3.94, past it.
        assert_eq!(w.observe(6, 6.0, &"f"), None);
        assert_eq!(w.observe(7, 6.0, &"g"), Some("e"));
        assert_eq!(w.rollbacks, vec![7]);
        assert_eq!(w.learning_rate_factor(), 0.5);
        // The average restarts at the lowest: the next rise is counted from there.
        assert_eq!(w.observe(8, 2.786, &"h"), None);
        assert_eq!(w.observe(9, 6.0, &"i"), None);
        assert_eq!(w.observe(10, 6.0, &"j"), Some("e"));
        assert_eq!(w.learning_rate_factor(), 0.25);
    }

    #[test]
    fn a_negative_lowest_cost_is_measured_by_its_magnitude_and_zero_tolerance_never_rolls_back() {
        let mut w = SpikeWatch::new(0.5);
        assert_eq!(w.observe(1, -2.0, &1), None);
        // The threshold is -2 + 0.5 * |-2| = -1: -1.7 is within it, -0.96 past it.
        assert_eq!(w.observe(2, -0.5, &2), None);
        assert_eq!(w.observe(3, 2.0, &3), Some(1));
        let mut off = SpikeWatch::new(0.0);
        for epoch in 1..50 {
            assert_eq!(off.observe(epoch, epoch as f64, &0), None);
        }
        assert!(off.rollbacks.is_empty());
        assert_eq!(off.learning_rate_factor(), 1.0);
    }
}
