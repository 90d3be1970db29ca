//! Expert demonstrations for EDS, made by prophet's own planner on generated training scenes.
//!
//! The paper's EDS starts its expert memory `M_E` from "a small number of artificial expert
//! teaching experience"; here the expert is the planner (optimiser, then sampler, each path
//! certified by the safety crate), run on the generated scenes the policy trains on. The result
//! is data ([`prophet_policy::demos::DemonstrationSet`]): `prophet train` makes it here and hands
//! it to the trainer, so `prophet-policy` never depends on this crate.
//!
//! Scenes `first_index, first_index + 1, ...` of the family are planned in order until `count`
//! demonstrations are made or `max_scenes` scenes were tried. A scene gives no demonstration when
//! the planner finds no certified path within its time limit, or when the path needs more
//! environment steps than the episode allows (`max_steps` steps of at most `max_joint_step` per
//! joint: the replay would be truncated before the goal).

use std::path::PathBuf;

use prophet_policy::demos::{densify, Demonstration, DemonstrationSet, SceneRef};
use prophet_safety::generate::{default_urdf, generate, Family, GenerateError, GeneratorSettings};
use prophet_safety::{CollisionWorld, Scene};

use crate::pipeline::{PlanStatus, Planner};
use crate::settings::PlannerSettings;

/// How demonstrations are made. Every field has a documented default; see
/// [`validate`](Self::validate).
#[derive(Debug, Clone, PartialEq)]
pub struct DemonstrationSettings {
    /// Generator family of the training scenes (default `table_medium`, the paper's medium
    /// complexity and the environment's default).
    pub family: Family,
    /// Generator seed of the training scenes (default 0, the environment's default).
    pub seed: u64,
    /// First scene index planned (default 0).
    pub first_index: u64,
    /// Demonstrations wanted: the paper's "a few" (default 20).
    pub count: usize,
    /// Scenes tried at most (default 40).
    pub max_scenes: usize,
    /// The environment's joint increment of action 1 (rad; one value or one per joint; default
    /// [0.05], the environment's default).
    pub max_joint_step: Vec<f64>,
    /// The environment's step limit N_step (default 300); longer paths are skipped.
    pub max_steps: usize,
    /// The planner (default settings, 1 s per scene).
    pub planner: PlannerSettings,
    /// The scene generator (default settings, as the environment uses).
    pub generator: GeneratorSettings,
}

impl Default for DemonstrationSettings {
    fn default() -> Self {
        DemonstrationSettings {
            family: Family::TableMedium,
            seed: 0,
            first_index: 0,
            count: 20,
            max_scenes: 40,
            max_joint_step: vec![0.05],
            max_steps: 300,
            planner: PlannerSettings::default(),
            generator: GeneratorSettings::default(),
        }
    }
}

impl DemonstrationSettings {
    pub fn validate(&self) -> Result<(), DemonstrationError> {
        let bad = |problem: String| Err(DemonstrationError::InvalidSettings { problem });
        if self.count == 0 {
            return bad("count must be at least 1".into());
        }
        if self.max_scenes < self.count {
            return bad(format!(
                "max_scenes ({}) must be at least count ({})",
                self.max_scenes, self.count
            ));
        }
        if self.max_steps == 0 {
            return bad("max_steps must be at least 1".into());
        }
        if self.max_joint_step.is_empty()
            || !self
                .max_joint_step
                .iter()
                .all(|s| s.is_finite() && *s > 0.0)
        {
            return bad(format!(
                "max_joint_step must be finite and > 0, got {:?}",
                self.max_joint_step
            ));
        }
        self.planner
            .validate()
            .map_err(|problem| DemonstrationError::InvalidSettings {
                problem: format!("planner: {problem}"),
            })?;
        self.generator
            .validate()
            .map_err(DemonstrationError::Generate)?;
        Ok(())
    }
}

/// Why demonstrations could not be made (a scene that yields none is not an error: see
/// [`SceneAttempt`]).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DemonstrationError {
    #[error("invalid demonstration settings: {problem}")]
    InvalidSettings { problem: String },
    #[error("scene generation: {0}")]
    Generate(#[from] GenerateError),
    #[error("generated scene {index}: {message}")]
    Scene { index: u64, message: String },
    #[error("planner: {message}")]
    Planner { message: String },
}

