//! Rewards: the paper's compound obstacle-avoidance reward (COR, eq. 10-15) and the sparse
//! baseline used by runs without COR.
//!
//! # COR
//! `r = k1 r_pose + k2 r_apf + k3 r_step` with
//! - `r_pose = -|p_tcp - p_goal| - phi * e_rot` (eq. 10),
//! - `r_apf = r_att + r_rep` (eq. 11), from `m1` = the minimum arm-obstacle distance (m) and
//!   `m2` = the TCP-goal distance (m):
//!   - `r_att = (1 - 4 m1 / c2) m2^2 - (1/c2 + c2 - 4 m1) m2 + 1` (eq. 12), through (0, 1) and
//!     (c2, 0), clamped to [0, 1];
//!   - `r_rep = (1 - 2 m2 / c1) m1^2 + (1/c1 - c1 + 2 m2) m1 - 1` for `m1 <= c1`, else 0
//!     (eq. 13 with the paper's `c2^-1` in the first factor read as `c1^-1`), through (0, -1) and
//!     (c1, 0), in [-1, 0];
//! - `r_step = -(t_step + 1) / N_step + 1/2` (eq. 14), `t_step` = 0 on an episode's first step.
//!
//! # Departures from the paper (also in docs/paper-notes.md)
//! - Orientation error: the paper sums absolute Euler-angle differences, which jump by 2 pi at
//!   the angle wrap and depend on the Euler convention. We use the rotation angle between the
//!   TCP and goal orientations (geodesic distance on SO(3), in [0, pi]): wrap-safe and
//!   convention-free; it is zero exactly when the paper's term is.
//! - `r_rep`: the printed first factor `1 - 2 c2^-1 m2` gives a curve that does not pass
//!   (c1, 0), which the text says it does; `1 - 2 c1^-1 m2` does, and keeps the stated range
//!   [-1, 0]. We use `c1^-1`.
//! - `r_att`: with c2 = 1.6 the printed curve dips below 0 inside the stated domain (about -0.24
//!   at m1 = 0, m2 = 1.11); its stated range [0, 1] holds exactly only for c2 = 1. We clamp it to
//!   [0, 1].
//! - Domains: `m1` is clamped to [0, c2/2] and `m2` to [0, c2], the domains the paper states
//!   (a penetrating arm has m1 = 0; a TCP beyond the goal's influence has m2 = c2).
//! - Terminal terms (not in the paper). Eq. 15 pays a negative reward on nearly every step and
//!   nothing after the episode ends, so a collision *ends the negative rewards*: a learner can
//!   prefer an early collision to a long approach. COR here adds, on the step that ends the
//!   episode:
//!   - on a collision, the **absorbing continuation**: the discounted eq.-15 rewards the arm would
//!     still collect if it stayed frozen at the colliding configuration until `N_step`
//!     (`sum_{k=1}^{N_step - t - 1} gamma^k r(t + k)`, `gamma` = [`CorSettings::terminal_discount`],
//!     the learner's discount), minus a fixed [`CorSettings::collision_penalty`]. Colliding is
//!     then never better than stopping just before the obstacle (zero actions pay the same
//!     frozen rewards without the penalty). `terminal_discount = 0` and `collision_penalty = 0`
//!     give the paper's eq. 15 back;
//!   - on reaching the goal, [`CorSettings::success_bonus`]: near the goal eq. 15 can be positive
//!     (at most `k2 + k3 / 2` = 0.1 per step: `r_pose <= 0`, `r_apf <= 1`, `r_step <= 1/2`), so
//!     hovering just outside the tolerance could pay up to `0.1 / (1 - gamma)` = 3.3 at
//!     gamma 0.97 while reaching ends the rewards. The default bonus, 5, makes reaching better.

use serde::{Deserialize, Serialize};

/// The COR weights and constants; defaults are the paper's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CorSettings {
    /// Weight of `r_pose` (default 1).
    pub k1: f64,
    /// Weight of `r_apf` (default 0.05).
    pub k2: f64,
    /// Weight of `r_step` (default 0.1).
    pub k3: f64,
    /// Obstacle influence radius (m, default 0.05).
    pub c1: f64,
    /// Goal influence range (m, default 1.6).
    pub c2: f64,
    /// Weight of the orientation error in `r_pose` (1/rad, default 0.97).
    pub phi: f64,
    /// Steps per episode in `r_step` (default 300).
    pub n_step: usize,
    /// Departure (see the module doc): subtracted on a colliding step, after the absorbing
    /// continuation (default 1, the sparse baseline's penalty).
    pub collision_penalty: f64,
    /// Departure: the discount of the absorbing continuation paid on a colliding step; set it to
    /// the learner's gamma (default 0.97, the paper's). 0 leaves the continuation out.
    pub terminal_discount: f64,
    /// Departure: added on the step that reaches the goal (default 5).
    pub success_bonus: f64,
}

