//! Expert demonstrations as data: a scene reference, the goal reached and a joint path, and
//! their conversion into environment transitions for the expert memory `M_E` of EDS.
//!
//! Demonstrations are made by prophet's own planner (`prophet_planner::demonstrations`) and
//! handed to the trainer as values or as a JSON file (`prophet.demonstrations/1`), so that this
//! crate never depends on the planner.
//!
//! # From a path to transitions
//! The arm environment's action is a bounded joint increment: `q += a_i * max_joint_step_i`,
//! `a` in `[-1, 1]`. A planned path's waypoints are further apart than one step, so the path is
//! first [`densify`]-ed: each joint-linear segment is cut into the fewest equal pieces whose
//! every joint moves at most its `max_joint_step`. Then each piece becomes one action, by a
//! function of `(q, q_next)` ([`bounded_increment`] by default: `a_i = (q_next_i - q_i) /
//! max_joint_step_i`), stepped through the environment, and every step is recorded as a
//! [`Transition`] with the environment's own observation, reward and outcome. The replay stops
//! at the first step the environment ends (it may report the goal reached a little before the
//! last waypoint: its tolerance is coarser than the planner's).

use std::path::{Path, PathBuf};

use crate::env::{Env, SceneSource};
use crate::environment::{Environment, Outcome};
use crate::memory::Transition;

/// The format tag of demonstration files.
pub const DEMONSTRATIONS_FORMAT: &str = "prophet.demonstrations/1";

/// Which scene a demonstration was planned in.
#[derive(Debug, Clone, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SceneRef {
    /// Generated scene `index` of a generator family (`prophet_safety::generate`, by its name:
    /// `table_low`, ...) from `seed`.
    Generated {
        family: String,
        seed: u64,
        index: u64,
    },
    /// A scene file (`prophet.scene/1`).
    File { path: PathBuf },
}

/// One expert demonstration: a collision-free joint path from the scene's start to a
/// configuration that reaches one of its goals.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Demonstration {
    pub scene: SceneRef,
    /// Index of the scene goal the path reaches (into the scene file's `goals`).
    pub goal: usize,
    /// Joint positions (rad, chain order), first = the scene's start, last = the goal
    /// configuration; joint-linear between waypoints.
    pub waypoints: Vec<Vec<f64>>,
    /// What made it: "optimizer", "sampler", with "+repair" when repaired.
    pub source: String,
}

/// A set of demonstrations, as written to and read from a file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemonstrationSet {
    /// [`DEMONSTRATIONS_FORMAT`].
    pub format: String,
    pub demonstrations: Vec<Demonstration>,
}

/// Why a demonstration could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DemoError {
    #[error("demonstration {index}: no waypoints")]
    Empty { index: usize },
    #[error("demonstration {index}: waypoint {waypoint} has {found} joints, expected {expected}")]
    DimensionMismatch {
        index: usize,
        waypoint: usize,
        expected: usize,
        found: usize,
    },
    #[error("demonstration {index}: waypoint {waypoint} joint {joint} is not finite")]
    NonFinite {
        index: usize,
        waypoint: usize,
        joint: usize,
    },
    #[error("max_joint_step must hold one value or one per joint ({dof}), each finite and > 0; got {given:?}")]
    InvalidStep { dof: usize, given: Vec<f64> },
    #[error("the environment acts on {env} joints, the demonstration has {demo}")]
    EnvironmentMismatch { env: usize, demo: usize },
    #[error("the action function returned {found} components, the environment takes {expected}")]
    ActionLength { expected: usize, found: usize },
    #[error("the environment's scenes do not include the demonstration's scene {scene:?}")]
    SceneNotInEnvironment { scene: SceneRef },
    #[error("goal {goal} of the demonstration's scene has no collision-free IK configuration in the environment")]
    GoalNotUsable { goal: usize },
    #[error("environment: {message}")]
    Environment { message: String },
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    #[error("{path}: not a demonstration file: {message}")]
    Format { path: PathBuf, message: String },
}

