//! The interface between learners and environments: continuous observations and actions,
//! with `terminated` (a true end of the task: goal reached, collision) kept apart from
//! `truncated` (the step limit), as Gymnasium does, so that learners bootstrap through
//! truncation and not through termination.

/// How an episode stands after a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Outcome {
    /// Still going.
    Running,
    /// The TCP reached the goal within tolerance (terminated).
    Reached,
    /// The arm touched an obstacle or itself (terminated).
    Collided,
    /// The step limit ended the episode (truncated).
    TimeLimit,
}

impl Outcome {
    /// The episode ended in the task's own terms (no bootstrapping past this step).
    pub fn terminated(self) -> bool {
        matches!(self, Outcome::Reached | Outcome::Collided)
    }

    /// The episode was cut by the step limit (bootstrap from the next observation).
    pub fn truncated(self) -> bool {
        matches!(self, Outcome::TimeLimit)
    }

    /// The episode is over, for whatever reason.
    pub fn done(self) -> bool {
        self != Outcome::Running
    }
}

/// One transition's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The observation after the action (normalised).
    pub observation: Vec<f32>,
    pub reward: f32,
    pub outcome: Outcome,
}

/// A seeded episodic environment with a continuous action box `[-1, 1]^action_dim`.
pub trait Environment {
    fn observation_dim(&self) -> usize;
    fn action_dim(&self) -> usize;
    /// Starts a new episode and returns its first observation.
    fn reset(&mut self) -> Vec<f32>;
    /// Applies `action` (each component in `[-1, 1]`; values outside are clamped).
    fn step(&mut self, action: &[f32]) -> Step;
}
