//! The policy file: the one artifact shared by training and simulation.
//!
//! A policy is an MLP `u = NN(x̂, t̂)` over normalised state and time, plus the
//! metadata needed to use it safely: which system it controls, the domain and
//! units it was trained in, the normalisation, the horizon, the control bounds,
//! the target, the whole training config and the final metrics.
//!
//! Inference here is plain Rust (no burn) so the physics runner stays lean: a
//! batch of robots goes through the network in one pass over contiguous rows.
//! Training builds the same network in burn (`control::train`) and exports it
//! with [`MlpWeights::from_layers`]; both paths apply [`PolicyMeta`]'s mapping
//! through the functions below, so they cannot drift apart.

use super::features::{input_width, network_inputs, state_features, time_input};
use crate::config::train::TrainConfig;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// File format tag written into every policy file.
pub const POLICY_FORMAT: &str = "husky-sim-policy";
/// Version of the policy file layout. Bump on incompatible changes.
pub const POLICY_FORMAT_VERSION: u32 = 1;
/// Largest magnitude of a policy's domain corners, state offset and target
/// mean (state units): bounded well inside f64 so that `(x - offset) / scale`
/// and the span of the domain stay finite. A training config's domain is
/// held to it up front, so training never writes a policy it cannot read.
pub const MAX_ABS_STATE: f64 = 1e12;

/// The smallest input scale, target std and time scale a policy file holds
/// (state units, s): the network runs in f32, where a smaller divisor would
/// make its inputs infinite. A training config is held to it up front.
pub const MIN_SCALE: f64 = 1e-9;

/// Everything a user of the weights must know.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PolicyMeta {
    /// Name of the control-affine system, e.g. `unicycle`.
    pub system: String,
    /// State dimension d.
    pub state_dim: usize,
    /// Control dimension m.
    pub control_dim: usize,
    /// Units of each state coordinate, e.g. `["m", "m", "rad"]`.
    pub state_units: Vec<String>,
    /// Units of each control, e.g. `["m/s", "rad/s"]`.
    pub control_units: Vec<String>,
    /// Lower corner of the training domain, in state units.
    pub domain_low: Vec<f64>,
    /// Upper corner of the training domain, in state units.
    pub domain_high: Vec<f64>,
    /// State coordinates that are angles and wrap to (-π, π] instead of
    /// being clamped to the domain.
    pub angle_dims: Vec<usize>,
    /// Horizon T of the reverse process in seconds: t = 0 is the start
    /// (p_initial), t = T the target. Later times are clamped to T.
    pub horizon_s: f64,
    /// The network's time input is `min(max(t, 0), T) / time_scale_s`.
    pub time_scale_s: f64,
    /// Integration step used in training, in seconds.
    pub dt_s: f64,
    /// Network input is `(x - state_offset) / state_scale` per coordinate
    /// (an angle wrapped first), except with `cos_sin_angles`.
    pub state_offset: Vec<f64>,
    /// See `state_offset`.
    pub state_scale: Vec<f64>,
    /// Optional actuator bounds: `u_i = u_max_i * tanh(raw_i)`, so |u_i| < u_max_i.
    pub control_bounds: Option<Vec<f64>>,
    /// Mean of p_target in state units (only `cost_dims` are meaningful).
    pub target_mean: Vec<f64>,
    /// Standard deviation of p_target per coordinate, in state units.
    pub target_std: Vec<f64>,
    /// The state coordinates the cost compared (e.g. `[0, 1]` for x, y only).
    pub cost_dims: Vec<usize>,
    /// The whole training config, as TOML text, so a policy can be reproduced.
    pub train_config_toml: String,
    /// Final metrics of the training run (cost, KL, distances).
    pub metrics: serde_json::Value,
    /// husky-sim version that wrote the file.
    pub crate_version: String,
    /// The engine, arithmetic and CPU of the training (absent in files
    /// written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trained_on: Option<super::provenance::Provenance>,
    /// Whether each angle coordinate enters the network as (cos θ, sin θ)
    /// instead of its wrapped, scaled value: cos θ in the angle's own input
    /// slot, sin θ in slot `state_dim + j` for the j-th of `angle_dims`, then
    /// the time input (see [`network_inputs`]). Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub cos_sin_angles: bool,
    /// Whether the network's state input is the target mean in the robot's
    /// frame, (p, q) = R(−θ)(μ − (x, y)) / [`target_frame_scale`] (state
    /// (x, y, θ); see [`target_in_robot_frame`]), and the [`box_radius`],
    /// instead of the state itself. Default false.
    ///
    /// [`target_frame_scale`]: super::features::target_frame_scale
    /// [`target_in_robot_frame`]: super::features::target_in_robot_frame
    /// [`box_radius`]: super::features::box_radius
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub target_frame: bool,
    /// With `target_frame`, the major axis of a target that is not round in
    /// (x, y) (radians from the x axis): the network also sees it from the
    /// robot's frame ([`super::features::target_axis_inputs`]). Absent for a
    /// round target.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_axis_rad: Option<f64>,
}

