//! Actors: the deterministic tanh actor of DDPG and TD3 (with its target network) and SAC's
//! tanh-squashed Gaussian actor.

use rand::Rng;
use tch::{nn, nn::Module, nn::OptimizerConfig, Device, Kind, Tensor};

use super::noise::normal_tensor;
use crate::nn::{Mlp, OutputActivation, SoftUpdate};

/// `mu(s) = tanh(MLP(s))` with a target copy and its optimiser.
#[derive(Debug)]
pub struct DeterministicActor {
    pub vs: nn::VarStore,
    pub net: Mlp,
    target_vs: nn::VarStore,
    pub target: Mlp,
    sync: SoftUpdate,
    opt: nn::Optimizer,
}

impl DeterministicActor {
    pub fn new<R: Rng + ?Sized>(
        obs_dim: usize,
        hidden: &[usize],
        action_dim: usize,
        lr: f64,
        prior: Option<(&[f32], f64)>,
        rng: &mut R,
    ) -> DeterministicActor {
        let dims = layer_dims(obs_dim, hidden, action_dim);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = with_prior(
            Mlp::new(&vs.root(), &dims, OutputActivation::Tanh, rng),
            &vs,
            prior,
        );
        let target_vs = nn::VarStore::new(Device::Cpu);
        let target = with_prior(
            Mlp::new(&target_vs.root(), &dims, OutputActivation::Tanh, rng),
            &target_vs,
            prior,
        );
        let sync = SoftUpdate::new(&vs, &target_vs);
        let opt = nn::Adam::default()
            .build(&vs, lr)
            .expect("Adam builds over a CPU var store");
        DeterministicActor {
            vs,
            net,
            target_vs,
            target,
            sync,
            opt,
        }
    }

    /// One gradient step on `loss` (a function of this actor's output).
    pub fn step(&mut self, loss: &Tensor) {
        self.opt.backward_step(loss);
    }

    pub fn soft_update(&self, tau: f64) {
        self.sync.update(tau);
    }

    /// The target network's store (for tests comparing online and target parameters).
    pub fn target_store(&self) -> &nn::VarStore {
        &self.target_vs
    }
}

/// `net` with the action prior `(P, speed)` (`P` `[action_dim, obs_dim]`, see `crate::prior`)
/// when given.
fn with_prior(net: Mlp, vs: &nn::VarStore, p: Option<(&[f32], f64)>) -> Mlp {
    match p {
        Some((p, speed)) => net.with_prior(&vs.root(), p, speed),
        None => net,
    }
}

/// The actor's loss from the critic's values `q` (`[n, 1]`) of its own actions: `-mean(q)`, or
/// with an action prior `-lambda mean(q) + mean(residual^2)`, `lambda = alpha / mean(|q|)`
/// (detached), `alpha` = [`LearnerSettings::residual_alpha`](super::LearnerSettings): the
/// TD3+BC form (Fujimoto and Gu 2021) with the prior in the role of the behaviour policy, so
/// that the learned correction stays small where the critic does not clearly prefer another
/// action (an untrained critic's gradient otherwise drives the correction to saturation within a
/// few hundred updates and the prior is lost).
pub fn actor_objective(q: &Tensor, residual: Option<&Tensor>, alpha: f64) -> Tensor {
    match residual {
        None => -q.mean(Kind::Float),
        Some(r) => {
            let lambda = alpha / q.abs().mean(Kind::Float).detach().clamp_min(1e-6);
            -(q.mean(Kind::Float) * lambda) + r.square().mean(Kind::Float)
        }
    }
}

/// `dims` of an MLP from `input` through `hidden` to `output`.
pub fn layer_dims(input: usize, hidden: &[usize], output: usize) -> Vec<usize> {
    std::iter::once(input)
        .chain(hidden.iter().copied())
        .chain(std::iter::once(output))
        .collect()
}

/// Bounds of SAC's log standard deviation (the SAC reference implementation's).
const LOG_STD_MIN: f64 = -20.0;
const LOG_STD_MAX: f64 = 2.0;

/// SAC's actor: `a = tanh(m(s) + sigma(s) * eps)`, `eps ~ N(0, I)`, with `m` the MLP's output
/// and `log sigma` a second linear head on the same last hidden layer. The deterministic action
/// is `tanh(m(s))`: the MLP alone with a tanh output, the checkpoint's actor layout.
#[derive(Debug)]
pub struct GaussianActor {
    pub vs: nn::VarStore,
    pub net: Mlp,
    pub log_std: nn::Linear,
    opt: nn::Optimizer,
    action_dim: usize,
}

/// An action sample and its log-density.
#[derive(Debug)]
pub struct Sample {
    /// `[n, action_dim]`, in `(-1, 1)`.
    pub action: Tensor,
    /// `[n, 1]`, log pi(a | s) including the tanh change of variables.
    pub log_prob: Tensor,
    /// With an action prior: the learned part of the mean's pre-activation (see
    /// [`actor_objective`]).
    pub residual: Option<Tensor>,
}

impl GaussianActor {
    pub fn new<R: Rng + ?Sized>(
        obs_dim: usize,
        hidden: &[usize],
        action_dim: usize,
        lr: f64,
        prior: Option<(&[f32], f64)>,
        rng: &mut R,
    ) -> GaussianActor {
        let dims = layer_dims(obs_dim, hidden, action_dim);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = with_prior(
            Mlp::new(&vs.root(), &dims, OutputActivation::Tanh, rng),
            &vs,
            prior,
        );
        let last_hidden = *hidden.last().expect("at least one hidden layer");
        let mut log_std = nn::linear(
            vs.root() / "log_std",
            last_hidden as i64,
            action_dim as i64,
            nn::LinearConfig::default(),
        );
        crate::nn::init::init_linear(&mut log_std, rng);
        let opt = nn::Adam::default()
            .build(&vs, lr)
            .expect("Adam builds over a CPU var store");
        GaussianActor {
            vs,
            net,
            log_std,
            opt,
            action_dim,
        }
    }

    /// Reparameterised samples for a batch of observations, with noise drawn from `rng`.
    pub fn sample<R: Rng + ?Sized>(&self, obs: &Tensor, rng: &mut R) -> Sample {
        let n = obs.size()[0] as usize;
        let features = self.net.features(obs);
        let (mean, residual) = self.net.head_parts(&features, obs);
        let log_std = self
            .log_std
            .forward(&features)
            .clamp(LOG_STD_MIN, LOG_STD_MAX);
        let eps = normal_tensor(rng, n, self.action_dim);
        let u = &mean + log_std.exp() * &eps;
        let action = u.tanh();
        // log N(u; mean, sigma) = -eps^2/2 - log sigma - log(2 pi)/2, per component;
        // log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), the stable form.
        let gauss = eps.square() * -0.5 - &log_std - 0.5 * (2.0 * std::f64::consts::PI).ln();
        let squash = (-&u * 2.0).softplus();
        let correction = (-&u - squash + std::f64::consts::LN_2) * 2.0;
        let log_prob = (gauss - correction).sum_dim_intlist([1i64].as_slice(), true, Kind::Float);
        Sample {
            action,
            log_prob,
            residual,
        }
    }

    /// The deterministic action `tanh(m(s))`.
    pub fn mean_action(&self, obs: &Tensor) -> Tensor {
        self.net.forward(obs)
    }

    pub fn step(&mut self, loss: &Tensor) {
        self.opt.backward_step(loss);
    }
}
