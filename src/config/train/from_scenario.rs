//! `husky-sim train --scenario`: the training task a run scenario implies.
//!
//! The scenario gives the task: where the fleet starts (the domain), where
//! it must end (p_target), how fast a robot may go (the control bounds and,
//! through them, the noise schedule and the horizon) and, where the run's
//! obstacle avoidance is off, what it must not enter (the obstacles, grown
//! by the robot's footprint; with the avoidance on, the default, the policy
//! is trained on the free task and the avoidance steers it round them at
//! run time). Everything else is
//! the recipe of `scenarios/train_husky.toml` (with obstacles, its
//! world-input form: no target-frame inputs, rollback or restarts), the one
//! documented default ([`RECIPE`]), with its effort, turn and path weights priced for the
//! task's drive-time scale (see [`REFERENCE_DOMAIN_HALF_WIDTH_M`]); for
//! `four_husky.toml` the derivation gives that file's schedule back to
//! within a few per cent and its cost exactly.
//!
//! The schedule is the capped geometric one (`forward.std_rate`): the
//! forward cloud's standard deviation grows geometrically from the target's
//! s0 to s_c = [`Recipe::steady_spread_ratio`] · s0, then linearly at c to
//! the domain's spread S (the root of its second moment about the target
//! mean). Its reverse velocity is c·x/s far from the target (a steady
//! drive along a straight line) and (α/2)·x near it, α = 2c/s_c. The
//! horizon is T = [s_c ln(s_c/s0) + S − s_c] / c; c puts the reverse speed
//! of a sample at the domain's farthest corner at
//! [`Recipe::corner_speed_share`] of the speed limit, unless T would then
//! exceed [`HORIZON_SHARE_OF_RUN`] of the scenario's duration (c grows to
//! fit) or be shorter than a drive from that corner plus a half turn. The
//! horizon adds [`Recipe::hold_s`] at the target. A robot slower than the
//! Husky in both its limits takes the recipe in its own time units: step
//! and hold stretched by [`time_stretch`].

use super::*;
use crate::config::scenario::Scenario;
use crate::error::Error;

/// The recipe's fixed settings (those of `scenarios/train_husky.toml`).
pub struct Recipe {
    /// Forward samples M.
    pub samples: usize,
    /// Measurement instances N and their weights (the last ones decide
    /// where the robots end).
    pub instance_weights: [f64; 16],
    /// Kernel bandwidth as a fraction of each forward cloud's spread.
    pub relative_bandwidth: f64,
    /// Weight of the seconds driven backwards.
    pub reverse_weight: f64,
    /// Weight of the control effort.
    pub effort_weight: f64,
    /// Hidden layer widths.
    pub hidden: [usize; 2],
    /// Adam: epochs, learning rate, gradient clip norm.
    pub epochs: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Gradient clip norm.
    pub grad_clip_norm: f64,
    /// Target integration step (s); the step count stays in
    /// [`MIN_STEPS`, `MAX_DERIVED_STEPS`].
    pub dt_s: f64,
    /// Weight of the squared yaw rate (the spin at the yaw limit).
    pub turn_weight: f64,
    /// Weight of the path length.
    pub path_weight: f64,
    /// `cost.drive_floor` (off: at 0.5 it trains larger tasks than
    /// train_husky.toml's, but obstacles.toml's policy ends worse;
    /// docs/train_from_scenario.md).
    pub drive_floor: Option<f64>,
    /// The learning rate at the last epoch (cosine decay).
    pub final_learning_rate: f64,
    /// `cost.angle_weight`: the heading compared beside (x, y), so that the
    /// final headings stay spread (docs/training.md).
    pub angle_weight: f64,
    /// Where the schedule's growth turns linear, as a multiple of the
    /// target's standard deviation.
    pub steady_spread_ratio: f64,
    /// The reverse speed at the domain's farthest corner, as a share of the
    /// speed limit (the rest is room to turn).
    pub corner_speed_share: f64,
    /// Seconds at p_target at the end of the reverse process
    /// (`forward.hold_s`), added to the horizon.
    pub hold_s: f64,
    /// A fresh forward draw every this many epochs (`forward.resample_every`).
    pub resample_every: usize,
    /// Validation of the saved network every this many epochs
    /// (`optim.validate_every`).
    pub validate_every: usize,
    /// With obstacles: the intrusion cost's weight and clearance (m), and
    /// the margin (m) added to the robot's footprint radius when growing them.
    pub obstacle_weight: f64,
    /// See `obstacle_weight`.
    pub obstacle_clearance_m: f64,
    /// See `obstacle_weight`.
    pub obstacle_margin_m: f64,
    /// Where the task allows them: `train_husky.toml`'s target-frame settings.
    pub target_frame: TargetFrameRecipe,
}

