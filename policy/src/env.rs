//! The arm environment: a kinematic arm (any chain; the UR10 in the generated scenes) in a
//! scene, moved by bounded joint increments towards a TCP pose goal.
//!
//! # Episode
//! - `reset` picks the scene (resampled every [`EnvConfig::resample_every`] episodes, uniformly
//!   from the configured set), one of its goals (uniformly) and starts from the scene's start.
//!   Each goal's IK configurations that keep the scene clearance are computed once per scene
//!   (closed-form UR IK nearest the start, else damped least squares); the observation's joint
//!   offset is to the nearest of them. With [`GoalChoice::DirectFirst`] (the default) a goal
//!   whose straight joint segment from the start to some of its configurations is certified
//!   (`segment_is_safe` at the scene clearance) keeps only those configurations: the offset then
//!   points at a configuration the straight line reaches, which is what the planner tries first
//!   (a departure from the paper, which does not say which IK solution the goal is; see
//!   docs/paper-notes.md). A goal without one keeps all of them.
//! - `step(a)`: `a` is clamped to [-1, 1] (NaN counts as 0), `q += a_i * max_joint_step_i`,
//!   clamped to the joint limits. Then, in this order: **Collided** when the clearance is below
//!   [`EnvConfig::collision_margin`] (default 0: "clearance below zero"; arm-obstacle distances
//!   from the per-body features, self pairs from the safety crate's early-exit validity check);
//!   **Reached** when the TCP is within [`EnvConfig::position_tolerance`] and
//!   [`EnvConfig::orientation_tolerance`] of the goal; **TimeLimit** (truncated) after
//!   [`EnvConfig::max_steps`] = N_step = 300 steps. Only the configuration after each step is
//!   checked, not the motion between steps (the planner certifies policy paths segment by
//!   segment).
//! - The reward is COR (`reward.rs`, the paper's eq. 15) or the sparse baseline.
//!
//! # Obstacle complexity (paper Table 6)
//! The paper names low, medium and high complexity without defining them. [`Complexity`] maps
//! them onto the generator's table families: low = `table_low` (2-3 clutter obstacles of
//! 0.08-0.20 m), medium = `table_medium` (5-7 of 0.10-0.30 m), high = `table_high` (10-14 of
//! 0.12-0.40 m), each on the table fixture (see `prophet_safety::generate`).
//!
//! # Determinism
//! All randomness (scene, goal) comes from one `ChaCha8Rng` seeded with the `seed` of
//! [`Env::new`]; generated scenes are a pure function of (family, seed, index). Equal
//! (config, seed) and equal actions give equal observations, rewards and outcomes.

use std::path::PathBuf;
use std::sync::Arc;

use prophet_ik::{IkSolver, IkTolerances, NumericIk, NumericIkSettings, UrIk};
use prophet_safety::generate::{default_urdf, generate, Family, GeneratorSettings};
use prophet_safety::scene::GoalTarget;
use prophet_safety::{CollisionWorld, Scene};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::environment::{Environment, Outcome, Step};
use crate::observation::{
    observation_dim, GoalConfigurations, Measured, ObservationSettings, Observer,
};
use crate::reward::{RewardInputs, RewardSettings};

/// The paper's obstacle complexity levels (Table 6), mapped onto generator families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Complexity {
    Low,
    Medium,
    High,
}

impl Complexity {
    pub const ALL: [Complexity; 3] = [Complexity::Low, Complexity::Medium, Complexity::High];

    /// The generator family of this level (see the module doc).
    pub fn family(self) -> Family {
        match self {
            Complexity::Low => Family::TableLow,
            Complexity::Medium => Family::TableMedium,
            Complexity::High => Family::TableHigh,
        }
    }
}

/// Where an environment's scenes come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SceneSource {
    /// Scene files (`prophet.scene/1`).
    Files { paths: Vec<PathBuf> },
    /// Generated scenes `0..count` of a generator family (its name: `table_low`, ...,
    /// `window`) from `seed`, generated on first use and kept.
    Generated {
        family: String,
        seed: u64,
        count: usize,
        /// Keep at most this many clutter obstacles (those after the fixtures); `None`: all.
        #[serde(default)]
        max_clutter: Option<usize>,
    },
}

