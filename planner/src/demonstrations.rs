//! Expert demonstrations for EDS, made by prophet's own planner on generated training scenes.
//!
//! The paper's EDS starts its expert memory `M_E` from "a small number of artificial expert
//! teaching experience"; here the expert is the planner (optimiser, then sampler, each path
//! certified by the safety crate), run on the generated scenes the policy trains on. The result
//! is data ([`prophet_policy::demos::DemonstrationSet`]): `prophet train` makes it here and hands
//! it to the trainer, so `prophet-policy` never depends on this crate.
//!
//! The scenes ([`DemoScenes`]: generated scenes `first_index, first_index + 1, ...` of a family,
//! or scene files) are planned in order until `count` demonstrations are made or the scenes run
//! out (`max_scenes` for generated ones). [`DemonstrationSettings::for_env`] takes the scenes,
//! joint step and step limit of an environment configuration, so that every demonstration
//! replays in that environment. A scene gives no demonstration when
//! the planner finds no certified path within its time limit, or when the path needs more
//! environment steps than the episode allows (`max_steps` steps of at most `max_joint_step` per
//! joint: the replay would be truncated before the goal).

use std::path::PathBuf;

use prophet_policy::demos::{densify, Demonstration, DemonstrationSet, SceneRef};
use prophet_policy::env::{EnvConfig, SceneSource};
use prophet_safety::generate::{default_urdf, generate, Family, GenerateError, GeneratorSettings};
use prophet_safety::{CollisionWorld, Scene};

use crate::pipeline::{PlanStatus, Planner};
use crate::settings::PlannerSettings;

/// Which scenes demonstrations are planned in.
#[derive(Debug, Clone, PartialEq)]
pub enum DemoScenes {
    /// Generated scenes `first_index, first_index + 1, ...` of a family from `seed`, at most
    /// `max_scenes` of them, each with its clutter cut to `max_clutter` obstacles when given
    /// (as the environment's `SceneSource::Generated` does).
    Generated {
        family: Family,
        seed: u64,
        first_index: u64,
        max_scenes: usize,
        max_clutter: Option<usize>,
    },
    /// Scene files, in order.
    Files { paths: Vec<PathBuf> },
}

/// How demonstrations are made. Every field has a documented default; see
/// [`validate`](Self::validate).
#[derive(Debug, Clone, PartialEq)]
pub struct DemonstrationSettings {
    /// Default: generated `table_medium` scenes of seed 0 from index 0, at most 40 (the
    /// environment's default scenes are the first 100 of these).
    pub scenes: DemoScenes,
    /// Demonstrations wanted: the paper's "a few" (default 20).
    pub count: usize,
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
            scenes: DemoScenes::Generated {
                family: Family::TableMedium,
                seed: 0,
                first_index: 0,
                max_scenes: 40,
                max_clutter: None,
            },
            count: 20,
            max_joint_step: vec![0.05],
            max_steps: 300,
            planner: PlannerSettings::default(),
            generator: GeneratorSettings::default(),
        }
    }
}

impl DemonstrationSettings {
    /// Settings whose demonstrations replay in an environment of `config`: its scenes (for
    /// generated ones, indices below its count, at most 40 tried), its joint step and its step
    /// limit; `count` and the planner at their defaults.
    pub fn for_env(config: &EnvConfig) -> Result<Self, DemonstrationError> {
        let scenes = match &config.scenes {
            SceneSource::Generated {
                family,
                seed,
                count,
                max_clutter,
            } => DemoScenes::Generated {
                family: family.parse()?,
                seed: *seed,
                first_index: 0,
                max_scenes: (*count).min(40),
                max_clutter: *max_clutter,
            },
            SceneSource::Files { paths } => DemoScenes::Files {
                paths: paths.clone(),
            },
        };
        Ok(DemonstrationSettings {
            scenes,
            max_joint_step: config.max_joint_step.clone(),
            max_steps: config.max_steps,
            ..DemonstrationSettings::default()
        })
    }

