//! Initialising an actor-critic set from expert demonstrations before RL (PAC's prophet is the
//! "expert strategy"): behaviour cloning for its actor and fitted discounted Monte-Carlo returns
//! for its critics.
//!
//! - Actor: `actor_steps` Adam steps (the set's own actor optimiser and learning rate) on
//!   `mean((mu(s) - a_demo)^2)` over uniform mini-batches of the demonstrations' (state,
//!   action) pairs (SAC: its deterministic action `tanh(m(s))`; the log-std head is left alone).
//! - Critics: `critic_steps` steps of the set's own critic step on `mean((Q(s, a) - G)^2)` for
//!   every Q network, `G_t = r_t + gamma G_{t+1}` the discounted return of each demonstration
//!   from its step `t` ([`discounted_returns`], gamma = the set's). Demonstrations that reached
//!   the goal end terminated, so their returns are exact.
//! - Then the targets are copied from the online networks, so that RL starts from the fitted
//!   set on both sides of its TD targets.
//!
//! # The copycat problem
//! The arm environment's observation ends with the previous action (`observation.rs`), and a
//! demonstration's consecutive actions are nearly equal: a clone fitted on them learns "repeat the
//! last action" (a tiny loss on the demonstrations), and closed loop it repeats its own first
//! action (the copycat problem of behaviour cloning with an action history). With
//! [`ImitationSettings::mask_previous_action`] (default on) the actor's behaviour-cloning inputs
//! have their last `action_dim` components replaced by uniform noise in [-1, 1] on every step,
//! so the clone cannot lean on them; the critics see the true observations.
//!
//! The losses before and after are measured on every demonstration transition (no gradient),
//! so a caller (and the tests) can check that the fit took.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use super::batch::BatchTensors;
use super::critic::CriticTarget;
use super::learner::ActorCritic;
use super::settings::LearnerError;
use crate::demos::discounted_returns;
use crate::memory::{Batch, Transition};

/// How the initialisation goes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImitationSettings {
    /// Behaviour-cloning steps of the actor (default 10,000: cloning the straight-line expert on
    /// table_medium from 100 of its episodes reached 13 of 60 goals closed loop after 2,000
    /// steps, 37 of 60 after 10,000, the expert itself about 2 in 3).
    pub actor_steps: usize,
    /// Fitted-return steps of the critics (default 2,000).
    pub critic_steps: usize,
    /// Rows per step, drawn uniformly with replacement (default 256).
    pub batch_size: usize,
    /// Replace the last `action_dim` observation components (the arm environment's previous
    /// action) of the actor's inputs by uniform noise in [-1, 1] (default true; see the module
    /// doc).
    pub mask_previous_action: bool,
}

impl Default for ImitationSettings {
    fn default() -> Self {
        ImitationSettings {
            actor_steps: 10_000,
            critic_steps: 2_000,
            batch_size: 256,
            mask_previous_action: true,
        }
    }
}

