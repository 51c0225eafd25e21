//! `[cost]`: the divergence, its instances and kernel, and the running
//! costs on the controls.

use super::*;

/// Which divergence the cost uses.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(rename_all = "snake_case")]
pub enum CostKind {
    /// The kernel (blob) KL estimate of the paper's section 5.1.
    #[default]
    Kl,
    /// Squared differences of mean and standard deviation per coordinate.
    Moments,
}

/// The cost: divergence at N measurement instances t_i = i T / N.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CostConfig {
    /// Divergence.
    #[serde(default)]
    pub kind: CostKind,
    /// Number of measurement instances N.
    pub instances: usize,
    /// Weight of each instance (default all 1); the cost is Σ w_i D_i / Σ w_i.
    #[serde(default)]
    pub instance_weights: Option<Vec<f64>>,
    /// Gaussian kernel bandwidth δ (state units), or, with
    /// `relative_bandwidth`, δ as a fraction of the forward cloud's spread.
    #[serde(default = "default_bandwidth")]
    pub bandwidth: f64,
    /// Scale δ at each instance by the mean standard deviation (over the cost
    /// coordinates) of the forward samples it is compared with. One δ cannot
    /// suit both a 40 m wide cloud and a 0.45 m target; this keeps the kernel
    /// at a fixed fraction of the cloud's size.
    #[serde(default)]
    pub relative_bandwidth: bool,
    /// Coordinates the divergence compares (default: all but `target.uniform_dims`).
    #[serde(default)]
    pub dims: Option<Vec<usize>>,
    /// Weight of the intrusion term: Σ_k dt × mean depth (state units × s) by
    /// which the policy tries to move samples into obstacles. A blocked step
    /// has no gradient, so without it the policy is never taught to steer
    /// round an obstacle, only stopped at it. 0 (default) leaves it out.
    #[serde(default)]
    pub obstacle_weight: f64,
    /// The intrusion term counts depth into the obstacles grown by this
    /// clearance (state units), so the policy learns to keep that far away
    /// from them, not only out of them. 0 (default): the obstacles as given.
    #[serde(default)]
    pub obstacle_clearance: f64,
    /// What a reverse step into an obstacle does: `slide` along its boundary
    /// (the default; the rest of the cost still has a gradient), `stop`
    /// (the planar position stays where the step started, as a robot's would
    /// against a wall, while a heading still turns) or `pass` (the
    /// step is taken: only the intrusion cost keeps samples out, a soft
    /// constraint that trains the policy's field inside the obstacles too).
    #[serde(default)]
    pub obstacle_contact: ObstacleContact,
    /// Compare ln(1 + D_i) instead of D_i at each instance. Far from the
    /// target the late instances' divergences are thousands of times the
    /// early ones' and their gradient drowns everything else; the logarithm
    /// weighs every instance by how far it is from its own floor, and near
    /// convergence (D_i small) it is D_i again. Default false.
    #[serde(default, skip_serializing_if = "is_false")]
    pub log_divergence: bool,
    /// Weight of the reversing term (unicycle only): Σ_k dt × the mean over
    /// samples of min(v, 0)² (v in control units). The KL does not care in
    /// which direction a unicycle drives, so without it the field flips the
    /// commanded speed whenever the heading points away from where the cloud
    /// goes; with it the policy pays for each second driven backwards and
    /// learns to turn first. 0 (default) leaves it out.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub reverse_weight: f64,
    /// Weight of the control-effort term: Σ_k dt × the mean over samples of
    /// Σ_j (u_j / u_max_j)² (u_max the control bounds, 1 without them), the
    /// kinetic energy a Schrödinger bridge minimises beside the density
    /// constraint: a calm field over one that sits at its limits. 0 (default)
    /// leaves it out.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub effort_weight: f64,
    /// Weight of a term on the turn alone: Σ_k dt × the mean over samples of
    /// (u_1 / u_max_1)², the unicycle's yaw rate. A field that spins at its
    /// limit and flips the speed with the heading meets the KL as well as one
    /// that turns once and drives; this term makes the spin cost seconds ×
    /// weight and a turn on the spot at most a few tenths of it. 0 (default)
    /// leaves it out.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub turn_weight: f64,
    /// Weight of the path length: Σ_k dt × the mean over samples of
    /// |u_0 / u_max_0| (smoothed within 0.05 of 0), the distance driven over
    /// the speed limit. The KL of a rotationally symmetric task is the same
    /// for a field that spirals in as for one that drives straight at the
    /// target; this term prices the detour, and unlike the effort it does
    /// not depend on how fast the path is driven. 0 (default) leaves it out.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub path_weight: f64,
    /// The running cost on the controls (the four weights above) grows
    /// linearly from 0 to its weights over the first this many epochs.
    /// Far from the target the log-KL gains little from a small move while
    /// the path and effort terms charge for it, so from scratch, on a large
    /// domain, standing still can be the nearest optimum: the ramp lets the
    /// KL move the cloud first. 0 (default): the full weights from epoch 1.
    #[serde(default, skip_serializing_if = "is_zero_usize")]
    pub drive_ramp_epochs: usize,
    /// Price the effort, turn and path terms against the KL: each epoch
    /// their weights are multiplied by max(floor, 1 / (1 + D_T)), D_T the
    /// previous epoch's divergence at the last instance (the floor at epoch
    /// 1). Far from the target those terms then cost little beside the
    /// log-KL, and near convergence they are at full weight; the reversing
    /// term always is (without it the policy learns to drive backwards).
    /// Unset (default): fixed weights.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive_floor: Option<f64>,
    /// Compare the angle coordinates that the divergence leaves out (the
    /// heading where the target leaves it free) too, as (c δ cos θ, c δ sin θ)
    /// beside the cost coordinates, c this weight: a pair of samples then
    /// also weighs exp(−c² (1 − cos Δθ)) in the kernel, and the reverse
    /// cloud's headings are matched to the forward cloud's (uniform). Without
    /// it the heading is a free latent of the policy: every Husky policy
    /// drives its robots to one final heading (docs/training.md). Training
    /// only: `eval` and the validation compare the cost coordinates. 0
    /// (default) leaves the angles out.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub angle_weight: f64,
    /// Weight of each sample's own kernel term K(0) = 1 in the kernel KL's
    /// self sum, in training only (in (0, 1]; default 1, the paper's
    /// estimate; `eval` and the validation always use 1). At a few hundred
    /// samples a sample in the target's tail has almost no neighbour within
    /// δ, so its own term props up its density estimate and the estimate
    /// is lowest for a cloud with its tail cut (docs/training.md); a weight
    /// below 1 moves it towards the leave-one-out estimate.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub self_weight: f64,
    /// Bandwidth δ (state units) of the kernel KL that `eval` reports
    /// (default: the training kernel at the target). Fixing it keeps reported
    /// figures comparable when the training kernel changes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eval_bandwidth: Option<f64>,
}

/// See [`CostConfig::obstacle_contact`].
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleContact {
    /// Slide along the boundary.
    #[default]
    Slide,
    /// Keep the (x, y) of where the step started; the other coordinates move.
    Stop,
    /// Go on into the obstacle (and pay the intrusion cost for every step
    /// spent inside).
    Pass,
}

fn default_bandwidth() -> f64 {
    0.1
}

fn one() -> f64 {
    1.0
}

fn is_one(x: &f64) -> bool {
    *x == 1.0
}