/// One dense layer, `y = x W + b` with `W` stored row-major `[inputs][outputs]`
/// (the layout of burn's `Linear`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DenseLayer {
    /// Input width.
    pub inputs: usize,
    /// Output width.
    pub outputs: usize,
    /// `inputs * outputs` weights, row-major by input.
    pub weight: Vec<f32>,
    /// `outputs` biases.
    pub bias: Vec<f32>,
}

/// The MLP: ReLU between layers, none after the last.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MlpWeights {
    /// Hidden activation; only `relu` exists today.
    pub activation: String,
    /// Layers from input to output.
    pub layers: Vec<DenseLayer>,
}

impl MlpWeights {
    /// Build from `(inputs, outputs, weight, bias)` per layer.
    pub fn from_layers(layers: Vec<DenseLayer>) -> Self {
        Self {
            activation: "relu".into(),
            layers,
        }
    }
}

/// The on-disk policy file (JSON).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PolicyFile {
    /// Always [`POLICY_FORMAT`].
    pub format: String,
    /// Always [`POLICY_FORMAT_VERSION`] for files this version reads.
    pub format_version: u32,
    /// How to use the weights.
    pub meta: PolicyMeta,
    /// The network.
    pub network: MlpWeights,
}

impl PolicyFile {
    /// A file of this format version holding `network` with `meta`.
    pub fn new(meta: PolicyMeta, network: MlpWeights) -> Self {
        Self {
            format: POLICY_FORMAT.into(),
            format_version: POLICY_FORMAT_VERSION,
            meta,
            network,
        }
    }
}

/// A loaded, validated policy ready for batched inference.
#[derive(Debug, Clone)]
pub struct Policy {
    /// Metadata from the file.
    pub meta: PolicyMeta,
    network: MlpWeights,
    widest: usize,
}

