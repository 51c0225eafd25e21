//! One training epoch's cost and gradient by either engine (`optim.engine`):
//! the fused engine's hand-written rollout and reverse pass, or burn's
//! autodiff over the rollout. The training loop sees one [`EpochResult`].

use super::network::Mlp;
use super::problem::{scalar, Problem};
use super::train::uses_fused;
use crate::config::train::{Engine, TrainConfig};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};

/// What an epoch gives the training loop, whichever engine computed it.
pub(super) struct EpochResult {
    /// The cost (Σ w_i D_i plus the obstacle term).
    pub(super) cost: f64,
    /// D_i per measurement instance.
    pub(super) per_instance: Vec<f64>,
    /// The reverse cloud at each instance (flat f32), when asked for.
    pub(super) clouds: Vec<Vec<f32>>,
    /// The gradient of the cost with respect to the network.
    pub(super) grads: GradientsParams,
}

/// How one epoch's cost and gradient are computed (`optim.engine`): the
/// fused engine's hand-written rollout and reverse pass, or burn's autodiff
/// over the rollout (which keeps the forward samples as tensors).
#[allow(clippy::large_enum_variant)]
pub(super) enum EpochEngine {
    Fused {
        engine: super::fused::FusedEngine,
        /// The device burn's own gradients live on (the autodiff device's inner one).
        grad_device: Device,
    },
    Burn {
        start: Tensor<2>,
        forward: Vec<Tensor<2>>,
    },
}

impl EpochEngine {
    pub(super) fn new(config: &TrainConfig, problem: &Problem, device: &Device) -> Self {
        if uses_fused(config) {
            Self::Fused {
                engine: super::fused::FusedEngine::new(),
                grad_device: device.clone().inner(),
            }
        } else {
            let (start, forward) = problem.forward_tensors(device);
            Self::Burn { start, forward }
        }
    }

    /// Which engine this is.
    pub(super) fn kind(&self) -> Engine {
        match self {
            Self::Fused { .. } => Engine::Fused,
            Self::Burn { .. } => Engine::Burn,
        }
    }

    /// The problem drew a fresh forward process.
    pub(super) fn forward_redrawn(&mut self, problem: &Problem, device: &Device) {
        if let Self::Burn { start, forward } = self {
            (*start, *forward) = problem.forward_tensors(device);
        }
    }

    pub(super) fn epoch(&mut self, problem: &Problem, net: &Mlp, want_clouds: bool) -> EpochResult {
        match self {
            Self::Fused {
                engine,
                grad_device,
            } => {
                let e = engine.epoch(problem, &net.to_weights(), want_clouds);
                let grads = net.gradients_from(&e.grads, grad_device);
                EpochResult {
                    cost: e.cost,
                    per_instance: e.per_instance,
                    // Empty unless asked for.
                    clouds: e.states,
                    grads,
                }
            }
            Self::Burn { start, forward } => {
                let (cost, terms, states) = problem.cost(net, start.clone(), forward);
                let clouds = if want_clouds {
                    states
                        .iter()
                        .map(|s| {
                            s.clone()
                                .detach()
                                .into_data()
                                .try_into_vec::<f32>()
                                .expect("f32")
                        })
                        .collect()
                } else {
                    Vec::new()
                };
                EpochResult {
                    cost: scalar(&cost),
                    per_instance: terms.iter().map(scalar).collect(),
                    clouds,
                    grads: GradientsParams::from_grads(cost.backward(), net),
                }
            }
        }
    }
}
