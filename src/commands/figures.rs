//! `husky-sim figures`: the paper's figures 1, 3 and 4 redrawn from the
//! shipped configs and policies, as PNGs and one JSON of the numbers
//! (docs/figures.md sets them beside the paper's).
//!
//! - Figure 1: the initial and final densities of the unicycle among
//!   obstacles (`assets/policies/notebook_obstacle.json`, 2000 test states).
//! - Figure 3: the 5-D bilinear system (`scenarios/train_five_d.toml`): the
//!   final KL on test states against training epochs for several numbers of
//!   measurement instances N at M = 2000 (a) and M = 300 (b), and the
//!   training cost at N = 40 for several M (c).
//! - Figure 4: the unicycle from N(0, I) to N(4, 0.2 I)
//!   (`scenarios/train_unicycle_gaussians.toml`): the final KL against
//!   epochs for several N (a) and several M (b).
//!
//! Every variant is its base config with `forward.samples`, `cost.instances`
//! (uniform instance weights) and, with `--epochs`, `optim.epochs` changed.

use crate::cli::{FigureId, FiguresArgs};
use crate::config::train::TrainConfig;
use crate::control::eval::{evaluate, final_divergence, TestDraw};
use crate::control::policy::Policy;
use crate::control::train::{train, TrainObserver};
use crate::error::{Error, Result};
use crate::plot::{plot_series, Series};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Test states of every evaluation (the paper's 2000).
const TEST_STATES: usize = 2000;
/// Seed of the test states (eval's default).
const TEST_SEED: u64 = 12345;
/// Evaluations per training curve (plus the first and last epoch).
const CURVE_POINTS: usize = 15;

/// Line colours, one per variant of a panel.
const COLORS: [(u8, u8, u8); 4] = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40)];

/// What one training of a study (the base config with M and N set) gave,
/// as written to `figures.json`.
#[derive(Debug, Serialize)]
struct VariantResult {
    samples: usize,
    instances: usize,
    epochs: usize,
    seconds: f64,
    /// (epoch, final KL on the test states) along training.
    test_kl: Vec<(usize, f64)>,
    /// The estimator's floor at the test states' size.
    test_kl_floor: f64,
    /// (epoch, training cost).
    cost: Vec<(usize, f64)>,
}

/// Evaluates the network on fixed test states every `every` epochs.
struct Curve<'a> {
    config: &'a TrainConfig,
    every: usize,
    epochs: usize,
    points: Vec<(usize, f64)>,
    draw: TestDraw,
}

impl TrainObserver for Curve<'_> {
    fn wants_policy(&self, epoch: usize) -> bool {
        epoch == 1 || epoch == self.epochs || epoch.is_multiple_of(self.every)
    }

    fn on_policy(&mut self, epoch: usize, policy: &Policy) -> Result<()> {
        let kl = final_divergence(policy, self.config, &self.draw)?;
        self.points.push((epoch, kl));
        Ok(())
    }
}