impl DemoError {
    /// A stable machine-readable name of the error's kind.
    pub fn kind(&self) -> &'static str {
        match self {
            DemoError::Empty { .. } => "empty",
            DemoError::DimensionMismatch { .. } => "dimension_mismatch",
            DemoError::NonFinite { .. } => "non_finite",
            DemoError::InvalidStep { .. } => "invalid_step",
            DemoError::EnvironmentMismatch { .. } => "environment_mismatch",
            DemoError::ActionLength { .. } => "action_length",
            DemoError::SceneNotInEnvironment { .. } => "scene_not_in_environment",
            DemoError::GoalNotUsable { .. } => "goal_not_usable",
            DemoError::Environment { .. } => "environment",
            DemoError::Io { .. } => "io",
            DemoError::Format { .. } => "format",
        }
    }
}

/// A demonstration replayed through an environment.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    /// One per environment step, in order.
    pub transitions: Vec<Transition>,
    /// How the last step ended; [`Outcome::Running`] when the path ran out before the
    /// environment ended the episode.
    pub outcome: Outcome,
    /// Steps of the densified path (the replay may stop earlier).
    pub planned_steps: usize,
}

impl Replay {
    /// The replay reached the goal without collision (its transitions are expert data).
    pub fn reached(&self) -> bool {
        self.outcome == Outcome::Reached
    }
}

impl Demonstration {
    /// Joints per waypoint.
    pub fn dof(&self) -> usize {
        self.waypoints.first().map_or(0, Vec::len)
    }

    /// Checks that there is a waypoint, that all have the same length and that every value is
    /// finite; `index` names the demonstration in the error.
    pub fn validate(&self, index: usize) -> Result<(), DemoError> {
        let dof = self.dof();
        if self.waypoints.is_empty() || dof == 0 {
            return Err(DemoError::Empty { index });
        }
        for (w, q) in self.waypoints.iter().enumerate() {
            if q.len() != dof {
                return Err(DemoError::DimensionMismatch {
                    index,
                    waypoint: w,
                    expected: dof,
                    found: q.len(),
                });
            }
            if let Some(joint) = q.iter().position(|v| !v.is_finite()) {
                return Err(DemoError::NonFinite {
                    index,
                    waypoint: w,
                    joint,
                });
            }
        }
        Ok(())
    }

    /// Replays the path through `env` with [`bounded_increment`] actions (open loop along the
    /// densified waypoints). See [`Demonstration::replay_with`].
    pub fn replay<E: Environment + ?Sized>(
        &self,
        env: &mut E,
        first_obs: Vec<f32>,
        max_joint_step: &[f64],
    ) -> Result<Replay, DemoError> {
        let steps = per_joint_steps(max_joint_step, self.dof())?;
        self.replay_with(env, first_obs, max_joint_step, |_, q, q_next| {
            bounded_increment(q, q_next, &steps)
        })
    }

    /// Replays the path through `env`, which the caller has already reset to this
    /// demonstration's scene, start and goal (the arm environment's `reset_to`), `first_obs`
    /// being the observation that reset returned. The path is densified for `max_joint_step`
    /// (one value for every joint or one per joint, the environment's setting) and each piece
    /// `(q, q_next)` becomes the action `action_of(env, q, q_next)` (the environment is passed
    /// so that the action can be computed from its actual state).
    pub fn replay_with<E, F>(
        &self,
        env: &mut E,
        first_obs: Vec<f32>,
        max_joint_step: &[f64],
        mut action_of: F,
    ) -> Result<Replay, DemoError>
    where
        E: Environment + ?Sized,
        F: FnMut(&E, &[f64], &[f64]) -> Vec<f32>,
    {
        self.validate(0)?;
        let dof = self.dof();
        if env.action_dim() != dof {
            return Err(DemoError::EnvironmentMismatch {
                env: env.action_dim(),
                demo: dof,
            });
        }
        let path = densify(&self.waypoints, max_joint_step)?;
        let planned_steps = path.len() - 1;
        let mut transitions = Vec::with_capacity(planned_steps);
        let mut obs = first_obs;
        let mut outcome = Outcome::Running;
        for pair in path.windows(2) {
            let action = action_of(env, &pair[0], &pair[1]);
            if action.len() != dof {
                return Err(DemoError::ActionLength {
                    expected: dof,
                    found: action.len(),
                });
            }
            let step = env.step(&action);
            outcome = step.outcome;
            transitions.push(Transition {
                obs,
                action,
                reward: step.reward,
                next_obs: step.observation.clone(),
                terminated: outcome.terminated(),
                reached: outcome == Outcome::Reached,
            });
            obs = step.observation;
            if outcome.done() {
                break;
            }
        }
        Ok(Replay {
            transitions,
            outcome,
            planned_steps,
        })
    }
}

