//! Training config (`husky-sim train <config.toml>`): the system, the domain,
//! the target, the forward (noising) process, the obstacles, the cost, the
//! network and the optimiser. Every field is documented with its unit; the
//! whole file is stored in the policy's metadata so a policy can be reproduced.

mod cost;
mod from_scenario;
mod notebook;
mod optim;
mod validate;

pub use cost::{CostConfig, CostKind, ObstacleContact};
pub use from_scenario::{Recipe, DOMAIN_MARGIN_M, HORIZON_SHARE_OF_RUN, MIN_DOMAIN_ASPECT, RECIPE};
use optim::{
    default_beta1, default_beta2, default_plateau_epochs, default_restarts, is_zero_usize,
};
pub use optim::{Engine, OptimConfig, MAX_RESTARTS, PLATEAU_IMPROVEMENT, VALIDATION_SAMPLES};

use super::scenario::{validate_obstacle, ScenarioFile};
use super::Validator;
use crate::error::Result;
use crate::geom::obstacles::ObstacleSpec;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The whole training config.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// A short name, used for output file names.
    pub name: String,
    /// Seed of every random draw (forward samples, network init, test states).
    #[serde(default)]
    pub seed: u64,
    /// The control-affine system: `unicycle`, `five_d` or `brockett`.
    pub system: String,
    /// The box domain Ω.
    pub domain: DomainConfig,
    /// p_target, a Gaussian (correlated in x, y at most).
    pub target: TargetConfig,
    /// The forward (noising) process.
    pub forward: ForwardConfig,
    /// Obstacles in the x–y plane (coordinates 0 and 1), never entered by samples.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    /// More obstacles: the footprints of a scenario's `[[obstacles]]`, grown
    /// by a margin. [`TrainConfig::load`] appends them to `obstacles` (and
    /// clears this field), so a policy's stored config lists them exactly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obstacles_from: Option<ObstaclesFrom>,
    /// The training cost.
    pub cost: CostConfig,
    /// The network and its output bounds.
    pub policy: PolicyConfig,
    /// The optimiser.
    pub optim: OptimConfig,
    /// Where outputs go.
    #[serde(default)]
    pub output: OutputConfig,
}

/// A box Ω = Π [low_i, high_i] in state units.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DomainConfig {
    /// Lower corner (state units).
    pub low: Vec<f64>,
    /// Upper corner (state units).
    pub high: Vec<f64>,
    /// Coordinates that are angles: they wrap to (-π, π] instead of reflecting
    /// at the box (their low/high must then be -π and π).
    #[serde(default)]
    pub angle_dims: Vec<usize>,
}

/// `[obstacles_from]`: train around the obstacles of the scenario the policy
/// will drive, so the two lists cannot drift apart.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstaclesFrom {
    /// Scenario file, relative to this config's directory.
    pub scenario: PathBuf,
    /// Grow every footprint by this distance (m): the policy treats a robot
    /// as a point, so use at least the robot's half diagonal plus a margin.
    pub inflate_m: f64,
}

/// p_target = N(mean, diag(std²)).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TargetConfig {
    /// Mean (state units).
    pub mean: Vec<f64>,
    /// Standard deviation per coordinate (state units).
    pub std: Vec<f64>,
    /// Coordinates on which p_target is uniform over the domain instead (e.g.
    /// the heading when any final heading will do). They are not noised, the
    /// cost ignores them by default, and p_initial is uniform on them too.
    #[serde(default)]
    pub uniform_dims: Vec<usize>,
    /// Correlation of coordinates 0 and 1 (x and y) in p_target, in (−1, 1)
    /// (default 0): with `std` the full covariance of a planar target,
    /// `[[s0², ρ s0 s1], [ρ s0 s1, s1²]]`.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub correlation_xy: f64,
}

/// How the noise scale evolves with forward time.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(rename_all = "snake_case")]
pub enum NoiseSchedule {
    /// σ(t) = σ: the paper's notebooks.
    #[default]
    Constant,
    /// σ(t) = σ · e^{α t / 2}: the variance grows geometrically (variance
    /// exploding), so the reverse velocity stays proportional to the distance
    /// to the target and fits actuator limits (see DESIGN.md §2).
    Geometric,
}