/// What the recipe changes where the task allows the target-frame inputs
/// ([`TrainConfig::target_frame_unfit`] is `None`: no obstacles in the
/// derived config): `policy.target_frame`, the reversing weight those
/// inputs need, the rollback on cost spikes and the restarts. Elsewhere
/// the world-input recipe stands.
#[derive(Debug, Clone, Copy)]
pub struct TargetFrameRecipe {
    /// `cost.reverse_weight` (the world-input recipe's is `Recipe::reverse_weight`).
    pub reverse_weight: f64,
    /// `optim.spike_rollback`.
    pub spike_rollback: f64,
    /// `optim.restarts`.
    pub restarts: usize,
}

impl TargetFrameRecipe {
    /// Turns a world-input config into the target-frame one.
    fn apply(&self, config: &mut TrainConfig) {
        config.policy.target_frame = true;
        config.cost.reverse_weight = self.reverse_weight;
        config.optim.spike_rollback = self.spike_rollback;
        config.optim.restarts = self.restarts;
    }
}

/// The default recipe.
pub const RECIPE: Recipe = Recipe {
    samples: 500,
    instance_weights: [
        1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 3.0, 4.0,
    ],
    relative_bandwidth: 0.3,
    reverse_weight: 0.3,
    effort_weight: 0.02,
    hidden: [100, 50],
    epochs: 600,
    learning_rate: 0.003,
    grad_clip_norm: 1.0,
    dt_s: 0.25,
    turn_weight: 0.2,
    path_weight: 0.15,
    drive_floor: None,
    final_learning_rate: 0.0003,
    angle_weight: 1.0,
    steady_spread_ratio: 5.5,
    corner_speed_share: 0.9,
    hold_s: 8.0,
    resample_every: 1,
    validate_every: 25,
    obstacle_weight: 100.0,
    obstacle_clearance_m: 0.6,
    obstacle_margin_m: 0.3,
    target_frame: TargetFrameRecipe {
        reverse_weight: 1.0,
        spike_rollback: 1.0,
        restarts: 3,
    },
};

/// The task whose drive-time scale S / v_max the recipe's effort, turn and
/// path weights were set on: four_husky.toml's derived domain, (−21, 21)²
/// m about its target, at 1 m/s. A derived task's weights are scaled by
/// its own scale against this one; the reversing weight is not.
pub const REFERENCE_DOMAIN_HALF_WIDTH_M: f64 = 21.0;
/// See [`REFERENCE_DOMAIN_HALF_WIDTH_M`].
pub const REFERENCE_SPEED_MPS: f64 = 1.0;

/// The reference robot's yaw-rate limit (rad/s), the Husky's: with
/// [`REFERENCE_SPEED_MPS`], what a step of [`Recipe::dt_s`] was set for.
pub const REFERENCE_YAW_RATE_RPS: f64 = 2.0;

/// How many times slower than the reference robot one is in both limits
/// (at least 1): its integration step and hold are the recipe's times this,
/// so that a step covers at most the reference's 0.25 m and 0.5 rad and a
/// task that is four_husky's in slower time units trains in as many steps
/// (a Husky at half its limits: 176 steps of 0.5 s, not 352 of 0.25 s;
/// docs/train_from_scenario.md). A faster robot keeps the recipe's step.
pub fn time_stretch(max_speed_mps: f64, max_yaw_rate_rps: f64) -> f64 {
    (REFERENCE_SPEED_MPS / max_speed_mps)
        .min(REFERENCE_YAW_RATE_RPS / max_yaw_rate_rps)
        .max(1.0)
}

/// The reference task's drive-time scale S / v_max (s), computed as a
/// derived task's is, so that four_husky's weights are the recipe's to the
/// bit.
fn reference_drive_time_s() -> f64 {
    let h = REFERENCE_DOMAIN_HALF_WIDTH_M;
    domain_second_moment([-h, -h], [h, h], [0.0, 0.0]).sqrt() / REFERENCE_SPEED_MPS
}