impl Demonstration {
    /// Replays the demonstration in the arm environment: finds its scene among the
    /// environment's scenes (same generator family and seed and an index below the count, or
    /// the same scene file path) and its goal among that scene's usable goals, resets the
    /// environment to them ([`Env::reset_to`]) and steps it with bounded increments from the
    /// environment's actual joints to each densified waypoint (closed loop, so no drift).
    pub fn replay_in(&self, env: &mut Env) -> Result<Replay, DemoError> {
        let index = match (&env.config().scenes, &self.scene) {
            (
                SceneSource::Generated {
                    family,
                    seed,
                    count,
                    ..
                },
                SceneRef::Generated {
                    family: f,
                    seed: s,
                    index,
                },
            ) if family == f && seed == s && *index < *count as u64 => *index as usize,
            (SceneSource::Files { paths }, SceneRef::File { path }) => paths
                .iter()
                .position(|p| p == path)
                .ok_or_else(|| DemoError::SceneNotInEnvironment {
                    scene: self.scene.clone(),
                })?,
            _ => {
                return Err(DemoError::SceneNotInEnvironment {
                    scene: self.scene.clone(),
                })
            }
        };
        let env_error = |e: crate::env::EnvError| DemoError::Environment {
            message: e.to_string(),
        };
        // Load the scene to learn which of its goals the environment can use.
        env.reset_to(index, 0).map_err(env_error)?;
        let goal = env
            .scene()
            .goals
            .iter()
            .position(|(g, _)| *g == self.goal)
            .ok_or(DemoError::GoalNotUsable { goal: self.goal })?;
        let first = env.reset_to(index, goal).map_err(env_error)?;
        let steps = per_joint_steps(&env.config().max_joint_step, self.dof())?;
        self.replay_with(env, first, &steps.clone(), |env, _q, q_next| {
            bounded_increment(env.joints(), q_next, &steps)
        })
    }
}

impl DemonstrationSet {
    pub fn new(demonstrations: Vec<Demonstration>) -> Self {
        DemonstrationSet {
            format: DEMONSTRATIONS_FORMAT.to_string(),
            demonstrations,
        }
    }

    /// Replays every demonstration in the arm environment ([`Demonstration::replay_in`]), in
    /// order. Replays that did not reach the goal are returned too (check
    /// [`Replay::reached`] before using them as expert data); a demonstration whose scene or goal
    /// the environment does not hold is an error.
    pub fn replay_all_in(&self, env: &mut Env) -> Result<Vec<Replay>, DemoError> {
        self.demonstrations
            .iter()
            .map(|d| d.replay_in(env))
            .collect()
    }

    /// Pretty JSON with a final newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("demonstrations serialise");
        s.push('\n');
        s
    }

    /// Parses and validates a demonstration file's text (`path` names it in errors).
    pub fn from_json(text: &str, path: &Path) -> Result<Self, DemoError> {
        let set: DemonstrationSet = serde_json::from_str(text).map_err(|e| DemoError::Format {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        if set.format != DEMONSTRATIONS_FORMAT {
            return Err(DemoError::Format {
                path: path.to_path_buf(),
                message: format!(
                    "format is {:?}, expected {DEMONSTRATIONS_FORMAT:?}",
                    set.format
                ),
            });
        }
        for (i, d) in set.demonstrations.iter().enumerate() {
            d.validate(i)?;
        }
        Ok(set)
    }

    pub fn read(path: impl AsRef<Path>) -> Result<Self, DemoError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| DemoError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_json(&text, path)
    }

    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), DemoError> {
        let path = path.as_ref();
        std::fs::write(path, self.to_json()).map_err(|e| DemoError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }
}

