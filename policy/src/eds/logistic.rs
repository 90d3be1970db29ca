//! A logistic-regression discriminator in plain Rust: `D(s, a) = sigmoid(w . [s, a] + b)`, one
//! gradient step of the binary cross-entropy per update. The trivial [`Discriminator`] for tests
//! and small problems (no libtorch); training uses the tch network.

use super::xgail::Discriminator;
use crate::memory::Batch;

/// `D(s, a) = sigmoid(w . [s, a] + b)`.
#[derive(Debug, Clone, PartialEq)]
pub struct LogisticDiscriminator {
    /// One weight per observation component, then one per action component.
    pub weights: Vec<f64>,
    pub bias: f64,
    /// Gradient step size (default for [`LogisticDiscriminator::new`]: 0.5).
    pub learning_rate: f64,
}

impl LogisticDiscriminator {
    /// Zero weights (`D = 1/2` everywhere) for pairs of the given dimensions.
    pub fn new(obs_dim: usize, action_dim: usize) -> Self {
        LogisticDiscriminator {
            weights: vec![0.0; obs_dim + action_dim],
            bias: 0.0,
            learning_rate: 0.5,
        }
    }

    fn logit(&self, obs: &[f32], action: &[f32]) -> f64 {
        self.bias
            + obs
                .iter()
                .chain(action)
                .zip(&self.weights)
                .map(|(x, w)| f64::from(*x) * w)
                .sum::<f64>()
    }

    /// Adds the gradient of the mean cross-entropy over `batch` with `label` into `grad`
    /// (weights, then bias) and returns the summed loss.
    fn accumulate(&self, batch: &Batch, label: f64, grad: &mut [f64]) -> f64 {
        let mut loss = 0.0;
        let k = self.weights.len();
        for i in 0..batch.len {
            let obs = &batch.obs[i * batch.obs_dim..(i + 1) * batch.obs_dim];
            let action = &batch.action[i * batch.action_dim..(i + 1) * batch.action_dim];
            let z = self.logit(obs, action);
            let p = sigmoid(z);
            // -[y log p + (1 - y) log(1 - p)], written stably in z.
            loss += softplus(z) - label * z;
            let e = p - label;
            for (g, x) in grad[..k].iter_mut().zip(obs.iter().chain(action)) {
                *g += e * f64::from(*x);
            }
            grad[k] += e;
        }
        loss
    }
}

fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

/// `ln(1 + e^z)` without overflow.
fn softplus(z: f64) -> f64 {
    if z > 0.0 {
        z + (-z).exp().ln_1p()
    } else {
        z.exp().ln_1p()
    }
}

impl Discriminator for LogisticDiscriminator {
    fn expert_probability(&self, batch: &Batch, out: &mut Vec<f32>) {
        out.clear();
        for i in 0..batch.len {
            let obs = &batch.obs[i * batch.obs_dim..(i + 1) * batch.obs_dim];
            let action = &batch.action[i * batch.action_dim..(i + 1) * batch.action_dim];
            out.push(sigmoid(self.logit(obs, action)) as f32);
        }
    }

    /// One gradient step on the mean cross-entropy of both batches (expert label 1, generated
    /// label 0); returns that loss before the step.
    fn update(&mut self, expert: &Batch, generated: &Batch) -> f32 {
        let n = expert.len + generated.len;
        if n == 0 {
            return 0.0;
        }
        let mut grad = vec![0.0; self.weights.len() + 1];
        let loss =
            self.accumulate(expert, 1.0, &mut grad) + self.accumulate(generated, 0.0, &mut grad);
        let scale = self.learning_rate / n as f64;
        let k = self.weights.len();
        for (w, g) in self.weights.iter_mut().zip(&grad[..k]) {
            *w -= scale * g;
        }
        self.bias -= scale * grad[k];
        (loss / n as f64) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::{FifoBank, Transition};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn batch_of(rows: &[([f32; 2], f32)]) -> Batch {
        let mut bank = FifoBank::new(rows.len()).unwrap();
        for (obs, a) in rows {
            bank.push(Transition {
                obs: obs.to_vec(),
                action: vec![*a],
                reward: 0.0,
                next_obs: obs.to_vec(),
                terminated: false,
                reached: false,
            })
            .unwrap();
        }
        let mut batch = Batch::new(2, 1);
        for t in bank.iter() {
            batch.push_row(t).unwrap();
        }
        batch
    }

    #[test]
    fn an_untrained_discriminator_says_one_half_and_its_first_loss_is_ln_2() {
        let mut d = LogisticDiscriminator::new(2, 1);
        let expert = batch_of(&[([0.1, 0.2], 1.0), ([0.3, -0.1], 0.8)]);
        let generated = batch_of(&[([0.0, 0.5], -1.0)]);
        let mut p = Vec::new();
        d.expert_probability(&expert, &mut p);
        assert_eq!(p, vec![0.5, 0.5]);
        let loss = d.update(&expert, &generated);
        assert!((f64::from(loss) - std::f64::consts::LN_2).abs() < 1e-7);
        // The first step moves the weights along the analytic gradient:
        // dL/dw = mean((p - y) x) with p = 1/2.
        let (actions, labels) = ([1.0, 0.8, -1.0], [1.0, 1.0, 0.0]);
        let grad: f64 = actions.iter().zip(labels).map(|(a, y)| (0.5 - y) * a).sum();
        let expected_action_weight = -0.5 * grad / 3.0;
        assert!((d.weights[2] - expected_action_weight).abs() < 1e-7);
    }

    #[test]
    fn the_discriminator_learns_to_tell_expert_actions_from_generated_ones() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let mut d = LogisticDiscriminator::new(2, 1);
        let draw = |rng: &mut ChaCha8Rng, expert: bool| -> Vec<([f32; 2], f32)> {
            (0..64)
                .map(|_| {
                    let obs = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
                    let a = if expert {
                        rng.random_range(0.5..1.0)
                    } else {
                        rng.random_range(-1.0..0.2)
                    };
                    (obs, a)
                })
                .collect()
        };
        let mut first = None;
        let mut last = 0.0;
        for _ in 0..300 {
            let e = batch_of(&draw(&mut rng, true));
            let g = batch_of(&draw(&mut rng, false));
            last = d.update(&e, &g);
            first.get_or_insert(last);
        }
        assert!(last < first.unwrap() * 0.5, "{first:?} -> {last}");
        let mut p = Vec::new();
        d.expert_probability(&batch_of(&[([0.0, 0.0], 0.9), ([0.0, 0.0], -0.9)]), &mut p);
        assert!(p[0] > 0.9 && p[1] < 0.1, "{p:?}");
    }

    #[test]
    fn the_loss_stays_finite_for_confident_discriminators() {
        let mut d = LogisticDiscriminator::new(2, 1);
        d.weights = vec![0.0, 0.0, 800.0];
        let loss = d.update(
            &batch_of(&[([0.0, 0.0], -1.0)]),
            &batch_of(&[([0.0, 0.0], 1.0)]),
        );
        assert!(loss.is_finite() && (loss - 800.0).abs() < 1e-3, "{loss}");
    }
}