impl Default for CorSettings {
    fn default() -> Self {
        CorSettings {
            k1: 1.0,
            k2: 0.05,
            k3: 0.1,
            c1: 0.05,
            c2: 1.6,
            phi: 0.97,
            n_step: 300,
            collision_penalty: 1.0,
            terminal_discount: 0.97,
            success_bonus: 5.0,
        }
    }
}

/// The sparse baseline: `success_bonus` when the goal is reached, `-collision_penalty` on a
/// collision, `step_penalty` subtracted on every step (default 0: the plain sparse reward).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SparseSettings {
    /// Reward of the step that reaches the goal (default 1).
    pub success_bonus: f64,
    /// Subtracted on the step that collides (default 1).
    pub collision_penalty: f64,
    /// Subtracted on every step (default 0).
    pub step_penalty: f64,
}

impl Default for SparseSettings {
    fn default() -> Self {
        SparseSettings {
            success_bonus: 1.0,
            collision_penalty: 1.0,
            step_penalty: 0.0,
        }
    }
}

/// Which reward an environment pays.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RewardSettings {
    /// The paper's COR (eq. 15).
    Cor(CorSettings),
    /// The sparse baseline (runs without `--cor`).
    Sparse(SparseSettings),
}

impl Default for RewardSettings {
    fn default() -> Self {
        RewardSettings::Cor(CorSettings::default())
    }
}

/// Why reward settings were rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RewardError {
    #[error("reward setting {name} = {value} must be {requirement}")]
    Invalid {
        name: &'static str,
        value: f64,
        requirement: &'static str,
    },
}

impl RewardError {
    /// A short machine-readable name of the error kind.
    pub fn kind(&self) -> &'static str {
        match self {
            RewardError::Invalid { .. } => "invalid_reward_settings",
        }
    }
}

fn check(
    name: &'static str,
    value: f64,
    ok: bool,
    requirement: &'static str,
) -> Result<(), RewardError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(RewardError::Invalid {
            name,
            value,
            requirement,
        })
    }
}

impl CorSettings {
    /// Rejects non-finite weights, non-positive c1, c2 and n_step, and c1 >= c2/2 (the
    /// repulsion must act inside the domain of m1).
    pub fn validate(&self) -> Result<(), RewardError> {
        check("k1", self.k1, true, "finite")?;
        check("k2", self.k2, true, "finite")?;
        check("k3", self.k3, true, "finite")?;
        check("phi", self.phi, self.phi >= 0.0, "finite and >= 0")?;
        check("c1", self.c1, self.c1 > 0.0, "finite and > 0")?;
        check("c2", self.c2, self.c2 > 0.0, "finite and > 0")?;
        check("c1", self.c1, self.c1 <= self.c2 / 2.0, "at most c2 / 2")?;
        check("n_step", self.n_step as f64, self.n_step > 0, "> 0")?;
        check("collision_penalty", self.collision_penalty, true, "finite")?;
        check(
            "terminal_discount",
            self.terminal_discount,
            (0.0..1.0).contains(&self.terminal_discount),
            "in [0, 1)",
        )?;
        check("success_bonus", self.success_bonus, true, "finite")?;
        Ok(())
    }

    /// `r_pose` (eq. 10): minus the position error (m) minus phi times the rotation angle (rad).
    pub fn r_pose(&self, position_error: f64, rotation_error: f64) -> f64 {
        -position_error - self.phi * rotation_error
    }

    /// `r_att` (eq. 12), with m1 clamped to [0, c2/2], m2 to [0, c2] and the value to [0, 1]
    /// (see the module doc: the printed curve leaves [0, 1] for c2 != 1).
    pub fn r_att(&self, m1: f64, m2: f64) -> f64 {
        let c2 = self.c2;
        let m1 = m1.clamp(0.0, c2 / 2.0);
        let m2 = m2.clamp(0.0, c2);
        let r = (1.0 - 4.0 * m1 / c2) * m2 * m2 - (1.0 / c2 + c2 - 4.0 * m1) * m2 + 1.0;
        // Departure: clamped to the paper's stated range [0, 1].
        r.clamp(0.0, 1.0)
    }

