//! The validation of training (`optim.validate_every`): a fixed draw of test
//! states, apart from the final evaluation's, on which the candidate
//! networks are rolled out; the one with the lowest final divergence is kept.

use super::eval::{final_divergence, TestDraw};
use super::policy::{MlpWeights, Policy, PolicyFile, PolicyMeta};
use super::worker::Worker;
use crate::config::train::{TrainConfig, VALIDATION_SAMPLES};
use crate::error::{Error, Result};
use std::path::Path;
use std::sync::mpsc;

/// The validation of [`crate::config::train::OptimConfig::validate_every`]:
/// a fixed draw of test states, and the best network seen on it.
pub(super) struct Validation<'a> {
    config: &'a TrainConfig,
    draw: &'a TestDraw,
    /// The best network so far, its epoch and validation divergence.
    pub best: Option<MlpWeights>,
    pub best_epoch: usize,
    pub best_divergence: f64,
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
        }
    }

    /// Roll `network` out on the validation draw; keep it if it is the best.
    pub fn consider(&mut self, epoch: usize, network: MlpWeights, meta: &PolicyMeta) -> Result<()> {
        let file = PolicyFile::new(meta.clone(), network.clone());
        let policy = Policy::from_file(file, Path::new("<validation>"))?;
        let d = final_divergence(&policy, self.config, self.draw)?;
        // A NaN never wins; the first finite one does.
        if d < self.best_divergence || self.best.is_none() {
            self.best_divergence = d;
            self.best_epoch = epoch;
            self.best = Some(network);
        }
        Ok(())
    }
}

/// What the validation of one run chose: the best network, its epoch and
/// its validation divergence.
pub(super) struct Validated {
    pub network: MlpWeights,
    pub epoch: usize,
    pub divergence: f64,
}

/// The [`Validation`] of one run on a thread of its own. It only chooses
/// among the networks training passes by, so training need not wait for
/// it: the same networks are validated in the same order as inline, and
/// the choice is the same.
pub(super) struct Validator {
    /// Declared before `worker`: a run that ends on an error drops the
    /// sender first, and the worker then finishes the validations queued.
    sender: Option<mpsc::Sender<(usize, MlpWeights)>>,
    worker: Worker<Result<Validated>>,
    last_sent: usize,
}

impl Validator {
    /// Start validating on `draw` the networks of a run with `meta`.
    pub fn spawn(config: &TrainConfig, draw: &TestDraw, meta: &PolicyMeta) -> Self {
        let (sender, receiver) = mpsc::channel::<(usize, MlpWeights)>();
        let (config, draw, meta) = (config.clone(), draw.clone(), meta.clone());
        let worker = Worker::spawn(move || {
            let mut v = Validation::new(&config, &draw);
            for (epoch, network) in receiver {
                // Ctrl-C stops training at its next epoch: the validations
                // still queued are not worth waiting for.
                if crate::interrupt::requested() {
                    return Err(Error::Interrupted);
                }
                v.consider(epoch, network, &meta)?;
            }
            Ok(Validated {
                network: v.best.expect("at least one validation"),
                epoch: v.best_epoch,
                divergence: v.best_divergence,
            })
        });
        Self {
            sender: Some(sender),
            worker,
            last_sent: 0,
        }
    }

    /// Queue the network of `epoch` for validation.
    pub fn consider(&mut self, epoch: usize, network: MlpWeights) {
        self.last_sent = epoch;
        if let Some(s) = &self.sender {
            // Fails only once the worker stopped on an error, which
            // `finish` reports.
            let _ = s.send((epoch, network));
        }
    }

    /// The choice, once the run's last epoch `epochs_run` has been
    /// validated too (`network` is its network, in case a plateau ended
    /// the run between two checks).
    pub fn finish(mut self, epochs_run: usize, network: &MlpWeights) -> Result<Validated> {
        if self.last_sent != epochs_run {
            self.consider(epochs_run, network.clone());
        }
        self.sender = None;
        self.worker.join()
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
    }
}
