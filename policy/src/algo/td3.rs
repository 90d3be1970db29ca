//! TD3 (Fujimoto et al. 2018): DDPG with twin critics (the minimum in the target), target policy
//! smoothing (clipped noise on the target action) and delayed actor and target updates.

use rand_chacha::ChaCha8Rng;
use tch::{nn::VarStore, Tensor};

use super::actor::{actor_objective, DeterministicActor};
use super::batch::BatchTensors;
use super::critic::{CriticTarget, Critics};
use super::ddpg::noisy;
use super::learner::{bootstrap, ActorCritic};
use super::noise::normal_tensor;
use super::settings::{Algo, LearnerSettings};

#[derive(Debug)]
pub struct Td3 {
    settings: LearnerSettings,
    obs_dim: usize,
    action_dim: usize,
    actor: DeterministicActor,
    critics: Critics,
    /// Critic updates so far (the actor steps on every `policy_delay`-th).
    critic_updates: u64,
}

impl Td3 {
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        settings: LearnerSettings,
        rng: &mut ChaCha8Rng,
    ) -> Td3 {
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
            2,
            obs_dim,
            action_dim,
            &settings.hidden,
            settings.critic_lr,
            rng,
        );
        Td3 {
            settings,
            obs_dim,
            action_dim,
            actor,
            critics,
            critic_updates: 0,
        }
    }
}

impl ActorCritic for Td3 {
    fn algo(&self) -> Algo {
        Algo::Td3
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

    fn td_target(&self, batch: &BatchTensors, rng: &mut ChaCha8Rng) -> Tensor {
        tch::no_grad(|| {
            let clip = self.settings.target_noise_clip;
            let noise = (normal_tensor(rng, batch.len, self.action_dim)
                * self.settings.target_noise)
                .clamp(-clip, clip);
            let next_action = (self.actor.target.forward(&batch.next_obs) + noise).clamp(-1.0, 1.0);
            let next_q = self.critics.target_min(&batch.next_obs, &next_action);
            bootstrap(batch, self.settings.gamma, &next_q)
        })
    }

    fn critic_step(&mut self, batch: &BatchTensors, targets: &[CriticTarget<'_>]) -> f64 {
        self.critics.step(&batch.obs, &batch.action, targets)
    }

    fn actor_step(&mut self, batch: &BatchTensors, _rng: &mut ChaCha8Rng) -> Option<f64> {
        self.critic_updates += 1;
        if self.critic_updates % self.settings.policy_delay != 0 {
            return None;
        }
        if self.critic_updates <= self.settings.actor_burn_in {
            // The critics' targets follow on their schedule; the actor waits.
            self.critics.soft_update(self.settings.tau);
            return None;
        }
        let (action, residual) = self.actor.net.forward_parts(&batch.obs);
        let q1 = &self.critics.q_all(&batch.obs, &action)[0];
        let loss = actor_objective(q1, residual.as_ref(), self.settings.residual_alpha);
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
