//! Driftless control-affine systems `ẋ = Σ_i g_i(x) u_i`.
//!
//! Each system is written once per numeric path: batched burn tensors for the
//! differentiable rollout, and scalar f64 for tests and the kinematic checks.
//! Adding a system is one impl of [`ControlAffine`] plus a line in [`by_name`].

use burn::tensor::Tensor;

/// A driftless control-affine system.
pub trait ControlAffine: Send + Sync {
    /// Name used in configs and policy files.
    fn name(&self) -> &'static str;
    /// State dimension d.
    fn state_dim(&self) -> usize;
    /// Control dimension m.
    fn control_dim(&self) -> usize;
    /// Units of each state coordinate.
    fn state_units(&self) -> Vec<String>;
    /// Units of each control.
    fn control_units(&self) -> Vec<String>;
    /// ẋ for a batch: `x` is `[M, d]`, `u` is `[M, m]`, the result `[M, d]`.
    fn velocity(&self, x: Tensor<2>, u: Tensor<2>) -> Tensor<2>;
    /// ẋ for one state, in f64.
    fn velocity_one(&self, x: &[f64], u: &[f64], xdot: &mut [f64]);
    /// The Jacobians of ẋ at one state, in f64: `dfdx[i * d + k] = ∂ẋ_i/∂x_k`
    /// and `dfdu[i * m + j] = ∂ẋ_i/∂u_j`. The fused training epoch
    /// (`control::fused`) needs them; a system that returns `false` (the
    /// default) is trained by burn's autodiff instead.
    fn jacobians_one(&self, _x: &[f64], _u: &[f64], _dfdx: &mut [f64], _dfdu: &mut [f64]) -> bool {
        false
    }
}

/// Names accepted by [`by_name`].
pub const NAMES: [&str; 3] = ["unicycle", "five_d", "brockett"];

/// Look a system up by its config name.
pub fn by_name(name: &str) -> Option<Box<dyn ControlAffine>> {
    match name {
        "unicycle" => Some(Box::new(Unicycle)),
        "five_d" => Some(Box::new(FiveD)),
        "brockett" => Some(Box::new(Brockett)),
        _ => None,
    }
}

fn col(x: &Tensor<2>, i: usize) -> Tensor<2> {
    x.clone().narrow(1, i, 1)
}

/// The unicycle: ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω; state (x, y, θ), control (v, ω).
pub struct Unicycle;

impl ControlAffine for Unicycle {
    fn name(&self) -> &'static str {
        "unicycle"
    }
    fn state_dim(&self) -> usize {
        3
    }
    fn control_dim(&self) -> usize {
        2
    }
    fn state_units(&self) -> Vec<String> {
        vec!["m".into(), "m".into(), "rad".into()]
    }
    fn control_units(&self) -> Vec<String> {
        vec!["m/s".into(), "rad/s".into()]
    }
    fn velocity(&self, x: Tensor<2>, u: Tensor<2>) -> Tensor<2> {
        let theta = col(&x, 2);
        let v = col(&u, 0);
        let omega = col(&u, 1);
        Tensor::cat(
            vec![v.clone() * theta.clone().cos(), v * theta.sin(), omega],
            1,
        )
    }
    fn velocity_one(&self, x: &[f64], u: &[f64], xdot: &mut [f64]) {
        xdot[0] = u[0] * x[2].cos();
        xdot[1] = u[0] * x[2].sin();
        xdot[2] = u[1];
    }
    fn jacobians_one(&self, x: &[f64], u: &[f64], dfdx: &mut [f64], dfdu: &mut [f64]) -> bool {
        let (s, c) = x[2].sin_cos();
        dfdx.fill(0.0);
        dfdx[2] = -u[0] * s;
        dfdx[3 + 2] = u[0] * c;
        dfdu.copy_from_slice(&[c, 0.0, s, 0.0, 0.0, 1.0]);
        true
    }
}

