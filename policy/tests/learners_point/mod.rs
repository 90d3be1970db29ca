//! A small reaching task for the learner tests: a point in the plane moves by bounded
//! increments towards a goal. It exercises the learners on a problem with a known solution
//! (head straight for the goal) in a few thousand steps, independent of the arm environment.

use prophet_policy::{Environment, Outcome, Step};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Half-width of the square the point and goal live in.
const EXTENT: f32 = 1.0;
/// The largest move per step along each axis (action 1).
const MAX_MOVE: f32 = 0.1;
/// Reached when the point is this close to the goal.
pub const TOLERANCE: f32 = 0.1;
/// Episodes are truncated after this many steps.
pub const MAX_STEPS: usize = 50;

/// Observation: position, goal minus position (both in units of the extent).
/// Reward: minus the distance to the goal after the move (dense); reaching terminates.
#[derive(Debug)]
pub struct PointReach {
    rng: ChaCha8Rng,
    position: [f32; 2],
    goal: [f32; 2],
    steps: usize,
}

impl PointReach {
    pub fn new(seed: u64) -> PointReach {
        PointReach {
            rng: ChaCha8Rng::seed_from_u64(seed),
            position: [0.0; 2],
            goal: [0.0; 2],
            steps: 0,
        }
    }

    fn distance(&self) -> f32 {
        ((self.goal[0] - self.position[0]).powi(2) + (self.goal[1] - self.position[1]).powi(2))
            .sqrt()
    }

    fn observation(&self) -> Vec<f32> {
        vec![
            self.position[0] / EXTENT,
            self.position[1] / EXTENT,
            (self.goal[0] - self.position[0]) / EXTENT,
            (self.goal[1] - self.position[1]) / EXTENT,
        ]
    }
}

impl Environment for PointReach {
    fn observation_dim(&self) -> usize {
        4
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn reset(&mut self) -> Vec<f32> {
        loop {
            for i in 0..2 {
                self.position[i] = self.rng.random_range(-EXTENT..EXTENT);
                self.goal[i] = self.rng.random_range(-EXTENT..EXTENT);
            }
            if self.distance() > 2.0 * TOLERANCE {
                break;
            }
        }
        self.steps = 0;
        self.observation()
    }

    fn step(&mut self, action: &[f32]) -> Step {
        for (p, a) in self.position.iter_mut().zip(action) {
            *p = (*p + MAX_MOVE * a.clamp(-1.0, 1.0)).clamp(-EXTENT, EXTENT);
        }
        self.steps += 1;
        let distance = self.distance();
        let outcome = if distance < TOLERANCE {
            Outcome::Reached
        } else if self.steps >= MAX_STEPS {
            Outcome::TimeLimit
        } else {
            Outcome::Running
        };
        Step {
            observation: self.observation(),
            reward: -distance,
            outcome,
        }
    }
}
