//! Range and consistency checks of a training config: every failure names
//! its field. What an engine supports is the engine's to say
//! (`control::train::check_engine`).

use super::*;
use crate::control::policy::{MAX_ABS_STATE, MIN_SCALE};

impl TrainConfig {
    /// Range and consistency checks; each failure names its field.
    pub fn validate(&self, path: &Path) -> Result<()> {
        let v = Validator::new(path);
        let (d, control_dim) = system_dims(&self.system).ok_or_else(|| {
            v.fail(
                "system",
                format!(
                    "one of {:?}, found {:?}",
                    SYSTEMS.map(|(name, _, _)| name),
                    self.system
                ),
            )
        })?;
        if self.name.is_empty() || !self.name.chars().all(name_char) {
            return Err(v.fail("name", "a non-empty name of letters, digits, '_' or '-'"));
        }
        v.len("domain.low", self.domain.low.len(), d)?;
        v.len("domain.high", self.domain.high.len(), d)?;
        // The policy file holds the domain only within MAX_ABS_STATE (and
        // the uniform draws in it need a finite span): refused here, not
        // after every epoch has trained.
        for (name, values) in [("low", &self.domain.low), ("high", &self.domain.high)] {
            for (i, x) in values.iter().enumerate() {
                v.bounded(
                    &format!("domain.{name}[{i}]"),
                    *x,
                    MAX_ABS_STATE,
                    "the largest domain a policy file holds",
                )?;
            }
        }
        for i in 0..d {
            if self.domain.high[i] - self.domain.low[i] < 2.0 * MIN_SCALE {
                return Err(v.fail(
                    &format!("domain.high[{i}]"),
                    format!(
                        "a value above domain.low[{i}] = {} by at least {:e} (the \
                         smallest span a policy's input scaling holds)",
                        self.domain.low[i],
                        2.0 * MIN_SCALE
                    ),
                ));
            }
        }
        for &i in &self.domain.angle_dims {
            if i >= d {
                return Err(v.fail("domain.angle_dims", format!("indices < {d}, found {i}")));
            }
            let pi = std::f64::consts::PI;
            if (self.domain.low[i] + pi).abs() > 1e-3 || (self.domain.high[i] - pi).abs() > 1e-3 {
                return Err(v.fail(
                    &format!("domain.low[{i}]/domain.high[{i}]"),
                    "-3.14159.. and 3.14159.. for an angle dim",
                ));
            }
        }
        v.len("target.mean", self.target.mean.len(), d)?;
        v.len("target.std", self.target.std.len(), d)?;
        v.all_finite("target.mean", &self.target.mean)?;
        for (i, s) in self.target.std.iter().enumerate() {
            policy_scale(&v, &format!("target.std[{i}]"), *s)?;
        }
        let rho = self.target.correlation_xy;
        if rho != 0.0 {
            if !(rho.is_finite() && rho.abs() < 1.0) {
                return Err(v.fail(
                    "target.correlation_xy",
                    format!("a correlation in (-1, 1), found {rho}"),
                ));
            }
            if d < 2 || self.target.uniform_dims.iter().any(|&i| i < 2) {
                return Err(v.fail(
                    "target.correlation_xy",
                    "coordinates 0 and 1 both Gaussian (not in target.uniform_dims)",
                ));
            }
        }
        for i in 0..d {
            let m = self.target.mean[i];
            if !self.domain.angle_dims.contains(&i)
                && (m <= self.domain.low[i] || m >= self.domain.high[i])
            {
                return Err(v.fail(&format!("target.mean[{i}]"), "a point inside the domain"));
            }
        }
        let f = &self.forward;
        v.in_range("forward.samples", f.samples, 2, MAX_SAMPLES)?;
        v.non_negative("forward.sigma", f.sigma)?;
        v.non_negative("forward.alpha", f.alpha)?;
        v.non_negative("forward.std_rate", f.std_rate)?;
        v.non_negative("forward.hold_s", f.hold_s)?;
        if f.hold_s >= f.horizon_s {
            return Err(v.fail(
                "forward.hold_s",
                format!("less than forward.horizon_s = {} s", f.horizon_s),
            ));
        }
        v.non_negative("forward.sigma_min", f.sigma_min)?;
        v.non_negative("forward.drift_k", f.drift_k)?;
        if let Some(c) = &f.drift_center {
            v.len("forward.drift_center", c.len(), d)?;
            v.all_finite("forward.drift_center", c)?;
            if f.drift_k == 0.0 {
                return Err(v.fail(
                    "forward.drift_center",
                    "no drift_center without a forward.drift_k > 0 (it is the drift's centre)",
                ));
            }
        }
        v.non_negative("forward.obstacle_margin", f.obstacle_margin)?;
        v.positive("forward.horizon_s", f.horizon_s)?;
        v.positive("forward.dt_s", f.dt_s)?;
        if f.dt_s > f.horizon_s {
            return Err(v.fail("forward.dt_s", "a step no longer than forward.horizon_s"));
        }
        let steps = f.horizon_s / f.dt_s;
        if steps > MAX_STEPS as f64 {
            return Err(v.fail(
                "forward.dt_s",
                format!("at most {MAX_STEPS} steps over forward.horizon_s, found {steps:.0}"),
            ));
        }
        if (steps - steps.round()).abs() > 1e-6 * steps.max(1.0) {
            return Err(v.fail(
                "forward.horizon_s",
                format!(
                    "a whole number of forward.dt_s steps, found {steps:.4} steps of {} s",
                    f.dt_s
                ),
            ));
        }
        if f.sigma == 0.0 && f.drift_k == 0.0 {
            return Err(v.fail(
                "forward.sigma",
                "a noise scale > 0 (or a drift_k > 0): without either there is no forward process",
            ));
        }
        if f.schedule == NoiseSchedule::Geometric && f.alpha <= 0.0 {
            return Err(v.fail("forward.alpha", "a rate > 0 with schedule = \"geometric\""));
        }
        if f.std_rate > 0.0 && f.schedule != NoiseSchedule::Geometric {
            return Err(v.fail(
                "forward.std_rate",
                "0 unless schedule = \"geometric\" (it caps that schedule's growth)",
            ));
        }
        if self.target.uniform_dims.iter().any(|&i| i >= d) || self.target.uniform_dims.len() >= d {
            return Err(v.fail(
                "target.uniform_dims",
                format!("indices < {d}, leaving at least one Gaussian coordinate"),
            ));
        }
        check_dims(&v, "cost.dims", self.cost.dims.as_deref(), d)?;
        for (i, o) in self.obstacles.iter().enumerate() {
            validate_obstacle_spec(o, &v, &format!("obstacles[{i}]"))?;
            if o.contains(self.target.mean[0], self.target.mean[1]) {
                return Err(v.fail(
                    &format!("obstacles[{i}]"),
                    "an obstacle that does not cover the target mean",
                ));
            }
            let margin = self.forward.obstacle_margin;
            if margin > 0.0
                && o.grown(margin)
                    .contains(self.target.mean[0], self.target.mean[1])
            {
                return Err(v.fail(
                    "forward.obstacle_margin",
                    format!("a margin that keeps the target mean outside obstacles[{i}] grown by it, found {margin}"),
                ));
            }
        }
        if !self.obstacles.is_empty() && d < 2 {
            return Err(v.fail("obstacles", "a system with at least 2 state coordinates"));
        }
        let c = &self.cost;
        v.at_least("cost.instances", c.instances, 1)?;
        if c.instances > self.steps() {
            return Err(v.fail(
                "cost.instances",
                format!("at most T/dt = {} instances", self.steps()),
            ));
        }
        v.positive_at_most("cost.bandwidth", c.bandwidth, MAX_BANDWIDTH, BANDWIDTH_WHY)?;
        v.non_negative("cost.obstacle_weight", c.obstacle_weight)?;
        v.non_negative("cost.obstacle_clearance", c.obstacle_clearance)?;
        v.non_negative("cost.effort_weight", c.effort_weight)?;
        v.non_negative("cost.turn_weight", c.turn_weight)?;
        v.non_negative("cost.path_weight", c.path_weight)?;
        if let Some(floor) = c.drive_floor {
            if !(0.0..=1.0).contains(&floor) {
                return Err(v.fail(
                    "cost.drive_floor",
                    format!("a number in [0, 1], found {floor}"),
                ));
            }
        }
        v.non_negative("cost.reverse_weight", c.reverse_weight)?;
        if c.reverse_weight > 0.0 && self.system != "unicycle" {
            return Err(v.fail(
                "cost.reverse_weight",
                format!(
                    "0 for the system {:?}: only the unicycle has a forward speed to keep positive",
                    self.system
                ),
            ));
        }
        if let Some(h) = c.eval_bandwidth {
            // Unbounded: too wide a kernel leaves eval unable to judge, which
            // `train` reports (it cannot make the training diverge).
            v.positive("cost.eval_bandwidth", h)?;
        }
        v.non_negative("cost.angle_weight", c.angle_weight)?;
        v.positive_at_most(
            "cost.self_weight",
            c.self_weight,
            1.0,
            "each sample's own weight in the kernel KL's self sum",
        )?;
        if c.angle_weight > 0.0 {
            if c.kind != CostKind::Kl {
                return Err(v.fail("cost.angle_weight", "0 unless cost.kind = \"kl\""));
            }
            if self.compared_angles().is_empty() {
                return Err(v.fail(
                    "cost.angle_weight",
                    "0 unless domain.angle_dims has an angle outside the cost coordinates",
                ));
            }
        }
        if let Some(w) = &c.instance_weights {
            v.len("cost.instance_weights", w.len(), c.instances)?;
            for (i, x) in w.iter().enumerate() {
                v.non_negative(&format!("cost.instance_weights[{i}]"), *x)?;
            }
            if w.iter().sum::<f64>() <= 0.0 {
                return Err(v.fail("cost.instance_weights", "at least one weight > 0"));
            }
        }
        if self.policy.hidden.is_empty()
            || self
                .policy
                .hidden
                .iter()
                .any(|&w| w == 0 || w > MAX_HIDDEN_WIDTH)
            || self.policy.hidden.len() > MAX_HIDDEN_LAYERS
        {
            return Err(v.fail(
                "policy.hidden",
                format!(
                    "1 to {MAX_HIDDEN_LAYERS} widths in 1..={MAX_HIDDEN_WIDTH}, found {:?}",
                    self.policy.hidden
                ),
            ));
        }
        if let Some(b) = &self.policy.control_bounds {
            v.len("policy.control_bounds", b.len(), control_dim)?;
            for (i, x) in b.iter().enumerate() {
                policy_scale(&v, &format!("policy.control_bounds[{i}]"), *x)?;
            }
        }
        if self.policy.target_frame {
            if let Some(why) = self.target_frame_unfit() {
                return Err(v.fail(
                    "policy.target_frame",
                    format!("false unless the task has {why}"),
                ));
            }
        }
        v.in_range("optim.epochs", self.optim.epochs, 1, MAX_EPOCHS)?;
        let (lr, why) = (MAX_LEARNING_RATE, LEARNING_RATE_WHY);
        v.positive_at_most("optim.learning_rate", self.optim.learning_rate, lr, why)?;
        if let Some(end) = self.optim.final_learning_rate {
            v.positive_at_most("optim.final_learning_rate", end, lr, why)?;
        }
        v.non_negative("optim.weight_decay", self.optim.weight_decay)?;
        v.non_negative("optim.grad_clip_norm", self.optim.grad_clip_norm)?;
        v.non_negative("optim.spike_rollback", self.optim.spike_rollback)?;
        v.in_range("optim.restarts", self.optim.restarts, 1, MAX_RESTARTS)?;
        if self.optim.restarts > 1 && self.optim.validate_every == 0 {
            return Err(v.fail(
                "optim.restarts",
                "1 unless optim.validate_every > 0: the runs are compared on the validation draw",
            ));
        }
        for (field, value) in [
            ("optim.ema_decay", self.optim.ema_decay),
            ("optim.adam_beta1", self.optim.adam_beta1),
            ("optim.adam_beta2", self.optim.adam_beta2),
        ] {
            if !(value.is_finite() && (0.0..1.0).contains(&value)) {
                return Err(v.fail(field, format!("a number in [0, 1), found {value}")));
            }
        }
        Ok(())
    }

