//! The reverse process: the controlled system rolled forward under the policy
//! `u = NN(x̂, t̂)`, differentiable through the whole horizon (BPTT).
//!
//! The same function serves training (on an autodiff device) and evaluation
//! (on a plain device), so test rollouts are exactly the trained dynamics:
//! explicit Euler steps, non-angle coordinates clamped to the domain, angles
//! wrapped, and a step that would end inside an obstacle not taken.

use super::network::Mlp;
use super::obstacles::ObstacleField;
use super::policy::PolicyMeta;
use super::system::ControlAffine;
use burn::tensor::{Bool, Device, Tensor, TensorData};

/// Everything the rollout needs besides the network and the start states.
pub struct Rollout<'a> {
    /// The system.
    pub system: &'a dyn ControlAffine,
    /// The policy's mapping (normalisation, horizon, bounds, domain, angles).
    pub meta: &'a PolicyMeta,
    /// Obstacles in the x–y plane.
    pub obstacles: &'a ObstacleField,
    /// Number of steps of dt.
    pub steps: usize,
    /// Step (s).
    pub dt_s: f64,
}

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
        let x = self.wrap_angles(x);
        let xn = (x - row(&m.state_offset, device)) / row(&m.state_scale, device);
        let t = super::policy::time_input(t_s, m);
        let tcol = Tensor::<2>::full([n, 1], t as f32, device);
        let raw = net.forward(Tensor::cat(vec![xn, tcol], 1));
        match &m.control_bounds {
            Some(b) => raw.tanh() * row(b, device),
            None => raw,
        }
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
        let device = x0.device();
        let m = self.meta;
        let d = m.state_dim;
        let mut low = m.domain_low.clone();
        let mut high = m.domain_high.clone();
        for &i in &m.angle_dims {
            low[i] = -1e30;
            high[i] = 1e30;
        }
        let low = row(&low, &device);
        let high = row(&high, &device);
        let mut out: Vec<Option<Tensor<2>>> = vec![None; keep.len()];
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
            let xdot = self.system.velocity(x.clone(), u);
            let mut next = (x.clone() + xdot.mul_scalar(self.dt_s))
                .max_pair(low.clone().expand(x.dims()))
                .min_pair(high.clone().expand(x.dims()));
            if !self.obstacles.is_empty() {
                let blocked = self.blocked_mask(&next, d);
                next = next.mask_where(blocked, x.clone());
            }
            x = next;
            store(step + 1, &x);
        }
        out.into_iter()
            .map(|s| s.expect("every kept step is within 0..=steps"))
            .collect()
    }

    /// `[M, d]` mask of the samples whose (x, y) lies inside an obstacle.
    fn blocked_mask(&self, x: &Tensor<2>, d: usize) -> Tensor<2, Bool> {
        let values = x
            .clone()
            .detach()
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32 states");
        let n = values.len() / d;
        let mut mask = Vec::with_capacity(n * d);
        for s in 0..n {
            let b = self
                .obstacles
                .blocked(values[s * d] as f64, values[s * d + 1] as f64);
            mask.extend(std::iter::repeat_n(b, d));
        }
        Tensor::from_data(TensorData::new(mask, [n, d]), &x.device())
    }
}