    /// `r_rep` (eq. 13, corrected), with m1 clamped to [0, c2/2] and m2 to [0, c2]; 0 beyond c1.
    pub fn r_rep(&self, m1: f64, m2: f64) -> f64 {
        let (c1, c2) = (self.c1, self.c2);
        let m1 = m1.clamp(0.0, c2 / 2.0);
        let m2 = m2.clamp(0.0, c2);
        if m1 > c1 {
            return 0.0;
        }
        // Departure: the paper prints 1 - 2 c2^-1 m2; only c1^-1 passes (c1, 0).
        (1.0 - 2.0 * m2 / c1) * m1 * m1 + (1.0 / c1 - c1 + 2.0 * m2) * m1 - 1.0
    }

    /// `r_apf = r_att + r_rep` (eq. 11).
    pub fn r_apf(&self, m1: f64, m2: f64) -> f64 {
        self.r_att(m1, m2) + self.r_rep(m1, m2)
    }

    /// `r_step` (eq. 14); `t_step` counts from 0 on an episode's first step.
    pub fn r_step(&self, t_step: usize) -> f64 {
        -((t_step as f64 + 1.0) / self.n_step as f64) + 0.5
    }

    /// Eq. 15 alone: `k1 r_pose + k2 r_apf + k3 r_step`, without the terminal terms.
    pub fn shaped(&self, inputs: &RewardInputs) -> f64 {
        self.k1 * self.r_pose(inputs.position_error, inputs.rotation_error)
            + self.k2 * self.r_apf(inputs.min_obstacle_distance, inputs.position_error)
            + self.k3 * self.r_step(inputs.t_step)
    }

    /// The absorbing continuation of a collision at `inputs` (see the module doc): the
    /// discounted eq.-15 rewards of staying at the colliding configuration on steps
    /// `t_step + 1 .. N_step - 1`.
    pub fn absorbing_continuation(&self, inputs: &RewardInputs) -> f64 {
        let gamma = self.terminal_discount;
        let (mut total, mut weight) = (0.0, 1.0);
        for t in inputs.t_step + 1..self.n_step {
            weight *= gamma;
            if weight < 1e-12 {
                break;
            }
            total += weight
                * self.shaped(&RewardInputs {
                    t_step: t,
                    ..*inputs
                });
        }
        total
    }

    /// The step's reward: eq. 15, plus on a colliding step the absorbing continuation minus
    /// the collision penalty, plus on a reaching step the success bonus (departures: see the
    /// module doc).
    pub fn reward(&self, inputs: &RewardInputs) -> f64 {
        let mut r = self.shaped(inputs);
        if inputs.collided {
            // Departure from the paper: without it an early collision ends the negative rewards.
            r += self.absorbing_continuation(inputs) - self.collision_penalty;
        } else if inputs.reached {
            // Departure from the paper: reaching must beat hovering just outside the tolerance.
            r += self.success_bonus;
        }
        r
    }
}

impl SparseSettings {
    /// Rejects non-finite values.
    pub fn validate(&self) -> Result<(), RewardError> {
        check("success_bonus", self.success_bonus, true, "finite")?;
        check("collision_penalty", self.collision_penalty, true, "finite")?;
        check("step_penalty", self.step_penalty, true, "finite")?;
        Ok(())
    }

    pub fn reward(&self, inputs: &RewardInputs) -> f64 {
        let mut r = -self.step_penalty;
        if inputs.reached {
            r += self.success_bonus;
        }
        if inputs.collided {
            r -= self.collision_penalty;
        }
        r
    }
}

impl RewardSettings {
    pub fn validate(&self) -> Result<(), RewardError> {
        match self {
            RewardSettings::Cor(c) => c.validate(),
            RewardSettings::Sparse(s) => s.validate(),
        }
    }

    /// The reward of one step.
    pub fn reward(&self, inputs: &RewardInputs) -> f64 {
        match self {
            RewardSettings::Cor(c) => c.reward(inputs),
            RewardSettings::Sparse(s) => s.reward(inputs),
        }
    }
}

/// What a step's reward depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardInputs {
    /// |p_tcp - p_goal| after the step (m); also m2 of eq. 12-13.
    pub position_error: f64,
    /// Rotation angle between the TCP and goal orientations after the step (rad).
    pub rotation_error: f64,
    /// m1 of eq. 12-13: the minimum arm-obstacle distance after the step (m; negative when
    /// penetrating, clamped to 0 by the formulas).
    pub min_obstacle_distance: f64,
    /// The step's index in its episode (0 on the first step).
    pub t_step: usize,
    /// The step reached the goal.
    pub reached: bool,
    /// The step collided.
    pub collided: bool,
}
