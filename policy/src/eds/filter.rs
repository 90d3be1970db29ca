//! The episode recorder and the successful-trajectory filter of EDS.
//!
//! The learner's transitions go to the exploration memory `M_L` one by one; the recorder keeps
//! the current episode beside them so that, when the episode ends, the filter can decide whether
//! it reached the goal without collision and, if so, the whole episode is copied to the expert
//! memory `M_E` (paper, section 3.2: "the successful trajectory filter screens high-quality data
//! from the exploration memory bank M_L to the expert memory bank M_E").

use crate::environment::Outcome;
use crate::memory::Transition;

/// A finished episode: its transitions in order and how it ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    pub transitions: Vec<Transition>,
    pub outcome: Outcome,
}

impl Episode {
    /// The episode reached the goal without collision: it ended [`Outcome::Reached`], its last
    /// transition is marked reached, and no transition before it terminated (a collision ends an
    /// episode, so a terminated transition that is not the reaching one is a collision).
    pub fn is_successful(&self) -> bool {
        let Some((last, before)) = self.transitions.split_last() else {
            return false;
        };
        self.outcome == Outcome::Reached
            && last.reached
            && last.terminated
            && before.iter().all(|t| !t.terminated)
    }
}

/// Collects the transitions of the episode under way.
#[derive(Debug, Clone, Default)]
pub struct EpisodeRecorder {
    current: Vec<Transition>,
}

impl EpisodeRecorder {
    pub fn new() -> Self {
        EpisodeRecorder::default()
    }

    /// Transitions of the episode under way.
    pub fn len(&self) -> usize {
        self.current.len()
    }

    pub fn is_empty(&self) -> bool {
        self.current.is_empty()
    }

    /// Records one transition with the outcome the environment reported for it; returns the
    /// finished episode when `outcome` ends it (reached, collided or time limit) and starts a new
    /// one.
    pub fn record(&mut self, transition: Transition, outcome: Outcome) -> Option<Episode> {
        self.current.push(transition);
        if outcome.done() {
            Some(Episode {
                transitions: std::mem::take(&mut self.current),
                outcome,
            })
        } else {
            None
        }
    }

    /// Drops the episode under way (the caller reset the environment mid-episode).
    pub fn abandon(&mut self) {
        self.current.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(x: f32, outcome: Outcome) -> (Transition, Outcome) {
        (
            Transition {
                obs: vec![x],
                action: vec![0.5],
                reward: -1.0,
                next_obs: vec![x + 1.0],
                terminated: outcome.terminated(),
                reached: outcome == Outcome::Reached,
            },
            outcome,
        )
    }

    #[test]
    fn the_recorder_returns_each_episode_when_it_ends_and_starts_the_next_empty() {
        let mut rec = EpisodeRecorder::new();
        let mut ended = Vec::new();
        let script = [
            Outcome::Running,
            Outcome::Running,
            Outcome::Reached,
            Outcome::Running,
            Outcome::Collided,
            Outcome::TimeLimit,
            Outcome::Running,
        ];
        for (i, &o) in script.iter().enumerate() {
            let (t, o) = step(i as f32, o);
            if let Some(e) = rec.record(t, o) {
                ended.push(e);
            }
        }
        let lens: Vec<usize> = ended.iter().map(|e| e.transitions.len()).collect();
        assert_eq!(lens, [3, 2, 1]);
        let outcomes: Vec<Outcome> = ended.iter().map(|e| e.outcome).collect();
        assert_eq!(
            outcomes,
            [Outcome::Reached, Outcome::Collided, Outcome::TimeLimit]
        );
        assert_eq!(ended[1].transitions[0].obs, vec![3.0]);
        assert_eq!(rec.len(), 1);
    }

    #[test]
    fn only_episodes_that_reach_the_goal_without_collision_are_successful() {
        let episode = |outcomes: &[Outcome]| {
            let mut rec = EpisodeRecorder::new();
            let mut last = None;
            for (i, &o) in outcomes.iter().enumerate() {
                let (t, o) = step(i as f32, o);
                last = rec.record(t, o);
            }
            last.expect("the script ends the episode")
        };
        use Outcome::*;
        assert!(episode(&[Running, Running, Reached]).is_successful());
        assert!(episode(&[Reached]).is_successful());
        assert!(!episode(&[Running, Collided]).is_successful());
        assert!(!episode(&[Running, TimeLimit]).is_successful());
        // An episode whose record contradicts its outcome (a collision flagged before the end)
        // is not trusted.
        let mut broken = episode(&[Running, Running, Reached]);
        broken.transitions[0].terminated = true;
        assert!(!broken.is_successful());
        let mut unmarked = episode(&[Running, Reached]);
        unmarked.transitions[1].reached = false;
        assert!(!unmarked.is_successful());
        assert!(!Episode {
            transitions: vec![],
            outcome: Reached
        }
        .is_successful());
    }
}