impl SceneSource {
    /// Generated scenes of a complexity level.
    pub fn complexity(level: Complexity, seed: u64, count: usize) -> Self {
        SceneSource::Generated {
            family: level.family().name().to_string(),
            seed,
            count,
            max_clutter: None,
        }
    }

    fn len(&self) -> usize {
        match self {
            SceneSource::Files { paths } => paths.len(),
            SceneSource::Generated { count, .. } => *count,
        }
    }
}

impl Default for SceneSource {
    fn default() -> Self {
        SceneSource::complexity(Complexity::Medium, 0, 100)
    }
}

/// The environment's configuration; serialisable so that a checkpoint's `policy.json` carries
/// it. Every field has a documented default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvConfig {
    /// Default: 100 generated `table_medium` scenes of seed 0.
    pub scenes: SceneSource,
    /// Episodes per scene before a new one is drawn (default 1: every episode).
    pub resample_every: usize,
    /// Joint increment (rad) of action 1: one value for every joint, or one per joint
    /// (default [0.05]).
    pub max_joint_step: Vec<f64>,
    /// N_step, the steps after which an episode is truncated (default 300).
    pub max_steps: usize,
    /// TCP position tolerance of the goal (m, default 0.02).
    pub position_tolerance: f64,
    /// TCP rotation-angle tolerance of the goal (rad, default 0.1).
    pub orientation_tolerance: f64,
    /// A step collides when the clearance falls below this (m, default 0).
    pub collision_margin: f64,
    pub reward: RewardSettings,
    pub observation: ObservationSettings,
    /// Which IK configurations of a goal the observation's offset may point at (default
    /// [`GoalChoice::DirectFirst`]).
    pub goal_choice: GoalChoice,
    /// Which usable goals episodes are drawn from (default [`GoalSet::All`]).
    pub goal_set: GoalSet,
}

/// Which of a scene's usable goals [`Env`]'s episodes draw from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalSet {
    /// Every usable goal.
    #[default]
    All,
    /// Only goals with no certified straight line from the start
    /// ([`LoadedScene::straight_line`]): the planner tries those lines first and runs the
    /// policy only on the other goals. Scenes without such a goal are drawn again.
    WithoutStraightLine,
}

/// Which of a goal's collision-free IK configurations the observation's joint offset may point
/// at (always the nearest of those kept, re-chosen every step).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalChoice {
    /// Every collision-free configuration.
    Nearest,
    /// Those whose straight joint segment from the scene's start is certified at the scene
    /// clearance, when there is one; else every collision-free configuration.
    DirectFirst,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            scenes: SceneSource::default(),
            resample_every: 1,
            max_joint_step: vec![0.05],
            max_steps: 300,
            position_tolerance: 0.02,
            orientation_tolerance: 0.1,
            collision_margin: 0.0,
            reward: RewardSettings::default(),
            observation: ObservationSettings::default(),
            goal_choice: GoalChoice::DirectFirst,
            goal_set: GoalSet::All,
        }
    }
}

/// Why an environment could not be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EnvError {
    #[error("invalid environment config: {problem}")]
    InvalidConfig { problem: String },
    #[error("scene {index}: {source}")]
    Scene {
        index: usize,
        source: prophet_safety::SceneError,
    },
    #[error("scene {index}: generation failed: {source}")]
    Generate {
        index: usize,
        source: prophet_safety::generate::GenerateError,
    },
    #[error("scene {index}: collision world: {source}")]
    World {
        index: usize,
        source: prophet_safety::SafetyError,
    },
    #[error("scene {index}: no goal has a collision-free IK configuration")]
    NoReachableGoal { index: usize },
    #[error("scene {index}: observation has {got} values, the first scene's has {expected} (robots, attachments and joint counts must agree)")]
    ObservationMismatch {
        index: usize,
        expected: usize,
        got: usize,
    },
}

