//! The reverse process: the controlled system rolled forward under the policy
//! `u = NN(x̂, t̂)`, differentiable through the whole horizon (BPTT).
//!
//! The same function serves training (on an autodiff device) and evaluation
//! (on a plain device), so test rollouts are exactly the trained dynamics:
//! explicit Euler steps, a step that would end inside an obstacle slid along
//! its boundary instead (or stopped, or let through: `cost.obstacle_contact`),
//! non-angle coordinates clamped to the domain, angles wrapped.

use super::network::Mlp;
use super::policy::PolicyMeta;
use super::system::ControlAffine;
use crate::config::train::ObstacleContact;
use crate::geom::obstacles::ObstacleField;
use burn::tensor::{Bool, Device, Tensor, TensorData};

/// Everything the rollout needs besides the network and the start states.
pub struct Rollout<'a> {
    /// The system.
    pub system: &'a dyn ControlAffine,
    /// The policy's mapping (normalisation, horizon, bounds, domain, angles).
    pub meta: &'a PolicyMeta,
    /// Obstacles in the x–y plane.
    pub obstacles: &'a ObstacleField,
    /// The obstacles grown by the intrusion cost's clearance; `None` when the
    /// clearance is 0 (the intrusion is then measured against `obstacles`,
    /// with the same projection that slides the samples).
    pub clearance: Option<&'a ObstacleField>,
    /// What a step into an obstacle does.
    pub contact: ObstacleContact,
    /// The running cost on the controls, if any.
    pub drive: Option<DriveCost>,
    /// Number of steps of dt.
    pub steps: usize,
    /// Step (s).
    pub dt_s: f64,
}

/// The running cost on the controls (`cost.reverse_weight`, `effort_weight`,
/// `turn_weight`, `path_weight`): Σ_k dt × mean over samples of
/// `reverse · min(u_0, 0)² + effort · Σ_j (u_j / scale_j)²` plus
/// `turn · (u_1 / scale_1)² + path · |u_0 / scale_0|` (the absolute value
/// smoothed within [`PATH_SMOOTHING`] of 0).
#[derive(Debug, Clone, PartialEq)]
pub struct DriveCost {
    /// Weight of the squared backward speed (control 0).
    pub reverse: f64,
    /// Weight of the normalised control energy.
    pub effort: f64,
    /// Weight of the normalised energy of control 1 alone (the yaw rate).
    pub turn: f64,
    /// Weight of the normalised magnitude of control 0 (the path length).
    pub path: f64,
    /// Per control: the bound it is normalised by (1 without bounds).
    pub scale: Vec<f64>,
}

/// The factors of the running cost's weights (reverse, effort, turn, path)
/// at `epoch` (from 1): `cost.drive_ramp_epochs` scales all four,
/// `cost.drive_floor` the last three by max(floor, 1 / (1 + D_T)) with D_T
/// the previous epoch's divergence at the last instance (`None` at epoch 1).
pub fn drive_scale(
    config: &crate::config::train::TrainConfig,
    epoch: usize,
    last_divergence: Option<f64>,
) -> [f64; 4] {
    let c = &config.cost;
    let ramp = if c.drive_ramp_epochs > 0 {
        (epoch as f64 / c.drive_ramp_epochs as f64).min(1.0)
    } else {
        1.0
    };
    let price = match c.drive_floor {
        Some(floor) => {
            let d = last_divergence.unwrap_or(f64::INFINITY).max(0.0);
            (1.0 / (1.0 + d)).max(floor)
        }
        None => 1.0,
    };
    [ramp, ramp * price, ramp * price, ramp * price]
}

/// The path term's |a| is √(a² + ε²) − ε with this ε (a the normalised
/// speed): smooth at 0, so the gradient does not chatter at a standstill.
pub const PATH_SMOOTHING: f64 = 0.05;

impl DriveCost {
    /// The running cost of a training config and its policy's bounds, its
    /// weights (reverse, effort, turn, path) times `scale` (see
    /// [`drive_scale`]; `None` when every weight is 0).
    pub fn of(
        config: &crate::config::train::TrainConfig,
        meta: &PolicyMeta,
        scale: [f64; 4],
    ) -> Option<Self> {
        let c = &config.cost;
        let weights = [
            c.reverse_weight,
            c.effort_weight,
            c.turn_weight,
            c.path_weight,
        ];
        weights.iter().any(|&w| w > 0.0).then(|| Self {
            reverse: scale[0] * c.reverse_weight,
            effort: scale[1] * c.effort_weight,
            turn: scale[2] * c.turn_weight,
            path: scale[3] * c.path_weight,
            scale: meta
                .control_bounds
                .clone()
                .unwrap_or_else(|| vec![1.0; meta.control_dim]),
        })
    }

