//! SAC (Haarnoja et al. 2018, with the learned temperature of the follow-up paper): a
//! tanh-squashed Gaussian actor, twin critics with soft-updated targets (no target actor), and
//! alpha tuned towards an entropy target.

use rand_chacha::ChaCha8Rng;
use tch::{nn, nn::OptimizerConfig, nn::VarStore, Device, Kind, Tensor};

use super::actor::{actor_objective, GaussianActor};
use super::batch::BatchTensors;
use super::critic::{CriticTarget, Critics};
use super::learner::{bootstrap, ActorCritic};
use super::settings::{Algo, LearnerSettings};

#[derive(Debug)]
pub struct Sac {
    settings: LearnerSettings,
    obs_dim: usize,
    action_dim: usize,
    actor: GaussianActor,
    critics: Critics,
    /// Critic updates so far (for the actor's burn-in).
    critic_updates: u64,
    _alpha_vs: VarStore,
    log_alpha: Tensor,
    alpha_opt: nn::Optimizer,
    target_entropy: f64,
}

impl Sac {
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        settings: LearnerSettings,
        rng: &mut ChaCha8Rng,
    ) -> Sac {
        let prior = settings.prior_matrix(obs_dim);
        let actor = GaussianActor::new(
            obs_dim,
            &settings.hidden,
            action_dim,
            settings.actor_lr,
            prior.as_ref().map(|(m, speed)| (m.as_slice(), *speed)),
            rng,
        );
        let critics = Critics::new(
            2,
            obs_dim,
            action_dim,
            &settings.hidden,
            settings.critic_lr,
            rng,
        );
        let alpha_vs = VarStore::new(Device::Cpu);
        let log_alpha = alpha_vs.root().var(
            "log_alpha",
            &[1],
            nn::Init::Const(settings.initial_alpha.ln()),
        );
        let alpha_opt = nn::Adam::default()
            .build(&alpha_vs, settings.alpha_lr)
            .expect("Adam builds over a CPU var store");
        let target_entropy = settings.target_entropy.unwrap_or(-(action_dim as f64));
        Sac {
            settings,
            obs_dim,
            action_dim,
            actor,
            critics,
            critic_updates: 0,
            _alpha_vs: alpha_vs,
            log_alpha,
            alpha_opt,
            target_entropy,
        }
    }

    /// The current temperature.
    pub fn alpha(&self) -> f64 {
        self.log_alpha.exp().double_value(&[0])
    }
}

impl ActorCritic for Sac {
    fn algo(&self) -> Algo {
        Algo::Sac
    }
    fn observation_dim(&self) -> usize {
        self.obs_dim
    }
    fn action_dim(&self) -> usize {
        self.action_dim
    }
    fn settings(&self) -> &LearnerSettings {
        &self.settings
    }

    fn act_batch(&self, obs: &Tensor, explore: bool, rng: &mut ChaCha8Rng) -> Tensor {
        tch::no_grad(|| {
            if explore {
                self.actor.sample(obs, rng).action
            } else {
                self.actor.mean_action(obs)
            }
        })
    }

    fn q_value(&self, obs: &Tensor, action: &Tensor) -> Tensor {
        tch::no_grad(|| self.critics.q_min(obs, action))
    }

    fn td_target(&self, batch: &BatchTensors, rng: &mut ChaCha8Rng) -> Tensor {
        tch::no_grad(|| {
            let next = self.actor.sample(&batch.next_obs, rng);
            let alpha = self.log_alpha.exp();
            let next_v =
                self.critics.target_min(&batch.next_obs, &next.action) - alpha * next.log_prob;
            bootstrap(batch, self.settings.gamma, &next_v)
        })
    }

    fn critic_step(&mut self, batch: &BatchTensors, targets: &[CriticTarget<'_>]) -> f64 {
        self.critics.step(&batch.obs, &batch.action, targets)
    }

    fn actor_step(&mut self, batch: &BatchTensors, rng: &mut ChaCha8Rng) -> Option<f64> {
        self.critic_updates += 1;
        if self.critic_updates <= self.settings.actor_burn_in {
            // The critics' targets follow on their schedule; the actor waits.
            self.critics.soft_update(self.settings.tau);
            return None;
        }
        let alpha = self.log_alpha.exp().detach();
        let sample = self.actor.sample(&batch.obs, rng);
        let q = self.critics.q_min(&batch.obs, &sample.action);
        // -mean(q) through the prior-aware objective, plus the entropy term.
        let loss = (alpha * &sample.log_prob).mean(Kind::Float)
            + actor_objective(&q, sample.residual.as_ref(), self.settings.residual_alpha);
        self.actor.step(&loss);
        let alpha_loss =
            -(&self.log_alpha * (sample.log_prob.detach() + self.target_entropy)).mean(Kind::Float);
        self.alpha_opt.backward_step(&alpha_loss);
        self.critics.soft_update(self.settings.tau);
        Some(loss.double_value(&[]))
    }

    fn actor_store(&self) -> &VarStore {
        &self.actor.vs
    }

    fn critic_store(&self) -> &VarStore {
        &self.critics.vs
    }

    fn deterministic_action(&self, obs: &Tensor) -> Tensor {
        self.actor.mean_action(obs)
    }

    fn actor_optimiser_step(&mut self, loss: &Tensor) {
        self.actor.step(loss);
    }

    fn sync_targets(&mut self) {
        self.critics.soft_update(1.0);
    }
}