impl EnvError {
    /// A short machine-readable name of the error kind.
    pub fn kind(&self) -> &'static str {
        match self {
            EnvError::InvalidConfig { .. } => "invalid_config",
            EnvError::Scene { .. } => "scene",
            EnvError::Generate { .. } => "generate",
            EnvError::World { .. } => "world",
            EnvError::NoReachableGoal { .. } => "no_reachable_goal",
            EnvError::ObservationMismatch { .. } => "observation_mismatch",
        }
    }
}

impl EnvConfig {
    /// Checks every field before anything is built.
    pub fn validate(&self) -> Result<(), EnvError> {
        let bad = |problem: String| Err(EnvError::InvalidConfig { problem });
        if self.scenes.len() == 0 {
            return bad("scenes: no scene (empty file list or count 0)".into());
        }
        if let SceneSource::Generated { family, .. } = &self.scenes {
            if let Err(e) = family.parse::<Family>() {
                return bad(format!("scenes.family: {e}"));
            }
        }
        if self.resample_every == 0 {
            return bad("resample_every must be > 0".into());
        }
        if self.max_joint_step.is_empty()
            || self
                .max_joint_step
                .iter()
                .any(|s| !(s.is_finite() && *s > 0.0))
        {
            return bad(format!(
                "max_joint_step {:?} must hold one or one-per-joint finite values > 0",
                self.max_joint_step
            ));
        }
        if self.max_steps == 0 {
            return bad("max_steps must be > 0".into());
        }
        for (name, v) in [
            ("position_tolerance", self.position_tolerance),
            ("orientation_tolerance", self.orientation_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} = {v} must be finite and > 0"));
            }
        }
        if !self.collision_margin.is_finite() {
            return bad(format!(
                "collision_margin = {} must be finite",
                self.collision_margin
            ));
        }
        self.reward
            .validate()
            .map_err(|e| EnvError::InvalidConfig {
                problem: e.to_string(),
            })?;
        self.observation
            .validate()
            .map_err(|problem| EnvError::InvalidConfig { problem })?;
        Ok(())
    }
}

/// A scene ready for episodes: the world and each usable goal with its IK configurations.
#[derive(Debug)]
pub struct LoadedScene {
    pub scene: Scene,
    pub world: CollisionWorld,
    /// Goals with at least one collision-free IK configuration, with their index in
    /// `scene.goals`.
    pub goals: Vec<(usize, GoalConfigurations)>,
    /// Per usable goal: whether the straight joint segment from the start to one of its
    /// configurations is certified at the scene clearance (whatever the goal choice). The
    /// planner tries exactly these lines first and runs the policy only on the other goals.
    pub straight_line: Vec<bool>,
}

