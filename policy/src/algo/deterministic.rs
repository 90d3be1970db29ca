//! DDPG and TD3: the deterministic-actor learners, one struct for both.
//!
//! - DDPG (Lillicrap et al. 2016): a deterministic actor, one critic, both with soft-updated
//!   targets; exploration by Gaussian action noise.
//! - TD3 (Fujimoto et al. 2018): DDPG with twin critics (the minimum in the target), target
//!   policy smoothing (clipped noise on the target action) and delayed actor and target updates
//!   (every `policy_delay`-th critic update).
//!
//! Everything else (the actor and its action prior, exploration, the critic step, the actor
//! objective, the burn-in, checkpoints) is the same code for both.

use rand_chacha::ChaCha8Rng;
use tch::{nn::VarStore, Tensor};

use super::actor::{actor_objective, DeterministicActor};
use super::batch::BatchTensors;
use super::critic::{CriticTarget, Critics};
use super::learner::{bootstrap, ActorCritic};
use super::noise::normal_tensor;
use super::settings::{Algo, LearnerSettings};

/// A DDPG or TD3 actor-critic set.
#[derive(Debug)]
pub struct Deterministic {
    algo: Algo,
    settings: LearnerSettings,
    obs_dim: usize,
    action_dim: usize,
    actor: DeterministicActor,
    critics: Critics,
    /// Critic updates so far (TD3's policy delay, the actor's burn-in).
    critic_updates: u64,
}

impl Deterministic {
    /// A DDPG set seeded from `rng` (settings validated by the caller, see
    /// [`super::learner::build`]).
    pub fn ddpg(
        obs_dim: usize,
        action_dim: usize,
        settings: LearnerSettings,
        rng: &mut ChaCha8Rng,
    ) -> Deterministic {
        Deterministic::new(Algo::Ddpg, obs_dim, action_dim, settings, rng)
    }

    /// A TD3 set seeded from `rng`.
    pub fn td3(
        obs_dim: usize,
        action_dim: usize,
        settings: LearnerSettings,
        rng: &mut ChaCha8Rng,
    ) -> Deterministic {
        Deterministic::new(Algo::Td3, obs_dim, action_dim, settings, rng)
    }

    fn new(
        algo: Algo,
        obs_dim: usize,
        action_dim: usize,
        settings: LearnerSettings,
        rng: &mut ChaCha8Rng,
    ) -> Deterministic {
        assert!(
            algo != Algo::Sac,
            "SAC has a Gaussian actor (sac.rs), not a deterministic one"
        );
        let prior = settings.prior_matrix(obs_dim);
        let actor = DeterministicActor::new(
            obs_dim,
            &settings.hidden,
            action_dim,
            settings.actor_lr,
            prior.as_ref().map(|(m, speed)| (m.as_slice(), *speed)),
            rng,
        );
        let twins = if algo == Algo::Td3 { 2 } else { 1 };
        let critics = Critics::new(
            twins,
            obs_dim,
            action_dim,
            &settings.hidden,
            settings.critic_lr,
            rng,
        );
        Deterministic {
            algo,
            settings,
            obs_dim,
            action_dim,
            actor,
            critics,
            critic_updates: 0,
        }
    }

    /// The actor steps on every this-many critic updates (DDPG: every one).
    fn policy_delay(&self) -> u64 {
        match self.algo {
            Algo::Td3 => self.settings.policy_delay,
            _ => 1,
        }
    }
}

/// `mu(s)` plus clipped Gaussian noise of standard deviation `sigma`.
pub(crate) fn noisy(mean: Tensor, sigma: f64, rng: &mut ChaCha8Rng) -> Tensor {
    let size = mean.size();
    let noise = normal_tensor(rng, size[0] as usize, size[1] as usize);
    (mean + noise * sigma).clamp(-1.0, 1.0)
}

impl ActorCritic for Deterministic {
    fn algo(&self) -> Algo {
        self.algo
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
            let next_action = self.actor.target.forward(&batch.next_obs);
            let next_action = match self.algo {
                // Target policy smoothing.
                Algo::Td3 => {
                    let clip = self.settings.target_noise_clip;
                    let noise = (normal_tensor(rng, batch.len, self.action_dim)
                        * self.settings.target_noise)
                        .clamp(-clip, clip);
                    (next_action + noise).clamp(-1.0, 1.0)
                }
                _ => next_action,
            };
            let next_q = self.critics.target_min(&batch.next_obs, &next_action);
            bootstrap(batch, self.settings.gamma, &next_q)
        })
    }

    fn critic_step(&mut self, batch: &BatchTensors, targets: &[CriticTarget<'_>]) -> f64 {
        self.critics.step(&batch.obs, &batch.action, targets)
    }

    fn actor_step(&mut self, batch: &BatchTensors, _rng: &mut ChaCha8Rng) -> Option<f64> {
        self.critic_updates += 1;
        if !self.critic_updates.is_multiple_of(self.policy_delay()) {
            return None;
        }
        if self.critic_updates <= self.settings.actor_burn_in {
            // The critics' targets follow on their schedule; the actor waits.
            self.critics.soft_update(self.settings.tau);
            return None;
        }
        let (action, residual) = self.actor.net.forward_parts(&batch.obs);
        // DDPG's one critic; TD3's first twin (the TD3 paper's actor objective).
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
