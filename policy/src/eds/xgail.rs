//! xGAIL, the expert-memory amplification of EDS (paper, section 3.2 and Figure 2): a
//! discriminator `D(s, a)` learns to tell expert pairs (from `M_E`) from generated ones (from the
//! generated memory `M_G`); a generator policy learns from the GAIL reward that `D` gives its
//! pairs; its rollouts go to `M_G`, and those that reach the goal without collision move on to
//! `M_E`, so a few demonstrations grow into many expert transitions.
//!
//! The paper names xGAIL without its details; our reading (see `docs/paper-notes.md`, "EDS"):
//! - Off-policy, as Discriminator-Actor-Critic (Kostrikov et al., 2019): the generator is an
//!   off-policy actor-critic updated from batches of `M_G` whose rewards are replaced by the GAIL
//!   reward of the current `D` at update time; `M_G` itself keeps the environment's reward, so
//!   that transitions promoted to `M_E` carry the task reward the main learner's critic learns.
//! - The GAIL reward is `log D - log(1 - D)` by default ([`GailReward::LogitDifference`]): it is
//!   negative where `D` calls a pair generated and positive where expert, so it does not pay the
//!   generator for merely staying alive (`-log(1 - D)` is always positive, which in a reaching
//!   task whose episodes end at the goal rewards not reaching it: the survival bias DAC points
//!   out). `-log(1 - D)` is available as [`GailReward::NegLogOneMinus`].
//! - Promoted rollouts are *copied* to `M_E`: they stay in `M_G` as the discriminator's generated
//!   samples until evicted (FIFO).
//! - `D`'s expert side is `M_E`: demonstrations, the filter's successful episodes and promoted
//!   rollouts alike.

use rand::Rng;

use super::filter::EpisodeRecorder;
use super::{EdsError, EdsSettings, XGailSettings};
use crate::environment::Environment;
use crate::memory::{Batch, FifoBank, Transition};

/// The reward the generator learns from, a function of `D(s, a)` (the discriminator's
/// probability that the pair is expert).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GailReward {
    /// `log D - log(1 - D)` (the logit of `D`): unbiased in sign, the default.
    LogitDifference,
    /// `-log(1 - D)`: always positive (GAIL's original form for the generator's cost).
    NegLogOneMinus,
}

/// Probabilities are clamped to `[GAIL_EPSILON, 1 - GAIL_EPSILON]` before the logarithms, so the
/// reward stays finite (about +-13.8 at most).
pub const GAIL_EPSILON: f32 = 1e-6;

/// The GAIL reward of a pair the discriminator gives probability `d` of being expert.
pub fn gail_reward(kind: GailReward, d: f32) -> f32 {
    let d = f64::from(d.clamp(GAIL_EPSILON, 1.0 - GAIL_EPSILON));
    let r = match kind {
        GailReward::LogitDifference => d.ln() - (1.0 - d).ln(),
        GailReward::NegLogOneMinus => -(1.0 - d).ln(),
    };
    r as f32
}

/// The discriminator `D(s, a)` of xGAIL (a tch network in training; anything in tests).
pub trait Discriminator {
    /// Writes `D(s, a)`, the probability that the pair is expert, for every row of `batch`
    /// (`obs` and `action`; the other fields are ignored) into `out` (cleared first).
    fn expert_probability(&self, batch: &Batch, out: &mut Vec<f32>);
    /// One update on expert rows (label 1) and generated rows (label 0); returns the loss.
    fn update(&mut self, expert: &Batch, generated: &Batch) -> f32;
}

/// The generator policy of xGAIL (an off-policy actor-critic in training).
pub trait Generator {
    /// The exploratory action for `obs`, each component in `[-1, 1]`, written into `action`
    /// (its length is the environment's action dimension).
    fn act(&mut self, obs: &[f32], action: &mut [f32]);
    /// One update from `batch`, whose `reward` holds the GAIL rewards.
    fn update(&mut self, batch: &Batch);
}

/// What one [`XGail::round`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RoundReport {
    /// Environment steps of the generator.
    pub steps: usize,
    /// Episodes that ended during the round.
    pub episodes: usize,
    /// Of those, the ones that reached the goal without collision.
    pub successes: usize,
    /// Transitions copied from `M_G` to `M_E`.
    pub promoted: usize,
    /// The discriminator's loss (`None` when it was not updated: `M_E` or `M_G` empty).
    pub discriminator_loss: Option<f32>,
    /// Generator updates made.
    pub generator_updates: usize,
    /// Mean GAIL reward over the generator's update batches (`None` without updates).
    pub mean_gail_reward: Option<f32>,
}

/// The generated memory `M_G` and the state of the generator's rollout.
#[derive(Debug, Clone)]
pub struct XGail {
    settings: XGailSettings,
    generated: FifoBank,
    recorder: EpisodeRecorder,
    /// The observation the generator acts on next (`None`: the environment needs a reset).
    obs: Option<Vec<f32>>,
    expert_batch: Batch,
    generated_batch: Batch,
    probabilities: Vec<f32>,
    promoted_total: u64,
}

