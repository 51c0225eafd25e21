//! `husky-sim train <config>`: Algorithm 1, then the policy file, the training
//! log (CSV), the plots and the final evaluation.

use super::eval::{CLOUDS_PNG, EVAL_JSON};
use crate::cli::TrainArgs;
use crate::config::scenario::Scenario;
use crate::config::train::TrainConfig;
use crate::control::eval::MIN_LEARNED_FRACTION;
use crate::control::train::{train, EpochLog, StopReason, TrainObserver};
use crate::error::{Error, Result};
use crate::io::Origin;
use crate::record::TrainRecorder;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// A progress bar on a terminal (off one, a line at every tenth of the
/// epochs, for logs) and the optional rerun recording of costs and sample
/// clouds.
struct Progress {
    bar: Option<ProgressBar>,
    /// Off a terminal: when training started, for the lines' estimate.
    lines_since: Option<std::time::Instant>,
    /// Runs of `optim.restarts` (at least 1).
    runs: usize,
    recorder: Option<TrainRecorder>,
    clouds_every: usize,
    epochs: usize,
    /// Epochs of the earlier runs of `optim.restarts`: the recording's
    /// timeline runs on through the restarts.
    offset: usize,
}

impl TrainObserver for Progress {
    fn on_epoch(&mut self, log: &EpochLog) -> Result<()> {
        if let Some(bar) = &self.bar {
            bar.set_message(format!("cost {:.4}", log.cost));
            bar.inc(1);
        }
        if let Some(started) = self.lines_since {
            let total = self.epochs * self.runs;
            let done = self.offset + log.epoch;
            if done.is_multiple_of(total.div_ceil(10)) && done < total {
                let elapsed = started.elapsed().as_secs_f64();
                eprintln!(
                    "training: epoch {} of {} (run {} of {}), cost {:.4}, {elapsed:.0} s, about {:.0} s left",
                    log.epoch,
                    self.epochs,
                    self.offset / self.epochs.max(1) + 1,
                    self.runs,
                    log.cost,
                    elapsed / done as f64 * (total - done) as f64
                );
            }
        }
        if let Some(r) = &mut self.recorder {
            r.log_epoch(self.offset + log.epoch, log.cost, &log.per_instance)?;
        }
        Ok(())
    }

    fn on_restart(&mut self, restart: usize, of: usize) -> Result<()> {
        self.offset = restart * self.epochs;
        if let Some(bar) = &self.bar {
            bar.set_position(self.offset as u64);
            bar.set_prefix(format!(" (run {} of {of})", restart + 1));
        }
        Ok(())
    }

    fn wants_clouds(&self, epoch: usize) -> bool {
        self.recorder.is_some()
            && (epoch == 1
                || epoch == self.epochs
                || epoch.is_multiple_of(self.clouds_every.max(1)))
    }

    fn on_clouds(
        &mut self,
        epoch: usize,
        index: usize,
        t_s: f64,
        forward: &[f32],
        reverse: &[f32],
        dim: usize,
    ) -> Result<()> {
        match &mut self.recorder {
            Some(r) => r.log_clouds(self.offset + epoch, index, t_s, forward, reverse, dim),
            None => Ok(()),
        }
    }
}

/// The training log `train` writes into its output directory.
const LOG_CSV: &str = "training_log.csv";
/// The plot of the cost per epoch.
const COST_PNG: &str = "cost.png";
/// Where a policy that did not learn goes instead of the policy path.
const REJECTED_POLICY: &str = "rejected_policy.json";
/// Where a trained policy goes when its own path cannot be written.
const UNSAVED_POLICY: &str = "unsaved_policy.json";
/// Every file `train` writes into its output directory (a rejected training
/// writes them under [`crate::io::rejected_name`]s).
const OUT_DIR_FILES: [&str; 6] = [
    LOG_CSV,
    EVAL_JSON,
    COST_PNG,
    CLOUDS_PNG,
    REJECTED_POLICY,
    UNSAVED_POLICY,
];