impl LoadedScene {
    /// Builds the world and the goals' IK configurations (those that keep the scene clearance;
    /// with [`GoalChoice::DirectFirst`] only the directly reachable ones when there are any).
    pub fn new(scene: Scene, index: usize, target: GoalChoice) -> Result<Self, EnvError> {
        let world = CollisionWorld::from_scene(&scene)
            .map_err(|source| EnvError::World { index, source })?;
        let chain = world.chain().clone();
        let solver: Box<dyn IkSolver> = match UrIk::new(chain.clone(), IkTolerances::default()) {
            Ok(ur) => Box::new(ur),
            Err(_) => {
                let settings = NumericIkSettings {
                    max_solutions: 8,
                    ..NumericIkSettings::default()
                };
                Box::new(NumericIk::new(chain.clone(), settings).map_err(|e| {
                    EnvError::InvalidConfig {
                        problem: format!("scene {index}: numeric IK: {e}"),
                    }
                })?)
            }
        };
        let mut goals = Vec::new();
        let mut straight_line = Vec::new();
        for (g, goal) in scene.goals.iter().enumerate() {
            let (pose, configurations) = match &goal.target {
                GoalTarget::Pose(pose) => {
                    let configurations = match solver.solve(pose, Some(&scene.start)) {
                        Ok(solutions) => solutions
                            .iter()
                            .filter(|q| world.is_valid(q, scene.clearance))
                            .map(<[f64]>::to_vec)
                            .collect(),
                        Err(_) => Vec::new(),
                    };
                    (*pose, configurations)
                }
                GoalTarget::Joints(q) => {
                    let ok = chain.validate_joints(q).is_ok() && world.is_valid(q, scene.clearance);
                    (
                        chain.tcp_pose(q),
                        if ok { vec![q.clone()] } else { Vec::new() },
                    )
                }
            };
            let mut configurations = configurations;
            let direct: Vec<Vec<f64>> = configurations
                .iter()
                .filter(|q| {
                    world
                        .segment_is_safe(&scene.start, q, scene.clearance)
                        .is_safe()
                })
                .cloned()
                .collect();
            let has_line = !direct.is_empty();
            if target == GoalChoice::DirectFirst && has_line {
                configurations = direct;
            }
            if !configurations.is_empty() {
                straight_line.push(has_line);
                goals.push((
                    g,
                    GoalConfigurations {
                        pose,
                        configurations,
                    },
                ));
            }
        }
        if goals.is_empty() {
            return Err(EnvError::NoReachableGoal { index });
        }
        Ok(LoadedScene {
            scene,
            world,
            goals,
            straight_line,
        })
    }
}

/// The arm environment. See the module documentation.
#[derive(Debug)]
pub struct Env {
    config: EnvConfig,
    rng: ChaCha8Rng,
    scenes: Vec<Option<Arc<LoadedScene>>>,
    observer: Observer,
    dof: usize,
    observation_dim: usize,
    step_size: Vec<f64>,
    // Episode state.
    current: usize,
    goal: usize,
    episodes_on_scene: usize,
    q: Vec<f64>,
    previous_action: Vec<f32>,
    t: usize,
    done: bool,
    last: Option<Measured>,
    observation: Vec<f32>,
}

impl Env {
    /// An environment of `config` seeded with `seed`. Loads (or generates) the first scene to
    /// fix the dimensions; other scenes load on first use.
    pub fn new(config: EnvConfig, seed: u64) -> Result<Self, EnvError> {
        config.validate()?;
        let count = config.scenes.len();
        let mut env = Env {
            observer: Observer::new(config.observation),
            rng: ChaCha8Rng::seed_from_u64(seed),
            scenes: vec![None; count],
            dof: 0,
            observation_dim: 0,
            step_size: Vec::new(),
            current: 0,
            goal: 0,
            episodes_on_scene: 0,
            q: Vec::new(),
            previous_action: Vec::new(),
            t: 0,
            done: true,
            last: None,
            observation: Vec::new(),
            config,
        };
        let first = env.load(0)?;
        let dof = first.world.dof();
        let steps = &env.config.max_joint_step;
        if steps.len() != 1 && steps.len() != dof {
            return Err(EnvError::InvalidConfig {
                problem: format!(
                    "max_joint_step has {} values for {dof} joints (give 1 or {dof})",
                    steps.len()
                ),
            });
        }
        env.step_size = (0..dof)
            .map(|i| steps[if steps.len() == 1 { 0 } else { i }])
            .collect();
        env.dof = dof;
        env.observation_dim = observation_dim(dof, env.observer.feature_bodies(&first.world));
        env.previous_action = vec![0.0; dof];
        Ok(env)
    }

