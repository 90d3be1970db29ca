//! Seeded initialisation of linear layers.
//!
//! tch initialises parameters from libtorch's process-wide generator, which every network (and
//! every test running in parallel) shares. The learners instead draw every initial weight from
//! the caller's seeded generator, so a run is reproduced by its seed alone. The distribution is
//! PyTorch's default for `nn.Linear` (Kaiming uniform with a = sqrt(5)): weights and biases
//! uniform in `[-1/sqrt(fan_in), 1/sqrt(fan_in)]`.

use rand::Rng;
use tch::{nn, Tensor};

/// Overwrites a layer's weight and bias with draws from `rng` (PyTorch's default distribution
/// for `nn.Linear`), without recording the copy in the autograd graph.
pub fn init_linear<R: Rng + ?Sized>(layer: &mut nn::Linear, rng: &mut R) {
    let size = layer.ws.size();
    let (out_dim, in_dim) = (size[0], size[1]);
    let bound = 1.0 / (in_dim as f32).sqrt();
    let weights: Vec<f32> = (0..out_dim * in_dim)
        .map(|_| rng.random_range(-bound..bound))
        .collect();
    let biases: Vec<f32> = (0..out_dim)
        .map(|_| rng.random_range(-bound..bound))
        .collect();
    tch::no_grad(|| {
        layer
            .ws
            .copy_(&Tensor::from_slice(&weights).view([out_dim, in_dim]));
        if let Some(bs) = layer.bs.as_mut() {
            bs.copy_(&Tensor::from_slice(&biases));
        }
    });
}
