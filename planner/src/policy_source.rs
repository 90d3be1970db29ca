//! The learned policy as a path source: the trained actor (backend-free inference, no libtorch)
//! is rolled out from the start towards the candidates' goal, with the observation the training
//! environment builds (`prophet_policy::observation::Observer`, the same code), and its
//! waypoints are handed to the planner uncertified: the planner certifies them and repairs
//! what fails.
//!
//! # Rollout
//! Candidates are grouped by goal (in the planner's ranking: the goal of the nearest candidate
//! first). For each goal: its TCP pose is the forward kinematics of its first candidate, and
//! the joint offset in the observation is to the nearest of that goal's candidates, as in
//! training. Each step applies the actor's action scaled by the trained `max_joint_step`,
//! clamped to the joint limits, and stops the goal
//! - with failure on a collision (clearance below the trained `collision_margin`, as in
//!   training), after the trained step limit, or at the deadline;
//! - with success when the TCP is within the trained tolerances of the goal **and** the nearest
//!   candidate is within [`PolicySourceSettings::snap_tolerance`] (max-norm, rad): the last
//!   waypoint is then replaced by that candidate's configuration, so that the path ends exactly
//!   on a candidate;
//! - with success, every [`PolicySourceSettings::connect_every`] steps, when the straight
//!   segment from the current configuration to the nearest candidate is certified at the
//!   planner's margin (goal connect): that candidate is then the last waypoint.
//!
//! # Shortcut
//! The rollout's waypoints (one per step of at most `max_joint_step`, nearly collinear where the
//! actor goes straight) are then shortcut by [`Context::shortcut`]: from each kept waypoint the
//! farther later waypoint joined by a certified straight segment, through the plan's memo of
//! segment checks. The result is handed over certified, ending on the same candidate, with few
//! waypoints for the timing. When some step of the rollout that the shortcut cannot skip is
//! not certified at the planner's margin (the rollout only checks its configurations, at the
//! trained `collision_margin`), that step is kept as it is, the rest is shortcut around it
//! ([`Context::shortcut_partial`]), and the path is handed over uncertified: the planner
//! repairs it (fewer waypoints than the rollout's), or moves on to the next source.

use std::path::Path;
use std::time::Instant;

use prophet_policy::env::EnvConfig;
use prophet_policy::inference::{
    Actor, ActorManifest, InferenceError, Scratch, MANIFEST_FILE, WEIGHTS_FILE,
};
use prophet_policy::observation::{GoalConfigurations, Observer};
use prophet_policy::robot_signature::RobotSignature;
use prophet_safety::CollisionWorld;

use crate::pipeline::{Candidate, Context, FoundPath, PathSource};

/// [`PolicySourceSettings::connect_every`]'s default: off. Measured (callgrind, the 30 of 400
/// generated table_medium scenes, seed 777, where no straight line certifies, with the TD3
/// candidate in docs/results/candidates/td3_prior_60k_seed1): the policy source's own
/// instructions were 259 M without goal connect and 630 M / 433 M / 317 M with it every 5 /
/// 10 / 20 steps, with about as many paths found (14, 13, 11, 13): the connect checks that fail
/// cost more than the rollout steps they save.
pub const CONNECT_EVERY_DEFAULT: usize = 0;

/// How the policy is rolled out (the trained environment's action scale, tolerances and step
/// limit, plus the snap distance).
#[derive(Debug, Clone, PartialEq)]
pub struct PolicySourceSettings {
    /// The environment the actor was trained in (observation scales, `max_joint_step`,
    /// `max_steps`, tolerances, `collision_margin`); its scene source is not used.
    pub env: EnvConfig,
    /// The robot the actor was trained on (from the manifest): worlds of another robot are
    /// skipped, even when their observation has the actor's size (`None`: not checked).
    pub robot: Option<RobotSignature>,
    /// Largest joint distance (max-norm, rad) from the rollout's last configuration to the
    /// candidate it snaps to (default 0.2).
    pub snap_tolerance: f64,
    /// Every this many steps the rollout tries the certified straight segment from its current
    /// configuration to the nearest candidate and ends there when it certifies; 0 never
    /// (default [`CONNECT_EVERY_DEFAULT`]).
    pub connect_every: usize,
}

impl Default for PolicySourceSettings {
    fn default() -> Self {
        PolicySourceSettings {
            env: EnvConfig::default(),
            robot: None,
            snap_tolerance: 0.2,
            connect_every: CONNECT_EVERY_DEFAULT,
        }
    }
}