/// Euler–Maruyama forward process `X += V(X) dt + σ(t) √dt ξ` in Ω.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ForwardConfig {
    /// Number of samples M.
    pub samples: usize,
    /// Noise scale σ (state units / √s); with `geometric`, σ at t = 0.
    pub sigma: f64,
    /// Noise schedule.
    #[serde(default)]
    pub schedule: NoiseSchedule,
    /// Growth rate α (1/s) of the geometric schedule.
    #[serde(default)]
    pub alpha: f64,
    /// With `geometric`: the most the forward cloud's standard deviation
    /// s(t) = s0 e^{αt/2} (s0 = σ/√α) may grow per second (state units/s; 0,
    /// the default: no limit). Past s_c = 2 c / α it grows linearly,
    /// s = s_c + c (t − t_c), with σ(t)² = 2 c s(t). The reverse velocity is
    /// then (α/2)·x near the target and c·x/s far from it: far samples drive
    /// at a steady speed instead of the speed limit, and the exponential
    /// approach, which is slow, covers only the last part of the horizon.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub std_rate: f64,
    /// A floor under σ(t) (state units / √s). With the geometric schedule the
    /// noise near the target is tiny, so the reverse velocity there is too
    /// slow to correct a residual error; a floor gives the last seconds of
    /// the reverse process the authority of a constant-σ process.
    #[serde(default)]
    pub sigma_min: f64,
    /// The forward process stands still for this long (s) before its noise
    /// starts (0, the default): the reverse process then ends with
    /// `hold_s` seconds at p_target, and the policy learns to stay there,
    /// not only to arrive. A run that lasts longer than the horizon uses
    /// the policy at its last time; without a hold that field was never
    /// asked to keep the cloud in place, and robots drift out of the target.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub hold_s: f64,
    /// Drift V(x) = -k (x - c); 0 gives V = 0 (uniform p_initial). With a
    /// drift, p_initial is its stationary Gaussian N(c, σ²/(2k)).
    #[serde(default)]
    pub drift_k: f64,
    /// The drift's centre c (state units; default: the target mean). The
    /// paper's unicycle experiment steers N(0, I) to N(4, 0.2 I): an
    /// Ornstein–Uhlenbeck process towards 0 from p_target.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drift_center: Option<Vec<f64>>,
    /// Horizon T (s).
    pub horizon_s: f64,
    /// Integration step dt (s), shared by the forward and reverse processes.
    pub dt_s: f64,
    /// Draw fresh p_target samples and a fresh forward process every this
    /// many epochs (0, the default: once, as Algorithm 1 is written). Fresh
    /// clouds keep the policy from fitting one set of M paths, so it
    /// generalises better to new test states.
    #[serde(default)]
    pub resample_every: usize,
    /// The forward process (and p_target's samples) keep this far from the
    /// obstacles (state units; default 0). Set it to `cost.obstacle_clearance`
    /// so the densities the policy tracks agree with the intrusion cost:
    /// without it the KL asks for samples right at an obstacle's boundary
    /// while the clearance term pushes them away, and the policy learns to
    /// lean on the obstacles instead of steering clear of them.
    #[serde(default)]
    pub obstacle_margin: f64,
}

/// The MLP `NN(x̂, t̂)` and its output bounds.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PolicyConfig {
    /// Hidden layer widths, e.g. `[100, 50]`.
    pub hidden: Vec<usize>,
    /// Actuator bounds |u_i| < u_max_i (control units), through a scaled tanh.
    #[serde(default)]
    pub control_bounds: Option<Vec<f64>>,
    /// How inputs reach the network: `domain` maps the box to [-1, 1]^d and
    /// time to [0, 1]; `none` feeds raw state units and seconds (the paper's
    /// notebooks).
    #[serde(default)]
    pub input_scaling: InputScaling,
    /// Feed each of `domain.angle_dims` to the network as (cos θ, sin θ)
    /// instead of its wrapped value, which jumps at ±π: the network then sees
    /// a heading the way the dynamics do (a unicycle's velocity is linear in
    /// cos θ and sin θ). Default false.
    #[serde(default, skip_serializing_if = "is_false")]
    pub cos_sin_angles: bool,
    /// Feed the network only the target mean in the robot's own frame,
    /// (p, q) = R(−θ)(μ − (x, y)) over the domain's scale, the box radius
    /// max(|x̂|, |ŷ|) and the time, for a planar pose (x, y, θ). The policy
    /// is then the same under quarter turns about the domain's centre (a
    /// start turned with its heading drives the turned path), so with the
    /// target there the final cloud cannot be off-centre or lopsided: with
    /// world inputs that was one training's outcome among others (final
    /// means up to 0.14 m out, clouds heavier on one side;
    /// docs/training.md). A target that is not round in (x, y) adds its
    /// major axis as seen from the robot (two inputs; see
    /// `control::features`), and the turn that leaves the policy the same
    /// is then the half turn. Needs no obstacles (the network cannot see
    /// them). Default false.
    #[serde(default, skip_serializing_if = "is_false")]
    pub target_frame: bool,
    /// Start from the weights of this policy file (relative to the config's
    /// directory; resolved on load) instead of a random initialisation, e.g.
    /// to teach an obstacle-free policy to go round obstacles. Its layer
    /// widths must match `hidden`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<PathBuf>,
}

