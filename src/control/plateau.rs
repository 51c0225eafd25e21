//! When training stops early: the plateau watch (`optim.plateau_epochs`)
//! and the reason a run ended.

use crate::config::train::PLATEAU_IMPROVEMENT;

/// Why a training run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// It ran all `optim.epochs`.
    Budget,
    /// The lowest cost had not fallen by [`PLATEAU_IMPROVEMENT`] since epoch
    /// `since`, so it stopped after `epoch` (`optim.plateau_epochs`).
    Plateau {
        /// The last epoch that lowered the cost by more than the tolerance.
        since: usize,
        /// The last epoch run.
        epoch: usize,
    },
}

impl StopReason {
    /// One line for the metadata and the console.
    pub fn describe(&self, budget: usize) -> String {
        match *self {
            StopReason::Budget => format!("after all {budget} epochs"),
            StopReason::Plateau { since, epoch } => format!(
                "at epoch {epoch} of {budget}: the lowest cost had not fallen by {:.0} % since \
                 epoch {since} (optim.plateau_epochs = {})",
                PLATEAU_IMPROVEMENT * 100.0,
                epoch - since
            ),
        }
    }
}

/// Detects a cost plateau: no fall of the lowest cost by more than
/// [`PLATEAU_IMPROVEMENT`] (relative) in `patience` epochs.
pub(super) struct PlateauWatch {
    patience: usize,
    mark: f64,
    mark_epoch: usize,
}

impl PlateauWatch {
    pub(super) fn new(patience: usize) -> Self {
        Self {
            patience,
            mark: f64::INFINITY,
            mark_epoch: 0,
        }
    }

    /// Record `cost` at `epoch`; `Some(since)` once the cost has been on a
    /// plateau since epoch `since` for `patience` epochs.
    pub(super) fn stalled(&mut self, epoch: usize, cost: f64) -> Option<usize> {
        // The lowest cost may be negative (log terms, a KL estimate below
        // its floor): progress is a fall by the tolerance of its magnitude.
        if self.mark_epoch == 0 || cost < self.mark - PLATEAU_IMPROVEMENT * self.mark.abs() {
            self.mark = cost;
            self.mark_epoch = epoch;
        }
        (self.patience > 0 && epoch - self.mark_epoch >= self.patience).then_some(self.mark_epoch)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plateau_is_declared_after_patience_epochs_without_a_one_percent_fall() {
        let mut w = PlateauWatch::new(3);
        // 100 → 50 is progress; 49.8 and 49.6 are within 1 % of 50.
        assert_eq!(w.stalled(1, 100.0), None);
        assert_eq!(w.stalled(2, 50.0), None);
        assert_eq!(w.stalled(3, 49.8), None);
        assert_eq!(w.stalled(4, 49.6), None);
        assert_eq!(w.stalled(5, 60.0), Some(2));
        // Progress resets the count; a negative cost falls by |cost|.
        let mut w = PlateauWatch::new(2);
        for (e, c) in [(1, -1.0), (2, -1.005), (3, -1.2), (4, -1.21)] {
            assert_eq!(w.stalled(e, c), None, "epoch {e}");
        }
        assert_eq!(w.stalled(5, -1.0), Some(3));
        // Patience 0: never.
        let mut w = PlateauWatch::new(0);
        assert!((1..100).all(|e| w.stalled(e, 1.0).is_none()));
    }
}