    /// Its value for controls `u: [M, m]` over one step of `dt` (`[1]`).
    fn step(&self, u: &Tensor<2>, dt: f64) -> Tensor<1> {
        let device = u.device();
        let [n, m] = u.dims();
        let mut per_sample = Tensor::<2>::zeros([n, 1], &device);
        if self.effort > 0.0 {
            let inv: Vec<f64> = self.scale.iter().map(|s| 1.0 / s).collect();
            let scaled = u.clone() * row(&inv, &device);
            per_sample = per_sample + (scaled.clone() * scaled).sum_dim(1).mul_scalar(self.effort);
        }
        if self.turn > 0.0 && m > 1 {
            let turn = u.clone().narrow(1, 1, 1).div_scalar(self.scale[1]);
            per_sample = per_sample + (turn.clone() * turn).mul_scalar(self.turn);
        }
        if self.path > 0.0 && m > 0 {
            let speed = u.clone().narrow(1, 0, 1).div_scalar(self.scale[0]);
            let eps = PATH_SMOOTHING;
            let magnitude = (speed.clone() * speed)
                .add_scalar(eps * eps)
                .sqrt()
                .sub_scalar(eps);
            per_sample = per_sample + magnitude.mul_scalar(self.path);
        }
        if self.reverse > 0.0 && m > 0 {
            let back = u.clone().narrow(1, 0, 1).clamp_max(0.0);
            per_sample = per_sample + (back.clone() * back).mul_scalar(self.reverse);
        }
        per_sample.reshape([n]).mean().mul_scalar(dt).reshape([1])
    }
}

/// How far outside an obstacle's boundary a sliding sample is put (state
/// units), so the next step starts in the free space.
pub(crate) const EXIT_CLEARANCE: f64 = 1e-3;

/// Row tensor `[1, n]` from values.
fn row(values: &[f64], device: &Device) -> Tensor<2> {
    let v: Vec<f32> = values.iter().map(|&x| x as f32).collect();
    Tensor::from_data(TensorData::new(v, [1, values.len()]), device)
}

