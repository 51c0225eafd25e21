//! The paper's Algorithm 1.
//!
//! 1. Run the forward process for M samples of p_target over [0, T] and keep
//!    the samples at the forward times T − t_i of the N measurement instances.
//! 2. Each epoch: roll the controlled system forward from the final forward
//!    samples under `u = NN(x̂, t̂)`, measure it at t_i, estimate the divergence
//!    to the forward samples at T − t_i, and take one Adam step on the
//!    weighted sum, back-propagating through the whole rollout.

use super::diffusion::Samples;
use super::epoch::EpochEngine;
use super::eval::{evaluate, EvalReport, TestDraw};
use super::network::Mlp;
use super::plateau::PlateauWatch;
pub use super::plateau::StopReason;
use super::policy::{MlpWeights, PolicyFile};
use super::problem::{ForwardDraws, Problem};
use super::provenance::Provenance;
use super::rollback::SpikeWatch;
use super::validation::{validation_draw, Validator};
use crate::config::train::{Engine, TrainConfig, VALIDATION_SAMPLES};
use crate::error::{Error, Result};
use burn::optim::{decay::WeightDecayConfig, AdamConfig};
use burn::tensor::Device;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

/// One line of the training log.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpochLog {
    /// Epoch, from 1.
    pub epoch: usize,
    /// The weighted cost that was minimised.
    pub cost: f64,
    /// The divergence at each measurement instance t_1 … t_N.
    pub per_instance: Vec<f64>,
    /// Wall time since training started (s).
    pub seconds: f64,
}

/// Receives training progress (the rerun recorder, a progress bar).
pub trait TrainObserver {
    /// After each epoch.
    fn on_epoch(&mut self, _log: &EpochLog) -> Result<()> {
        Ok(())
    }
    /// Before restart `restart` (from 1) of `of` runs (`optim.restarts`):
    /// the epochs that follow count from 1 again.
    fn on_restart(&mut self, _restart: usize, _of: usize) -> Result<()> {
        Ok(())
    }
    /// Whether this epoch's network is wanted as a policy (see `on_policy`).
    fn wants_policy(&self, _epoch: usize) -> bool {
        false
    }
    /// The network of epoch `epoch`, before its update, as a policy: e.g. to
    /// evaluate it on test states while training (`husky-sim figures`).
    fn on_policy(&mut self, _epoch: usize, _policy: &super::policy::Policy) -> Result<()> {
        Ok(())
    }
    /// Whether this epoch's sample clouds are wanted.
    fn wants_clouds(&self, _epoch: usize) -> bool {
        false
    }
    /// The forward and reverse clouds at instance `index` (reverse time `t_s`),
    /// both `[M, dim]` row-major.
    fn on_clouds(
        &mut self,
        _epoch: usize,
        _index: usize,
        _t_s: f64,
        _forward: &[f32],
        _reverse: &[f32],
        _dim: usize,
    ) -> Result<()> {
        Ok(())
    }
}

/// What a training run produced.
pub struct TrainOutcome {
    /// The policy file (weights + metadata, final metrics included).
    pub policy: PolicyFile,
    /// One entry per epoch.
    pub log: Vec<EpochLog>,
    /// Why training ended.
    pub stop: StopReason,
    /// Epochs after which training went back to an earlier network
    /// (`optim.spike_rollback`).
    pub rollbacks: Vec<usize>,
    /// The run kept of `optim.restarts` (0 without restarts).
    pub restart: usize,
    /// Every run's score, in order: its best validation divergence (with
    /// `optim.validate_every`), else its lowest epoch cost.
    pub restart_scores: Vec<f64>,
    /// Wall time of every run (s), without the final evaluation.
    pub seconds: f64,
    /// The evaluation on fresh test states that went into the metadata.
    pub eval: EvalReport,
    /// The reverse starting cloud (final forward samples) and the target samples.
    pub forward_final: Samples,
    /// Samples of p_target used in training.
    pub target: Samples,
}

/// Number of fresh test states in the final evaluation stored in a policy.
pub const FINAL_EVAL_SAMPLES: usize = 2000;

/// Whether epochs run on the fused engine: `optim.engine`, with `auto`
/// resolved to fused wherever [`super::fused::unsupported`] allows.
pub fn uses_fused(config: &TrainConfig) -> bool {
    match config.optim.engine {
        Engine::Burn => false,
        Engine::Fused => true,
        Engine::Auto => super::fused::unsupported(config).is_none(),
    }
}

