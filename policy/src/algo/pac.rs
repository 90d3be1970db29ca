//! PAC, the prophet actor-critic (paper eq. 1-8), over any base learner: an original and a
//! prophet [`ActorCritic`] set of the same algorithm and architecture, each with its targets.
//!
//! - Action selection (eq. 1-3): `a_o = mu_o(s) + noise`, `a_p = mu_p(s) + noise` (each set's
//!   behaviour policy: DDPG/TD3 Gaussian noise, SAC a sample); the executed action is the one
//!   with the larger `Q_o(s, a) + Q_p(s, a)` (each set's [`ActorCritic::q_value`]: TD3 and SAC
//!   the minimum of their twins). Ties go to the original.
//! - Critic loss (eq. 5-7): `L = lambda1 L1 + lambda2 L2` for each set, `L1` the set's own TD
//!   loss against its target `y` (eq. 4), `L2` the prophet auxiliary loss masked by `1 - d_t`
//!   (`d_t = 1` where the TCP reached the goal). As printed, L2 compares two target values and
//!   carries no gradient; here each online critic regresses, besides its own target, onto the
//!   other set's detached target: `L2_o = mean((1 - d) (Q_o(s, a) - y_p)^2)` and symmetrically
//!   for the prophet (see docs/paper-notes.md).
//! - Delayed prophet updates (eq. 8): the original set updates on every step, the prophet set on
//!   every `prophet_every`-th (`n_f`; the paper's "0.97" cannot be a step count).
//! - Deterministic actions (evaluation): eq. 3 over the two deterministic actions `mu_o(s)` and
//!   `mu_p(s)` (no noise), or one set's alone ([`PacSettings::evaluation`]). The checkpoint's
//!   `actor.*` is the original's, the prophet's sits under `prophet.` (a caller that deploys one
//!   MLP chooses which, see `prophet train`).
//! - The prophet is the "expert strategy": [`Pac::initialise_prophet`] fits it to expert
//!   demonstrations before RL (behaviour cloning, fitted returns: `imitation.rs`).

use std::cell::Cell;

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::Tensor;

use super::batch::BatchTensors;
use super::critic::CriticTarget;
use super::imitation::{initialise_from_demonstrations, ImitationReport, ImitationSettings};
use super::learner::{act_one, build_actor_critic, set_tensors, ActorCritic, Learner, UpdateStats};
use super::settings::{Algo, LearnerError, LearnerSettings};
use crate::memory::Batch;

/// PAC's own settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PacSettings {
    /// Weight of each set's own TD loss L1 (paper: 1).
    pub lambda1: f64,
    /// Weight of the prophet auxiliary loss L2 (paper: 1; 0 is the ablation without it).
    pub lambda2: f64,
    /// `n_f`: the prophet set updates on every `prophet_every`-th update (at least 1).
    pub prophet_every: u64,
    /// Where deterministic actions come from (default: eq. 3 over both sets).
    pub evaluation: PacEvaluation,
}

/// Where PAC's deterministic (evaluation) actions come from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PacEvaluation {
    /// Eq. 3 over `mu_o(s)` and `mu_p(s)`.
    #[default]
    Selected,
    /// `mu_o(s)` alone.
    Original,
    /// `mu_p(s)` alone.
    Prophet,
}

impl Default for PacSettings {
    fn default() -> Self {
        PacSettings {
            lambda1: 1.0,
            lambda2: 1.0,
            prophet_every: 2,
            evaluation: PacEvaluation::Selected,
        }
    }
}