impl PolicySourceSettings {
    pub fn validate(&self) -> Result<(), String> {
        self.env.validate().map_err(|e| e.to_string())?;
        if !(self.snap_tolerance.is_finite() && self.snap_tolerance >= 0.0) {
            return Err(format!(
                "snap_tolerance = {} must be finite and >= 0",
                self.snap_tolerance
            ));
        }
        Ok(())
    }
}

/// Why a policy source could not be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PolicySourceError {
    #[error("policy checkpoint: {0}")]
    Checkpoint(#[from] InferenceError),
    #[error("invalid policy source settings: {0}")]
    InvalidSettings(String),
    #[error("the actor takes {actor} observations, the environment builds {env} for this robot")]
    ObservationMismatch { actor: usize, env: usize },
}

impl PolicySourceError {
    /// A short machine-readable name of the error kind.
    pub fn kind(&self) -> &'static str {
        match self {
            PolicySourceError::Checkpoint(e) => e.kind(),
            PolicySourceError::InvalidSettings(_) => "invalid_settings",
            PolicySourceError::ObservationMismatch { .. } => "observation_mismatch",
        }
    }
}

/// A trained actor as the planner's first path source. See the module documentation.
#[derive(Debug, Clone)]
pub struct PolicySource {
    actor: Actor,
    settings: PolicySourceSettings,
}

impl PolicySource {
    /// A source of `actor` rolled out with `settings`.
    pub fn new(actor: Actor, settings: PolicySourceSettings) -> Result<Self, PolicySourceError> {
        settings
            .validate()
            .map_err(PolicySourceError::InvalidSettings)?;
        Ok(PolicySource { actor, settings })
    }

    /// Loads a checkpoint (directory with `policy.safetensors` and `policy.json`, or the
    /// safetensors file) and rolls it out with the environment its manifest names (the default
    /// environment when the manifest has none).
    pub fn load(path: &Path) -> Result<Self, PolicySourceError> {
        Self::load_with(path, PolicySourceSettings::default())
    }

    /// [`Self::load`] with the rollout settings of `settings` except its environment, which
    /// comes from the manifest (the default environment when the manifest has none).
    pub fn load_with(
        path: &Path,
        settings: PolicySourceSettings,
    ) -> Result<Self, PolicySourceError> {
        let (actor, manifest) = Actor::load(path)?;
        Self::with_manifest(actor, manifest, settings)
    }

    /// [`Self::load_with`] of a checkpoint in memory (the safetensors bytes and the manifest's
    /// text; `name` stands for its folder in errors).
    pub fn from_checkpoint(
        weights: &[u8],
        manifest: &str,
        name: &Path,
        settings: PolicySourceSettings,
    ) -> Result<Self, PolicySourceError> {
        let (actor, manifest) = Actor::from_checkpoint(
            weights,
            &name.join(WEIGHTS_FILE),
            manifest,
            &name.join(MANIFEST_FILE),
        )?;
        Self::with_manifest(actor, manifest, settings)
    }

    /// The source of `actor` with `settings`, the environment and robot from its manifest.
    fn with_manifest(
        actor: Actor,
        manifest: ActorManifest,
        settings: PolicySourceSettings,
    ) -> Result<Self, PolicySourceError> {
        let settings = PolicySourceSettings {
            env: manifest.env.unwrap_or_default(),
            robot: manifest.robot,
            ..settings
        };
        Self::new(actor, settings)
    }

    pub fn actor(&self) -> &Actor {
        &self.actor
    }

    pub fn settings(&self) -> &PolicySourceSettings {
        &self.settings
    }

    /// Whether the actor can run on `world`'s robot: `Err` with the reason when its observation
    /// or action size differs, or when it was trained on another robot (the manifest's
    /// [`RobotSignature`]). The rollout skips such worlds.
    pub fn fits(&self, world: &CollisionWorld) -> Result<(), String> {
        let mut observer = Observer::new(self.settings.env.observation);
        let expected = prophet_policy::observation::observation_dim(
            world.dof(),
            observer.feature_bodies(world),
        );
        let steps = self.settings.env.max_joint_step.len();
        if expected != self.actor.observation_dim()
            || world.dof() != self.actor.action_dim()
            || (steps != 1 && steps != world.dof())
        {
            return Err(format!(
                "the actor takes {} observations and {} actions, this robot has {expected} and {}",
                self.actor.observation_dim(),
                self.actor.action_dim(),
                world.dof()
            ));
        }
        if let Some(trained) = &self.settings.robot {
            if let Some(difference) = trained.difference(&RobotSignature::of(world.chain())) {
                return Err(format!("trained on another robot ({difference})"));
            }
        }
        Ok(())
    }