    /// Loads scene `index` (cached).
    fn load(&mut self, index: usize) -> Result<Arc<LoadedScene>, EnvError> {
        if let Some(s) = &self.scenes[index] {
            return Ok(s.clone());
        }
        let scene = match &self.config.scenes {
            SceneSource::Files { paths } => Scene::from_file(&paths[index])
                .map_err(|source| EnvError::Scene { index, source })?,
            SceneSource::Generated {
                family,
                seed,
                max_clutter,
                ..
            } => generated_scene(family, *seed, index, *max_clutter)?,
        };
        let loaded = Arc::new(LoadedScene::new(scene, index, self.config.goal_choice)?);
        if self.observation_dim != 0 {
            let got = observation_dim(
                loaded.world.dof(),
                self.observer.feature_bodies(&loaded.world),
            );
            if got != self.observation_dim {
                return Err(EnvError::ObservationMismatch {
                    index,
                    expected: self.observation_dim,
                    got,
                });
            }
        }
        self.scenes[index] = Some(loaded.clone());
        Ok(loaded)
    }

    /// Loads every scene now (otherwise each loads on first use), reporting the first failure.
    pub fn preload(&mut self) -> Result<(), EnvError> {
        for i in 0..self.scenes.len() {
            self.load(i)?;
        }
        Ok(())
    }

    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// The current scene (the first scene before the first reset).
    pub fn scene(&self) -> &LoadedScene {
        self.scenes[self.current]
            .as_deref()
            .expect("the current scene is loaded")
    }

    /// Index of the current goal among the current scene's usable goals
    /// ([`LoadedScene::goals`]).
    pub fn goal_index(&self) -> usize {
        self.goal
    }

    /// Index of the current scene in the configured set.
    pub fn scene_index(&self) -> usize {
        self.current
    }

    /// The current goal with its IK configurations.
    pub fn goal(&self) -> &GoalConfigurations {
        &self.scene().goals[self.goal].1
    }

    /// The current joint configuration.
    pub fn joints(&self) -> &[f64] {
        &self.q
    }

    /// Steps taken in the current episode.
    pub fn steps(&self) -> usize {
        self.t
    }

    /// What the last reset or step measured (TCP, errors, obstacle distance).
    pub fn measured(&self) -> Option<&Measured> {
        self.last.as_ref()
    }

    /// Starts an episode on scene `index` and goal `goal` (an index into the scene's usable
    /// goals, [`LoadedScene::goals`]) without drawing from the generator: for demonstrations and
    /// evaluation on chosen problems.
    pub fn reset_to(&mut self, index: usize, goal: usize) -> Result<Vec<f32>, EnvError> {
        let loaded = self.load(index)?;
        if goal >= loaded.goals.len() {
            return Err(EnvError::InvalidConfig {
                problem: format!(
                    "scene {index} has {} usable goals, not {}",
                    loaded.goals.len(),
                    goal + 1
                ),
            });
        }
        self.current = index;
        self.goal = goal;
        self.start_episode(&loaded);
        Ok(self.observation.clone())
    }

    /// Sets `goal` to a random goal of `loaded` with no straight line, drawing other scenes
    /// while it has none (at most 20 times the scene count, then it panics with the reason).
    fn draw_without_straight_line(&mut self, mut loaded: Arc<LoadedScene>) -> Arc<LoadedScene> {
        let n = self.scenes.len();
        for _ in 0..20 * n {
            let hard: Vec<usize> = (0..loaded.goals.len())
                .filter(|&g| !loaded.straight_line[g])
                .collect();
            if !hard.is_empty() {
                self.goal = hard[self.rng.random_range(0..hard.len())];
                return loaded;
            }
            self.current = self.rng.random_range(0..n);
            self.episodes_on_scene = 1;
            loaded = match self.load(self.current) {
                Ok(l) => l,
                Err(e) => panic!("environment reset: {e}"),
            };
        }
        panic!(
            "environment reset: no goal without a certified straight line found in {} draws over {n} scenes (goal_set without_straight_line)",
            20 * n
        );
    }

    fn start_episode(&mut self, loaded: &LoadedScene) {
        self.q.clear();
        self.q.extend_from_slice(&loaded.scene.start);
        self.previous_action.iter_mut().for_each(|a| *a = 0.0);
        self.t = 0;
        self.done = false;
        let goal = &loaded.goals[self.goal].1;
        self.last = Some(self.observer.observe(
            &loaded.world,
            &self.q,
            goal,
            &self.previous_action,
            &mut self.observation,
        ));
    }
}