/// Refuse `optim.engine = "fused"` for a config the fused engine does not
/// cover (the config describes; the engine decides what it supports).
pub fn check_engine(config: &TrainConfig, path: &std::path::Path) -> Result<()> {
    if config.optim.engine != Engine::Fused {
        return Ok(());
    }
    match super::fused::unsupported(config) {
        None => Ok(()),
        Some(reason) => Err(Error::invalid(
            path,
            "optim.engine",
            format!("\"burn\" or \"auto\" here: the fused engine does not support {reason}"),
        )),
    }
}

/// Train a policy (Algorithm 1) and evaluate it on fresh test states. The
/// policy returned is the network of the epoch with the lowest cost (or the
/// average of the weights, or the best on the validation draw). Training
/// ends after `optim.epochs`, or earlier on a cost plateau
/// (`optim.plateau_epochs`). With `optim.restarts` it runs that many times
/// from different initial networks and forward draws and keeps the run
/// whose network does best on the validation draw.
pub fn train(config: &TrainConfig, observer: &mut dyn TrainObserver) -> Result<TrainOutcome> {
    let started = Instant::now();
    let runs = config.optim.restarts.max(1);
    let mut chosen: Option<(usize, Candidate<'_>)> = None;
    let mut scores = Vec::with_capacity(runs);
    let draw = validation_draw(config);
    for restart in 0..runs {
        if restart > 0 {
            observer.on_restart(restart, runs)?;
        }
        let run = train_candidate(config, restart, draw.as_ref(), started, observer)?;
        scores.push(run.score);
        // A NaN never wins; of equal scores the first run is kept.
        let better = |best: &Candidate<'_>| {
            run.score < best.score || (best.score.is_nan() && !run.score.is_nan())
        };
        if chosen.as_ref().is_none_or(|(_, best)| better(best)) {
            chosen = Some((restart, run));
        }
    }
    let seconds = started.elapsed().as_secs_f64();
    let (restart, run) = chosen.expect("at least one run");
    let mut file = PolicyFile::new(run.problem.meta.clone(), run.network);
    file.meta.trained_on = Some(run.provenance);
    let policy = super::policy::Policy::from_file(file.clone(), Path::new("<trained>"))?;
    let eval = evaluate(
        &policy,
        config,
        FINAL_EVAL_SAMPLES,
        config.seed.wrapping_add(1),
    )?;
    let mut metrics = run.metrics;
    if runs > 1 {
        metrics["restarts"] = serde_json::json!({
            "runs": runs,
            "chosen": restart,
            "validation_divergences": &scores,
        });
    }
    metrics["eval"] = serde_json::to_value(&eval.summary)
        .map_err(|e| Error::Runtime(format!("the evaluation as JSON: {e}")))?;
    file.meta.metrics = metrics;
    Ok(TrainOutcome {
        policy: file,
        log: run.log,
        stop: run.stop,
        rollbacks: run.rollbacks,
        restart,
        restart_scores: scores,
        seconds,
        eval,
        forward_final: run.problem.forward_final,
        target: run.problem.target,
    })
}

/// The seed of restart `k` of `optim.restarts`: the config's own for the
/// first (so one run is the run without restarts), then well apart.
fn restart_seed(seed: u64, k: usize) -> u64 {
    seed ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// One run of [`train`]: the network it would save and how it got there.
struct Candidate<'a> {
    problem: Problem<'a>,
    network: MlpWeights,
    provenance: Provenance,
    log: Vec<EpochLog>,
    stop: StopReason,
    rollbacks: Vec<usize>,
    /// The policy metadata's `metrics` but the evaluation.
    metrics: serde_json::Value,
    /// What the runs are compared on: the best validation divergence
    /// (with `optim.validate_every`), else the lowest epoch cost.
    score: f64,
}