/// See [`PolicyConfig::input_scaling`].
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(rename_all = "snake_case")]
pub enum InputScaling {
    /// Box to [-1, 1]^d, time to [0, 1].
    #[default]
    Domain,
    /// Raw state units and seconds.
    None,
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// Output paths (relative to the current directory).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// The policy file (default `out/<name>/policy.json`).
    #[serde(default)]
    pub policy: Option<PathBuf>,
    /// Directory of the training log and plots (default `out/<name>`).
    #[serde(default)]
    pub dir: Option<PathBuf>,
}

impl TrainConfig {
    /// Validate a config built in code (`path` names it in messages).
    pub fn checked(self, path: &Path) -> Result<Self> {
        self.validate(path)?;
        Ok(self)
    }

    /// Read and validate a training config.
    pub fn load(path: &Path) -> Result<Self> {
        let mut config: TrainConfig = super::load_toml(path)?;
        config.resolve_obstacles_from(path)?;
        if let Some(init) = &config.policy.init_from {
            let dir = path.parent().unwrap_or_else(|| Path::new("."));
            let resolved = dir.join(init);
            if !resolved.is_file() {
                return Err(crate::Error::invalid(
                    path,
                    "policy.init_from",
                    format!(
                        "a policy file to start from (relative to the config), {} is not a file",
                        resolved.display()
                    ),
                ));
            }
            config.policy.init_from = Some(resolved);
        }
        config.validate(path)?;
        Ok(config)
    }

    /// Append the grown footprints of `obstacles_from`'s scenario to
    /// `obstacles` and clear `obstacles_from`.
    fn resolve_obstacles_from(&mut self, path: &Path) -> Result<()> {
        let Some(from) = self.obstacles_from.take() else {
            return Ok(());
        };
        let v = Validator::new(path);
        v.non_negative("obstacles_from.inflate_m", from.inflate_m)?;
        let scenario_path = path
            .parent()
            .unwrap_or_else(|| Path::new("."))
            .join(&from.scenario);
        if !scenario_path.is_file() {
            return Err(v.fail(
                "obstacles_from.scenario",
                format!(
                    "an existing scenario file, `{}` {}",
                    scenario_path.display(),
                    super::why_not_a_file(&scenario_path)
                ),
            ));
        }
        let scenario: ScenarioFile = super::load_toml(&scenario_path)?;
        if scenario.obstacles.is_empty() {
            return Err(v.fail(
                "obstacles_from.scenario",
                format!(
                    "a scenario with [[obstacles]], `{}` has none",
                    scenario_path.display()
                ),
            ));
        }
        let sv = Validator::new(&scenario_path);
        for (i, o) in scenario.obstacles.iter().enumerate() {
            validate_obstacle(&sv, &format!("obstacles[{i}]"), o)?;
            self.obstacles.push(o.grown_footprint(from.inflate_m));
        }
        Ok(())
    }