/// Execute `husky-sim figures`.
pub fn execute(args: &FiguresArgs) -> Result<()> {
    crate::config::train::check_epochs_flag(args.epochs)?;
    let which: Vec<FigureId> = if args.figures.is_empty() {
        vec![FigureId::One, FigureId::Three, FigureId::Four]
    } else {
        args.figures.clone()
    };
    // Read every input before the first (long) training.
    let fig1 = which
        .contains(&FigureId::One)
        .then(|| load_policy(&args.policy))
        .transpose()
        .map_err(|e| unreadable_flag(e, "--policy", &args.policy, "a readable policy file"))?;
    let load = |name: &str| {
        TrainConfig::load(&args.configs.join(name)).map_err(|e| {
            let holding = format!("a directory holding {name} (the checkout's scenarios/)");
            unreadable_flag(e, "--configs", &args.configs, &holding)
        })
    };
    let fig3 = which
        .contains(&FigureId::Three)
        .then(|| load("train_five_d.toml"))
        .transpose()?;
    let fig4 = which
        .contains(&FigureId::Four)
        .then(|| load("train_unicycle_gaussians.toml"))
        .transpose()?;
    crate::io::check_output_dir(&args.out, crate::io::Origin::Flag("--out"))?;
    std::fs::create_dir_all(&args.out).map_err(|e| Error::io(&args.out, e))?;
    crate::interrupt::install();

    let mut summary = serde_json::Map::new();
    if let Some((policy, config)) = &fig1 {
        let report = evaluate(policy, config, TEST_STATES, TEST_SEED)?;
        let path = args.out.join("fig1_clouds.png");
        super::eval::write_clouds(&path, config, &report)?;
        crate::outln!("figure 1 -> {}", path.display());
        summary.insert(
            "figure_1".into(),
            serde_json::to_value(&report.summary).expect("plain data"),
        );
    }
    if let Some(base) = &fig3 {
        let variants = [
            (2000, 2),
            (2000, 10),
            (2000, 40),
            (300, 2),
            (300, 10),
            (300, 40),
            (1000, 40),
        ];
        let results = run_study(base, &variants, args.epochs)?;
        let panel = |m: usize| pick(&results, |v| v.samples == m);
        plot_kl(
            &args.out.join("fig3a_five_d_kl_m2000.png"),
            "5-D system, M = 2000: final KL on 2000 test states",
            &panel(2000),
            by_instances,
        )?;
        plot_kl(
            &args.out.join("fig3b_five_d_kl_m300.png"),
            "5-D system, M = 300: final KL on 2000 test states",
            &panel(300),
            by_instances,
        )?;
        let at_40 = pick(&results, |v| v.instances == 40);
        plot_cost(
            &args.out.join("fig3c_five_d_cost_n40.png"),
            "5-D system, N = 40: training cost",
            &at_40,
        )?;
        crate::outln!("figure 3 -> {}/fig3[abc]_*.png", args.out.display());
        summary.insert("figure_3".into(), to_json(&results));
    }
    if let Some(base) = &fig4 {
        let m = base.forward.samples;
        let variants = [(m, 2), (m, 10), (m, 40), (100, 10), (300, 10)];
        let results = run_study(base, &variants, args.epochs)?;
        let by_n = pick(&results, |v| v.samples == m);
        let by_m = pick(&results, |v| v.instances == 10);
        plot_kl(
            &args.out.join("fig4a_unicycle_kl_by_n.png"),
            &format!("unicycle N(0, I) to N(4, 0.2 I), M = {m}: final KL"),
            &by_n,
            by_instances,
        )?;
        plot_kl(
            &args.out.join("fig4b_unicycle_kl_by_m.png"),
            "unicycle N(0, I) to N(4, 0.2 I), N = 10: final KL",
            &by_m,
            by_samples,
        )?;
        crate::outln!("figure 4 -> {}/fig4[ab]_*.png", args.out.display());
        summary.insert("figure_4".into(), to_json(&results));
    }
    // The figures not redrawn this time keep their numbers from before.
    let path = args.out.join("figures.json");
    let earlier = std::fs::read_to_string(&path)
        .ok()
        .and_then(|text| {
            serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(&text).ok()
        })
        .unwrap_or_default();
    for (figure, numbers) in earlier {
        summary.entry(figure).or_insert(numbers);
    }
    let json = serde_json::to_string_pretty(&summary).expect("plain data");
    crate::io::write_atomic(&path, json.as_bytes())?;
    crate::outln!("numbers -> {}", path.display());
    Ok(())
}

/// A file the flag named that cannot be read becomes an error about the
/// flag (the OS's bare "No such file" did not say which flag to fix); a
/// file that reads but is bad keeps its own message.
fn unreadable_flag(e: Error, flag: &str, value: &Path, expected: &str) -> Error {
    match e {
        Error::Io { path, source } => Error::arg(
            flag,
            value.display(),
            format!("{expected} (`{}`: {source})", path.display()),
        ),
        other => other,
    }
}

fn load_policy(path: &Path) -> Result<(Policy, TrainConfig)> {
    let policy = Policy::load(path)?;
    let config = super::eval::config_of(&policy, path)?;
    Ok((policy, config))
}

