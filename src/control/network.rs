//! The policy network in burn: an MLP `(x̂, t̂) → raw u` with ReLU between
//! layers, and its conversion to and from the policy file's [`MlpWeights`].
//!
//! Weights are initialised from the config's seed with our own ChaCha RNG
//! (PyTorch's default: U(-1/√fan_in, 1/√fan_in) for weights and biases), so a
//! training run is reproducible regardless of the backend's RNG.

use super::policy::{DenseLayer, MlpWeights};
use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::optim::GradientsParams;
use burn::tensor::{activation::relu, Device, Tensor, TensorData};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// The MLP.
#[derive(Module, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
}

fn linear_from(
    weight: Vec<f32>,
    bias: Vec<f32>,
    inputs: usize,
    outputs: usize,
    device: &Device,
) -> Linear {
    Linear {
        weight: Param::from_tensor(Tensor::from_data(
            TensorData::new(weight, [inputs, outputs]),
            device,
        )),
        bias: Some(Param::from_tensor(Tensor::from_data(
            TensorData::new(bias, [outputs]),
            device,
        ))),
    }
}

impl Mlp {
    /// A freshly initialised network with the given widths, e.g. `[4, 100, 50, 2]`.
    pub fn init(widths: &[usize], rng: &mut ChaCha8Rng, device: &Device) -> Self {
        let layers = widths
            .windows(2)
            .map(|w| {
                let (i, o) = (w[0], w[1]);
                let k = 1.0 / (i as f32).sqrt();
                let weight = (0..i * o).map(|_| rng.random_range(-k..k)).collect();
                let bias = (0..o).map(|_| rng.random_range(-k..k)).collect();
                linear_from(weight, bias, i, o, device)
            })
            .collect();
        Self { layers }
    }

    /// Rebuild from exported weights (on any device, with or without autodiff).
    pub fn from_weights(weights: &MlpWeights, device: &Device) -> Self {
        let layers = weights
            .layers
            .iter()
            .map(|l| {
                linear_from(
                    l.weight.clone(),
                    l.bias.clone(),
                    l.inputs,
                    l.outputs,
                    device,
                )
            })
            .collect();
        Self { layers }
    }

    /// Export the weights for the policy file.
    pub fn to_weights(&self) -> MlpWeights {
        let layers = self
            .layers
            .iter()
            .map(|l| {
                let w = l.weight.val();
                let [inputs, outputs] = w.dims();
                DenseLayer {
                    inputs,
                    outputs,
                    weight: w.into_data().try_into_vec::<f32>().expect("f32 weights"),
                    bias: l
                        .bias
                        .as_ref()
                        .map(|b| {
                            b.val()
                                .into_data()
                                .try_into_vec::<f32>()
                                .expect("f32 biases")
                        })
                        .unwrap_or_else(|| vec![0.0; outputs]),
                }
            })
            .collect();
        MlpWeights::from_layers(layers)
    }

    /// Adam's input from plain gradients, one `(weight [inputs × outputs],
    /// bias)` pair per layer as the fused epoch computes them, on `device`
    /// (the device burn's own gradients live on).
    pub fn gradients_from(
        &self,
        grads: &[(Vec<f32>, Vec<f32>)],
        device: &Device,
    ) -> GradientsParams {
        assert_eq!(
            grads.len(),
            self.layers.len(),
            "one gradient pair per layer"
        );
        let mut out = GradientsParams::new();
        for (layer, (w, b)) in self.layers.iter().zip(grads) {
            let [inputs, outputs] = layer.weight.dims();
            out.register(
                layer.weight.id,
                Tensor::<2>::from_data(TensorData::new(w.clone(), [inputs, outputs]), device),
            );
            if let Some(bias) = &layer.bias {
                out.register(
                    bias.id,
                    Tensor::<1>::from_data(TensorData::new(b.clone(), [outputs]), device),
                );
            }
        }
        out
    }

    /// Raw outputs for a batch of normalised inputs `[M, d + 1]`.
    pub fn forward(&self, input: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        let mut h = input;
        for (k, layer) in self.layers.iter().enumerate() {
            h = layer.forward(h);
            if k != last {
                h = relu(h);
            }
        }
        h
    }
}