impl PacSettings {
    pub fn validate(&self) -> Result<(), LearnerError> {
        for (name, value) in [("lambda1", self.lambda1), ("lambda2", self.lambda2)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(LearnerError::InvalidSetting {
                    name,
                    value,
                    reason: "must be finite and non-negative",
                });
            }
        }
        if self.prophet_every == 0 {
            return Err(LearnerError::InvalidSetting {
                name: "prophet_every",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        Ok(())
    }
}

/// Which set's action was executed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Chosen {
    Original,
    Prophet,
}

/// Eq. 3: the candidate with the larger summed value; ties go to the original.
pub fn select(q_original_candidate: f64, q_prophet_candidate: f64) -> Chosen {
    if q_prophet_candidate > q_original_candidate {
        Chosen::Prophet
    } else {
        Chosen::Original
    }
}

/// The two sets and their update counter.
pub struct Pac {
    original: Box<dyn ActorCritic>,
    prophet: Box<dyn ActorCritic>,
    settings: PacSettings,
    updates: u64,
    prophet_updates: u64,
    /// Exploring actions taken from the prophet, and in all (interior mutability: `act` takes
    /// `&self`).
    prophet_chosen: Cell<u64>,
    explored: Cell<u64>,
}

impl std::fmt::Debug for Pac {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pac")
            .field("algo", &self.original.algo())
            .field("settings", &self.settings)
            .field("updates", &self.updates)
            .field("prophet_updates", &self.prophet_updates)
            .finish()
    }
}

impl Pac {
    /// Two sets of `algo`, the original built first from `rng`, then the prophet.
    pub fn new(
        algo: Algo,
        observation_dim: usize,
        action_dim: usize,
        learner: &LearnerSettings,
        settings: PacSettings,
        rng: &mut ChaCha8Rng,
    ) -> Result<Pac, LearnerError> {
        settings.validate()?;
        let original = build_actor_critic(algo, observation_dim, action_dim, learner, rng)?;
        let prophet = build_actor_critic(algo, observation_dim, action_dim, learner, rng)?;
        Ok(Pac::from_sets(original, prophet, settings))
    }

    /// PAC over two given sets (same algorithm and dimensions).
    pub fn from_sets(
        original: Box<dyn ActorCritic>,
        prophet: Box<dyn ActorCritic>,
        settings: PacSettings,
    ) -> Pac {
        assert_eq!(original.algo(), prophet.algo(), "PAC sets of one algorithm");
        assert_eq!(
            (original.observation_dim(), original.action_dim()),
            (prophet.observation_dim(), prophet.action_dim()),
            "PAC sets of the same dimensions"
        );
        Pac {
            original,
            prophet,
            settings,
            updates: 0,
            prophet_updates: 0,
            prophet_chosen: Cell::new(0),
            explored: Cell::new(0),
        }
    }

    pub fn original(&self) -> &dyn ActorCritic {
        self.original.as_ref()
    }

    pub fn prophet(&self) -> &dyn ActorCritic {
        self.prophet.as_ref()
    }

    /// Mutable access to the prophet set, to initialise it from demonstrations before RL.
    pub fn prophet_mut(&mut self) -> &mut dyn ActorCritic {
        self.prophet.as_mut()
    }

    /// Switches where deterministic actions come from (e.g. to evaluate each set alone).
    pub fn set_evaluation(&mut self, evaluation: PacEvaluation) {
        self.settings.evaluation = evaluation;
    }

    /// Updates of the prophet set so far (eq. 8's delayed counter).
    pub fn prophet_updates(&self) -> u64 {
        self.prophet_updates
    }

    /// Of the exploring actions so far, how many came from the prophet, and how many in all.
    pub fn prophet_share(&self) -> (u64, u64) {
        (self.prophet_chosen.get(), self.explored.get())
    }

    /// Fits the prophet set to expert demonstrations (each one demonstration's transitions in
    /// order) before RL: behaviour cloning for its actor, fitted discounted returns for its
    /// critics (`imitation.rs`).
    pub fn initialise_prophet(
        &mut self,
        demonstrations: &[Vec<crate::memory::Transition>],
        settings: &ImitationSettings,
        rng: &mut ChaCha8Rng,
    ) -> Result<ImitationReport, LearnerError> {
        initialise_from_demonstrations(self.prophet.as_mut(), demonstrations, settings, rng)
    }