    pub fn validate(&self) -> Result<(), DemonstrationError> {
        let bad = |problem: String| Err(DemonstrationError::InvalidSettings { problem });
        if self.count == 0 {
            return bad("count must be at least 1".into());
        }
        match &self.scenes {
            DemoScenes::Generated { max_scenes, .. } if *max_scenes == 0 => {
                return bad("max_scenes must be at least 1".into());
            }
            DemoScenes::Files { paths } if paths.is_empty() => {
                return bad("no scene files".into());
            }
            _ => {}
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

/// Plans demonstrations on the training scenes (see the module documentation).
pub fn make_demonstrations(
    settings: &DemonstrationSettings,
) -> Result<Demonstrations, DemonstrationError> {
    settings.validate()?;
    let tries = match &settings.scenes {
        DemoScenes::Generated { max_scenes, .. } => *max_scenes,
        DemoScenes::Files { paths } => paths.len(),
    };
    let mut demos = Vec::new();
    let mut attempts = Vec::new();
    for k in 0..tries {
        if demos.len() >= settings.count {
            break;
        }
        let (index, scene, scene_ref) = load_scene(settings, k)?;
        let world = CollisionWorld::from_scene(&scene).map_err(|e| DemonstrationError::Scene {
            index,
            message: e.to_string(),
        })?;
        let planner = Planner::new(&scene.chain, settings.planner.clone()).map_err(|e| {
            DemonstrationError::Planner {
                message: e.to_string(),
            }
        })?;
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
            scene: scene_ref,
            goal,
            waypoints: path,
            source: result.source.unwrap_or_default(),
        });
    }
    tracing::info!(
        demonstrations = demos.len(),
        scenes = attempts.len(),
        "expert demonstrations planned"
    );
    Ok(Demonstrations {
        set: DemonstrationSet::new(demos),
        attempts,
    })
}

/// The `k`-th scene of the settings: its index (generated: the generator index; files: the
/// position in the list), the scene, and its reference.
fn load_scene(
    settings: &DemonstrationSettings,
    k: usize,
) -> Result<(u64, Scene, SceneRef), DemonstrationError> {
    match &settings.scenes {
        DemoScenes::Generated {
            family,
            seed,
            first_index,
            max_clutter,
            ..
        } => {
            let index = first_index + k as u64;
            // The scene's URDF path is written relative to this folder and resolved against it
            // again; the URDF's own folder is the one the environment uses too.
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
            let mut generated = generate(*family, *seed, index, &dir, &settings.generator)?;
            if let Some(max) = max_clutter {
                let keep = generated.meta.fixtures + (*max).min(generated.meta.clutter);
                generated.scene.obstacles.truncate(keep);
            }
            let path = dir.join(&generated.meta.scene);
            let scene = Scene::from_str(&generated.scene_json(), &path).map_err(|e| {
                DemonstrationError::Scene {
                    index,
                    message: e.to_string(),
                }
            })?;
            let scene_ref = SceneRef::Generated {
                family: family.name().to_string(),
                seed: *seed,
                index,
            };
            Ok((index, scene, scene_ref))
        }
        DemoScenes::Files { paths } => {
            let path = &paths[k];
            let scene = Scene::from_file(path).map_err(|e| DemonstrationError::Scene {
                index: k as u64,
                message: e.to_string(),
            })?;
            Ok((k as u64, scene, SceneRef::File { path: path.clone() }))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prophet_policy::env::{Env, EnvConfig, SceneSource};
    use prophet_policy::Outcome;
    use prophet_safety::certify::certify_path;
    use prophet_safety::scene::GoalTarget;

    fn env_config(max_clutter: Option<usize>) -> EnvConfig {
        EnvConfig {
            scenes: SceneSource::Generated {
                family: "table_low".into(),
                seed: 0,
                count: 8,
                max_clutter,
            },
            ..EnvConfig::default()
        }
    }

    fn few() -> DemonstrationSettings {
        DemonstrationSettings {
            count: 3,
            ..DemonstrationSettings::for_env(&env_config(None)).unwrap()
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
    fn settings_for_an_environment_take_its_scenes_step_and_step_limit() {
        let config = EnvConfig {
            max_joint_step: vec![0.02],
            max_steps: 120,
            ..env_config(Some(2))
        };
        let s = DemonstrationSettings::for_env(&config).unwrap();
        assert_eq!(
            s.scenes,
            DemoScenes::Generated {
                family: Family::TableLow,
                seed: 0,
                first_index: 0,
                max_scenes: 8,
                max_clutter: Some(2)
            }
        );
        assert_eq!((s.max_joint_step, s.max_steps), (vec![0.02], 120));
        let unknown = EnvConfig {
            scenes: SceneSource::Generated {
                family: "tables".into(),
                seed: 0,
                count: 8,
                max_clutter: None,
            },
            ..EnvConfig::default()
        };
        assert_eq!(
            DemonstrationSettings::for_env(&unknown).unwrap_err().kind(),
            "generate"
        );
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
        // Clutter cut to one obstacle in both: the demonstrations are planned in the scenes the
        // environment holds.
        let config = env_config(Some(1));
        let settings = DemonstrationSettings {
            count: 3,
            ..DemonstrationSettings::for_env(&config).unwrap()
        };
        let made = make_demonstrations(&settings).unwrap();
        assert_eq!(made.set.demonstrations.len(), 3);
        let mut env = Env::new(config, 0).unwrap();
        for d in &made.set.demonstrations {
            let replay = d.replay_in(&mut env).unwrap();
            assert_eq!(replay.outcome, Outcome::Reached, "{:?}", d.scene);
            assert!(replay.transitions.len() <= replay.planned_steps);
            assert_eq!(env.scene().scene.obstacles.len(), 2, "table + one clutter");
        }
    }

    #[test]
    fn demonstrations_of_scene_files_name_the_files_and_replay_in_an_environment_of_them() {
        let dir = std::env::temp_dir().join(format!("prophet-demo-files-{}", std::process::id()));
        let paths = prophet_safety::generate::write_scenes(Family::TableLow, 2, 5, &dir).unwrap();
        let config = EnvConfig {
            scenes: SceneSource::Files {
                paths: paths.clone(),
            },
            ..EnvConfig::default()
        };
        let settings = DemonstrationSettings::for_env(&config).unwrap();
        let made = make_demonstrations(&settings).unwrap();
        assert_eq!(made.set.demonstrations.len(), 2, "{:?}", made.attempts);
        let mut env = Env::new(config, 0).unwrap();
        for (d, path) in made.set.demonstrations.iter().zip(&paths) {
            assert_eq!(d.scene, SceneRef::File { path: path.clone() });
            assert!(d.replay_in(&mut env).unwrap().reached());
        }
        std::fs::remove_dir_all(&dir).unwrap();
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
            max_steps: 1,
            scenes: DemoScenes::Generated {
                family: Family::TableLow,
                seed: 0,
                first_index: 0,
                max_scenes: 2,
                max_clutter: None,
            },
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
                scenes: DemoScenes::Files { paths: vec![] },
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