/// Train every variant of `base`, in order, with a line per training.
fn run_study(
    base: &TrainConfig,
    variants: &[(usize, usize)],
    epochs: Option<usize>,
) -> Result<Vec<VariantResult>> {
    let mut results = Vec::with_capacity(variants.len());
    for &(samples, instances) in variants {
        let mut config = base.clone();
        config.forward.samples = samples;
        config.cost.instances = instances;
        config.cost.instance_weights = None;
        if let Some(e) = epochs {
            config.optim.epochs = e;
        }
        let path = PathBuf::from(format!("{} (M = {samples}, N = {instances})", base.name));
        config.validate(&path)?;
        let epochs = config.optim.epochs;
        let mut curve = Curve {
            config: &config,
            every: (epochs / CURVE_POINTS).max(1),
            epochs,
            points: Vec::new(),
            draw: TestDraw::new(&config, TEST_STATES, TEST_SEED),
        };
        let started = Instant::now();
        let outcome = train(&config, &mut curve)?;
        let seconds = started.elapsed().as_secs_f64();
        let last = curve.points.last().map_or(f64::NAN, |p| p.1);
        let floor = curve.draw.floor(&config);
        crate::outln!(
            "{}: M = {samples}, N = {instances}: {} epochs in {seconds:.1} s, final KL {last:.3} (floor {:.3})",
            base.name,
            outcome.log.len(),
            floor
        );
        results.push(VariantResult {
            samples,
            instances,
            epochs: outcome.log.len(),
            seconds,
            test_kl: curve.points,
            test_kl_floor: floor,
            cost: outcome.log.iter().map(|l| (l.epoch, l.cost)).collect(),
        });
    }
    Ok(results)
}

fn pick(results: &[VariantResult], keep: impl Fn(&VariantResult) -> bool) -> Vec<&VariantResult> {
    results.iter().filter(|r| keep(r)).collect()
}

fn to_json(results: &[VariantResult]) -> serde_json::Value {
    serde_json::to_value(results).expect("plain data")
}

/// One coloured line per labelled point list.
fn coloured(lines: &[(String, Vec<(f64, f64)>)]) -> Vec<Series<'_>> {
    lines
        .iter()
        .zip(COLORS.iter().cycle())
        .map(|((label, points), &color)| Series {
            label,
            color,
            points,
        })
        .collect()
}

/// The final KL against epochs, one line per variant, and the floor.
fn plot_kl(
    path: &Path,
    title: &str,
    runs: &[&VariantResult],
    label: impl Fn(&VariantResult) -> String,
) -> Result<()> {
    let lines: Vec<(String, Vec<(f64, f64)>)> = runs
        .iter()
        .map(|r| {
            let points = r.test_kl.iter().map(|&(e, kl)| (e as f64, kl)).collect();
            (label(r), points)
        })
        .collect();
    let floor = runs.first().map_or(f64::NAN, |r| r.test_kl_floor);
    let last_epoch = runs.iter().map(|r| r.epochs).max().unwrap_or(1) as f64;
    let floor_line = [(1.0, floor), (last_epoch, floor)];
    let mut series = coloured(&lines);
    series.push(Series {
        label: "estimator's floor",
        color: (120, 120, 120),
        points: &floor_line,
    });
    plot_series(
        path,
        title,
        "training epoch",
        "final KL (test states)",
        &series,
        true,
    )
}

fn by_instances(r: &VariantResult) -> String {
    format!("N = {}", r.instances)
}

fn by_samples(r: &VariantResult) -> String {
    format!("M = {}", r.samples)
}

/// The training cost against epochs, one line per variant.
fn plot_cost(path: &Path, title: &str, runs: &[&VariantResult]) -> Result<()> {
    let lines: Vec<(String, Vec<(f64, f64)>)> = runs
        .iter()
        .map(|r| {
            let points = r.cost.iter().map(|&(e, c)| (e as f64, c)).collect();
            (by_samples(r), points)
        })
        .collect();
    plot_series(
        path,
        title,
        "training epoch",
        "cost",
        &coloured(&lines),
        true,
    )
}
