//! The learner interfaces: [`ActorCritic`], the pieces of one algorithm's update, and
//! [`Learner`], what the training loop drives.

use rand_chacha::ChaCha8Rng;
use tch::{nn::VarStore, Tensor};

use super::batch::BatchTensors;
pub use super::critic::CriticTarget;
use super::settings::{Algo, LearnerError, LearnerSettings};
use super::{Deterministic, Sac};
use crate::memory::Batch;

/// The losses of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    pub critic_loss: f64,
    /// `None` when the actor did not update on this step (TD3's policy delay).
    pub actor_loss: Option<f64>,
    /// Actor gradient steps made by this update over every set (0 or 1 for a plain learner;
    /// PAC adds the prophet's): the "effective policy updates" of the sample utilisation.
    pub policy_updates: u32,
}

/// One actor-critic set: an actor, its critics, their targets and optimisers.
///
/// The pieces are separate so that a composite learner (PAC) can weigh several targets in one
/// critic step and choose actions by several sets' critics.
pub trait ActorCritic {
    fn algo(&self) -> Algo;
    fn observation_dim(&self) -> usize;
    fn action_dim(&self) -> usize;
    fn settings(&self) -> &LearnerSettings;

    /// Actions `[n, action_dim]` for observations `[n, observation_dim]`, without gradient:
    /// the deterministic policy, or with `explore` the behaviour policy (DDPG and TD3: Gaussian
    /// noise, clipped to the action box; SAC: a sample of the squashed Gaussian).
    fn act_batch(&self, obs: &Tensor, explore: bool, rng: &mut ChaCha8Rng) -> Tensor;

    /// The value the set assigns to `(obs, action)`, `[n, 1]`, without gradient (DDPG: Q; TD3
    /// and SAC: the minimum of the twins).
    fn q_value(&self, obs: &Tensor, action: &Tensor) -> Tensor;

    /// The bootstrapped target `y = r + gamma (1 - terminated) V'(s')`, `[n, 1]`, without
    /// gradient (eq. 4 of the paper for this set).
    fn td_target(&self, batch: &BatchTensors, rng: &mut ChaCha8Rng) -> Tensor;