impl ImitationSettings {
    pub fn validate(&self) -> Result<(), LearnerError> {
        if self.batch_size == 0 {
            return Err(LearnerError::InvalidSetting {
                name: "imitation.batch_size",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        Ok(())
    }
}

/// What the initialisation did: the mean losses over every demonstration transition before
/// and after.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImitationReport {
    pub transitions: usize,
    /// `mean((mu(s) - a)^2)` over the demonstrations, per action component.
    pub actor_loss_before: f64,
    pub actor_loss_after: f64,
    /// `mean((Q(s, a) - G)^2)` over the demonstrations, the first Q network.
    pub critic_loss_before: f64,
    pub critic_loss_after: f64,
}

/// The demonstrations as one batch with the discounted returns in place of the rewards.
fn with_returns(episodes: &[Vec<Transition>], gamma: f32) -> Result<Batch, LearnerError> {
    let first = episodes
        .iter()
        .flatten()
        .next()
        .ok_or(LearnerError::Demonstrations {
            reason: "no demonstration transitions to learn from",
        })?;
    let rows = episodes.iter().map(Vec::len).sum();
    let mut batch = Batch::with_capacity(first.obs.len(), first.action.len(), rows);
    for episode in episodes {
        let returns = discounted_returns(episode, gamma);
        for (t, g) in episode.iter().zip(returns) {
            let mut row = t.as_ref();
            row.reward = g;
            batch
                .push_row(row)
                .map_err(|_| LearnerError::Demonstrations {
                    reason: "the demonstration transitions differ in their dimensions",
                })?;
        }
    }
    Ok(batch)
}

/// `n` rows of `all` drawn uniformly with replacement.
fn draw(all: &Batch, n: usize, rng: &mut ChaCha8Rng, out: &mut Batch) {
    out.reset(all.obs_dim, all.action_dim);
    for _ in 0..n {
        let i = rng.random_range(0..all.len);
        out.push_row(all.row(i).expect("index below len"))
            .expect("rows of the same bank");
    }
}

fn losses(set: &dyn ActorCritic, all: &BatchTensors) -> (f64, f64) {
    tch::no_grad(|| {
        let actor = (set.deterministic_action(&all.obs) - &all.action)
            .square()
            .mean(Kind::Float)
            .double_value(&[]);
        let q = set.q_value(&all.obs, &all.action);
        let critic = (q - &all.reward)
            .square()
            .mean(Kind::Float)
            .double_value(&[]);
        (actor, critic)
    })
}

/// Fits `set` to the demonstrations (`episodes`, each one demonstration's transitions in order);
/// see the module documentation.
pub fn initialise_from_demonstrations(
    set: &mut dyn ActorCritic,
    episodes: &[Vec<Transition>],
    settings: &ImitationSettings,
    rng: &mut ChaCha8Rng,
) -> Result<ImitationReport, LearnerError> {
    settings.validate()?;
    let all = with_returns(episodes, set.settings().gamma as f32)?;
    if (all.obs_dim, all.action_dim) != (set.observation_dim(), set.action_dim()) {
        return Err(LearnerError::Demonstrations {
            reason: "the demonstrations' observation or action length is not the learner's",
        });
    }
    let all_tensors = BatchTensors::from_batch(&all);
    let (actor_loss_before, critic_loss_before) = losses(set, &all_tensors);
    let mut rows = Batch::with_capacity(all.obs_dim, all.action_dim, settings.batch_size);
    for _ in 0..settings.actor_steps {
        draw(&all, settings.batch_size, rng, &mut rows);
        if settings.mask_previous_action {
            let (o, a) = (rows.obs_dim, rows.action_dim);
            for row in rows.obs.chunks_exact_mut(o) {
                for v in &mut row[o - a..] {
                    *v = rng.random_range(-1.0f32..=1.0);
                }
            }
        }
        let b = BatchTensors::from_batch(&rows);
        let loss = (set.deterministic_action(&b.obs) - &b.action)
            .square()
            .mean(Kind::Float);
        set.actor_optimiser_step(&loss);
    }
    for _ in 0..settings.critic_steps {
        draw(&all, settings.batch_size, rng, &mut rows);
        let b = BatchTensors::from_batch(&rows);
        set.critic_step(
            &b,
            &[CriticTarget {
                weight: 1.0,
                value: &b.reward,
                mask: None,
            }],
        );
    }
    set.sync_targets();
    let (actor_loss_after, critic_loss_after) = losses(set, &all_tensors);
    Ok(ImitationReport {
        transitions: all.len,
        actor_loss_before,
        actor_loss_after,
        critic_loss_before,
        critic_loss_after,
    })
}

/// Mean squared error of `set`'s deterministic actions against `actions` on `obs` (both
/// row-major), for checks outside training.
pub fn action_error(set: &dyn ActorCritic, obs: &[f32], actions: &[f32]) -> f64 {
    let (o, a) = (set.observation_dim() as i64, set.action_dim() as i64);
    let x = Tensor::from_slice(obs).view([-1, o]);
    let y = Tensor::from_slice(actions).view([-1, a]);
    tch::no_grad(|| {
        (set.deterministic_action(&x) - y)
            .square()
            .mean(Kind::Float)
            .double_value(&[])
    })
}