    /// Parse and validate config text; `path` is only used in messages.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self> {
        let config: TrainConfig = super::from_table(super::parse_toml(text, path)?, path)?;
        config.validate(path)?;
        Ok(config)
    }

    /// State dimension implied by the domain.
    pub fn state_dim(&self) -> usize {
        self.domain.low.len()
    }

    /// Adam's learning rate at `epoch` (1-based).
    pub fn learning_rate_at(&self, epoch: usize) -> f64 {
        self.optim.learning_rate_at(epoch)
    }

    /// The forward drift's centre: `forward.drift_center`, else the target mean.
    pub fn drift_center(&self) -> &[f64] {
        self.forward
            .drift_center
            .as_deref()
            .unwrap_or(&self.target.mean)
    }

    /// The coordinates the cost compares.
    pub fn cost_dims(&self) -> Vec<usize> {
        self.cost.dims.clone().unwrap_or_else(|| self.noise_dims())
    }

    /// The angle coordinates the divergence compares as (cos θ, sin θ)
    /// beside [`Self::cost_dims`] (`cost.angle_weight`): the domain's angles
    /// outside the cost coordinates, none without the weight.
    pub fn compared_angles(&self) -> Vec<usize> {
        if self.cost.angle_weight <= 0.0 {
            return Vec::new();
        }
        let dims = self.cost_dims();
        self.domain
            .angle_dims
            .iter()
            .copied()
            .filter(|a| !dims.contains(a))
            .collect()
    }

    /// The coordinates the forward process noises: all but the uniform ones.
    pub fn noise_dims(&self) -> Vec<usize> {
        (0..self.state_dim())
            .filter(|i| !self.target.uniform_dims.contains(i))
            .collect()
    }

    /// Number of integration steps K = T / dt.
    pub fn steps(&self) -> usize {
        (self.forward.horizon_s / self.forward.dt_s).round() as usize
    }

    /// Reverse-process step index of measurement instance i (1-based i ≤ N).
    pub fn instance_steps(&self) -> Vec<usize> {
        let k = self.steps();
        let n = self.cost.instances;
        (1..=n).map(|i| (i * k + n / 2) / n).collect()
    }

    /// Normalised instance weights (sum 1).
    pub fn instance_weights(&self) -> Vec<f64> {
        let w = self
            .cost
            .instance_weights
            .clone()
            .unwrap_or_else(|| vec![1.0; self.cost.instances]);
        let s: f64 = w.iter().sum();
        w.iter().map(|v| v / s).collect()
    }

    /// The policy output path.
    pub fn policy_path(&self) -> PathBuf {
        self.output
            .policy
            .clone()
            .unwrap_or_else(|| self.output_dir().join("policy.json"))
    }

    /// The log/plot directory.
    pub fn output_dir(&self) -> PathBuf {
        self.output
            .dir
            .clone()
            .unwrap_or_else(|| PathBuf::from("out").join(&self.name))
    }
}

/// Most samples per epoch (M × M kernel sums; beyond this an epoch takes hours).
pub const MAX_SAMPLES: usize = 100_000;
/// Most integration steps over the horizon.
pub const MAX_STEPS: usize = 100_000;
/// Widest hidden layer.
pub const MAX_HIDDEN_WIDTH: usize = 4096;
/// Most hidden layers.
pub const MAX_HIDDEN_LAYERS: usize = 16;
/// Most epochs of one training (`optim.epochs`, `--epochs`): the shipped
/// recipes use hundreds; a million is weeks of the fastest epoch, and a
/// larger count is a typo, not a budget.
pub const MAX_EPOCHS: usize = 1_000_000;

/// Refuse an `--epochs` override outside `1..=`[`MAX_EPOCHS`], naming the
/// flag (the config's own `optim.epochs` is checked by validation against
/// the same bound).
pub fn check_epochs_flag(epochs: Option<usize>) -> Result<()> {
    match epochs {
        Some(e) if !(1..=MAX_EPOCHS).contains(&e) => Err(crate::Error::arg(
            "--epochs",
            e,
            format!("an integer in 1..={MAX_EPOCHS} (it replaces optim.epochs)"),
        )),
        _ => Ok(()),
    }
}

/// The control-affine systems a config may name: (name, state dimension,
/// control dimension). The dynamics are `control::system`'s; a test checks
/// that the two agree.
pub const SYSTEMS: [(&str, usize, usize); 3] =
    [("unicycle", 3, 2), ("five_d", 5, 2), ("brockett", 3, 2)];

/// The state and control dimensions of the system `name`.
pub fn system_dims(name: &str) -> Option<(usize, usize)> {
    SYSTEMS
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|&(_, d, m)| (d, m))
}