impl Policy {
    /// Validate a parsed file; `path` is only used in messages.
    pub fn from_file(file: PolicyFile, path: &Path) -> Result<Self> {
        let bad = |message: String| Error::Policy {
            path: path.to_path_buf(),
            message,
        };
        if file.format != POLICY_FORMAT {
            return Err(bad(format!(
                "`format` is {:?}, expected {POLICY_FORMAT:?}",
                file.format
            )));
        }
        if file.format_version != POLICY_FORMAT_VERSION {
            return Err(bad(format!(
                "`format_version` is {}, this husky-sim reads {POLICY_FORMAT_VERSION}",
                file.format_version
            )));
        }
        let m = &file.meta;
        let d = m.state_dim;
        match super::system::by_name(&m.system) {
            None => {
                return Err(bad(format!(
                    "`meta.system` is {:?}, expected unicycle, five_d or brockett",
                    m.system
                )))
            }
            Some(sys) if sys.state_dim() != d || sys.control_dim() != m.control_dim => {
                return Err(bad(format!(
                    "`meta.state_dim`/`meta.control_dim` are {d}/{}, the {} has {}/{}",
                    m.control_dim,
                    m.system,
                    sys.state_dim(),
                    sys.control_dim()
                )))
            }
            Some(_) => {}
        }
        if m.control_units.len() != m.control_dim {
            return Err(bad(format!(
                "`meta.control_units` has {} values, expected control_dim = {}",
                m.control_units.len(),
                m.control_dim
            )));
        }
        for (name, len) in [
            ("domain_low", m.domain_low.len()),
            ("domain_high", m.domain_high.len()),
            ("state_offset", m.state_offset.len()),
            ("state_scale", m.state_scale.len()),
            ("target_mean", m.target_mean.len()),
            ("target_std", m.target_std.len()),
            ("state_units", m.state_units.len()),
        ] {
            if len != d {
                return Err(bad(format!(
                    "`meta.{name}` has {len} values, expected state_dim = {d}"
                )));
            }
        }
        // The network runs in f32: a scale below MIN_SCALE would make its
        // inputs infinite there.
        for (name, values) in [
            ("state_scale", &m.state_scale),
            ("target_std", &m.target_std),
        ] {
            if values
                .iter()
                .any(|s| !(s.is_finite() && (MIN_SCALE..=MAX_ABS_STATE).contains(s)))
            {
                return Err(bad(format!(
                    "`meta.{name}` must be in [{MIN_SCALE:e}, {MAX_ABS_STATE:e}]"
                )));
            }
        }
        for (name, values) in [
            ("domain_low", &m.domain_low),
            ("domain_high", &m.domain_high),
            ("state_offset", &m.state_offset),
            ("target_mean", &m.target_mean),
        ] {
            if values
                .iter()
                .any(|v| !(v.is_finite() && v.abs() <= MAX_ABS_STATE))
            {
                return Err(bad(format!(
                    "`meta.{name}` must be finite (|value| <= {MAX_ABS_STATE:e})"
                )));
            }
        }
        if let Some(k) = (0..d).find(|&k| m.domain_low[k] >= m.domain_high[k]) {
            return Err(bad(format!(
                "`meta.domain_low[{k}]` must be below `meta.domain_high[{k}]`"
            )));
        }
        // The horizon first: the step is judged against it.
        if !(m.horizon_s.is_finite() && m.horizon_s > 0.0) {
            return Err(bad("`meta.horizon_s` must be finite and > 0".into()));
        }
        if !(m.dt_s.is_finite() && m.dt_s > 0.0 && m.dt_s <= m.horizon_s) {
            return Err(bad(
                "`meta.dt_s` must be finite, > 0 and at most horizon_s".into()
            ));
        }
        if !(m.time_scale_s.is_finite() && (MIN_SCALE..=MAX_ABS_STATE).contains(&m.time_scale_s)) {
            return Err(bad(format!(
                "`meta.time_scale_s` must be in [{MIN_SCALE:e}, {MAX_ABS_STATE:e}]"
            )));
        }
        if let Some(b) = &m.control_bounds {
            if b.len() != m.control_dim
                || b.iter().any(|v| !(MIN_SCALE..=MAX_ABS_STATE).contains(v))
            {
                return Err(bad(format!(
                    "`meta.control_bounds` must hold {} values in [{MIN_SCALE:e}, \
                     {MAX_ABS_STATE:e}]",
                    m.control_dim
                )));
            }
        }
        if m.angle_dims.iter().chain(&m.cost_dims).any(|&i| i >= d) {
            return Err(bad(
                "`meta.angle_dims`/`meta.cost_dims` index past state_dim".into(),
            ));
        }
        if m.target_frame && (d != 3 || m.angle_dims != [2] || m.target_mean.len() < 2) {
            return Err(bad(
                "`meta.target_frame` needs a planar pose: state_dim 3 with angle_dims [2]".into(),
            ));
        }
        if let Some(axis) = m.target_axis_rad {
            if !m.target_frame || !axis.is_finite() {
                return Err(bad(
                    "`meta.target_axis_rad` must be a finite angle, and only with `meta.target_frame`"
                        .into(),
                ));
            }
        }
        let net = &file.network;
        if net.activation != "relu" {
            return Err(bad(format!(
                "`network.activation` is {:?}, expected \"relu\"",
                net.activation
            )));
        }
        let mut width = input_width(&file.meta);
        for (i, l) in net.layers.iter().enumerate() {
            // An empty layer passes the shape checks but leaves the network
            // with nothing to compute (inference walks its weight rows).
            if l.inputs == 0 || l.outputs == 0 {
                return Err(bad(format!(
                    "`network.layers[{i}]` has {} inputs and {} outputs, expected at least 1 of each",
                    l.inputs, l.outputs
                )));
            }
            if l.inputs != width
                || l.inputs.checked_mul(l.outputs) != Some(l.weight.len())
                || l.bias.len() != l.outputs
            {
                return Err(bad(format!(
                    "`network.layers[{i}]` has inconsistent shapes (expected {width} inputs)"
                )));
            }
            if l.weight.iter().chain(&l.bias).any(|w| !w.is_finite()) {
                return Err(bad(format!(
                    "`network.layers[{i}]` holds a non-finite weight"
                )));
            }
            width = l.outputs;
        }
        if net.layers.is_empty() || width != m.control_dim {
            return Err(bad(format!(
                "network output width {width} does not match control_dim {}",
                m.control_dim
            )));
        }
        let widest = net
            .layers
            .iter()
            .map(|l| l.outputs.max(l.inputs))
            .max()
            .unwrap_or(0);
        Ok(Self {
            meta: file.meta,
            network: file.network,
            widest,
        })
    }