/// The paper's 5-D bilinear system: ẋ1 = u1, ẋ2 = u2, ẋ3 = x2 u1, ẋ4 = x3 u1, ẋ5 = x4 u1.
pub struct FiveD;

impl ControlAffine for FiveD {
    fn name(&self) -> &'static str {
        "five_d"
    }
    fn state_dim(&self) -> usize {
        5
    }
    fn control_dim(&self) -> usize {
        2
    }
    fn state_units(&self) -> Vec<String> {
        vec!["1".into(); 5]
    }
    fn control_units(&self) -> Vec<String> {
        vec!["1/s".into(); 2]
    }
    fn velocity(&self, x: Tensor<2>, u: Tensor<2>) -> Tensor<2> {
        let u1 = col(&u, 0);
        let u2 = col(&u, 1);
        let x234 = x.narrow(1, 1, 3);
        Tensor::cat(vec![u1.clone(), u2, x234 * u1], 1)
    }
    fn velocity_one(&self, x: &[f64], u: &[f64], xdot: &mut [f64]) {
        xdot[0] = u[0];
        xdot[1] = u[1];
        xdot[2] = x[1] * u[0];
        xdot[3] = x[2] * u[0];
        xdot[4] = x[3] * u[0];
    }
    fn jacobians_one(&self, x: &[f64], u: &[f64], dfdx: &mut [f64], dfdu: &mut [f64]) -> bool {
        dfdx.fill(0.0);
        dfdx[2 * 5 + 1] = u[0];
        dfdx[3 * 5 + 2] = u[0];
        dfdx[4 * 5 + 3] = u[0];
        dfdu.copy_from_slice(&[1.0, 0.0, 0.0, 1.0, x[1], 0.0, x[2], 0.0, x[3], 0.0]);
        true
    }
}

/// The Brockett (nonholonomic) integrator: ẋ1 = u1, ẋ2 = u2, ẋ3 = x1 u2 − x2 u1.
pub struct Brockett;

impl ControlAffine for Brockett {
    fn name(&self) -> &'static str {
        "brockett"
    }
    fn state_dim(&self) -> usize {
        3
    }
    fn control_dim(&self) -> usize {
        2
    }
    fn state_units(&self) -> Vec<String> {
        vec!["1".into(); 3]
    }
    fn control_units(&self) -> Vec<String> {
        vec!["1/s".into(); 2]
    }
    fn velocity(&self, x: Tensor<2>, u: Tensor<2>) -> Tensor<2> {
        let u1 = col(&u, 0);
        let u2 = col(&u, 1);
        let z = col(&x, 0) * u2.clone() - col(&x, 1) * u1.clone();
        Tensor::cat(vec![u1, u2, z], 1)
    }
    fn velocity_one(&self, x: &[f64], u: &[f64], xdot: &mut [f64]) {
        xdot[0] = u[0];
        xdot[1] = u[1];
        xdot[2] = x[0] * u[1] - x[1] * u[0];
    }
    fn jacobians_one(&self, x: &[f64], u: &[f64], dfdx: &mut [f64], dfdu: &mut [f64]) -> bool {
        dfdx.fill(0.0);
        dfdx[2 * 3] = u[1];
        dfdx[2 * 3 + 1] = -u[0];
        dfdu.copy_from_slice(&[1.0, 0.0, 0.0, 1.0, -x[1], x[0]]);
        true
    }
}

#[cfg(test)]
mod tests {
    /// The config's table of systems agrees with the dynamics here.
    #[test]
    fn config_dimensions_match_the_systems() {
        for (name, d, m) in crate::config::train::SYSTEMS {
            let sys = super::by_name(name).expect(name);
            assert_eq!((sys.state_dim(), sys.control_dim()), (d, m), "{name}");
        }
        assert_eq!(super::NAMES.len(), crate::config::train::SYSTEMS.len());
    }
}
