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
    /// A fixed linear skip `[out, in]` added to the output layer's pre-activation (the actor's
    /// action prior, `crate::prior`) as `atanh(speed u / max(1, |u|_inf))`, `u = P x`, stored
    /// as the non-trainable parameters `prior.weight` (`P`) and `prior.speed` (`[1]`).
    prior: Option<(Tensor, Tensor)>,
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
        Mlp {
            layers,
            output,
            prior: None,
        }
    }

    /// Adds the fixed skip `atanh(speed u / max(1, |u|_inf))`, `u = p x` (`p` row-major `[out,
    /// in]`), under `path / "prior"` and zeroes the output layer, so that the network starts as
    /// the prior exactly (with a tanh output: `speed u / max(1, |u|_inf)`) and learns a
    /// correction to it.
    pub fn with_prior(mut self, path: &nn::Path<'_>, p: &[f32], speed: f64) -> Mlp {
        let input = self.layers[0].ws.size()[1];
        let last = self.layers.last_mut().expect("an MLP has layers");
        let output = last.ws.size()[0];
        assert_eq!(
            p.len() as i64,
            output * input,
            "the prior must be [out, in]"
        );
        let weight = (path / "prior").zeros_no_train("weight", &[output, input]);
        let speed_t = (path / "prior").zeros_no_train("speed", &[1]);
        tch::no_grad(|| {
            let _ = last.ws.zero_();
            if let Some(bs) = last.bs.as_mut() {
                let _ = bs.zero_();
            }
            let mut w = weight.shallow_clone();
            w.copy_(&Tensor::from_slice(p).view([output, input]));
            let _ = speed_t.shallow_clone().fill_(speed);
        });
        self.prior = Some((weight, speed_t));
        self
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

    /// The output layer applied to [`Mlp::features`] of `x`, plus the prior's skip from `x`,
    /// before the output activation.
    pub fn head(&self, features: &Tensor, x: &Tensor) -> Tensor {
        self.head_parts(features, x).0
    }

    /// [`Mlp::head`] and, with a prior, the learned part of it (the output layer's value
    /// without the prior's skip): the residual the actor adds to the prior.
    pub fn head_parts(&self, features: &Tensor, x: &Tensor) -> (Tensor, Option<Tensor>) {
        let learned = self
            .layers
            .last()
            .expect("an MLP has layers")
            .forward(features);
        match &self.prior {
            Some((p, speed)) => {
                let u = x.linear::<Tensor>(p, None);
                let scale = u
                    .abs()
                    .amax([1i64].as_slice(), true)
                    .clamp_min(1.0)
                    .detach();
                let skip = (u / scale * speed).atanh();
                (&learned + skip, Some(learned))
            }
            None => (learned, None),
        }
    }

    /// The output for `x` and, with a prior, the residual ([`Mlp::head_parts`]).
    pub fn forward_parts(&self, x: &Tensor) -> (Tensor, Option<Tensor>) {
        let (y, residual) = self.head_parts(&self.features(x), x);
        let y = match self.output {
            OutputActivation::Identity => y,
            OutputActivation::Tanh => y.tanh(),
        };
        (y, residual)
    }

    /// The network's output for a batch `x` of shape `[n, dims[0]]`.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        self.forward_parts(x).0
    }
}