    /// The policy's raw rollout, before the shortcut: the waypoints of the first goal (in
    /// the order of [`PathSource::find`]) it reaches, start first and a candidate last, and the
    /// index of that candidate in `candidates`.
    pub fn rollout_path(
        &self,
        ctx: &Context<'_>,
        start: &[f64],
        candidates: &[Candidate],
        deadline: Instant,
    ) -> Option<(Vec<Vec<f64>>, usize)> {
        let world = ctx.world;
        if let Err(reason) = self.fits(world) {
            tracing::warn!(%reason, "policy source skipped");
            return None;
        }
        let mut observer = Observer::new(self.settings.env.observation);
        // Goals in the order of their best-ranked candidate.
        let mut goals: Vec<usize> = Vec::new();
        for c in candidates {
            if !goals.contains(&c.goal) {
                goals.push(c.goal);
            }
        }
        for g in goals {
            let indices: Vec<usize> = (0..candidates.len())
                .filter(|&i| candidates[i].goal == g)
                .collect();
            let configurations: Vec<Vec<f64>> =
                indices.iter().map(|&i| candidates[i].q.clone()).collect();
            let goal = GoalConfigurations {
                pose: world.chain().tcp_pose(&configurations[0]),
                configurations,
            };
            if let Some(found) = self.rollout(ctx, start, &goal, &indices, deadline, &mut observer)
            {
                return Some(found);
            }
            if Instant::now() >= deadline {
                break;
            }
        }
        None
    }

    /// Rolls the policy out towards one goal; the path (start first, snapped candidate last)
    /// and the index of that candidate in `candidates`.
    fn rollout(
        &self,
        ctx: &Context<'_>,
        start: &[f64],
        goal: &GoalConfigurations,
        indices: &[usize],
        deadline: Instant,
        observer: &mut Observer,
    ) -> Option<(Vec<Vec<f64>>, usize)> {
        let world = ctx.world;
        let env = &self.settings.env;
        let dof = world.dof();
        let (lower, upper) = world.limits();
        let step: Vec<f64> = (0..dof)
            .map(|i| env.max_joint_step[if env.max_joint_step.len() == 1 { 0 } else { i }])
            .collect();
        let mut q = start.to_vec();
        let mut previous = vec![0.0f32; dof];
        let mut action = vec![0.0f32; dof];
        let mut observation = Vec::with_capacity(self.actor.observation_dim());
        let mut scratch = Scratch::default();
        let mut path = vec![q.clone()];
        observer.observe(world, &q, goal, &previous, &mut observation);
        for step_index in 1..=env.max_steps {
            if Instant::now() >= deadline {
                return None;
            }
            self.actor.act_with(&observation, &mut action, &mut scratch);
            for i in 0..dof {
                let a = if action[i].is_nan() {
                    0.0
                } else {
                    action[i].clamp(-1.0, 1.0)
                };
                previous[i] = a;
                q[i] = (q[i] + a as f64 * step[i]).clamp(lower[i], upper[i]);
            }
            let (m, collided) = observer.observe_checked(
                world,
                &q,
                goal,
                &previous,
                env.collision_margin,
                &mut observation,
            );
            if collided {
                return None;
            }
            if path.last().is_some_and(|p| p != &q) {
                path.push(q.clone());
            }
            if m.position_error <= env.position_tolerance
                && m.rotation_error <= env.orientation_tolerance
            {
                let target = &goal.configurations[m.nearest];
                let gap = target
                    .iter()
                    .zip(&q)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                if gap > self.settings.snap_tolerance {
                    // At the pose on a configuration no candidate is near: not a path the
                    // planner can use.
                    return None;
                }
                if path.len() > 1 {
                    path.pop();
                }
                path.push(target.clone());
                return Some((path, indices[m.nearest]));
            }
            let connect = self.settings.connect_every;
            if connect > 0 && step_index % connect == 0 {
                let target = &goal.configurations[m.nearest];
                if ctx.segment_is_certified(&q, target) {
                    path.push(target.clone());
                    return Some((path, indices[m.nearest]));
                }
            }
        }
        None
    }
}

impl PathSource for PolicySource {
    fn name(&self) -> &'static str {
        "policy"
    }

    /// The rollout aims at the candidates themselves.
    fn uses_approach_chains(&self) -> bool {
        false
    }

    fn skip_reason(&self, world: &CollisionWorld) -> Option<String> {
        self.fits(world).err()
    }

    fn find(
        &self,
        ctx: &Context<'_>,
        start: &[f64],
        candidates: &[Candidate],
        deadline: Instant,
    ) -> Option<FoundPath> {
        let (path, candidate) = self.rollout_path(ctx, start, candidates, deadline)?;
        let (path, certified) = ctx.shortcut_partial(&path, deadline)?;
        Some(FoundPath {
            path,
            candidate,
            repaired: false,
            certified,
        })
    }
}
