//! DDPG (Lillicrap et al. 2016): a deterministic actor, one critic, both with soft-updated
//! targets; exploration by Gaussian action noise.

use rand_chacha::ChaCha8Rng;
use tch::{nn::VarStore, Tensor};

use super::actor::{actor_objective, DeterministicActor};
use super::batch::BatchTensors;
use super::critic::{CriticTarget, Critics};
use super::learner::{bootstrap, ActorCritic};
use super::noise::normal_tensor;
use super::settings::{Algo, LearnerSettings};

#[derive(Debug)]
pub struct Ddpg {
    settings: LearnerSettings,
    obs_dim: usize,
    action_dim: usize,
    actor: DeterministicActor,
    critics: Critics,
    /// Critic updates so far (for the actor's burn-in).
    critic_updates: u64,
}

impl Ddpg {
    /// A DDPG set seeded from `rng` (settings validated by the caller, see
    /// [`super::learner::build`]).
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        settings: LearnerSettings,
        rng: &mut ChaCha8Rng,
    ) -> Ddpg {
        let prior = settings.prior_matrix(obs_dim);
        let actor = DeterministicActor::new(
            obs_dim,
            &settings.hidden,
            action_dim,
            settings.actor_lr,
            prior.as_ref().map(|(m, speed)| (m.as_slice(), *speed)),
            rng,
        );
        let critics = Critics::new(
            1,
            obs_dim,
            action_dim,
            &settings.hidden,
            settings.critic_lr,
            rng,
        );
        Ddpg {
            settings,
            obs_dim,
            action_dim,
            actor,
            critics,
            critic_updates: 0,
        }
    }
}

/// `mu(s)` plus clipped Gaussian noise of standard deviation `sigma`.
pub(crate) fn noisy(mean: Tensor, sigma: f64, rng: &mut ChaCha8Rng) -> Tensor {
    let size = mean.size();
    let noise = normal_tensor(rng, size[0] as usize, size[1] as usize);
    (mean + noise * sigma).clamp(-1.0, 1.0)
}

impl ActorCritic for Ddpg {
    fn algo(&self) -> Algo {
        Algo::Ddpg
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
            let mean = self.actor.net.forward(obs);
            if explore {
                noisy(mean, self.settings.exploration_noise, rng)
            } else {
                mean
            }
        })
    }

    fn q_value(&self, obs: &Tensor, action: &Tensor) -> Tensor {
        tch::no_grad(|| self.critics.q_min(obs, action))
    }

    fn td_target(&self, batch: &BatchTensors, _rng: &mut ChaCha8Rng) -> Tensor {
        tch::no_grad(|| {
            let next_action = self.actor.target.forward(&batch.next_obs);
            let next_q = self.critics.target_min(&batch.next_obs, &next_action);
            bootstrap(batch, self.settings.gamma, &next_q)
        })
    }

    fn critic_step(&mut self, batch: &BatchTensors, targets: &[CriticTarget<'_>]) -> f64 {
        self.critics.step(&batch.obs, &batch.action, targets)
    }

    fn actor_step(&mut self, batch: &BatchTensors, _rng: &mut ChaCha8Rng) -> Option<f64> {
        self.critic_updates += 1;
        if self.critic_updates <= self.settings.actor_burn_in {
            // The critics' targets follow on their schedule; the actor waits.
            self.critics.soft_update(self.settings.tau);
            return None;
        }
        let (action, residual) = self.actor.net.forward_parts(&batch.obs);
        let q = &self.critics.q_all(&batch.obs, &action)[0];
        let loss = actor_objective(q, residual.as_ref(), self.settings.residual_alpha);
        self.actor.step(&loss);
        self.actor.soft_update(self.settings.tau);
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
        self.actor.net.forward(obs)
    }

    fn actor_optimiser_step(&mut self, loss: &Tensor) {
        self.actor.step(loss);
    }

    fn sync_targets(&mut self) {
        self.actor.soft_update(1.0);
        self.critics.soft_update(1.0);
    }
}
