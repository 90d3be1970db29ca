//! A multilayer perceptron: linear layers with ReLU between them and a chosen output activation.
//!
//! Its parameters are named `{i}.weight` (shape `[out, in]`) and `{i}.bias` (`[out]`) under the
//! path it is built on, `i = 0..L-1`: PyTorch's `nn.Sequential` of `nn.Linear`s without the
//! activation entries, the actor layout of the checkpoint (see `checkpoint.rs`).

use rand::Rng;
use tch::{nn, nn::Module, Tensor};

use super::init::init_linear;

/// What the last layer's output goes through.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputActivation {
    /// Nothing (critics, distribution parameters).
    Identity,
    /// tanh, for actions in `[-1, 1]`.
    Tanh,
}

/// Linear layers `dims[0] -> dims[1] -> ... -> dims[L]`, ReLU after every hidden layer.
#[derive(Debug)]
pub struct Mlp {
    layers: Vec<nn::Linear>,
    output: OutputActivation,
}

impl Mlp {
    /// Builds the layers under `path`, initialised from `rng`.
    ///
    /// `dims` holds the input width, the hidden widths and the output width (at least two
    /// entries, every one positive).
    pub fn new<R: Rng + ?Sized>(
        path: &nn::Path<'_>,
        dims: &[usize],
        output: OutputActivation,
        rng: &mut R,
    ) -> Mlp {
        assert!(
            dims.len() >= 2 && dims.iter().all(|&d| d > 0),
            "an MLP needs an input and an output width, all positive (got {dims:?})"
        );
        let layers = dims
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let mut layer = nn::linear(
                    path / i,
                    w[0] as i64,
                    w[1] as i64,
                    nn::LinearConfig::default(),
                );
                init_linear(&mut layer, rng);
                layer
            })
            .collect();
        Mlp { layers, output }
    }

    /// Number of linear layers.
    pub fn depth(&self) -> usize {
        self.layers.len()
    }

    /// The activations after the last hidden layer (the input of the output layer).
    pub fn features(&self, x: &Tensor) -> Tensor {
        let (_, hidden) = self.layers.split_last().expect("an MLP has layers");
        hidden
            .iter()
            .fold(x.shallow_clone(), |h, layer| layer.forward(&h).relu())
    }

    /// The output layer applied to [`Mlp::features`], before the output activation.
    pub fn head(&self, features: &Tensor) -> Tensor {
        self.layers
            .last()
            .expect("an MLP has layers")
            .forward(features)
    }

    /// The network's output for a batch `x` of shape `[n, dims[0]]`.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let y = self.head(&self.features(x));
        match self.output {
            OutputActivation::Identity => y,
            OutputActivation::Tanh => y.tanh(),
        }
    }
}