    /// Why this task cannot take the target-frame inputs
    /// (`policy.target_frame`), or `None` where it can: the one statement of
    /// the rule, which `validate` enforces and `--scenario` consults.
    pub fn target_frame_unfit(&self) -> Option<&'static str> {
        if self.state_dim() != 3 || self.domain.angle_dims != [2] {
            Some("a planar pose (x, y, θ): 3 state coordinates, domain.angle_dims = [2]")
        } else if self.policy.input_scaling != InputScaling::Domain {
            Some("policy.input_scaling = \"domain\" (the inputs are scaled by the domain)")
        } else if !self.obstacles.is_empty() || self.obstacles_from.is_some() {
            Some("no [[obstacles]]: the network sees only the target, not the obstacles")
        } else {
            None
        }
    }
}

/// Widest kernel (state units, or × the cloud's spread when relative):
/// far beyond it every sample looks alike to the divergence, and 1e300
/// trained to a NaN cost instead of being refused.
const MAX_BANDWIDTH: f64 = 1e3;
const BANDWIDTH_WHY: &str = "wider kernels see every sample alike";
/// Largest Adam learning rate: Adam moves each weight by about this much
/// per epoch (the shipped recipes use 0.003–0.015; 1e300 diverged to NaN).
const MAX_LEARNING_RATE: f64 = 10.0;
const LEARNING_RATE_WHY: &str = "Adam moves each weight by about this much per epoch";