/// Refuse an output of `train` that is one of its inputs (the config or
/// scenario, the scenario's URDF, the policy to start from) or another of
/// its outputs (the policy, the recording, the output directory's files).
fn check_distinct_files(
    config: &TrainConfig,
    source: &Path,
    scenario: Option<&Scenario>,
    (policy, policy_origin): (&Path, Origin),
    (out_dir, dir_origin): (&Path, Origin),
    rrd: Option<&Path>,
) -> Result<()> {
    let what = if scenario.is_some() {
        "the scenario"
    } else {
        "the training config"
    };
    let mut inputs = vec![(source, format!("{what} {}", source.display()))];
    if let Some(s) = scenario {
        inputs.push((
            s.urdf_path.as_path(),
            format!("the URDF {} (robot.urdf)", s.urdf_path.display()),
        ));
    }
    if let Some(init) = &config.policy.init_from {
        inputs.push((
            init.as_path(),
            format!(
                "the policy to start from {} (policy.init_from)",
                init.display()
            ),
        ));
    }
    let in_dir: Vec<PathBuf> = OUT_DIR_FILES
        .iter()
        .map(|n| out_dir.join(n))
        .flat_map(|p| [crate::io::rejected_name(&p), p])
        .collect();
    let mut outputs: Vec<(&Path, Origin, String)> = in_dir
        .iter()
        .map(|p| {
            let what = format!("{} (a file of the output directory)", p.display());
            (p.as_path(), dir_origin, what)
        })
        .collect();
    outputs.push((
        policy,
        policy_origin,
        format!("the policy {}", policy.display()),
    ));
    if let Some(rrd) = rrd {
        outputs.push((
            rrd,
            Origin::Flag("--rrd"),
            format!("the recording {}", rrd.display()),
        ));
    }
    crate::io::check_distinct(&inputs, &outputs)
}

