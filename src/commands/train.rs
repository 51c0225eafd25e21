//! `husky-sim train <config>`: Algorithm 1, then the policy file, the training
//! log (CSV), the plots and the final evaluation.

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
use std::path::Path;

/// A progress bar on a terminal (silence otherwise) and the optional rerun
/// recording of costs and sample clouds.
struct Progress {
    bar: Option<ProgressBar>,
    recorder: Option<TrainRecorder>,
    clouds_every: usize,
    epochs: usize,
}

impl TrainObserver for Progress {
    fn on_epoch(&mut self, log: &EpochLog) -> Result<()> {
        if let Some(bar) = &self.bar {
            bar.set_message(format!("cost {:.4}", log.cost));
            bar.inc(1);
        }
        if let Some(r) = &mut self.recorder {
            r.log_epoch(log.epoch, log.cost, &log.per_instance)?;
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
            Some(r) => r.log_clouds(epoch, index, t_s, forward, reverse, dim),
            None => Ok(()),
        }
    }
}

/// Execute `husky-sim train`.
pub fn execute(args: &TrainArgs) -> Result<()> {
    let (mut config, source) = match (&args.config, &args.scenario) {
        (Some(path), _) => (TrainConfig::load(path)?, path.clone()),
        (None, Some(path)) => {
            let scenario = Scenario::load(path)?;
            let radius = crate::sim::setup::footprint_radius(&scenario)?;
            (TrainConfig::from_scenario(&scenario, radius)?, path.clone())
        }
        (None, None) => unreachable!("clap requires a config or --scenario"),
    };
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
        println!(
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
    let origin = |given: bool, flag: &'static str, field: &'static str| {
        if given {
            Origin::Flag(flag)
        } else {
            Origin::Field(&source, field)
        }
    };
    crate::io::check_output_file(
        &policy_path,
        origin(
            args.policy.is_some(),
            "--policy",
            if args.scenario.is_some() {
                "policy.file"
            } else {
                "output.policy"
            },
        ),
    )?;
    crate::io::check_output_dir(
        &out_dir,
        if args.out.is_some() || args.scenario.is_some() {
            Origin::Flag("--out")
        } else {
            Origin::Field(&source, "output.dir")
        },
    )?;
    if let Some(rrd) = &args.rrd {
        crate::io::check_output_file(rrd, Origin::Flag("--rrd"))?;
    }
    if args.rrd_every == 0 {
        return Err(Error::arg(
            "--rrd-every",
            0,
            "at least 1 (epochs between cloud recordings)",
        ));
    }
    crate::interrupt::install();
    let bar = std::io::stderr().is_terminal().then(|| {
        let bar = ProgressBar::new(config.optim.epochs as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "training {bar:40} {pos}/{len} epochs {msg} [{elapsed}<{eta}]",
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
        recorder,
        clouds_every: args.rrd_every,
        epochs: config.optim.epochs,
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
    // A policy that did not learn is kept for inspection, not shipped.
    let learned = outcome.eval.summary.learned_fraction();
    let rejected = learned.is_some_and(|f| f < MIN_LEARNED_FRACTION);
    let written_to = if rejected {
        out_dir.join("rejected_policy.json")
    } else {
        policy_path.clone()
    };
    crate::io::write_atomic(&written_to, json.as_bytes())?;
    write_log(&out_dir.join("training_log.csv"), &outcome.log)?;
    let eval_json = serde_json::to_string_pretty(&outcome.eval.summary).expect("plain data");
    crate::io::write_atomic(&out_dir.join("eval.json"), eval_json.as_bytes())?;
    super::eval::write_figures(&out_dir, &config, &outcome.eval)?;
    let cost: Vec<(f64, f64)> = outcome
        .log
        .iter()
        .map(|l| (l.epoch as f64, l.cost))
        .collect();
    crate::plot::plot_series(
        &out_dir.join("cost.png"),
        &format!("{}: training cost", config.name),
        "epoch",
        "cost",
        &[crate::plot::Series {
            label: "weighted divergence",
            color: (31, 119, 180),
            points: &cost,
        }],
        false,
    )?;
    let s = &outcome.eval.summary;
    if let StopReason::Plateau { .. } = outcome.stop {
        eprintln!(
            "note: training stopped {}",
            outcome.stop.describe(config.optim.epochs)
        );
    }
    if rejected {
        return Err(Error::Runtime(format!(
            "training did not reach p_target: on {} fresh test states the divergence is {:.3}, \
             {:.0} % of the way (log scale) from p_initial's {:.3} to the floor {:.3}, below \
             the {:.0} % a policy needs to be shipped (mean xy distance {:.3}). Training ended \
             {}: change the recipe or the seed. {} was not written; the \
             policy is in {} and the log and plots in {}",
            s.samples,
            s.final_divergence,
            learned.unwrap_or(0.0) * 100.0,
            s.initial_divergence,
            s.target_floor_divergence,
            MIN_LEARNED_FRACTION * 100.0,
            s.mean_xy_distance,
            outcome.stop.describe(config.optim.epochs),
            policy_path.display(),
            written_to.display(),
            out_dir.display()
        )));
    }
    println!(
        "trained {} for {} epochs in {:.1} s: final cost {:.4}; on {} fresh test states: divergence {:.3} (target floor {:.3}; {} of the way from p_initial), mean xy distance {:.3}, final mean {:?}; policy -> {}, log and plots -> {}",
        config.name,
        outcome.log.len(),
        outcome.log.last().map_or(0.0, |l| l.seconds),
        outcome.log.last().map_or(f64::NAN, |l| l.cost),
        s.samples,
        s.final_divergence,
        s.target_floor_divergence,
        learned.map_or("n/a".to_string(), |f| format!("{:.0} %", f * 100.0)),
        s.mean_xy_distance,
        s.final_mean.iter().map(|v| (v * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
        policy_path.display(),
        out_dir.display()
    );
    Ok(())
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
