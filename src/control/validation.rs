//! The validation of training (`optim.validate_every`): a fixed draw of test
//! states, apart from the final evaluation's, on which the candidate
//! networks are rolled out; the one with the lowest final divergence is kept.

use super::eval::{final_divergence, TestDraw};
use super::policy::{MlpWeights, Policy, PolicyFile, PolicyMeta};
use crate::config::train::{TrainConfig, VALIDATION_SAMPLES};
use crate::error::Result;
use std::path::Path;

/// The validation of [`crate::config::train::OptimConfig::validate_every`]:
/// a fixed draw of test states, and the best network seen on it.
pub(super) struct Validation<'a> {
    config: &'a TrainConfig,
    draw: &'a TestDraw,
    /// The best network so far, its epoch and validation divergence.
    pub best: Option<MlpWeights>,
    pub best_epoch: usize,
    pub best_divergence: f64,
    /// The last epoch validated.
    pub last_epoch: usize,
}

/// The validation draw of `config`, or `None` without `optim.validate_every`:
/// drawn once, so that every run of `optim.restarts` is judged on the same
/// states.
pub(super) fn validation_draw(config: &TrainConfig) -> Option<TestDraw> {
    // Apart from the final eval's draw (seed + 1) and eval's defaults.
    (config.optim.validate_every > 0)
        .then(|| TestDraw::new(config, VALIDATION_SAMPLES, config.seed ^ 0x5eed_0003))
}

impl<'a> Validation<'a> {
    pub fn new(config: &'a TrainConfig, draw: &'a TestDraw) -> Self {
        Self {
            config,
            draw,
            best: None,
            best_epoch: 0,
            best_divergence: f64::INFINITY,
            last_epoch: 0,
        }
    }

    /// Roll `network` out on the validation draw; keep it if it is the best.
    pub fn consider(&mut self, epoch: usize, network: MlpWeights, meta: &PolicyMeta) -> Result<()> {
        let file = PolicyFile::new(meta.clone(), network.clone());
        let policy = Policy::from_file(file, Path::new("<validation>"))?;
        let d = final_divergence(&policy, self.config, self.draw)?;
        self.last_epoch = epoch;
        // A NaN never wins; the first finite one does.
        if d < self.best_divergence || self.best.is_none() {
            self.best_divergence = d;
            self.best_epoch = epoch;
            self.best = Some(network);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::train::{train, TrainObserver};

    struct Quiet;
    impl TrainObserver for Quiet {}

    /// The lowest validation divergence wins, wherever it comes in the
    /// sequence, and the first finite one is kept against a NaN.
    #[test]
    fn the_best_candidate_is_kept_whatever_its_place() {
        let mut config = TrainConfig::notebook_unicycle("v", 200, &[16], 30);
        config.policy.control_bounds = Some(vec![3.0, 3.0]);
        let trained = train(&config, &mut Quiet).unwrap().policy;
        config.optim.epochs = 1;
        config.optim.learning_rate = 1e-9;
        let untrained = train(&config, &mut Quiet).unwrap().policy;
        let meta = &trained.meta;
        config.optim.validate_every = 1;
        let draw = validation_draw(&config).unwrap();
        let mut v = Validation::new(&config, &draw);
        v.consider(1, untrained.network.clone(), meta).unwrap();
        let first = v.best_divergence;
        v.consider(2, trained.network.clone(), meta).unwrap();
        v.consider(3, untrained.network.clone(), meta).unwrap();
        assert_eq!(
            v.best_epoch, 2,
            "divergences: untrained {first}, trained {}",
            v.best_divergence
        );
        assert!(v.best_divergence < first);
        assert_eq!(v.best.as_ref(), Some(&trained.network));
        assert_eq!(v.last_epoch, 3);
    }
}