/// The larger of the two axes' second moments about `mean` of the uniform
/// box `low`..`high` (m²).
fn domain_second_moment(low: [f64; 2], high: [f64; 2], mean: [f64; 2]) -> f64 {
    (0..2)
        .map(|d| {
            let w = high[d] - low[d];
            w * w / 12.0 + (0.5 * (low[d] + high[d]) - mean[d]).powi(2)
        })
        .fold(0.0, f64::max)
}

/// The smallest ratio of the derived domain's short side to its long one.
/// In a thin domain (q0 of docs/train_from_scenario.md: 55 × 10 m) the
/// reverse rollout's clamp to the walls steers the training samples, and a
/// target-frame policy learnt to lean on them: at run time, with no walls,
/// 8 of 96 robots left the strip and ended 6–20 m out; with the short side
/// grown to half the long one every robot ended within 1.3 m.
pub const MIN_DOMAIN_ASPECT: f64 = 0.5;

/// The narrowest target `train --scenario` takes (m, standard deviation
/// along the ellipse's minor axis): far below the robot's own placement,
/// and in f32 a 1e-10 m target left the derived config invalid.
pub const MIN_TARGET_STD_M: f64 = 0.01;

/// The domain extends this far (m) beyond the start region on every side,
/// so a robot that starts at its edge and swerves stays where the policy
/// was trained.
pub const DOMAIN_MARGIN_M: f64 = 1.0;
/// The horizon takes at most this share of the run's `duration_s`; the rest
/// is for arriving and settling.
pub const HORIZON_SHARE_OF_RUN: f64 = 0.8;
/// Fewest integration steps over the horizon.
pub const MIN_STEPS: usize = 64;
/// Most integration steps over the horizon (the cost of an epoch grows with it).
pub const MAX_DERIVED_STEPS: usize = 1024;