/// Whether `c` may appear in a training config's `name` (which names output
/// files): an ASCII letter or digit, `_` or `-`.
pub fn name_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_' || c == '-'
}

/// A positive scale the policy file holds: within [`MIN_SCALE`, `MAX_ABS_STATE`]
/// (the network runs in f32), refused here rather than after training.
fn policy_scale(v: &Validator<'_>, field: &str, x: f64) -> Result<()> {
    v.positive(field, x)?;
    if (MIN_SCALE..=MAX_ABS_STATE).contains(&x) {
        Ok(())
    } else {
        Err(v.fail(
            field,
            format!("a number in [{MIN_SCALE:e}, {MAX_ABS_STATE:e}] (what a policy file holds), found {x}"),
        ))
    }
}

fn check_dims(v: &Validator<'_>, field: &str, dims: Option<&[usize]>, d: usize) -> Result<()> {
    if let Some(dims) = dims {
        let repeated = (1..dims.len()).any(|k| dims[..k].contains(&dims[k]));
        if dims.is_empty() || dims.iter().any(|&i| i >= d) || repeated {
            return Err(v.fail(
                field,
                format!("a non-empty list of different indices < {d}"),
            ));
        }
    }
    Ok(())
}

/// Range checks of one training-config obstacle, naming `field`.
fn validate_obstacle_spec(spec: &ObstacleSpec, v: &Validator<'_>, field: &str) -> Result<()> {
    match spec {
        ObstacleSpec::Ball { center, radius } => {
            v.all_finite(&format!("{field}.center"), center)?;
            v.positive(&format!("{field}.radius"), *radius)?;
        }
        ObstacleSpec::Cuboid {
            center,
            half_extents,
            yaw,
        } => {
            v.all_finite(&format!("{field}.center"), center)?;
            v.positive(&format!("{field}.half_extents[0]"), half_extents[0])?;
            v.positive(&format!("{field}.half_extents[1]"), half_extents[1])?;
            v.finite(&format!("{field}.yaw"), *yaw)?;
        }
        ObstacleSpec::ConvexPolygon { points } => {
            for (i, p) in points.iter().enumerate() {
                v.all_finite(&format!("{field}.points[{i}]"), p)?;
            }
            if spec.shape().is_none() || crate::geom::convex_hull(points.clone()).len() < 3 {
                return Err(v.fail(
                    &format!("{field}.points"),
                    "at least 3 points that span an area (not all on one line)",
                ));
            }
            // The contact code and the intrusion cost must see one shape.
            if !crate::geom::is_strictly_convex(points) {
                return Err(v.fail(
                    &format!("{field}.points"),
                    "the vertices of a convex polygon in order (no three collinear, no crossing)",
                ));
            }
        }
    }
    Ok(())
}
