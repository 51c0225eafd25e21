//! `[optim]`: Adam, its learning-rate schedule, the engine of an epoch and
//! the choice of the network that is saved.

use super::*;

/// Adam.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OptimConfig {
    /// Number of epochs E (one full rollout and update each).
    pub epochs: usize,
    /// Learning rate (of the first epoch, with `final_learning_rate`).
    pub learning_rate: f64,
    /// If set, the learning rate decays from `learning_rate` to this value
    /// along a half cosine over the epochs: large steps early, fine ones at
    /// the end of a fixed epoch budget.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_learning_rate: Option<f64>,
    /// L2 weight decay (0 = none).
    #[serde(default)]
    pub weight_decay: f64,
    /// Clip the gradient norm to this value (0 = no clipping).
    #[serde(default)]
    pub grad_clip_norm: f64,
    /// Adam's decay of the gradient average β1 (burn's and PyTorch's default 0.9).
    #[serde(default = "default_beta1", skip_serializing_if = "is_default_beta1")]
    pub adam_beta1: f64,
    /// Adam's decay of the squared-gradient average β2 (default 0.999). With a
    /// budget of a few hundred steps whose first gradients are orders of
    /// magnitude larger than the last, 0.999 remembers those first gradients
    /// for the whole run and shrinks every later step; a shorter memory
    /// (e.g. 0.95) keeps the step near the learning rate.
    #[serde(default = "default_beta2", skip_serializing_if = "is_default_beta2")]
    pub adam_beta2: f64,
    /// How an epoch's cost and gradient are computed: `fused` (a hand-written
    /// rollout and reverse pass, several times faster), `burn` (burn's
    /// autodiff) or `auto` (default: fused where it supports the config,
    /// i.e. without obstacles and with the KL cost, else burn). Both give the
    /// same cost and gradient up to f32 rounding; Adam is burn's either way.
    #[serde(default, skip_serializing_if = "Engine::is_auto")]
    pub engine: Engine,
    /// If > 0, the saved policy is an exponential moving average of the
    /// weights after each Adam step, `w̄ ← d w̄ + (1 − d) w` from w̄ = 0 and
    /// divided by 1 − d^E at the end (Polyak averaging with Adam's bias
    /// correction), instead of the network of the lowest epoch cost. With a
    /// fresh forward draw each epoch the lowest cost mostly picks the luckiest
    /// draw; the average smooths the last ~1/(1 − d) epochs' noise instead.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub ema_decay: f64,
    /// If > 0, every this many epochs (and after the last) the network that
    /// would be saved (the current one, or the average with `ema_decay`) is
    /// rolled out from a fixed validation draw of test states
    /// ([`VALIDATION_SAMPLES`], apart from the final eval's), and the policy
    /// saved is the one with the lowest final divergence there. The training
    /// cost of one epoch is a noisy, in-sample figure: with fresh forward
    /// draws its lowest value picks a lucky draw, and BPTT through a long
    /// horizon can leave a good basin late in training; the validation
    /// divergence is what `eval` reports.
    #[serde(default, skip_serializing_if = "is_zero_usize")]
    pub validate_every: usize,
    /// Stop early when the lowest cost so far has not fallen by more than
    /// [`PLATEAU_IMPROVEMENT`] (relative) for this many epochs (default 100;
    /// 0 trains every epoch). A stuck recipe then ends in minutes instead of
    /// running out its budget, and `train` judges the policy it has (see
    /// `EvalSummary::learned_fraction`).
    #[serde(
        default = "default_plateau_epochs",
        skip_serializing_if = "is_default_plateau_epochs"
    )]
    pub plateau_epochs: usize,
    /// If > 0, when the epoch cost (averaged over about five epochs) rises
    /// by more than this fraction above its lowest value, training goes on
    /// from the network of that lowest value with a fresh Adam state and
    /// half the learning rate (`control::rollback`). Back-propagation
    /// through a long rollout can step into a region where the last
    /// instances' divergences explode, and with `cost.log_divergence` their
    /// gradient is too weak to lead back out.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub spike_rollback: f64,
    /// Train this many times (default 1), each run from its own initial
    /// network and forward draws (derived from `seed`; the first run is the
    /// run without restarts), and keep the run whose network does best on
    /// the validation draw (`validate_every` must be > 0). Which basin BPTT
    /// settles in depends on the initial network: at the same recipe one
    /// seed in four ends at twice the divergence of the others.
    #[serde(
        default = "default_restarts",
        skip_serializing_if = "is_default_restarts"
    )]
    pub restarts: usize,
}

/// The most runs `optim.restarts` may ask for.
pub const MAX_RESTARTS: usize = 16;

pub(super) fn default_restarts() -> usize {
    1
}

fn is_default_restarts(n: &usize) -> bool {
    *n == default_restarts()
}

/// Test states of the validation draw of [`OptimConfig::validate_every`].
pub const VALIDATION_SAMPLES: usize = 1000;

pub(super) fn is_zero_usize(n: &usize) -> bool {
    *n == 0
}

/// The relative fall of the lowest cost that counts as progress for
/// [`OptimConfig::plateau_epochs`].
pub const PLATEAU_IMPROVEMENT: f64 = 0.01;

pub(super) fn default_plateau_epochs() -> usize {
    100
}

fn is_default_plateau_epochs(n: &usize) -> bool {
    *n == default_plateau_epochs()
}

pub(super) fn default_beta1() -> f64 {
    0.9
}

pub(super) fn default_beta2() -> f64 {
    0.999
}

fn is_default_beta1(b: &f64) -> bool {
    *b == default_beta1()
}

fn is_default_beta2(b: &f64) -> bool {
    *b == default_beta2()
}

/// See [`OptimConfig::engine`].
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Engine {
    /// Fused where supported, else burn.
    #[default]
    Auto,
    /// burn autodiff.
    Burn,
    /// The fused epoch (`control::fused`); an error where unsupported.
    Fused,
}

impl Engine {
    /// Whether this is the default.
    pub fn is_auto(&self) -> bool {
        *self == Engine::Auto
    }

    /// The name used in configs and policy files.
    pub fn name(self) -> &'static str {
        match self {
            Engine::Auto => "auto",
            Engine::Burn => "burn",
            Engine::Fused => "fused",
        }
    }
}

impl OptimConfig {
    /// The learning rate at `epoch` (1-based): constant, or the cosine decay
    /// to `final_learning_rate`.
    pub fn learning_rate_at(&self, epoch: usize) -> f64 {
        match self.final_learning_rate {
            None => self.learning_rate,
            Some(end) => {
                let span = self.epochs.saturating_sub(1).max(1) as f64;
                let x = (epoch.saturating_sub(1) as f64 / span).min(1.0);
                end + (self.learning_rate - end) * 0.5 * (1.0 + (std::f64::consts::PI * x).cos())
            }
        }
    }
}