impl TrainConfig {
    /// The training config of `scenario` (validated): see the module docs.
    /// `footprint_radius_m` is the robot's footprint radius about its base
    /// origin (from its URDF), by which the obstacles are grown.
    pub fn from_scenario(scenario: &Scenario, footprint_radius_m: f64) -> Result<Self> {
        let path = &scenario.path;
        let f = &scenario.file;
        let fail = |field: &str, expected: String| Error::invalid(path, field, expected);
        for (field, value) in [
            ("policy.position_scale", f.policy.position_scale),
            ("policy.time_scale", f.policy.time_scale),
        ] {
            if value != 1.0 {
                return Err(fail(
                    field,
                    format!(
                        "1 for `train --scenario`, which trains in metres and seconds, \
                         found {value}"
                    ),
                ));
            }
        }
        let c = f.target.covariance_m2;
        let (v_max, w_max) = (f.robot.max_speed_mps, f.robot.max_yaw_rate_rps);
        let mean = f.target.mean_m;
        let std = [c[0][0].sqrt(), c[1][1].sqrt()];
        // The narrowest axis of the target ellipse.
        let minor_std = crate::geom::symmetric_eigenvalues(c).0.max(0.0).sqrt();
        if minor_std < MIN_TARGET_STD_M {
            return Err(fail(
                "target.covariance_m2",
                format!(
                    "a target at least {MIN_TARGET_STD_M} m wide (standard deviation) along \
                     its narrowest axis for `train --scenario`, found {minor_std:.2e} m: the \
                     recipe's schedule and kernel are set in the target's width"
                ),
            ));
        }
        // The start region, with p_target's ±3σ box, grown by the margin.
        let (lo, hi) = f.fleet.start_box();
        let mut low: [f64; 2] =
            std::array::from_fn(|d| lo[d].min(mean[d] - 3.0 * std[d]) - DOMAIN_MARGIN_M);
        let mut high: [f64; 2] =
            std::array::from_fn(|d| hi[d].max(mean[d] + 3.0 * std[d]) + DOMAIN_MARGIN_M);
        // A thin domain's short side grown about its centre to
        // MIN_DOMAIN_ASPECT of the long one.
        for d in 0..2 {
            let short = MIN_DOMAIN_ASPECT * (high[1 - d] - low[1 - d]) - (high[d] - low[d]);
            if short > 0.0 {
                low[d] -= 0.5 * short;
                high[d] += 0.5 * short;
            }
        }
        let spread = domain_second_moment(low, high, mean);
        let s0_sq = 0.5 * (c[0][0] + c[1][1]);
        let s0 = s0_sq.sqrt();
        // At least e^{1/2} s0, so the forward cloud always spreads.
        let spread_std = spread.sqrt().max(s0 * 0.5f64.exp());
        let corner = (0..2)
            .map(|d| (mean[d] - low[d]).max(high[d] - mean[d]).powi(2))
            .sum::<f64>()
            .sqrt();
        let drive_time = corner / v_max + std::f64::consts::PI / w_max;
        // The horizon's share of the run: the drive plus the hold.
        let room = HORIZON_SHARE_OF_RUN * f.duration_s;
        if drive_time > room - RECIPE.hold_s {
            return Err(fail(
                "duration_s",
                format!(
                    "time for a robot to reach the target from the farthest corner of the \
                     start region: {corner:.1} m at robot.max_speed_mps = {v_max} and a half \
                     turn at robot.max_yaw_rate_rps = {w_max} take {drive_time:.1} s, more \
                     than the policy's horizon can be ({:.0} % of duration_s = {} s, less \
                     {} s at the target)",
                    HORIZON_SHARE_OF_RUN * 100.0,
                    f.duration_s,
                    RECIPE.hold_s
                ),
            ));
        }
        let s_c = (RECIPE.steady_spread_ratio * s0).min(spread_std);
        // c · T for the schedule's shape: the geometric part, then the linear one.
        let length = s_c * (s_c / s0).ln() + spread_std - s_c;
        let steady = RECIPE.corner_speed_share * v_max * spread_std / corner;
        // A robot slower than the reference in both limits takes the
        // recipe in its own time units: the step and the hold grow with it
        // (the hold as far as the run's duration leaves room).
        let slowness = time_stretch(v_max, w_max);
        let hold_s = (RECIPE.hold_s * slowness)
            .min(room - drive_time)
            .max(RECIPE.hold_s);
        let moving_s = (length / steady).min(room - hold_s).max(drive_time);
        let std_rate = length / moving_s;
        let horizon_s = moving_s + hold_s;
        let alpha = 2.0 * std_rate / s_c;
        let steps = ((horizon_s / (RECIPE.dt_s * slowness) / 16.0).round() as usize * 16)
            .clamp(MIN_STEPS, MAX_DERIVED_STEPS);
        let sigma = alpha.sqrt() * s0;
        let inflate = footprint_radius_m + RECIPE.obstacle_margin_m;
        // Where the run's obstacle avoidance is on (the default with
        // obstacles), it steers any policy round them, and the policy is
        // trained on the free task: trained round the grown obstacles from
        // scratch, the recipe never left p_initial (obstacles.toml: eval
        // divergence 7207, 0 % learned, 411 s on burn). With the avoidance
        // off, the policy itself must go round them.
        let train_around = !f.avoidance.active(!f.obstacles.is_empty());
        let mut obstacles: Vec<ObstacleSpec> = f
            .obstacles
            .iter()
            .map(|o| o.grown_footprint(inflate))
            .collect();
        if let Some(k) = obstacles
            .iter()
            .position(|o| o.signed_distance(mean[0], mean[1]) <= 0.0)
        {
            return Err(fail(
                "target.mean_m",
                format!(
                    "a target mean outside every obstacle grown by the robot's footprint \
                     ({inflate:.2} m): it is inside obstacles[{k}]"
                ),
            ));
        }
        // A robot at the target must fit beside every obstacle either way.
        if !train_around {
            obstacles.clear();
        }
        let with_obstacles = !obstacles.is_empty();
        // The drive terms are integrals over time of the normalised
        // controls, while the KL's pull on a sample per unit of normalised
        // control falls as v_max / S: at four_husky's prices a larger or
        // slower task finds standing still cheaper than arriving (the
        // poses and (−28, 28)² studies of docs/train_from_scenario.md).
        let drive_price = reference_drive_time_s() / (spread_std / v_max);
        let pi = std::f64::consts::PI;
        // A scenario's name may hold spaces or dots; a training config's
        // names files, so the others become '_' (`name with.space` trains
        // as `name_with_space`).
        let name: String = scenario
            .name
            .chars()
            .map(|c| {
                if super::validate::name_char(c) {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let mut config = TrainConfig {
            name: name.clone(),
            seed: f.seed,
            system: "unicycle".into(),
            domain: DomainConfig {
                low: vec![low[0], low[1], -pi],
                high: vec![high[0], high[1], pi],
                angle_dims: vec![2],
            },
            target: TargetConfig {
                mean: vec![mean[0], mean[1], 0.0],
                std: vec![std[0], std[1], 1.0],
                uniform_dims: vec![2],
                correlation_xy: c[0][1] / (std[0] * std[1]),
            },
            forward: ForwardConfig {
                samples: RECIPE.samples,
                sigma,
                schedule: NoiseSchedule::Geometric,
                alpha,
                std_rate,
                sigma_min: 0.0,
                hold_s,
                drift_k: 0.0,
                drift_center: None,
                horizon_s,
                dt_s: horizon_s / steps as f64,
                resample_every: RECIPE.resample_every,
                obstacle_margin: 0.0,
            },
            obstacles,
            obstacles_from: None,
            cost: CostConfig {
                kind: CostKind::Kl,
                instances: RECIPE.instance_weights.len(),
                instance_weights: Some(RECIPE.instance_weights.to_vec()),
                bandwidth: RECIPE.relative_bandwidth,
                relative_bandwidth: true,
                dims: None,
                obstacle_weight: if with_obstacles {
                    RECIPE.obstacle_weight
                } else {
                    0.0
                },
                obstacle_clearance: if with_obstacles {
                    RECIPE.obstacle_clearance_m
                } else {
                    0.0
                },
                obstacle_contact: ObstacleContact::Slide,
                log_divergence: true,
                reverse_weight: RECIPE.reverse_weight,
                effort_weight: drive_price * RECIPE.effort_weight,
                turn_weight: drive_price * RECIPE.turn_weight,
                path_weight: drive_price * RECIPE.path_weight,
                drive_ramp_epochs: 0,
                drive_floor: RECIPE.drive_floor,
                eval_bandwidth: None,
                self_weight: 1.0,
                angle_weight: RECIPE.angle_weight,
            },
            policy: PolicyConfig {
                hidden: RECIPE.hidden.to_vec(),
                control_bounds: Some(vec![v_max, w_max]),
                input_scaling: InputScaling::Domain,
                cos_sin_angles: true,
                target_frame: false,
                init_from: None,
            },
            optim: OptimConfig {
                epochs: RECIPE.epochs,
                learning_rate: RECIPE.learning_rate,
                final_learning_rate: Some(RECIPE.final_learning_rate),
                weight_decay: 0.0,
                grad_clip_norm: RECIPE.grad_clip_norm,
                adam_beta1: default_beta1(),
                adam_beta2: default_beta2(),
                engine: Engine::Auto,
                ema_decay: 0.0,
                validate_every: RECIPE.validate_every,
                // The cosine decay ends the run; a plateau stop would cut it
                // short at one of its noisy early peaks.
                plateau_epochs: 0,
                spike_rollback: 0.0,
                restarts: default_restarts(),
            },
            output: OutputConfig {
                policy: Some(scenario.policy_path.clone()),
                dir: Some(PathBuf::from("out").join(format!("train_{name}"))),
            },
        };
        if config.target_frame_unfit().is_none() {
            RECIPE.target_frame.apply(&mut config);
        }
        // The derivation must give a valid config; if not, that is a bug
        // here, reported against the scenario it came from.
        config.validate(path).map_err(|e| {
            Error::Runtime(format!(
                "the training config derived from {} is invalid ({e}); please report this",
                path.display()
            ))
        })?;
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scenario named with characters a training config's name refuses
    /// (its file stem, e.g. `name with.space.toml`) derives a valid config
    /// named with '_' in their place, not an internal error.
    #[test]
    fn a_scenario_name_with_spaces_and_dots_derives_a_valid_name() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut scenario = Scenario::load(&root.join("scenarios/four_husky.toml")).unwrap();
        scenario.name = "name with.space é".into();
        let config = TrainConfig::from_scenario(&scenario, 0.6).unwrap();
        assert_eq!(config.name, "name_with_space__");
        assert_eq!(
            config.output.dir,
            Some(PathBuf::from("out/train_name_with_space__"))
        );
    }
}