impl Rollout<'_> {
    /// Controls `[M, m]` for states `x: [M, d]` at reverse time `t_s`.
    pub fn controls(&self, net: &Mlp, x: Tensor<2>, t_s: f64, device: &Device) -> Tensor<2> {
        let m = &self.meta;
        let [n, _] = x.dims();
        let xn = if m.target_frame {
            Self::target_frame_features(m, x)
        } else if m.cos_sin_angles {
            self.cos_sin_features(x)
        } else {
            let x = self.wrap_angles(x);
            (x - row(&m.state_offset, device)) / row(&m.state_scale, device)
        };
        let t = super::features::time_input(t_s, m);
        let tcol = Tensor::<2>::full([n, 1], t as f32, device);
        let raw = net.forward(Tensor::cat(vec![xn, tcol], 1));
        match &m.control_bounds {
            Some(b) => raw.tanh() * row(b, device),
            None => raw,
        }
    }

    /// [`super::features::network_inputs`] on tensors: cos θ in each angle's
    /// column, the other columns scaled, then sin θ of each angle.
    fn cos_sin_features(&self, x: Tensor<2>) -> Tensor<2> {
        let m = &self.meta;
        let [_, d] = x.dims();
        let mut cols: Vec<Tensor<2>> = (0..d)
            .map(|i| {
                let c = x.clone().narrow(1, i, 1);
                if m.angle_dims.contains(&i) {
                    c.cos()
                } else {
                    let (off, scale) = (m.state_offset[i] as f32, m.state_scale[i] as f32);
                    c.sub_scalar(off).div_scalar(scale)
                }
            })
            .collect();
        cols.extend(
            m.angle_dims
                .iter()
                .map(|&i| x.clone().narrow(1, i, 1).sin()),
        );
        Tensor::cat(cols, 1)
    }

    /// [`super::features::target_in_robot_frame`],
    /// [`super::features::box_radius`] and, for a target that is not
    /// round, [`super::features::target_axis_inputs`] on tensors: `[M, 3]`
    /// or `[M, 5]`.
    fn target_frame_features(m: &super::policy::PolicyMeta, x: Tensor<2>) -> Tensor<2> {
        let s = super::features::target_frame_scale(m) as f32;
        let dx = x
            .clone()
            .narrow(1, 0, 1)
            .neg()
            .add_scalar(m.target_mean[0] as f32);
        let dy = x
            .clone()
            .narrow(1, 1, 1)
            .neg()
            .add_scalar(m.target_mean[1] as f32);
        let theta = x.clone().narrow(1, 2, 1);
        // (cos 2(φ − θ), sin 2(φ − θ)).
        let axis = m.target_axis_rad.map(|phi| {
            let a = theta.clone().mul_scalar(-2.0).add_scalar(2.0 * phi as f32);
            [a.clone().cos(), a.sin()]
        });
        let (cs, sn) = (theta.clone().cos(), theta.sin());
        let p = dx.clone() * cs.clone() + dy.clone() * sn.clone();
        let q = dy * cs - dx * sn;
        let pq = Tensor::cat(vec![p, q], 1).div_scalar(s);
        let scaled_abs = |i: usize| {
            let (off, scale) = (m.state_offset[i] as f32, m.state_scale[i] as f32);
            x.clone()
                .narrow(1, i, 1)
                .sub_scalar(off)
                .div_scalar(scale)
                .abs()
        };
        let (a, b) = (scaled_abs(0), scaled_abs(1));
        // max(a, b), differentiable as burn's abs is.
        let radius = (a.clone() + b.clone() + (a - b).abs()).mul_scalar(0.5);
        let mut columns = vec![pq, radius];
        columns.extend(axis.into_iter().flatten());
        Tensor::cat(columns, 1)
    }

    fn wrap_angles(&self, x: Tensor<2>) -> Tensor<2> {
        let angles = &self.meta.angle_dims;
        if angles.is_empty() {
            return x;
        }
        let [_, d] = x.dims();
        let tau = std::f64::consts::TAU as f32;
        let pi = std::f64::consts::PI as f32;
        let cols: Vec<Tensor<2>> = (0..d)
            .map(|i| {
                let c = x.clone().narrow(1, i, 1);
                if angles.contains(&i) {
                    // c − 2π floor((c + π) / 2π): floor has zero gradient, so
                    // the derivative with respect to c stays 1.
                    let turns = c.clone().add_scalar(pi).div_scalar(tau).floor().detach();
                    c - turns.mul_scalar(tau)
                } else {
                    c
                }
            })
            .collect();
        Tensor::cat(cols, 1)
    }

    /// Roll `x0: [M, d]` forward and return the states after each step index
    /// in `keep` (0 = `x0`), in the order of `keep`.
    pub fn run(&self, net: &Mlp, x0: Tensor<2>, keep: &[usize]) -> Vec<Tensor<2>> {
        self.run_full(net, x0, keep).states
    }

    /// [`Rollout::run`] plus what the obstacles did to the trajectories.
    pub fn run_full(&self, net: &Mlp, x0: Tensor<2>, keep: &[usize]) -> Trajectories {
        let device = x0.device();
        let m = self.meta;
        let mut low = m.domain_low.clone();
        let mut high = m.domain_high.clone();
        for &i in &m.angle_dims {
            low[i] = -1e30;
            high[i] = 1e30;
        }
        let low = row(&low, &device);
        let high = row(&high, &device);
        let [n, d] = x0.dims();
        let mut out: Vec<Option<Tensor<2>>> = vec![None; keep.len()];
        let mut intrusion = Tensor::<1>::zeros([1], &device);
        let mut drive = Tensor::<1>::zeros([1], &device);
        let mut blocked_ever = vec![false; n];
        let mut x = x0;
        let mut store = |step: usize, x: &Tensor<2>| {
            for (slot, &k) in out.iter_mut().zip(keep) {
                if k == step {
                    *slot = Some(x.clone());
                }
            }
        };
        store(0, &x);
        for step in 0..self.steps {
            let t = step as f64 * self.dt_s;
            let u = self.controls(net, x.clone(), t, &device);
            if let Some(cost) = &self.drive {
                drive = drive + cost.step(&u, self.dt_s);
            }
            let xdot = self.system.velocity(x.clone(), u);
            let mut next = x.clone() + xdot.mul_scalar(self.dt_s);
            if !self.obstacles.is_empty() {
                let xy = next.clone().narrow(1, 0, 2);
                // The intrusion cost: depth into the obstacles grown by the
                // clearance, ≈ dir · (exit − p), exact at the proposed point;
                // its gradient points the control away from the obstacle.
                let hits = Intrusions::of(self.obstacles, &next);
                let grown;
                let near = match self.clearance {
                    Some(field) => {
                        grown = Intrusions::of(field, &next);
                        &grown
                    }
                    None => &hits,
                };
                if near.any {
                    let depth = near.depth(xy.clone(), &device);
                    intrusion =
                        intrusion + depth.reshape([n]).mean().mul_scalar(self.dt_s).reshape([1]);
                }
                if hits.any {
                    for (flag, &b) in blocked_ever.iter_mut().zip(&hits.mask) {
                        *flag |= b;
                    }
                    // Slide: drop the move's component into the obstacle (to
                    // just outside its boundary) and keep the tangential one,
                    // so a sample goes round the obstacle and the gradient of
                    // the later cost still reaches the controls.
                    next = match self.contact {
                        ObstacleContact::Slide => {
                            let depth = hits.depth(xy.clone(), &device);
                            let dir =
                                Tensor::<2>::from_data(TensorData::new(hits.dir, [n, 2]), &device);
                            let slid = xy + dir * depth.add_scalar(EXIT_CLEARANCE);
                            if d > 2 {
                                Tensor::cat(vec![slid, next.narrow(1, 2, d - 2)], 1)
                            } else {
                                slid
                            }
                        }
                        ObstacleContact::Pass => next,
                        ObstacleContact::Stop => {
                            // Hold the blocked samples' planar position; the
                            // other coordinates (a heading) still move, as a
                            // robot against a wall can still turn away.
                            let mask: Vec<bool> = hits
                                .mask
                                .iter()
                                .flat_map(|&b| (0..d).map(move |k| b && k < 2))
                                .collect();
                            let mask = Tensor::<2, Bool>::from_data(
                                TensorData::new(mask, [n, d]),
                                &device,
                            );
                            next.mask_where(mask, x.clone())
                        }
                    };
                }
            }
            x = next
                .max_pair(low.clone().expand(x.dims()))
                .min_pair(high.clone().expand(x.dims()));
            store(step + 1, &x);
        }
        Trajectories {
            states: out
                .into_iter()
                .map(|s| s.expect("every kept step is within 0..=steps"))
                .collect(),
            intrusion,
            drive,
            blocked: blocked_ever,
        }
    }
}