/// Discounted returns `G_t = r_t + gamma G_{t+1}` of one episode's transitions, in order (for
/// fitting a critic to demonstrations: PAC's prophet initialisation). The return after the last
/// transition is 0: exact when it terminated (a reached replay); for a truncated episode the
/// tail beyond it is unknown and left out.
pub fn discounted_returns(transitions: &[Transition], gamma: f32) -> Vec<f32> {
    let mut out = vec![0.0f32; transitions.len()];
    let mut g = 0.0f64;
    for (o, t) in out.iter_mut().zip(transitions).rev() {
        g = f64::from(t.reward) + f64::from(gamma) * g;
        *o = g as f32;
    }
    out
}

/// `max_joint_step` as one value per joint (a single value applies to every joint).
pub fn per_joint_steps(max_joint_step: &[f64], dof: usize) -> Result<Vec<f64>, DemoError> {
    let ok = |v: &f64| v.is_finite() && *v > 0.0;
    let steps = match max_joint_step {
        [one] if ok(one) => vec![*one; dof],
        many if many.len() == dof && many.iter().all(ok) => many.to_vec(),
        _ => {
            return Err(DemoError::InvalidStep {
                dof,
                given: max_joint_step.to_vec(),
            })
        }
    };
    Ok(steps)
}

/// The waypoints with every joint-linear segment cut into the fewest equal pieces in which no
/// joint moves more than its `max_joint_step`: the first and every original waypoint are kept,
/// the inserted points lie on the segments.
pub fn densify(waypoints: &[Vec<f64>], max_joint_step: &[f64]) -> Result<Vec<Vec<f64>>, DemoError> {
    let Some(first) = waypoints.first() else {
        return Err(DemoError::Empty { index: 0 });
    };
    let steps = per_joint_steps(max_joint_step, first.len())?;
    let mut out = vec![first.clone()];
    for pair in waypoints.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        // A tiny slack keeps a segment of exactly k steps from becoming k + 1 by rounding.
        let pieces = a
            .iter()
            .zip(b)
            .zip(&steps)
            .map(|((x, y), s)| ((y - x).abs() / s * (1.0 - 1e-12)).ceil() as usize)
            .max()
            .unwrap_or(0);
        if pieces == 0 {
            continue; // repeated waypoint
        }
        for k in 1..pieces {
            let f = k as f64 / pieces as f64;
            out.push(a.iter().zip(b).map(|(x, y)| x + f * (y - x)).collect());
        }
        out.push(b.clone());
    }
    Ok(out)
}