/// Run `restart` of [`train`] (0 without restarts).
fn train_candidate<'a>(
    config: &'a TrainConfig,
    restart: usize,
    validation_draw: Option<&'a TestDraw>,
    started: Instant,
    observer: &mut dyn TrainObserver,
) -> Result<Candidate<'a>> {
    let device = Device::flex().autodiff();
    let run_seed = restart_seed(config.seed, restart);
    let mut problem = Problem::with_seed(config, run_seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(run_seed ^ 0x5eed_0001);
    let mut widths = vec![super::features::input_width(&problem.meta)];
    widths.extend(&config.policy.hidden);
    widths.push(problem.meta.control_dim);
    let mut net = match &config.policy.init_from {
        None => Mlp::init(&widths, &mut rng, &device),
        Some(path) => {
            let init = super::policy::Policy::load(path)?;
            let have: Vec<usize> = std::iter::once(init.network().layers[0].inputs)
                .chain(init.network().layers.iter().map(|l| l.outputs))
                .collect();
            if have != widths {
                // The start policy's own field: the config only names it.
                return Err(Error::Invalid {
                    path: path.clone(),
                    field: "network".into(),
                    expected: format!(
                        "a network of the widths this training config's policy (its \
                         policy.init_from) needs, {widths:?} (inputs, policy.hidden, \
                         controls), found {have:?}"
                    ),
                });
            }
            Mlp::from_weights(init.network(), &device)
        }
    };
    let mut adam = AdamConfig::new()
        .with_beta_1(config.optim.adam_beta1 as f32)
        .with_beta_2(config.optim.adam_beta2 as f32);
    if config.optim.weight_decay > 0.0 {
        adam = adam.with_weight_decay(Some(WeightDecayConfig::new(
            config.optim.weight_decay as f32,
        )));
    }
    if config.optim.grad_clip_norm > 0.0 {
        adam = adam.with_grad_clipping(Some(burn::grad_clipping::GradientClippingConfig::Norm(
            config.optim.grad_clip_norm as f32,
        )));
    }
    let mut optim = adam.init();
    check_engine(config, Path::new(&config.name))?;
    let mut engine = EpochEngine::new(config, &problem, &device);
    let every = config.forward.resample_every;
    let mut redraws = (every > 0)
        .then(|| ForwardDraws::spawn(config, ChaCha8Rng::seed_from_u64(run_seed ^ 0x5eed_0002)));
    // Not pre-sized by the epoch budget: a plateau may stop training long
    // before it, and the budget is the user's number.
    let mut log = Vec::new();
    let mut best: Option<(f64, usize, Mlp)> = None;
    let mut plateau = PlateauWatch::new(config.optim.plateau_epochs);
    let mut stop = StopReason::Budget;
    let ema_decay = config.optim.ema_decay;
    // Started from zero and divided by 1 − d^E at the end (Adam's bias
    // correction), so the untrained weights carry no share of the average.
    let mut average = (ema_decay > 0.0).then(|| {
        let mut zero = net.to_weights();
        scale_weights(&mut zero, 0.0);
        zero
    });
    let mut validation = validation_draw.map(|draw| Validator::spawn(config, draw, &problem.meta));
    let mut spikes = SpikeWatch::new(config.optim.spike_rollback);
    let mut last_divergence = None;
    for epoch in 1..=config.optim.epochs {
        if let Some(draws) = redraws
            .as_mut()
            .filter(|_| epoch > 1 && (epoch - 1) % every == 0)
        {
            problem.set_forward(draws.next_draw());
            engine.forward_redrawn(&problem, &device);
        }
        problem.drive_scale = super::rollout::drive_scale(config, epoch, last_divergence);
        let step = engine.epoch(&problem, &net, observer.wants_clouds(epoch));
        last_divergence = step.per_instance.last().copied();
        let cost_value = step.cost;
        if !cost_value.is_finite() {
            return Err(Error::Runtime(format!(
                "training diverged at epoch {epoch}: cost is {cost_value}; lower optim.learning_rate or cost.bandwidth"
            )));
        }
        for (i, reverse) in step.clouds.iter().enumerate() {
            let fwd = problem.forward_at_instances[i].to_f32();
            let t = problem.instance_steps[i] as f64 * config.forward.dt_s;
            observer.on_clouds(epoch, i, t, &fwd, reverse, problem.meta.state_dim)?;
        }
        if observer.wants_policy(epoch) {
            let file = PolicyFile::new(problem.meta.clone(), net.to_weights());
            let policy = super::policy::Policy::from_file(file, Path::new("<training>"))?;
            observer.on_policy(epoch, &policy)?;
        }
        // Keep the network of the lowest cost seen: BPTT through a long
        // horizon can take a bad Adam step late in training.
        if best.as_ref().is_none_or(|(c, _, _)| cost_value < *c) {
            best = Some((cost_value, epoch, net.clone()));
        }
        if let Some(back) = spikes.observe(epoch, cost_value, &net) {
            // This epoch's gradient belongs to the spiked network: drop it,
            // and Adam's moments, which point into the spike.
            net = back;
            optim = adam.init();
        } else {
            let lr = config.optim.learning_rate_at(epoch) * spikes.learning_rate_factor();
            net = optim.step(lr, net, step.grads);
        }
        if let Some(avg) = average.as_mut() {
            blend_weights(avg, &net.to_weights(), ema_decay);
        }
        if let Some(v) = validation.as_mut() {
            if epoch.is_multiple_of(config.optim.validate_every) || epoch == config.optim.epochs {
                let candidate = match &average {
                    Some(avg) => {
                        let mut w = avg.clone();
                        scale_weights(&mut w, 1.0 / (1.0 - ema_decay.powi(epoch as i32)));
                        w
                    }
                    None => net.to_weights(),
                };
                v.consider(epoch, candidate);
            }
        }
        let entry = EpochLog {
            epoch,
            cost: cost_value,
            per_instance: step.per_instance,
            seconds: started.elapsed().as_secs_f64(),
        };
        observer.on_epoch(&entry)?;
        log.push(entry);
        if crate::interrupt::requested() {
            return Err(Error::Interrupted);
        }
        if let Some(since) = plateau.stalled(epoch, cost_value) {
            stop = StopReason::Plateau { since, epoch };
            break;
        }
    }
    let epochs_run = log.len();
    let (best_cost, best_epoch, best_net) = best.expect("at least one epoch");
    // The average when averaging, else the lowest-cost epoch's network.
    if let Some(avg) = average.as_mut() {
        let updates = epochs_run as i32;
        scale_weights(avg, 1.0 / (1.0 - ema_decay.powi(updates)));
    }
    // With validation: the validated network (a plateau stop ends before
    // the last epoch's check, so the average as it stands is one more
    // candidate).
    let mut saved_network = if ema_decay > 0.0 { "ema" } else { "best_epoch" };
    let mut network = average.unwrap_or_else(|| best_net.to_weights());
    let mut validated = serde_json::Value::Null;
    let mut validation_score = None;
    if let Some(v) = validation {
        let v = v.finish(epochs_run, &network)?;
        validated = serde_json::json!({
            "epoch": v.epoch,
            "divergence": v.divergence,
            "samples": VALIDATION_SAMPLES,
        });
        saved_network = "best_validation";
        validation_score = Some(v.divergence);
        network = v.network;
    }
    let score = validation_score.unwrap_or(best_cost);
    let mut metrics = serde_json::json!({
        "final_cost": log.last().map(|l| l.cost),
        "best_cost": best_cost,
        "best_epoch": best_epoch,
        "saved_network": saved_network,
        "validation": validated,
        "epochs": epochs_run,
        "stopped": stop.describe(config.optim.epochs),
    });
    if config.optim.spike_rollback > 0.0 {
        metrics["rollbacks"] = serde_json::json!(spikes.rollbacks);
    }
    Ok(Candidate {
        provenance: Provenance::here(engine.kind(), config.forward.samples),
        problem,
        network,
        log,
        stop,
        rollbacks: spikes.rollbacks,
        metrics,
        score,
    })
}

