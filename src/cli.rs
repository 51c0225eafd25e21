//! The command line (clap derive). Each subcommand's arguments live here; the
//! work is done in [`crate::commands`].

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// husky-sim: train a diffusion-based feedback policy and drive URDF Huskies
/// with it in a physics engine, recording every run for the rerun viewer.
#[derive(Debug, Parser)]
#[command(name = "husky-sim", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Train a policy by the paper's Algorithm 1 (forward diffusion, reverse
    /// rollout, kernel KL, back-propagation through time).
    Train(TrainArgs),
    /// Evaluate a policy on fresh test states from p_initial.
    Eval(EvalArgs),
    /// Run a scenario: Huskies in rapier3d driven by a policy.
    Run(RunArgs),
    /// Run a scenario over seeds and parameter variants; tables and a plot.
    Sweep(SweepArgs),
    /// Benchmarks: a training epoch, physics throughput, a whole run.
    Bench(BenchArgs),
    /// Redraw the paper's figures 1, 3 and 4 (trains the variants of 3 and 4).
    Figures(FiguresArgs),
}

/// `husky-sim figures`.
#[derive(Debug, Args)]
pub struct FiguresArgs {
    /// Which figures (default: all).
    #[arg(value_enum)]
    pub figures: Vec<FigureId>,
    /// Output directory of the PNGs and `figures.json`.
    #[arg(long, default_value = "docs/figures")]
    pub out: PathBuf,
    /// Directory of the training configs (`train_five_d.toml`,
    /// `train_unicycle_gaussians.toml`).
    #[arg(long, default_value = "scenarios")]
    pub configs: PathBuf,
    /// The policy of figure 1 (the unicycle among obstacles).
    #[arg(long, default_value = "assets/policies/notebook_obstacle.json")]
    pub policy: PathBuf,
    /// Override every training's epochs (e.g. a quick look).
    #[arg(long)]
    pub epochs: Option<usize>,
}

/// The paper's figures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FigureId {
    /// Figure 1: initial and final densities, unicycle among obstacles.
    #[value(name = "1")]
    One,
    /// Figure 3: the 5-D system, final KL against epochs for N and M.
    #[value(name = "3")]
    Three,
    /// Figure 4: the unicycle from N(0, I) to N(4, 0.2 I), for N and M.
    #[value(name = "4")]
    Four,
}

/// `husky-sim train`.
#[derive(Debug, Args)]
// Negative numbers are read as values, so clap names the flag they were given to.
#[command(allow_negative_numbers = true)]
pub struct TrainArgs {
    /// Training config (TOML), e.g. scenarios/train_notebook.toml.
    #[arg(required_unless_present = "scenario", conflicts_with = "scenario")]
    pub config: Option<PathBuf>,
    /// Derive the training config from a run scenario instead (its start
    /// region, target, speed limits and obstacles; the rest from the default
    /// recipe) and train the policy its `[policy] file` names.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Print the training config (derived, or read and resolved) as TOML
    /// and exit without training; the output is valid input for `train`.
    #[arg(long)]
    pub print_config: bool,
    /// Where the policy file goes (default: the config's `output.policy`,
    /// with --scenario the scenario's `policy.file`).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Directory for the training log and plots (default: the config's
    /// `output.dir`, with --scenario `out/train_<name>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the number of epochs.
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Override the seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Record sample clouds and costs to this .rrd file.
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Record the sample clouds every K epochs (with --rrd).
    #[arg(long, default_value_t = 10, requires = "rrd")]
    pub rrd_every: usize,
}

/// `husky-sim eval`.
#[derive(Debug, Args)]
// Negative numbers are read as values, so clap names the flag they were given to.
#[command(allow_negative_numbers = true)]
pub struct EvalArgs {
    /// Policy file written by `husky-sim train`.
    pub policy: PathBuf,
    /// Number of fresh test states.
    #[arg(long, default_value_t = 2000)]
    pub samples: usize,
    /// Seed for the test states.
    #[arg(long, default_value_t = 12345)]
    pub seed: u64,
    /// Independent draws of test states (seeds seed, seed + 1, …): the
    /// report gives the first draw's figures and the spread over all, so a
    /// figure is read with its own noise.
    #[arg(long, default_value_t = 4)]
    pub draws: usize,
    /// Directory for the report and plots.
    #[arg(long, default_value = "out/eval")]
    pub out: PathBuf,
}

/// `husky-sim run`.
#[derive(Debug, Args)]
// Negative numbers are read as values, so clap names the flag they were given to.
#[command(allow_negative_numbers = true)]
pub struct RunArgs {
    /// Scenario file (TOML), e.g. scenarios/four_husky.toml.
    pub scenario: PathBuf,
    /// Output directory (default: the scenario's `output.dir`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Write the recording here instead of `<out>/<scenario>.rrd`.
    #[arg(long, conflicts_with_all = ["no_record", "spawn", "connect"])]
    pub rrd: Option<PathBuf>,
    /// Open a rerun viewer and stream to it live.
    #[arg(long, conflicts_with_all = ["no_record", "connect"])]
    pub spawn: bool,
    /// Stream to a running viewer (default URL: rerun's local default).
    #[arg(long, num_args = 0..=1, default_missing_value = "", conflicts_with = "no_record")]
    pub connect: Option<String>,
    /// Do not record.
    #[arg(long)]
    pub no_record: bool,
    /// Print only the summary line.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `husky-sim sweep`.
#[derive(Debug, Args)]
// Negative numbers are read as values, so clap names the flag they were given to.
#[command(allow_negative_numbers = true)]
pub struct SweepArgs {
    /// Scenario file (TOML). Not used with --merge.
    #[arg(required_unless_present = "merge")]
    pub scenario: Option<PathBuf>,
    /// Number of seeds per variant.
    #[arg(long, default_value_t = 16)]
    pub seeds: u64,
    /// First seed (seeds are first_seed, first_seed + 1, …).
    #[arg(long, default_value_t = 0)]
    pub first_seed: u64,
    /// A scenario field and the values to try, e.g.
    /// `--set robot.wheel_friction=0.5,0.8,1.0`. Repeat for a grid.
    #[arg(long = "set", value_name = "FIELD=V1,V2,…")]
    pub set: Vec<String>,
    /// Worker threads (default: the machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only shard i of n (0-based), e.g. `--shard 3/16`.
    #[arg(long, value_name = "I/N", allow_hyphen_values = true)]
    pub shard: Option<String>,
    /// Join the run lists (runs*.json) of the shards of one sweep.
    #[arg(long, num_args = 1.., value_name = "RUNS_JSON", conflicts_with_all = ["scenario", "set", "shard", "seeds", "first_seed", "jobs"])]
    pub merge: Vec<PathBuf>,
    /// Output directory (default: out/sweep_NAME, NAME the scenario's name).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `husky-sim bench`.
#[derive(Debug, Args)]
// Negative numbers are read as values, so clap names the flag they were given to.
#[command(allow_negative_numbers = true)]
pub struct BenchArgs {
    /// What to measure.
    #[arg(value_enum)]
    pub what: BenchTarget,
    /// Repetitions (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub reps: usize,
}

/// Benchmark targets.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum BenchTarget {
    /// One training epoch, unicycle, M = 500 and 2000, 100 steps, N = 10.
    Train,
    /// Physics steps per second for 4, 64 and 256 Huskies, with and without the policy.
    Physics,
    /// The whole `run` of scenarios/four_husky.toml, with and without recording.
    Run,
}