    /// Eq. 1-3 for one observation: both candidates, each scored by `Q_o + Q_p`.
    pub fn candidates(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> (Vec<f32>, Vec<f32>, f64, f64) {
        self.candidates_of(obs, true, rng)
    }

    /// Eq. 1-3 with each set's behaviour policy (`explore`) or deterministic action.
    fn candidates_of(
        &self,
        obs: &[f32],
        explore: bool,
        rng: &mut ChaCha8Rng,
    ) -> (Vec<f32>, Vec<f32>, f64, f64) {
        let x = Tensor::from_slice(obs).view([1, obs.len() as i64]);
        tch::no_grad(|| {
            let a_o = self.original.act_batch(&x, explore, rng);
            let a_p = self.prophet.act_batch(&x, explore, rng);
            let score = |a: &Tensor| {
                (self.original.q_value(&x, a) + self.prophet.q_value(&x, a)).double_value(&[0, 0])
            };
            let (s_o, s_p) = (score(&a_o), score(&a_p));
            let v = |a: Tensor| Vec::<f32>::try_from(a.view([-1])).expect("a float action");
            (v(a_o), v(a_p), s_o, s_p)
        })
    }
}

impl Learner for Pac {
    fn algo(&self) -> Algo {
        self.original.algo()
    }

    fn observation_dim(&self) -> usize {
        self.original.observation_dim()
    }

    fn action_dim(&self) -> usize {
        self.original.action_dim()
    }

    fn hidden(&self) -> &[usize] {
        &self.original.settings().hidden
    }

    fn act(&self, obs: &[f32], explore: bool, rng: &mut ChaCha8Rng) -> Vec<f32> {
        if !explore {
            return match self.settings.evaluation {
                PacEvaluation::Original => act_one(self.original.as_ref(), obs, false, rng),
                PacEvaluation::Prophet => act_one(self.prophet.as_ref(), obs, false, rng),
                PacEvaluation::Selected => {
                    let (a_o, a_p, s_o, s_p) = self.candidates_of(obs, false, rng);
                    match select(s_o, s_p) {
                        Chosen::Original => a_o,
                        Chosen::Prophet => a_p,
                    }
                }
            };
        }
        let (a_o, a_p, s_o, s_p) = self.candidates(obs, rng);
        self.explored.set(self.explored.get() + 1);
        match select(s_o, s_p) {
            Chosen::Original => a_o,
            Chosen::Prophet => {
                self.prophet_chosen.set(self.prophet_chosen.get() + 1);
                a_p
            }
        }
    }

    fn update(&mut self, batch: &Batch, rng: &mut ChaCha8Rng) -> UpdateStats {
        let batch = BatchTensors::from_batch(batch);
        let y_o = self.original.td_target(&batch, rng);
        let y_p = self.prophet.td_target(&batch, rng);
        let not_reached = 1.0 - &batch.reached;
        let (l1, l2) = (self.settings.lambda1, self.settings.lambda2);
        let terms = |own: &Tensor, other: &Tensor| {
            vec![
                (l1, own.shallow_clone(), false),
                (l2, other.shallow_clone(), true),
            ]
        };
        let critic_loss = critic_step(
            self.original.as_mut(),
            &batch,
            terms(&y_o, &y_p),
            &not_reached,
        );
        let actor_loss = self.original.actor_step(&batch, rng);
        let mut policy_updates = u32::from(actor_loss.is_some());
        self.updates += 1;
        if self.updates.is_multiple_of(self.settings.prophet_every) {
            critic_step(
                self.prophet.as_mut(),
                &batch,
                terms(&y_p, &y_o),
                &not_reached,
            );
            if self.prophet.actor_step(&batch, rng).is_some() {
                policy_updates += 1;
            }
            self.prophet_updates += 1;
        }
        UpdateStats {
            critic_loss,
            actor_loss,
            policy_updates,
        }
    }

    fn named_tensors(&self) -> Vec<(String, Tensor)> {
        let mut out = set_tensors(self.original.as_ref(), "");
        out.extend(set_tensors(self.prophet.as_ref(), "prophet."));
        out
    }
}

/// One critic step of `set` on weighted terms; a term flagged `true` is masked by `mask`.
/// Terms of weight 0 are left out.
fn critic_step(
    set: &mut dyn ActorCritic,
    batch: &BatchTensors,
    terms: Vec<(f64, Tensor, bool)>,
    mask: &Tensor,
) -> f64 {
    let targets: Vec<CriticTarget<'_>> = terms
        .iter()
        .filter(|(w, _, _)| *w > 0.0)
        .map(|(weight, value, masked)| CriticTarget {
            weight: *weight,
            value,
            mask: masked.then_some(mask),
        })
        .collect();
    set.critic_step(batch, &targets)
}