/// Multiply every weight and bias by `factor`.
fn scale_weights(w: &mut MlpWeights, factor: f64) {
    for l in &mut w.layers {
        for x in l.weight.iter_mut().chain(l.bias.iter_mut()) {
            *x = (*x as f64 * factor) as f32;
        }
    }
}

/// `avg ← decay avg + (1 − decay) w`, weight by weight (same architecture).
fn blend_weights(avg: &mut MlpWeights, w: &MlpWeights, decay: f64) {
    let (d, e) = (decay as f32, (1.0 - decay) as f32);
    for (a, l) in avg.layers.iter_mut().zip(&w.layers) {
        for (x, y) in a
            .weight
            .iter_mut()
            .zip(&l.weight)
            .chain(a.bias.iter_mut().zip(&l.bias))
        {
            *x = d * *x + e * y;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::policy::DenseLayer;

    fn net(w: f32, b: f32) -> MlpWeights {
        MlpWeights::from_layers(vec![DenseLayer {
            inputs: 2,
            outputs: 1,
            weight: vec![w, 2.0 * w],
            bias: vec![b],
        }])
    }

    #[test]
    fn the_corrected_average_of_a_constant_network_is_that_network() {
        // From zero, three updates with the same network, then / (1 − d³).
        let mut avg = net(0.0, 0.0);
        for _ in 0..3 {
            blend_weights(&mut avg, &net(2.0, 20.0), 0.9);
        }
        scale_weights(&mut avg, 1.0 / (1.0 - 0.9f64.powi(3)));
        let l = &avg.layers[0];
        assert!((l.weight[0] - 2.0).abs() < 1e-5 && (l.bias[0] - 20.0).abs() < 1e-4);
    }

    #[test]
    fn the_average_weighs_recent_networks_by_one_minus_the_decay() {
        // w̄ = 0.9 (0.9 w0 + 0.1 w1) + 0.1 w2 = 0.81 w0 + 0.09 w1 + 0.1 w2.
        let mut avg = net(1.0, 10.0);
        blend_weights(&mut avg, &net(2.0, 20.0), 0.9);
        blend_weights(&mut avg, &net(4.0, 40.0), 0.9);
        let want = 0.81 + 0.09 * 2.0 + 0.1 * 4.0;
        let l = &avg.layers[0];
        assert!((l.weight[0] - want).abs() < 1e-6 && (l.weight[1] - 2.0 * want).abs() < 1e-6);
        assert!((l.bias[0] - 10.0 * want).abs() < 1e-5);
    }
}