/// Execute `husky-sim train`.
pub fn execute(args: &TrainArgs) -> Result<()> {
    let (mut config, source, scenario) = match (&args.config, &args.scenario) {
        (Some(path), _) => (TrainConfig::load(path)?, path.clone(), None),
        (None, Some(path)) => {
            let scenario = Scenario::load(path)?;
            // A fleet `run` could not place is no task to train for.
            crate::sim::setup::initial_poses(&scenario, scenario.file.seed)?;
            let radius = crate::sim::setup::footprint_radius(&scenario)?;
            let config = TrainConfig::from_scenario(&scenario, radius)?;
            (config, path.clone(), Some(scenario))
        }
        (None, None) => unreachable!("clap requires a config or --scenario"),
    };
    crate::config::train::check_epochs_flag(args.epochs)?;
    if let Some(e) = args.epochs {
        config.optim.epochs = e;
    }
    if let Some(s) = args.seed {
        config.seed = s;
    }
    config.validate(&source)?;
    crate::control::train::check_engine(&config, &source)?;
    if args.print_config {
        let text = toml::to_string(&config)
            .map_err(|e| Error::Runtime(format!("cannot write the config as TOML: {e}")))?;
        crate::outln!(
            "# The training config of {} (husky-sim {}).\n{text}",
            source.display(),
            env!("CARGO_PKG_VERSION")
        );
        return Ok(());
    }
    if let Some(init) = &config.policy.init_from {
        crate::control::policy::Policy::load(init).map_err(|e| {
            Error::invalid(
                &source,
                "policy.init_from",
                format!("a valid policy file: {e}"),
            )
        })?;
    }
    let policy_path = args.policy.clone().unwrap_or_else(|| config.policy_path());
    let out_dir = args.out.clone().unwrap_or_else(|| config.output_dir());
    let policy_origin = if args.policy.is_some() {
        Origin::Flag("--policy")
    } else if args.scenario.is_some() {
        Origin::Field(&source, "policy.file")
    } else {
        Origin::Field(&source, "output.policy")
    };
    let dir_origin = if args.out.is_some() || args.scenario.is_some() {
        Origin::Flag("--out")
    } else {
        Origin::Field(&source, "output.dir")
    };
    crate::io::check_output_file(&policy_path, policy_origin)?;
    crate::io::check_output_dir(&out_dir, dir_origin)?;
    if let Some(rrd) = &args.rrd {
        crate::io::check_output_file(rrd, Origin::Flag("--rrd"))?;
    }
    check_distinct_files(
        &config,
        &source,
        scenario.as_ref(),
        (&policy_path, policy_origin),
        (&out_dir, dir_origin),
        args.rrd.as_deref(),
    )?;
    if args.rrd_every == 0 {
        return Err(Error::arg(
            "--rrd-every",
            0,
            "at least 1 (epochs between cloud recordings)",
        ));
    }
    crate::interrupt::install();
    let terminal = std::io::stderr().is_terminal();
    let bar = terminal.then(|| {
        let bar = ProgressBar::new((config.optim.epochs * config.optim.restarts.max(1)) as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "training{prefix} {bar:40} {pos}/{len} epochs {msg} [{elapsed}<{eta}]",
            )
            .expect("valid template"),
        );
        bar
    });
    let recorder = match &args.rrd {
        Some(path) => Some(TrainRecorder::open(path)?),
        None => None,
    };
    let mut progress = Progress {
        bar,
        lines_since: (!terminal).then(std::time::Instant::now),
        runs: config.optim.restarts.max(1),
        recorder,
        clouds_every: args.rrd_every,
        epochs: config.optim.epochs,
        offset: 0,
    };
    let outcome = train(&config, &mut progress);
    if let Some(bar) = &progress.bar {
        bar.finish_and_clear();
    }
    // Finish the recording also after an error or an interrupt: what was
    // recorded so far stays viewable.
    if let Some(r) = progress.recorder.take() {
        r.finish()?;
    }
    let outcome = outcome?;
    let json = serde_json::to_string_pretty(&outcome.policy)
        .map_err(|e| Error::Runtime(format!("cannot serialise the policy: {e}")))?;
    // A policy that did not learn is kept for inspection, not shipped; so is
    // one the divergence cannot judge (NaN, or p_initial scoring no worse
    // than the floor: a degenerate kernel or target).
    let learned = outcome.eval.summary.learned_fraction();
    let rejected = learned.is_none_or(|f| f < MIN_LEARNED_FRACTION);
    let written_to = if rejected {
        out_dir.join(REJECTED_POLICY)
    } else {
        policy_path.clone()
    };
    // A rejected training's log, figures and plots go under `.rejected`
    // names: the files of an earlier, shipped training in the same
    // directory stay as they were.
    let companion = |name: &str| {
        let path = out_dir.join(name);
        if rejected {
            crate::io::rejected_name(&path)
        } else {
            path
        }
    };
    // The policy first and on its own (minutes of training); its log,
    // figures and plots then change together. Where the policy's own path
    // cannot take it (a full or read-only disk), the output directory
    // keeps it, so the training is not lost.
    if let Err(e) = crate::io::write_atomic(&written_to, json.as_bytes()) {
        let fallback = out_dir.join(UNSAVED_POLICY);
        if rejected || crate::io::write_atomic(&fallback, json.as_bytes()).is_err() {
            return Err(e);
        }
        return Err(Error::Runtime(format!(
            "{e}; the trained policy is in {} (copy it where it belongs)",
            fallback.display()
        )));
    }
    crate::io::all_or_none(|| {
        write_log(&companion(LOG_CSV), &outcome.log)?;
        let eval_json = serde_json::to_string_pretty(&outcome.eval.summary).expect("plain data");
        crate::io::write_atomic(&companion(EVAL_JSON), eval_json.as_bytes())?;
        super::eval::write_clouds(&companion(CLOUDS_PNG), &config, &outcome.eval)?;
        let cost: Vec<(f64, f64)> = outcome
            .log
            .iter()
            .map(|l| (l.epoch as f64, l.cost))
            .collect();
        crate::plot::plot_series(
            &companion(COST_PNG),
            &format!("{}: training cost", config.name),
            "epoch",
            "cost",
            &[crate::plot::Series {
                label: "weighted divergence",
                color: (31, 119, 180),
                points: &cost,
            }],
            false,
        )
    })?;
    let s = &outcome.eval.summary;
    if let StopReason::Plateau { .. } = outcome.stop {
        eprintln!(
            "note: training stopped {}",
            outcome.stop.describe(config.optim.epochs)
        );
    }
    if !outcome.rollbacks.is_empty() {
        eprintln!(
            "note: the cost spiked; training went back to an earlier network (and halved the \
             learning rate) after epoch{} {:?} (optim.spike_rollback)",
            if outcome.rollbacks.len() == 1 {
                ""
            } else {
                "s"
            },
            outcome.rollbacks
        );
    }
    if outcome.restart_scores.len() > 1 {
        eprintln!(
            "note: kept run {} of {} (optim.restarts), the best on the validation draw: \
             divergences {:?}",
            outcome.restart + 1,
            outcome.restart_scores.len(),
            outcome.restart_scores
        );
    }
    let learned = match learned {
        Some(f) if f >= MIN_LEARNED_FRACTION => f,
        judged => {
            let why = match judged {
                None => format!(
                    "the divergence cannot judge this policy: on {} fresh test states it is \
                 {:.3}, against p_initial's {:.3} and the floor {:.3} (p_initial must score \
                 above 1.5x the floor, all finite): the evaluation kernel \
                 (cost.eval_bandwidth, or the training kernel at the target) or target.std \
                 is degenerate",
                    s.samples, s.final_divergence, s.initial_divergence, s.target_floor_divergence,
                ),
                Some(f) => format!(
                    "training did not reach p_target: on {} fresh test states the divergence is \
                 {:.3}, {:.0} % of the way (log scale) from p_initial's {:.3} to the floor \
                 {:.3}, below the {:.0} % a policy needs to be shipped (mean xy distance \
                 {:.3}). Training ended {}: {}",
                    s.samples,
                    s.final_divergence,
                    f * 100.0,
                    s.initial_divergence,
                    s.target_floor_divergence,
                    MIN_LEARNED_FRACTION * 100.0,
                    s.mean_xy_distance,
                    outcome.stop.describe(config.optim.epochs),
                    unlearned_hint(&config, scenario.is_some()),
                ),
            };
            return Err(Error::Runtime(format!(
                "{why}. {} was not written; the policy is in {} and the log and plots in {} \
                 (`*.rejected.*`, beside any earlier training's)",
                policy_path.display(),
                written_to.display(),
                out_dir.display()
            )));
        }
    };
    crate::outln!(
        "trained {} for {}{} epochs in {:.1} s: final cost {:.4}; on {} fresh test states: divergence {:.3} (target floor {:.3}; {} of the way from p_initial), mean xy distance {:.3}, final mean {:?}; policy -> {}, log and plots -> {}",
        config.name,
        match config.optim.restarts {
            0 | 1 => String::new(),
            runs => format!("{runs} runs of "),
        },
        outcome.log.len(),
        outcome.seconds,
        outcome.log.last().map_or(f64::NAN, |l| l.cost),
        s.samples,
        s.final_divergence,
        s.target_floor_divergence,
        format!("{:.0} %", learned * 100.0),
        s.mean_xy_distance,
        s.final_mean.iter().map(|v| (v * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
        policy_path.display(),
        out_dir.display()
    );
    Ok(())
}

/// What to try after a policy that did not learn, by where its config came
/// from.
fn unlearned_hint(config: &TrainConfig, derived: bool) -> &'static str {
    match (derived, config.obstacles.is_empty()) {
        (true, false) => {
            "the derived recipe trained round the scenario's obstacles from scratch (its \
             avoidance is off), which it does not learn round large ones; leave the avoidance \
             on (the default: the policy trains on the free task and the avoidance steers it \
             round them at run time), or train a config that starts from a free-task policy \
             (policy.init_from, as scenarios/train_husky_obstacles.toml)"
        }
        (true, true) => {
            "try another --seed, or edit the derived config (husky-sim train --scenario ... \
             --print-config) and train that"
        }
        (false, _) => "change the recipe or the seed",
    }
}

/// The training log as CSV: epoch, cost, kl_1..kl_N, seconds.
fn write_log(path: &Path, log: &[EpochLog]) -> Result<()> {
    let n = log.first().map_or(0, |l| l.per_instance.len());
    let mut text = String::from("epoch,cost");
    for i in 1..=n {
        text.push_str(&format!(",div_{i}"));
    }
    text.push_str(",seconds\n");
    for l in log {
        text.push_str(&format!("{},{}", l.epoch, l.cost));
        for v in &l.per_instance {
            text.push_str(&format!(",{v}"));
        }
        text.push_str(&format!(",{:.3}\n", l.seconds));
    }
    crate::io::write_atomic(path, text.as_bytes())
}
