//! The actor's action prior: a fixed skip from the observation's joint offset to the actor's
//! pre-activation output, `mu(s) = tanh(MLP(s) + prior(s))`, with
//! `prior(s) = atanh(k u / max(1, |u|_inf))` and `u = P s`.
//!
//! `P` is zero except `P[j][offset_start + j] = gain_j`, with `gain_j = joint_offset_scale /
//! max_joint_step_j`: `u_j = (q_goal - q)_j / max_joint_step_j`, the joint offset to the
//! nearest IK goal in units of the action's joint increment. With the MLP's output at zero, the
//! actor is the straight-line controller `a = k u / max(1, |u|_inf)`: along the straight joint-
//! space line to the goal, the joint with the largest offset at `k` ([`DEFAULT_SPEED`]) of its
//! step far from the goal, and `k` of the remaining offset near it (so it converges
//! geometrically). A per-joint saturation (`tanh(u_j)`) would not go straight: every joint at
//! full speed until it arrives, an axis-by-axis path that meets obstacles a straight segment
//! misses (measured on table_medium: 72 % of held-out episodes for it, while 87 % of the goals'
//! nearest IK configurations are reachable by a certified straight segment). `k < 1` keeps the
//! output tanh's slope at least `1 - k^2` everywhere, so the critic's gradient reaches the
//! learned correction. What the networks learn is the correction: going around obstacles,
//! choosing when not to go straight.
//!
//! # Departure from the paper
//! The paper's actors are plain MLPs from the observation to the action. Plain TD3 (prophet's
//! and stable-baselines3's, `tools/reference/td3_nd_reach_sb3.py`) does not learn a precise
//! six-dimensional reach within the paper's budgets (6-D point reaching: 0.00-0.02 success at
//! 8,000-30,000 steps), while the observation already carries the offset that solves the
//! unobstructed part of the task. The prior is residual policy learning (Silver et al. 2018,
//! "Residual Policy Learning"; Johannink et al. 2019, "Residual Reinforcement Learning for Robot
//! Control"): a fixed nominal controller plus a learned correction. It is general (any robot, any
//! scene: it reads only the observation and the environment's step size), it is fixed (not a
//! parameter the optimiser can change), and it is part of the checkpoint (`actor.prior.weight`,
//! a dense `[action_dim, observation_dim]` matrix, and `actor.prior.speed`, `[1]`), so PyTorch and the backend-free inference
//! compute the same actor. Off by default in [`crate::algo::LearnerSettings`]; `prophet train`
//! switches it on with `--prior` (off by default there too). See docs/paper-notes.md.

use serde::{Deserialize, Serialize};

/// Where the joint offset sits in the observation and how much of it makes one action unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionPrior {
    /// Index of the first joint-offset component in the observation.
    pub offset_start: usize,
    /// Per action component: pre-activation units per observation unit of joint offset.
    pub gains: Vec<f64>,
    /// `k` in (0, 1): the prior's largest action component far from the goal, and the fraction
    /// of the offset it moves near it (default [`DEFAULT_SPEED`]).
    pub speed: f64,
}

/// The default `k`: 0.9 of a joint step at full speed, where the output tanh keeps 1 - 0.81 =
/// 0.19 of its slope (a linear skip would saturate it at tens of units far from the goal, where
/// the correction then learns nothing).
pub const DEFAULT_SPEED: f64 = 0.9;

impl ActionPrior {
    /// The prior for an observation laid out as in [`crate::observation`] (`dof` joints: the
    /// offset starts at `dof + 6`), joint offsets scaled by `joint_offset_scale`, and actions of
    /// `max_joint_step` radians per unit (one value for every joint, or one per joint).
    pub fn joint_offset(dof: usize, joint_offset_scale: f64, max_joint_step: &[f64]) -> Self {
        let gains = (0..dof)
            .map(|j| {
                let step = if max_joint_step.len() == 1 {
                    max_joint_step[0]
                } else {
                    max_joint_step[j]
                };
                joint_offset_scale / step
            })
            .collect();
        ActionPrior {
            offset_start: dof + 6,
            gains,
            speed: DEFAULT_SPEED,
        }
    }

    /// The dense `[action_dim][observation_dim]` matrix `P`, row-major.
    pub fn matrix(&self, observation_dim: usize) -> Result<Vec<f32>, String> {
        let action_dim = self.gains.len();
        if self.offset_start + action_dim > observation_dim {
            return Err(format!(
                "action prior: offsets [{}, {}) do not fit an observation of {observation_dim}",
                self.offset_start,
                self.offset_start + action_dim
            ));
        }
        if let Some(g) = self.gains.iter().find(|g| !g.is_finite()) {
            return Err(format!("action prior: gain {g} is not finite"));
        }
        if !(self.speed > 0.0 && self.speed < 1.0) {
            return Err(format!(
                "action prior: speed {} must be in (0, 1)",
                self.speed
            ));
        }
        let mut p = vec![0.0f32; action_dim * observation_dim];
        for (j, g) in self.gains.iter().enumerate() {
            p[j * observation_dim + self.offset_start + j] = *g as f32;
        }
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_prior_moves_each_joint_by_its_offset_in_step_units() {
        let prior = ActionPrior::joint_offset(2, std::f64::consts::PI, &[0.05, 0.1]);
        let obs_dim = 2 + 6 + 2 + 3;
        let p = prior.matrix(obs_dim).unwrap();
        let mut obs = vec![0.0f32; obs_dim];
        // Offsets of 0.02 and -0.3 rad, scaled by pi as the observation does.
        obs[8] = (0.02 / std::f64::consts::PI) as f32;
        obs[9] = (-0.3 / std::f64::consts::PI) as f32;
        let pre: Vec<f32> = (0..2)
            .map(|j| (0..obs_dim).map(|i| p[j * obs_dim + i] * obs[i]).sum())
            .collect();
        assert!((pre[0] - 0.4).abs() < 1e-6, "{pre:?}");
        assert!((pre[1] + 3.0).abs() < 1e-6, "{pre:?}");
    }

    #[test]
    fn a_prior_that_does_not_fit_the_observation_is_refused() {
        let prior = ActionPrior::joint_offset(6, 1.0, &[0.05]);
        assert!(prior.matrix(17).is_err());
        assert!(prior.matrix(18).is_ok());
    }
}