/// The bounded-increment action from `q` to `q_next`: `(q_next_i - q_i) / step_i`, clamped to
/// `[-1, 1]` (a no-op clamp on a densified path).
pub fn bounded_increment(q: &[f64], q_next: &[f64], step: &[f64]) -> Vec<f32> {
    q.iter()
        .zip(q_next)
        .zip(step)
        .map(|((x, y), s)| ((y - x) / s).clamp(-1.0, 1.0) as f32)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::environment::Step;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_path(rng: &mut ChaCha8Rng, dof: usize) -> Vec<Vec<f64>> {
        let n = rng.random_range(1..6);
        (0..n)
            .map(|_| (0..dof).map(|_| rng.random_range(-3.0..3.0)).collect())
            .collect()
    }

    fn point_on_segment(p: &[f64], a: &[f64], b: &[f64]) -> bool {
        // p = a + f (b - a) for one f in [0, 1], every joint.
        let d: f64 = a.iter().zip(b).map(|(x, y)| (y - x).powi(2)).sum();
        if d == 0.0 {
            return p.iter().zip(a).all(|(x, y)| (x - y).abs() < 1e-12);
        }
        let f: f64 = p
            .iter()
            .zip(a)
            .zip(b)
            .map(|((p, a), b)| (p - a) * (b - a))
            .sum::<f64>()
            / d;
        (-1e-12..=1.0 + 1e-12).contains(&f)
            && p.iter()
                .zip(a)
                .zip(b)
                .all(|((p, a), b)| (a + f * (b - a) - p).abs() < 1e-9)
    }

    #[test]
    fn densified_paths_keep_every_waypoint_bound_every_step_and_stay_on_the_segments() {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        for case in 0..500 {
            let dof = rng.random_range(1..8);
            let path = random_path(&mut rng, dof);
            let steps: Vec<f64> = (0..dof).map(|_| rng.random_range(0.01..0.3)).collect();
            let dense = densify(&path, &steps).unwrap();
            assert_eq!(dense[0], path[0], "case {case}");
            assert_eq!(dense.last(), path.last(), "case {case}");
            for pair in dense.windows(2) {
                for j in 0..dof {
                    assert!(
                        (pair[1][j] - pair[0][j]).abs() <= steps[j] * (1.0 + 1e-9),
                        "case {case}"
                    );
                }
            }
            // Every original waypoint appears, in order; every point lies on its segment.
            let mut at = 0;
            for (w, q) in path.iter().enumerate() {
                let pos = dense[at..].iter().position(|p| p == q).expect("kept") + at;
                if w > 0 {
                    for p in &dense[at..=pos] {
                        assert!(point_on_segment(p, &path[w - 1], q), "case {case}");
                    }
                }
                at = pos;
            }
            // Fewest pieces: one per segment more would not be needed, one fewer would break
            // the bound.
            let expected: usize = path
                .windows(2)
                .map(|p| {
                    (0..dof)
                        .map(|j| ((p[1][j] - p[0][j]).abs() / steps[j]).ceil() as usize)
                        .max()
                        .unwrap()
                })
                .sum();
            assert_eq!(dense.len() - 1, expected, "case {case}");
        }
    }

    #[test]
    fn discounted_returns_sum_the_discounted_rewards_to_the_episodes_end() {
        let t = |r: f32| Transition {
            obs: vec![0.0],
            action: vec![0.0],
            reward: r,
            next_obs: vec![0.0],
            terminated: false,
            reached: false,
        };
        let episode = [t(1.0), t(1.0), t(1.0)];
        assert_eq!(discounted_returns(&episode, 0.5), vec![1.75, 1.5, 1.0]);
        let episode = [t(-1.0), t(0.0), t(10.0)];
        let g = discounted_returns(&episode, 0.97);
        assert!((g[0] - (-1.0 + 0.97f32.powi(2) * 10.0)).abs() < 1e-5);
        assert!(discounted_returns(&[], 0.9).is_empty());
    }

    #[test]
    fn a_segment_of_exactly_whole_steps_is_not_cut_once_more() {
        let dense = densify(&[vec![0.0, 0.0], vec![0.15, -0.05]], &[0.05]).unwrap();
        assert_eq!(dense.len(), 4);
    }

    #[test]
    fn bad_steps_are_rejected() {
        let path = [vec![0.0, 0.0]];
        for steps in [&[][..], &[0.0], &[-0.1], &[f64::NAN], &[0.1, 0.1, 0.1]] {
            assert_eq!(densify(&path, steps).unwrap_err().kind(), "invalid_step");
        }
        assert_eq!(densify(&[], &[0.1]).unwrap_err().kind(), "empty");
    }

    /// Free joints without obstacles: `q += a * step` clamped to +-3, reached within 1e-3 of
    /// `goal`, time limit `limit`. Observation = q, reward = -distance.
    struct FreeJoints {
        q: Vec<f64>,
        goal: Vec<f64>,
        step: Vec<f64>,
        t: usize,
        limit: usize,
        wall: Option<f64>,
    }

    impl FreeJoints {
        fn distance(&self) -> f64 {
            self.q
                .iter()
                .zip(&self.goal)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
        }
    }

    impl Environment for FreeJoints {
        fn observation_dim(&self) -> usize {
            self.q.len()
        }
        fn action_dim(&self) -> usize {
            self.q.len()
        }
        fn reset(&mut self) -> Vec<f32> {
            unreachable!("the tests set the start")
        }
        fn step(&mut self, action: &[f32]) -> Step {
            for ((q, a), s) in self.q.iter_mut().zip(action).zip(&self.step) {
                *q = (*q + f64::from(a.clamp(-1.0, 1.0)) * s).clamp(-3.0, 3.0);
            }
            self.t += 1;
            let outcome = if self.wall.is_some_and(|w| self.q[0] > w) {
                Outcome::Collided
            } else if self.distance() < 1e-3 {
                Outcome::Reached
            } else if self.t >= self.limit {
                Outcome::TimeLimit
            } else {
                Outcome::Running
            };
            Step {
                observation: self.q.iter().map(|&v| v as f32).collect(),
                reward: -self.distance() as f32,
                outcome,
            }
        }
    }

    fn demo(waypoints: Vec<Vec<f64>>) -> Demonstration {
        Demonstration {
            scene: SceneRef::Generated {
                family: "table_low".into(),
                seed: 0,
                index: 3,
            },
            goal: 0,
            waypoints,
            source: "optimizer".into(),
        }
    }

    fn env_at(start: &[f64], goal: &[f64], step: f64) -> FreeJoints {
        FreeJoints {
            q: start.to_vec(),
            goal: goal.to_vec(),
            step: vec![step; start.len()],
            t: 0,
            limit: 300,
            wall: None,
        }
    }

    #[test]
    fn a_replayed_demonstration_walks_the_environment_to_its_goal_in_bounded_steps() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for case in 0..50 {
            let mut path = random_path(&mut rng, 6);
            if path.len() < 2 {
                path.push(vec![0.5; 6]);
            }
            let goal = path.last().unwrap().clone();
            let mut env = env_at(&path[0], &goal, 0.05);
            env.limit = 10_000;
            let first: Vec<f32> = path[0].iter().map(|&v| v as f32).collect();
            let replay = demo(path.clone())
                .replay(&mut env, first.clone(), &[0.05])
                .unwrap();
            assert!(replay.reached(), "case {case}: {:?}", replay.outcome);
            let ts = &replay.transitions;
            assert_eq!(ts[0].obs, first);
            for pair in ts.windows(2) {
                assert_eq!(pair[0].next_obs, pair[1].obs, "case {case}");
            }
            assert!(ts.iter().flat_map(|t| &t.action).all(|a| a.abs() <= 1.0));
            assert!(ts.last().unwrap().terminated && ts.last().unwrap().reached);
            assert!(ts[..ts.len() - 1].iter().all(|t| !t.terminated));
            assert!(ts.len() <= replay.planned_steps);
            // Open loop in f32 actions: the environment ends within the goal tolerance.
            assert!(env.distance() < 1e-3, "case {case}");
        }
    }

    #[test]
    fn a_replay_stops_where_the_environment_ends_the_episode() {
        let path = vec![vec![0.0, 0.0], vec![1.0, 0.0]];
        let mut env = env_at(&path[0], &path[1], 0.1);
        env.wall = Some(0.55);
        let replay = demo(path.clone())
            .replay(&mut env, vec![0.0, 0.0], &[0.1])
            .unwrap();
        assert_eq!(replay.outcome, Outcome::Collided);
        assert_eq!(replay.transitions.len(), 6);
        assert_eq!(replay.planned_steps, 10);
        assert!(!replay.reached());

        let mut env = env_at(&path[0], &path[1], 0.1);
        env.limit = 4;
        let replay = demo(path).replay(&mut env, vec![0.0, 0.0], &[0.1]).unwrap();
        assert_eq!(replay.outcome, Outcome::TimeLimit);
        assert_eq!(replay.transitions.len(), 4);
        assert!(!replay.transitions[3].terminated);
    }

    #[test]
    fn a_closed_loop_action_function_sees_the_environment() {
        let path = vec![vec![0.0], vec![0.3]];
        let mut env = env_at(&path[0], &path[1], 0.1);
        let mut seen = Vec::new();
        let replay = demo(path)
            .replay_with(&mut env, vec![0.0], &[0.1], |env, _q, q_next| {
                seen.push(env.q[0]);
                bounded_increment(&env.q, q_next, &[0.1])
            })
            .unwrap();
        assert!(replay.reached());
        assert_eq!(seen.len(), 3);
        assert!((seen[2] - 0.2).abs() < 1e-7);
    }

    #[test]
    fn a_demonstration_of_another_arm_or_a_wrong_action_length_is_refused() {
        let mut env = env_at(&[0.0, 0.0], &[1.0, 1.0], 0.1);
        let three = demo(vec![vec![0.0; 3], vec![1.0; 3]]);
        assert_eq!(
            three.replay(&mut env, vec![0.0; 2], &[0.1]).unwrap_err(),
            DemoError::EnvironmentMismatch { env: 2, demo: 3 }
        );
        let two = demo(vec![vec![0.0; 2], vec![1.0; 2]]);
        let err = two
            .replay_with(&mut env, vec![0.0; 2], &[0.1], |_, _, _| vec![0.0])
            .unwrap_err();
        assert_eq!(err.kind(), "action_length");
    }

    #[test]
    fn demonstration_files_round_trip_and_bad_ones_are_rejected_with_the_reason() {
        let set = DemonstrationSet::new(vec![
            demo(vec![vec![0.0, 0.1], vec![0.2, 0.3]]),
            Demonstration {
                scene: SceneRef::File {
                    path: "scenes/x.json".into(),
                },
                ..demo(vec![vec![1.0, 2.0]])
            },
        ]);
        let p = Path::new("demos.json");
        let text = set.to_json();
        assert_eq!(DemonstrationSet::from_json(&text, p).unwrap(), set);
        assert!(text.contains("\"format\": \"prophet.demonstrations/1\""));
        assert!(text.contains("\"kind\": \"generated\""));

        let wrong_format = text.replace("prophet.demonstrations/1", "prophet.demos/0");
        assert_eq!(
            DemonstrationSet::from_json(&wrong_format, p)
                .unwrap_err()
                .kind(),
            "format"
        );
        let ragged = DemonstrationSet::new(vec![demo(vec![vec![0.0, 0.1], vec![0.2]])]).to_json();
        assert_eq!(
            DemonstrationSet::from_json(&ragged, p).unwrap_err(),
            DemoError::DimensionMismatch {
                index: 0,
                waypoint: 1,
                expected: 2,
                found: 1
            }
        );
        let empty = DemonstrationSet::new(vec![demo(vec![])]).to_json();
        assert_eq!(
            DemonstrationSet::from_json(&empty, p).unwrap_err().kind(),
            "empty"
        );
        let unknown = text.replace("\"source\"", "\"origin\"");
        assert_eq!(
            DemonstrationSet::from_json(&unknown, p).unwrap_err().kind(),
            "format"
        );
        // Non-finite values cannot come from JSON; validate catches them in values.
        let nan = demo(vec![vec![0.0, f64::NAN]]);
        assert_eq!(nan.validate(4).unwrap_err().kind(), "non_finite");
    }

    #[test]
    fn demonstration_files_are_written_and_read_back() {
        let dir = std::env::temp_dir().join(format!("prophet-demos-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("demos.json");
        let set = DemonstrationSet::new(vec![demo(vec![vec![0.25; 6], vec![-0.5; 6]])]);
        set.write(&path).unwrap();
        assert_eq!(DemonstrationSet::read(&path).unwrap(), set);
        std::fs::remove_file(&path).unwrap();
        assert_eq!(DemonstrationSet::read(&path).unwrap_err().kind(), "io");
        std::fs::remove_dir(&dir).unwrap();
    }
}
