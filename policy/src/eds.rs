//! EDS, the paper's amplifiable dual-memory sampling (section 3.2, Figure 2, eq. 9): an
//! exploration memory `M_L`, an expert memory `M_E` seeded with a few demonstrations and
//! amplified two ways, and a batch drawn from both with a weight on `M_E` that decays to zero.
//!
//! - [`dual`]: the split of eq. 9 ([`dual_split`]) and [`DualMemory`], which holds `M_L` and
//!   `M_E`, records the learner's transitions and draws its batches.
//! - [`filter`]: the episode recorder and the successful-trajectory filter (episodes of `M_L`
//!   that reach the goal without collision are copied to `M_E`).
//! - [`xgail`]: the xGAIL amplification: a discriminator `D(s, a)` between `M_E` and the generated
//!   memory `M_G`, a generator trained on the GAIL reward, and the flow of the generator's
//!   successful rollouts from `M_G` to `M_E`. The networks are traits ([`Discriminator`],
//!   [`Generator`]) so the tch networks of the learners plug in; [`logistic`] is a plain-Rust
//!   logistic-regression discriminator for tests and small problems.
//!
//! All banks are [`FifoBank`](crate::memory::FifoBank)s with the capacities of [`EdsSettings`].
//! The readings of the paper made here are listed in `docs/paper-notes.md`, section "EDS".
//!
//! # In a training loop
//! `M_E` starts from the demonstrations (the reached replays of
//! [`DemonstrationSet::replay_all_in`](crate::demos::DemonstrationSet::replay_all_in)); the loop
//! stores each transition with its outcome and draws each batch at its step, through
//! [`ReplayMemory`](crate::memory::ReplayMemory) exactly as it would with a plain bank:
//!
//! ```
//! use prophet_policy::eds::{DualMemory, EdsSettings};
//! use prophet_policy::memory::{Batch, ReplayMemory, Transition};
//! use prophet_policy::Outcome;
//! use rand::SeedableRng;
//!
//! let step_to = |x: f32, outcome: Outcome| Transition {
//!     obs: vec![x, 0.0],
//!     action: vec![0.5],
//!     reward: -1.0,
//!     next_obs: vec![x + 0.1, 0.0],
//!     terminated: outcome.terminated(),
//!     reached: outcome == Outcome::Reached,
//! };
//! let mut memory = DualMemory::new(&EdsSettings::default())?;
//! memory.add_expert(&[step_to(0.9, Outcome::Reached)])?; // a one-step "demonstration"
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
//! let mut batch = Batch::default();
//! for (step, outcome) in [Outcome::Running, Outcome::Running, Outcome::Reached].into_iter().enumerate() {
//!     memory.store(step_to(step as f32 * 0.1, outcome).as_ref(), outcome)?;
//!     memory.draw(&mut rng, step as u64, 8, &mut batch)?;
//! }
//! // Eq. 9 at t = 2: 4 rows from M_L, 4 from M_E, which now also holds the reached episode.
//! assert_eq!(batch.len, 8);
//! assert_eq!(memory.expert().len(), 1 + 3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod dual;
pub mod filter;
pub mod logistic;
pub mod xgail;

pub use dual::{dual_split, DualMemory, DualSplit};
pub use filter::{Episode, EpisodeRecorder};
pub use logistic::LogisticDiscriminator;
pub use xgail::{gail_reward, Discriminator, GailReward, Generator, RoundReport, XGail};

use crate::memory::MemoryError;

/// EDS settings. Every field has a documented default; see [`validate`](Self::validate).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EdsSettings {
    /// `T_s` of eq. 9: every `T_s` steps one row of the batch moves from `M_E` to `M_L`
    /// (default 3000, the paper's value). With a batch of `N` rows the expert share ends at step
    /// `N T_s / 2` (384,000 for N = 256).
    pub decay_steps: u64,
    /// Capacity of the exploration memory `M_L` in transitions (default 1,000,000).
    pub exploration_capacity: usize,
    /// Capacity of the expert memory `M_E` (default 100,000).
    pub expert_capacity: usize,
    /// Capacity of the generated memory `M_G` (default 100,000).
    pub generated_capacity: usize,
    /// Copy the learner's successful episodes from `M_L` to `M_E` (default true).
    pub filter_successes: bool,
    /// Generator (xGAIL) settings.
    pub xgail: XGailSettings,
}