    /// One critic step on `sum_k weight_k mean(mask_k (Q(s, a) - y_k)^2)` over every Q network.
    fn critic_step(&mut self, batch: &BatchTensors, targets: &[CriticTarget<'_>]) -> f64;

    /// The actor's part of an update, once per critic step: an actor step and the soft target
    /// updates when due (every step, or every `policy_delay`-th for TD3). Returns the actor loss
    /// when the actor stepped.
    fn actor_step(&mut self, batch: &BatchTensors, rng: &mut ChaCha8Rng) -> Option<f64>;

    /// The actor's parameter store (`{i}.weight`, `{i}.bias`; SAC adds `log_std.*`).
    fn actor_store(&self) -> &VarStore;

    /// The online critics' parameter store (`{j}.{i}.weight`...).
    fn critic_store(&self) -> &VarStore;

    /// The deterministic action `[n, action_dim]` **with** gradient through the actor (for
    /// behaviour cloning: DDPG and TD3 `mu(s)`, SAC `tanh(m(s))`).
    fn deterministic_action(&self, obs: &Tensor) -> Tensor;

    /// One step of the actor's optimiser on `loss` (a function of [`Self::deterministic_action`]).
    fn actor_optimiser_step(&mut self, loss: &Tensor);

    /// Copies the online networks into their targets (after an initialisation outside RL).
    fn sync_targets(&mut self);
}

/// What the training loop needs of a learner.
pub trait Learner {
    fn algo(&self) -> Algo;
    fn observation_dim(&self) -> usize;
    fn action_dim(&self) -> usize;
    fn hidden(&self) -> &[usize];

    /// The action for one observation (deterministic, or exploring with `explore`).
    fn act(&self, obs: &[f32], explore: bool, rng: &mut ChaCha8Rng) -> Vec<f32>;

    /// One gradient update from a replay batch.
    fn update(&mut self, batch: &Batch, rng: &mut ChaCha8Rng) -> UpdateStats;

    /// Every parameter to checkpoint, by checkpoint name: `actor.{i}.weight` / `.bias` (the
    /// layout the backend-free inference reads), then other prefixes (`critic.`, `sac.`...).
    fn named_tensors(&self) -> Vec<(String, Tensor)>;
}

impl<T: ActorCritic> Learner for T {
    fn algo(&self) -> Algo {
        ActorCritic::algo(self)
    }

    fn observation_dim(&self) -> usize {
        ActorCritic::observation_dim(self)
    }

    fn action_dim(&self) -> usize {
        ActorCritic::action_dim(self)
    }

    fn hidden(&self) -> &[usize] {
        &self.settings().hidden
    }

    fn act(&self, obs: &[f32], explore: bool, rng: &mut ChaCha8Rng) -> Vec<f32> {
        act_one(self, obs, explore, rng)
    }

    fn update(&mut self, batch: &Batch, rng: &mut ChaCha8Rng) -> UpdateStats {
        let batch = BatchTensors::from_batch(batch);
        let y = self.td_target(&batch, rng);
        let critic_loss = self.critic_step(
            &batch,
            &[CriticTarget {
                weight: 1.0,
                value: &y,
                mask: None,
            }],
        );
        let actor_loss = self.actor_step(&batch, rng);
        UpdateStats {
            critic_loss,
            actor_loss,
            policy_updates: u32::from(actor_loss.is_some()),
        }
    }

    fn named_tensors(&self) -> Vec<(String, Tensor)> {
        set_tensors(self, "")
    }
}

/// [`ActorCritic::act_batch`] for one observation.
pub fn act_one<A: ActorCritic + ?Sized>(
    set: &A,
    obs: &[f32],
    explore: bool,
    rng: &mut ChaCha8Rng,
) -> Vec<f32> {
    assert_eq!(
        obs.len(),
        set.observation_dim(),
        "observation of the wrong length"
    );
    let x = Tensor::from_slice(obs).view([1, obs.len() as i64]);
    let a = tch::no_grad(|| set.act_batch(&x, explore, rng));
    Vec::<f32>::try_from(a.view([-1])).expect("a float action tensor")
}

/// A set's parameters under `prefix`: `{prefix}actor.{i}.*`, `{prefix}critic.{j}.{i}.*`, and
/// SAC's log-std head as `{prefix}sac.log_std.*` (kept out of `actor.` so that `actor.` holds
/// exactly the deterministic actor's layers).
pub fn set_tensors<A: ActorCritic + ?Sized>(set: &A, prefix: &str) -> Vec<(String, Tensor)> {
    let mut out: Vec<(String, Tensor)> = Vec::new();
    for (name, t) in set.actor_store().variables() {
        let name = match name.strip_prefix("log_std.") {
            Some(rest) => format!("{prefix}sac.log_std.{rest}"),
            None => format!("{prefix}actor.{name}"),
        };
        out.push((name, t));
    }
    for (name, t) in set.critic_store().variables() {
        out.push((format!("{prefix}critic.{name}"), t));
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// A set of the given algorithm, seeded from `rng`.
pub fn build_actor_critic(
    algo: Algo,
    observation_dim: usize,
    action_dim: usize,
    settings: &LearnerSettings,
    rng: &mut ChaCha8Rng,
) -> Result<Box<dyn ActorCritic>, LearnerError> {
    settings.validate()?;
    if observation_dim == 0 || action_dim == 0 {
        return Err(LearnerError::ZeroDimension {
            observation_dim,
            action_dim,
        });
    }
    if let Some(prior) = &settings.action_prior {
        if prior.gains.len() != action_dim {
            return Err(LearnerError::InvalidPrior {
                problem: format!(
                    "action prior has {} gains, the actions {action_dim} components",
                    prior.gains.len()
                ),
            });
        }
        prior
            .matrix(observation_dim)
            .map_err(|problem| LearnerError::InvalidPrior { problem })?;
    }
    let s = settings.clone();
    Ok(match algo {
        Algo::Ddpg => Box::new(Deterministic::ddpg(observation_dim, action_dim, s, rng)),
        Algo::Td3 => Box::new(Deterministic::td3(observation_dim, action_dim, s, rng)),
        Algo::Sac => Box::new(Sac::new(observation_dim, action_dim, s, rng)),
    })
}

/// A plain learner of the given algorithm, seeded from `rng`.
pub fn build(
    algo: Algo,
    observation_dim: usize,
    action_dim: usize,
    settings: &LearnerSettings,
    rng: &mut ChaCha8Rng,
) -> Result<Box<dyn Learner>, LearnerError> {
    Ok(Box::new(Plain(build_actor_critic(
        algo,
        observation_dim,
        action_dim,
        settings,
        rng,
    )?)))
}

/// A boxed set driven as a learner on its own.
struct Plain(Box<dyn ActorCritic>);

impl ActorCritic for Plain {
    fn algo(&self) -> Algo {
        self.0.algo()
    }
    fn observation_dim(&self) -> usize {
        self.0.observation_dim()
    }
    fn action_dim(&self) -> usize {
        self.0.action_dim()
    }
    fn settings(&self) -> &LearnerSettings {
        self.0.settings()
    }
    fn act_batch(&self, obs: &Tensor, explore: bool, rng: &mut ChaCha8Rng) -> Tensor {
        self.0.act_batch(obs, explore, rng)
    }
    fn q_value(&self, obs: &Tensor, action: &Tensor) -> Tensor {
        self.0.q_value(obs, action)
    }
    fn td_target(&self, batch: &BatchTensors, rng: &mut ChaCha8Rng) -> Tensor {
        self.0.td_target(batch, rng)
    }
    fn critic_step(&mut self, batch: &BatchTensors, targets: &[CriticTarget<'_>]) -> f64 {
        self.0.critic_step(batch, targets)
    }
    fn actor_step(&mut self, batch: &BatchTensors, rng: &mut ChaCha8Rng) -> Option<f64> {
        self.0.actor_step(batch, rng)
    }
    fn actor_store(&self) -> &VarStore {
        self.0.actor_store()
    }
    fn critic_store(&self) -> &VarStore {
        self.0.critic_store()
    }
    fn deterministic_action(&self, obs: &Tensor) -> Tensor {
        self.0.deterministic_action(obs)
    }
    fn actor_optimiser_step(&mut self, loss: &Tensor) {
        self.0.actor_optimiser_step(loss)
    }
    fn sync_targets(&mut self) {
        self.0.sync_targets()
    }
}

impl std::fmt::Debug for Plain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Plain({})", self.0.algo())
    }
}

/// `r + gamma (1 - terminated) v`, the common form of every target.
pub(crate) fn bootstrap(batch: &BatchTensors, gamma: f64, next_value: &Tensor) -> Tensor {
    &batch.reward + (1.0 - &batch.terminated) * next_value * gamma
}