    /// Refuse a training config (the one parsed from
    /// `meta.train_config_toml`) that is not the one the metadata was
    /// derived from: rolled out, it would drive another system, draw states
    /// off the domain or scale time differently. Only an edited file gets
    /// here.
    pub fn check_stored_config(&self, config: &TrainConfig, path: &Path) -> Result<()> {
        let m = &self.meta;
        let mismatch = |field: &str| Error::Policy {
            path: path.to_path_buf(),
            message: format!(
                "`meta.train_config_toml` does not match the metadata (its `{field}` differs): \
                 the file was edited"
            ),
        };
        if config.system != m.system {
            return Err(mismatch("system"));
        }
        if config.domain.low != m.domain_low || config.domain.high != m.domain_high {
            return Err(mismatch("domain"));
        }
        if (config.forward.horizon_s - m.horizon_s).abs() > 1e-9 * m.horizon_s.max(1.0)
            || (config.forward.dt_s - m.dt_s).abs() > 1e-12
        {
            return Err(mismatch("forward.horizon_s / forward.dt_s"));
        }
        Ok(())
    }

    /// Read and validate a policy file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::io::read_to_string(path).map_err(|e| match e {
            Error::Io { source, .. } if source.kind() == std::io::ErrorKind::InvalidData => {
                Error::Policy {
                    path: path.to_path_buf(),
                    message: "not a policy file: binary data, expected the JSON text \
                              `husky-sim train` writes"
                        .into(),
                }
            }
            other => other,
        })?;
        let file: PolicyFile = serde_json::from_str(&text).map_err(|e| Error::Policy {
            path: path.to_path_buf(),
            message: format!("not a valid policy file: {e}"),
        })?;
        Self::from_file(file, path)
    }

    /// Back to the serialisable form.
    pub fn to_file(&self) -> PolicyFile {
        PolicyFile::new(self.meta.clone(), self.network.clone())
    }

    /// The network weights.
    pub fn network(&self) -> &MlpWeights {
        &self.network
    }

    /// State dimension.
    pub fn state_dim(&self) -> usize {
        self.meta.state_dim
    }

    /// Control dimension.
    pub fn control_dim(&self) -> usize {
        self.meta.control_dim
    }

    /// Controls for a batch of states at one time `t_s` (seconds since the
    /// start of the reverse process).
    ///
    /// `states` holds `n * state_dim` values row by row, in state units;
    /// `controls` receives `n * control_dim` values in control units, already
    /// inside the bounds. Angles are wrapped before normalisation.
    pub fn act_batch(&self, states: &[f64], t_s: f64, controls: &mut [f64]) {
        let t_in = time_input(t_s, &self.meta) as f32;
        self.act_rows(states, |_| t_in, controls);
    }

    /// Like [`Self::act_batch`], with a time per row (`times_s[r]` for row
    /// r): robots whose clocks run apart, one batched call.
    pub fn act_batch_at(&self, states: &[f64], times_s: &[f64], controls: &mut [f64]) {
        assert_eq!(
            states.len(),
            times_s.len() * self.meta.state_dim,
            "one time per state row"
        );
        self.act_rows(
            states,
            |r| time_input(times_s[r], &self.meta) as f32,
            controls,
        );
    }

    fn act_rows(&self, states: &[f64], time_of_row: impl Fn(usize) -> f32, controls: &mut [f64]) {
        let d = self.meta.state_dim;
        let m = self.meta.control_dim;
        let n = states.len() / d;
        assert_eq!(states.len(), n * d, "states must be n * state_dim long");
        assert_eq!(
            controls.len(),
            n * m,
            "controls must be n * control_dim long"
        );
        let mut a = vec![0f32; self.widest];
        let mut b = vec![0f32; self.widest];
        let features = state_features(&self.meta);
        for r in 0..n {
            network_inputs(&states[r * d..(r + 1) * d], &self.meta, &mut a);
            a[features] = time_of_row(r);
            let last = self.network.layers.len() - 1;
            for (k, layer) in self.network.layers.iter().enumerate() {
                b[..layer.outputs].copy_from_slice(&layer.bias);
                let rows = layer.weight.chunks_exact(layer.outputs);
                for (&ai, row) in a[..layer.inputs].iter().zip(rows) {
                    for (bj, wij) in b[..layer.outputs].iter_mut().zip(row) {
                        *bj += ai * wij;
                    }
                }
                if k != last {
                    for v in &mut b[..layer.outputs] {
                        *v = v.max(0.0);
                    }
                }
                std::mem::swap(&mut a, &mut b);
            }
            for j in 0..m {
                controls[r * m + j] =
                    bound_control(a[j] as f64, self.meta.control_bounds.as_deref(), j);
            }
        }
    }
}

/// Apply the actuator bound of control `j` to a raw network output.
pub fn bound_control(raw: f64, bounds: Option<&[f64]>, j: usize) -> f64 {
    match bounds {
        Some(b) => b[j] * raw.tanh(),
        None => raw,
    }
}