impl XGail {
    /// An empty `M_G` with the capacity of `settings`.
    pub fn new(settings: &EdsSettings) -> Result<Self, EdsError> {
        settings.validate()?;
        Ok(XGail {
            settings: settings.xgail.clone(),
            generated: FifoBank::new(settings.generated_capacity)?,
            recorder: EpisodeRecorder::new(),
            obs: None,
            expert_batch: Batch::default(),
            generated_batch: Batch::default(),
            probabilities: Vec::new(),
            promoted_total: 0,
        })
    }

    /// `M_G`.
    pub fn generated(&self) -> &FifoBank {
        &self.generated
    }

    /// Transitions promoted to `M_E` so far.
    pub fn promoted(&self) -> u64 {
        self.promoted_total
    }

    /// One round: `rollout_steps` steps of the generator in `env` (episodes carry on across
    /// rounds), each transition stored in `M_G` with the environment's reward, every episode
    /// that reaches the goal without collision copied to `expert` (`M_E`); then, when both
    /// memories hold transitions, one discriminator update on `discriminator_batch` rows of each
    /// and `generator_updates` generator updates on `generator_batch` rows of `M_G` relabelled
    /// with the GAIL reward.
    pub fn round<E, D, G, R>(
        &mut self,
        env: &mut E,
        discriminator: &mut D,
        generator: &mut G,
        expert: &mut FifoBank,
        rng: &mut R,
    ) -> Result<RoundReport, EdsError>
    where
        E: Environment + ?Sized,
        D: Discriminator + ?Sized,
        G: Generator + ?Sized,
        R: Rng + ?Sized,
    {
        let mut report = RoundReport::default();
        let action_dim = env.action_dim();
        let obs_dim = env.observation_dim();
        let mut action = vec![0.0f32; action_dim];
        for _ in 0..self.settings.rollout_steps {
            let obs = match self.obs.take() {
                Some(obs) => obs,
                None => {
                    self.recorder.abandon();
                    env.reset()
                }
            };
            if obs.len() != obs_dim {
                return Err(EdsError::EnvironmentMismatch {
                    what: "observation",
                    expected: obs_dim,
                    found: obs.len(),
                });
            }
            generator.act(&obs, &mut action);
            for a in &mut action {
                *a = a.clamp(-1.0, 1.0);
            }
            let step = env.step(&action);
            let transition = Transition {
                obs,
                action: action.clone(),
                reward: step.reward,
                next_obs: step.observation.clone(),
                terminated: step.outcome.terminated(),
                reached: step.outcome == crate::Outcome::Reached,
            };
            self.generated.push(transition.clone())?;
            report.steps += 1;
            if let Some(episode) = self.recorder.record(transition, step.outcome) {
                report.episodes += 1;
                if episode.is_successful() {
                    report.successes += 1;
                    for t in episode.transitions {
                        expert.push(t)?;
                        report.promoted += 1;
                    }
                }
            } else {
                self.obs = Some(step.observation);
            }
        }
        self.promoted_total += report.promoted as u64;

        if expert.is_empty() || self.generated.is_empty() {
            return Ok(report);
        }
        expert.sample_into(
            rng,
            self.settings.discriminator_batch,
            &mut self.expert_batch,
        )?;
        self.generated.sample_into(
            rng,
            self.settings.discriminator_batch,
            &mut self.generated_batch,
        )?;
        report.discriminator_loss =
            Some(discriminator.update(&self.expert_batch, &self.generated_batch));

        let mut reward_sum = 0.0f64;
        let mut rows = 0usize;
        for _ in 0..self.settings.generator_updates {
            self.generated.sample_into(
                rng,
                self.settings.generator_batch,
                &mut self.generated_batch,
            )?;
            discriminator.expert_probability(&self.generated_batch, &mut self.probabilities);
            for (r, &d) in self
                .generated_batch
                .reward
                .iter_mut()
                .zip(&self.probabilities)
            {
                *r = gail_reward(self.settings.reward, d);
                reward_sum += f64::from(*r);
            }
            rows += self.generated_batch.len;
            generator.update(&self.generated_batch);
            report.generator_updates += 1;
        }
        if rows > 0 {
            report.mean_gail_reward = Some((reward_sum / rows as f64) as f32);
        }
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gail_rewards_match_their_formulas() {
        for d in [0.01f32, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99] {
            let df = f64::from(d);
            let logit = gail_reward(GailReward::LogitDifference, d);
            assert!(
                (f64::from(logit) - (df / (1.0 - df)).ln()).abs() < 1e-5,
                "{d}"
            );
            let neg = gail_reward(GailReward::NegLogOneMinus, d);
            assert!((f64::from(neg) + (1.0 - df).ln()).abs() < 1e-5, "{d}");
            assert!(neg > 0.0);
        }
        assert_eq!(gail_reward(GailReward::LogitDifference, 0.5), 0.0);
        assert!(gail_reward(GailReward::LogitDifference, 0.2) < 0.0);
    }

    #[test]
    fn the_gail_rewards_stay_finite_at_certain_discriminators() {
        for kind in [GailReward::LogitDifference, GailReward::NegLogOneMinus] {
            for d in [0.0f32, 1.0, -3.0, 7.0] {
                let r = gail_reward(kind, d);
                assert!(r.is_finite() && r.abs() < 14.0, "{kind:?} {d} -> {r}");
            }
        }
        assert!(gail_reward(GailReward::LogitDifference, 1.0) > 13.0);
        assert!(gail_reward(GailReward::LogitDifference, 0.0) < -13.0);
    }
}