impl DemonstrationError {
    pub fn kind(&self) -> &'static str {
        match self {
            DemonstrationError::InvalidSettings { .. } => "invalid_settings",
            DemonstrationError::Generate(_) => "generate",
            DemonstrationError::Scene { .. } => "scene",
            DemonstrationError::Planner { .. } => "planner",
        }
    }
}

/// What became of one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneAttempt {
    pub index: u64,
    /// "demonstration", "too_long" (more than `max_steps` environment steps) or the planner's
    /// status kind ("no_path", "invalid_goal", ...).
    pub result: String,
    /// Environment steps the path needs (densified at `max_joint_step`), when a path was found.
    pub steps: Option<usize>,
}

/// The demonstrations and what each tried scene gave.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstrations {
    pub set: DemonstrationSet,
    pub attempts: Vec<SceneAttempt>,
}

/// Plans demonstrations on generated training scenes (see the module documentation).
pub fn make_demonstrations(
    settings: &DemonstrationSettings,
) -> Result<Demonstrations, DemonstrationError> {
    settings.validate()?;
    // The scene's URDF path is written relative to this folder and resolved against it again,
    // so any existing folder works; the URDF's own folder keeps the path short.
    let dir = settings
        .generator
        .urdf
        .parent()
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            default_urdf()
                .parent()
                .map(PathBuf::from)
                .unwrap_or_default()
        });
    let mut demos = Vec::new();
    let mut attempts = Vec::new();
    let mut planner: Option<Planner> = None;
    for k in 0..settings.max_scenes as u64 {
        if demos.len() >= settings.count {
            break;
        }
        let index = settings.first_index + k;
        let generated = generate(
            settings.family,
            settings.seed,
            index,
            &dir,
            &settings.generator,
        )?;
        let path = dir.join(&generated.meta.scene);
        let scene = Scene::from_str(&generated.scene_json(), &path).map_err(|e| {
            DemonstrationError::Scene {
                index,
                message: e.to_string(),
            }
        })?;
        let world = CollisionWorld::from_scene(&scene).map_err(|e| DemonstrationError::Scene {
            index,
            message: e.to_string(),
        })?;
        // Every generated scene has the same arm: one planner serves them all.
        if planner.is_none() {
            planner = Some(
                Planner::new(&scene.chain, settings.planner.clone()).map_err(|e| {
                    DemonstrationError::Planner {
                        message: e.to_string(),
                    }
                })?,
            );
        }
        let planner = planner.as_ref().expect("built above");
        let result = planner
            .plan(&world, &scene.start, &scene.goals, scene.clearance)
            .map_err(|e| DemonstrationError::Planner {
                message: e.to_string(),
            })?;
        let (PlanStatus::Solved, Some(path), Some(goal)) =
            (&result.status, result.path, result.goal_index)
        else {
            attempts.push(SceneAttempt {
                index,
                result: result.status.kind().to_string(),
                steps: None,
            });
            continue;
        };
        let steps = densify(&path, &settings.max_joint_step)
            .map_err(|e| DemonstrationError::InvalidSettings {
                problem: e.to_string(),
            })?
            .len()
            - 1;
        if steps > settings.max_steps {
            attempts.push(SceneAttempt {
                index,
                result: "too_long".into(),
                steps: Some(steps),
            });
            continue;
        }
        attempts.push(SceneAttempt {
            index,
            result: "demonstration".into(),
            steps: Some(steps),
        });
        demos.push(Demonstration {
            scene: SceneRef::Generated {
                family: settings.family.name().to_string(),
                seed: settings.seed,
                index,
            },
            goal,
            waypoints: path,
            source: result.source.unwrap_or_default(),
        });
    }
    tracing::info!(
        demonstrations = demos.len(),
        scenes = attempts.len(),
        family = settings.family.name(),
        "expert demonstrations planned"
    );
    Ok(Demonstrations {
        set: DemonstrationSet::new(demos),
        attempts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use prophet_policy::env::{Env, EnvConfig, SceneSource};
    use prophet_policy::Outcome;
    use prophet_safety::certify::certify_path;
    use prophet_safety::scene::GoalTarget;

    fn few() -> DemonstrationSettings {
        DemonstrationSettings {
            family: Family::TableLow,
            count: 3,
            max_scenes: 8,
            ..DemonstrationSettings::default()
        }
    }

    fn scene_of(d: &Demonstration, settings: &DemonstrationSettings) -> (Scene, CollisionWorld) {
        let SceneRef::Generated {
            family,
            seed,
            index,
        } = &d.scene
        else {
            panic!("generated scenes only");
        };
        let family: Family = family.parse().unwrap();
        let dir = default_urdf().parent().unwrap().to_path_buf();
        let g = generate(family, *seed, *index, &dir, &settings.generator).unwrap();
        let scene = Scene::from_str(&g.scene_json(), &dir.join(&g.meta.scene)).unwrap();
        let world = CollisionWorld::from_scene(&scene).unwrap();
        (scene, world)
    }

    #[test]
    fn demonstrations_start_at_the_scene_start_reach_a_goal_and_are_certified() {
        let settings = few();
        let made = make_demonstrations(&settings).unwrap();
        assert_eq!(made.set.demonstrations.len(), 3, "{:?}", made.attempts);
        assert_eq!(
            made.attempts
                .iter()
                .filter(|a| a.result == "demonstration")
                .count(),
            3
        );
        for d in &made.set.demonstrations {
            d.validate(0).unwrap();
            let (scene, world) = scene_of(d, &settings);
            assert_eq!(d.waypoints[0], scene.start);
            // Independent check: the safety crate's path certificate at the scene clearance.
            certify_path(&world, &d.waypoints, scene.clearance).expect("certified path");
            // The last waypoint puts the TCP on the goal pose.
            let goal = &scene.goals[d.goal];
            let GoalTarget::Pose(target) = &goal.target else {
                panic!("generated goals are poses")
            };
            let tcp = scene.chain.tcp_pose(d.waypoints.last().unwrap());
            let dp = (tcp.translation.vector - target.translation.vector).norm();
            let dr = tcp.rotation.angle_to(&target.rotation);
            assert!(dp <= goal.position_tolerance, "position error {dp}");
            assert!(dr <= goal.orientation_tolerance, "rotation error {dr}");
            // Within the episode's step budget.
            let steps = densify(&d.waypoints, &settings.max_joint_step)
                .unwrap()
                .len()
                - 1;
            assert!(steps <= settings.max_steps);
        }
    }

    #[test]
    fn planned_demonstrations_replayed_in_the_arm_environment_reach_their_goals() {
        let settings = few();
        let made = make_demonstrations(&settings).unwrap();
        let config = EnvConfig {
            scenes: SceneSource::Generated {
                family: settings.family.name().to_string(),
                seed: settings.seed,
                count: 8,
                max_clutter: None,
            },
            max_joint_step: settings.max_joint_step.clone(),
            max_steps: settings.max_steps,
            ..EnvConfig::default()
        };
        let mut env = Env::new(config, 0).unwrap();
        for d in &made.set.demonstrations {
            let replay = d.replay_in(&mut env).unwrap();
            assert_eq!(replay.outcome, Outcome::Reached, "{:?}", d.scene);
            assert!(replay.transitions.len() <= replay.planned_steps);
        }
    }

    #[test]
    fn the_same_settings_make_the_same_demonstrations() {
        let settings = DemonstrationSettings { count: 2, ..few() };
        let a = make_demonstrations(&settings).unwrap();
        let b = make_demonstrations(&settings).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn a_step_budget_too_small_for_any_path_gives_no_demonstration_and_says_why() {
        let settings = DemonstrationSettings {
            count: 1,
            max_scenes: 2,
            max_steps: 1,
            ..few()
        };
        let made = make_demonstrations(&settings).unwrap();
        assert!(made.set.demonstrations.is_empty());
        assert_eq!(made.attempts.len(), 2);
        for a in &made.attempts {
            assert!(a.result == "too_long" || a.result == "no_path", "{a:?}");
            if a.result == "too_long" {
                assert!(a.steps.unwrap() > 1);
            }
        }
    }

    #[test]
    fn bad_settings_are_rejected_before_planning() {
        let cases = [
            DemonstrationSettings { count: 0, ..few() },
            DemonstrationSettings {
                max_scenes: 1,
                ..few()
            },
            DemonstrationSettings {
                max_steps: 0,
                ..few()
            },
            DemonstrationSettings {
                max_joint_step: vec![0.0],
                ..few()
            },
        ];
        for s in cases {
            assert_eq!(
                make_demonstrations(&s).unwrap_err().kind(),
                "invalid_settings"
            );
        }
    }
}