/// Scene `index` of a generator family, optionally with its clutter cut to `max_clutter`.
fn generated_scene(
    family: &str,
    seed: u64,
    index: usize,
    max_clutter: Option<usize>,
) -> Result<Scene, EnvError> {
    let family: Family = family
        .parse()
        .map_err(|source| EnvError::Generate { index, source })?;
    let urdf = default_urdf();
    let dir = urdf
        .parent()
        .map(|p| p.to_path_buf())
        .unwrap_or_else(|| PathBuf::from("."));
    let mut g = generate(
        family,
        seed,
        index as u64,
        &dir,
        &GeneratorSettings::default(),
    )
    .map_err(|source| EnvError::Generate { index, source })?;
    if let Some(max) = max_clutter {
        let keep = g.meta.fixtures + max.min(g.meta.clutter);
        g.scene.obstacles.truncate(keep);
    }
    let path = dir.join(format!("{}.json", g.scene.name));
    Scene::from_str(&g.scene_json(), &path).map_err(|source| EnvError::Scene { index, source })
}

impl Environment for Env {
    fn observation_dim(&self) -> usize {
        self.observation_dim
    }

    fn action_dim(&self) -> usize {
        self.dof
    }

    fn reset(&mut self) -> Vec<f32> {
        let n = self.scenes.len();
        if self.last.is_none() || self.episodes_on_scene >= self.config.resample_every {
            self.current = self.rng.random_range(0..n);
            self.episodes_on_scene = 0;
        }
        self.episodes_on_scene += 1;
        let loaded = match self.load(self.current) {
            Ok(l) => l,
            // A scene that fails to load is a configuration error; the trait's reset cannot
            // return it, so it panics with the reason (`preload` reports it as an error).
            Err(e) => panic!("environment reset: {e}"),
        };
        let loaded = match self.config.goal_set {
            GoalSet::All => {
                self.goal = self.rng.random_range(0..loaded.goals.len());
                loaded
            }
            GoalSet::WithoutStraightLine => self.draw_without_straight_line(loaded),
        };
        self.start_episode(&loaded);
        self.observation.clone()
    }

    fn step(&mut self, action: &[f32]) -> Step {
        assert_eq!(action.len(), self.dof, "action length");
        assert!(!self.done, "step after the end of an episode: call reset");
        let loaded = self.scenes[self.current].clone().expect("loaded");
        let (lower, upper) = loaded.world.limits();
        for i in 0..self.dof {
            let a = if action[i].is_nan() {
                0.0
            } else {
                action[i].clamp(-1.0, 1.0)
            };
            self.previous_action[i] = a;
            self.q[i] = (self.q[i] + a as f64 * self.step_size[i]).clamp(lower[i], upper[i]);
        }
        let goal = &loaded.goals[self.goal].1;
        // Arm-obstacle pairs from the features; the validity check adds the self pairs (it
        // stops at the first pair closer than the margin). One placement of the bodies.
        let (m, collided) = self.observer.observe_checked(
            &loaded.world,
            &self.q,
            goal,
            &self.previous_action,
            self.config.collision_margin,
            &mut self.observation,
        );
        let reached = !collided
            && m.position_error <= self.config.position_tolerance
            && m.rotation_error <= self.config.orientation_tolerance;
        let t_step = self.t;
        self.t += 1;
        let outcome = if collided {
            Outcome::Collided
        } else if reached {
            Outcome::Reached
        } else if self.t >= self.config.max_steps {
            Outcome::TimeLimit
        } else {
            Outcome::Running
        };
        self.done = outcome.done();
        let reward = self.config.reward.reward(&RewardInputs {
            position_error: m.position_error,
            rotation_error: m.rotation_error,
            min_obstacle_distance: m.min_obstacle_distance,
            t_step,
            reached,
            collided,
        });
        self.last = Some(m);
        Step {
            observation: self.observation.clone(),
            reward: reward as f32,
            outcome,
        }
    }
}