impl Default for EdsSettings {
    fn default() -> Self {
        EdsSettings {
            decay_steps: 3000,
            exploration_capacity: 1_000_000,
            expert_capacity: 100_000,
            generated_capacity: 100_000,
            filter_successes: true,
            xgail: XGailSettings::default(),
        }
    }
}

/// xGAIL settings (one [`XGail::round`] = a rollout of the generator, then one discriminator
/// update and `generator_updates` generator updates).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct XGailSettings {
    /// Environment steps of the generator per round (default 300, one full episode at
    /// N_step = 300).
    pub rollout_steps: usize,
    /// Expert and generated rows per discriminator update, each (default 256).
    pub discriminator_batch: usize,
    /// Rows per generator update (default 256).
    pub generator_batch: usize,
    /// Generator updates per round (default 300, one per rollout step as in DAC).
    pub generator_updates: usize,
    /// The reward the generator learns from (default [`GailReward::LogitDifference`]).
    pub reward: GailReward,
}

impl Default for XGailSettings {
    fn default() -> Self {
        XGailSettings {
            rollout_steps: 300,
            discriminator_batch: 256,
            generator_batch: 256,
            generator_updates: 300,
            reward: GailReward::LogitDifference,
        }
    }
}

impl EdsSettings {
    /// Rejects zero decay steps and zero capacities or batch sizes.
    pub fn validate(&self) -> Result<(), EdsError> {
        let positive = |field: &'static str, v: u64| {
            if v == 0 {
                Err(EdsError::InvalidSettings {
                    field,
                    problem: "must be at least 1".into(),
                })
            } else {
                Ok(())
            }
        };
        positive("decay_steps", self.decay_steps)?;
        positive("exploration_capacity", self.exploration_capacity as u64)?;
        positive("expert_capacity", self.expert_capacity as u64)?;
        positive("generated_capacity", self.generated_capacity as u64)?;
        positive("xgail.rollout_steps", self.xgail.rollout_steps as u64)?;
        positive(
            "xgail.discriminator_batch",
            self.xgail.discriminator_batch as u64,
        )?;
        positive("xgail.generator_batch", self.xgail.generator_batch as u64)?;
        Ok(())
    }
}

/// Why an EDS operation could not be carried out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EdsError {
    #[error("invalid EDS setting {field}: {problem}")]
    InvalidSettings {
        field: &'static str,
        problem: String,
    },
    #[error(transparent)]
    Memory(#[from] MemoryError),
    #[error("the environment returned {found} action or observation components, expected {expected} ({what})")]
    EnvironmentMismatch {
        what: &'static str,
        expected: usize,
        found: usize,
    },
}

impl EdsError {
    /// A stable machine-readable name of the error's kind.
    pub fn kind(&self) -> &'static str {
        match self {
            EdsError::InvalidSettings { .. } => "invalid_settings",
            EdsError::Memory(e) => e.kind(),
            EdsError::EnvironmentMismatch { .. } => "environment_mismatch",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_settings_are_the_papers_and_valid() {
        let s = EdsSettings::default();
        assert_eq!(s.decay_steps, 3000);
        s.validate().unwrap();
    }

    #[test]
    fn zero_decay_steps_capacities_or_batches_are_rejected_by_name() {
        type Spoil = fn(&mut EdsSettings);
        let cases: [(&str, Spoil); 6] = [
            ("decay_steps", |s| s.decay_steps = 0),
            ("exploration_capacity", |s| s.exploration_capacity = 0),
            ("expert_capacity", |s| s.expert_capacity = 0),
            ("generated_capacity", |s| s.generated_capacity = 0),
            ("xgail.rollout_steps", |s| s.xgail.rollout_steps = 0),
            ("xgail.generator_batch", |s| s.xgail.generator_batch = 0),
        ];
        for (name, spoil) in cases {
            let mut s = EdsSettings::default();
            spoil(&mut s);
            match s.validate() {
                Err(EdsError::InvalidSettings { field, .. }) => assert_eq!(field, name),
                other => panic!("{name}: {other:?}"),
            }
        }
    }

    #[test]
    fn settings_round_trip_through_json_and_missing_fields_take_defaults() {
        let s: EdsSettings = serde_json::from_str(r#"{"decay_steps": 10}"#).unwrap();
        assert_eq!(s.decay_steps, 10);
        assert_eq!(s.expert_capacity, EdsSettings::default().expert_capacity);
        let text = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<EdsSettings>(&text).unwrap(), s);
        assert!(serde_json::from_str::<EdsSettings>(r#"{"decay": 10}"#).is_err());
    }
}
