//! The learners' settings (paper defaults where the paper gives them) and errors.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::prior::ActionPrior;

/// The base off-policy algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// Deep deterministic policy gradient (Lillicrap et al. 2016).
    Ddpg,
    /// Twin delayed DDPG (Fujimoto et al. 2018).
    Td3,
    /// Soft actor-critic with a learned temperature (Haarnoja et al. 2018).
    Sac,
}

impl Algo {
    pub const ALL: [Algo; 3] = [Algo::Ddpg, Algo::Td3, Algo::Sac];

    pub fn name(self) -> &'static str {
        match self {
            Algo::Ddpg => "ddpg",
            Algo::Td3 => "td3",
            Algo::Sac => "sac",
        }
    }
}

impl fmt::Display for Algo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Algo {
    type Err = LearnerError;

    fn from_str(s: &str) -> Result<Algo, LearnerError> {
        Algo::ALL
            .into_iter()
            .find(|a| a.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| LearnerError::UnknownAlgo { name: s.to_owned() })
    }
}

/// Settings shared by the learners, and each algorithm's own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LearnerSettings {
    /// Hidden layer widths of every actor and critic.
    pub hidden: Vec<usize>,
    /// Adam learning rate of the actor (paper: 3e-4).
    pub actor_lr: f64,
    /// Adam learning rate of the critics (paper: 3e-4).
    pub critic_lr: f64,
    /// Discount factor (paper: 0.97).
    pub gamma: f64,
    /// Soft target update rate, `target <- tau * online + (1 - tau) * target` (0.005, the value
    /// of the TD3 and SAC papers; the paper does not give one).
    pub tau: f64,
    /// DDPG and TD3: standard deviation of the Gaussian exploration noise added to the actor's
    /// action (actions in `[-1, 1]`).
    pub exploration_noise: f64,
    /// TD3: standard deviation of the target policy smoothing noise.
    pub target_noise: f64,
    /// TD3: the smoothing noise is clipped to `[-target_noise_clip, target_noise_clip]`.
    pub target_noise_clip: f64,
    /// TD3: the actor and the targets update once every `policy_delay` critic updates.
    pub policy_delay: u64,
    /// SAC: the initial temperature alpha.
    pub initial_alpha: f64,
    /// SAC: Adam learning rate of log alpha.
    pub alpha_lr: f64,
    /// SAC: the entropy target; `None` means `-action_dim` (the SAC paper's heuristic).
    pub target_entropy: Option<f64>,
    /// Every actor's fixed action prior, `mu(s) = tanh(MLP(s) + P s)` (`crate::prior`; a
    /// departure from the paper). `None` (the default): plain MLP actors.
    pub action_prior: Option<ActionPrior>,
    /// With an action prior: the weight `alpha` of the critic's term against the residual's
    /// size in the actor loss (`actor::actor_objective`; 2.5, TD3+BC's value).
    pub residual_alpha: f64,
    /// Critic updates before any actor update (default 0). With an action prior the critic
    /// first learns the values of the prior's behaviour, so that the first actor gradients
    /// are not an untrained critic's.
    pub actor_burn_in: u64,
}

impl Default for LearnerSettings {
    fn default() -> Self {
        LearnerSettings {
            hidden: vec![256, 256],
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            gamma: 0.97,
            tau: 0.005,
            exploration_noise: 0.1,
            target_noise: 0.2,
            target_noise_clip: 0.5,
            policy_delay: 2,
            initial_alpha: 0.2,
            alpha_lr: 3e-4,
            target_entropy: None,
            action_prior: None,
            residual_alpha: 2.5,
            actor_burn_in: 0,
        }
    }
}

impl LearnerSettings {
    pub fn validate(&self) -> Result<(), LearnerError> {
        let bad = |name: &'static str, value: f64, reason: &'static str| {
            Err(LearnerError::InvalidSetting {
                name,
                value,
                reason,
            })
        };
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(
                "hidden",
                self.hidden.first().copied().unwrap_or(0) as f64,
                "at least one hidden layer, every width positive",
            );
        }
        for (name, value) in [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("alpha_lr", self.alpha_lr),
            ("initial_alpha", self.initial_alpha),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return bad(name, value, "must be finite and positive");
            }
        }
        if !(self.gamma >= 0.0 && self.gamma < 1.0) {
            return bad("gamma", self.gamma, "must lie in [0, 1)");
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", self.tau, "must lie in (0, 1]");
        }
        for (name, value) in [
            ("exploration_noise", self.exploration_noise),
            ("target_noise", self.target_noise),
            ("target_noise_clip", self.target_noise_clip),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return bad(name, value, "must be finite and non-negative");
            }
        }
        if !(self.residual_alpha.is_finite() && self.residual_alpha > 0.0) {
            return bad(
                "residual_alpha",
                self.residual_alpha,
                "must be finite and positive",
            );
        }
        if self.policy_delay == 0 {
            return bad("policy_delay", 0.0, "must be at least 1");
        }
        if let Some(h) = self.target_entropy {
            if !h.is_finite() {
                return bad("target_entropy", h, "must be finite");
            }
        }
        Ok(())
    }

    /// The action prior's `[action_dim, observation_dim]` matrix and its speed, when there is one (checked
    /// by [`super::learner::build_actor_critic`]; panics on a prior that does not fit).
    pub fn prior_matrix(&self, observation_dim: usize) -> Option<(Vec<f32>, f64)> {
        self.action_prior.as_ref().map(|p| {
            let m = p
                .matrix(observation_dim)
                .expect("the action prior was checked against the dimensions");
            (m, p.speed)
        })
    }
}

/// Why a learner could not be built or saved.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LearnerError {
    #[error("unknown algorithm {name:?} (expected ddpg, td3 or sac)")]
    UnknownAlgo { name: String },
    #[error("setting {name} = {value}: {reason}")]
    InvalidSetting {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error(
        "observation_dim and action_dim must be positive (got {observation_dim}, {action_dim})"
    )]
    ZeroDimension {
        observation_dim: usize,
        action_dim: usize,
    },
    #[error("demonstrations: {reason}")]
    Demonstrations { reason: &'static str },
    #[error("{problem}")]
    InvalidPrior { problem: String },
}

impl LearnerError {
    pub fn kind(&self) -> &'static str {
        match self {
            LearnerError::UnknownAlgo { .. } => "unknown_algo",
            LearnerError::InvalidSetting { .. } => "invalid_setting",
            LearnerError::ZeroDimension { .. } => "zero_dimension",
            LearnerError::Demonstrations { .. } => "demonstrations",
            LearnerError::InvalidPrior { .. } => "invalid_prior",
        }
    }
}
