//! Standard normal draws from the caller's generator (Box-Muller; rand 0.9 has no normal
//! distribution without rand_distr).

use rand::Rng;
use tch::Tensor;

/// One draw of N(0, 1).
pub fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f32 {
    // u1 in (0, 1] keeps the logarithm finite.
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

/// A `[rows, cols]` tensor of independent N(0, 1) draws.
pub fn normal_tensor<R: Rng + ?Sized>(rng: &mut R, rows: usize, cols: usize) -> Tensor {
    let values: Vec<f32> = (0..rows * cols).map(|_| standard_normal(rng)).collect();
    Tensor::from_slice(&values).view([rows as i64, cols as i64])
}