/// The kept states of a rollout and its encounters with obstacles.
pub struct Trajectories {
    /// States at the kept step indices.
    pub states: Vec<Tensor<2>>,
    /// Σ over steps of dt × the mean depth (state units × s) by which the
    /// policy tried to move samples into obstacles; differentiable, so a cost
    /// can teach the policy to steer clear instead of being stopped.
    pub intrusion: Tensor<1>,
    /// The running cost on the controls ([`DriveCost`], weights included;
    /// 0 without one).
    pub drive: Tensor<1>,
    /// Per sample: whether any of its steps ran into an obstacle (and slid,
    /// stopped or, with `pass`, went in).
    pub blocked: Vec<bool>,
}

/// Proposed states inside obstacles, for one step.
struct Intrusions {
    any: bool,
    mask: Vec<bool>,
    exit: Vec<f32>,
    dir: Vec<f32>,
}

impl Intrusions {
    /// Which proposed states `x: [M, d]` lie inside an obstacle of `field`,
    /// with the way out of each.
    fn of(field: &ObstacleField, x: &Tensor<2>) -> Self {
        let [n, d] = x.dims();
        let values = x
            .clone()
            .detach()
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32 states");
        let mut hits = Intrusions {
            any: false,
            mask: vec![false; n],
            exit: vec![0.0; n * 2],
            dir: vec![0.0; n * 2],
        };
        for s in 0..n {
            let (px, py) = (values[s * d] as f64, values[s * d + 1] as f64);
            if let Some(w) = field.way_out(px, py) {
                hits.any = true;
                hits.mask[s] = true;
                hits.exit[2 * s..2 * s + 2].copy_from_slice(&w.point);
                hits.dir[2 * s..2 * s + 2].copy_from_slice(&w.dir);
            }
        }
        hits
    }

    /// `[M, 1]` depth of the proposed planar points `xy` along the way out
    /// (0 for the states outside), differentiable in `xy`.
    fn depth(&self, xy: Tensor<2>, device: &Device) -> Tensor<2> {
        let [n, _] = xy.dims();
        let exit = Tensor::<2>::from_data(TensorData::new(self.exit.clone(), [n, 2]), device);
        let dir = Tensor::<2>::from_data(TensorData::new(self.dir.clone(), [n, 2]), device);
        ((exit - xy) * dir).sum_dim(1)
    }
}
