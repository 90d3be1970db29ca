//! Demonstrations replayed in the arm environment: the generator's witness paths (collision-free
//! paths from the start to a goal, made independently of the planner) become transitions that
//! reach the goal, and the expert memory takes them.

use prophet_policy::demos::{Demonstration, DemonstrationSet, SceneRef};
use prophet_policy::eds::{DualMemory, EdsSettings};
use prophet_policy::env::{Env, EnvConfig, SceneSource};
use prophet_policy::Outcome;
use prophet_safety::generate::{default_urdf, generate, Family, GeneratorSettings};

const SCENES: usize = 3;

fn config() -> EnvConfig {
    EnvConfig {
        scenes: SceneSource::Generated {
            family: "table_low".into(),
            seed: 0,
            count: SCENES,
            max_clutter: None,
        },
        ..EnvConfig::default()
    }
}

/// The generator's first witness path of each scene, as a demonstration.
fn witness_demonstrations() -> Vec<Demonstration> {
    let dir = default_urdf().parent().unwrap().to_path_buf();
    (0..SCENES as u64)
        .map(|index| {
            let g = generate(
                Family::TableLow,
                0,
                index,
                &dir,
                &GeneratorSettings::default(),
            )
            .unwrap();
            let w = &g.meta.witnesses[0];
            Demonstration {
                scene: SceneRef::Generated {
                    family: "table_low".into(),
                    seed: 0,
                    index,
                },
                goal: w.goal,
                waypoints: w.path.clone(),
                source: "witness".into(),
            }
        })
        .collect()
}

#[test]
fn witness_paths_replayed_in_the_arm_environment_reach_their_goals_as_expert_transitions() {
    let mut env = Env::new(config(), 1).unwrap();
    let demos = witness_demonstrations();
    let mut memory = DualMemory::new(&EdsSettings::default()).unwrap();
    for (i, d) in demos.iter().enumerate() {
        let replay = d.replay_in(&mut env).unwrap();
        assert_eq!(replay.outcome, Outcome::Reached, "demonstration {i}");
        assert!(replay.reached());
        let ts = &replay.transitions;
        assert!(!ts.is_empty() && ts.len() <= replay.planned_steps);
        assert!(ts.len() <= env.config().max_steps);
        // Bounded increments, chained observations, one terminal transition at the end.
        assert!(ts.iter().flat_map(|t| &t.action).all(|a| a.abs() <= 1.0));
        for pair in ts.windows(2) {
            assert_eq!(pair[0].next_obs, pair[1].obs);
        }
        assert!(ts[..ts.len() - 1].iter().all(|t| !t.terminated));
        let last = ts.last().unwrap();
        assert!(last.terminated && last.reached);
        // One environment step per transition; where the replay stopped the TCP is at the goal
        // within the environment's tolerance (it can end a little before the last waypoint).
        assert_eq!(env.steps(), ts.len());
        let m = env.measured().unwrap();
        assert!(m.position_error <= env.config().position_tolerance);
        memory.add_expert(ts).unwrap();
    }
    let total: usize = memory.expert().len();
    assert!(total > 0);
    assert!(memory.exploration().is_empty());
}

#[test]
fn a_demonstration_of_a_scene_the_environment_does_not_hold_is_refused() {
    let mut env = Env::new(config(), 1).unwrap();
    let mut d = witness_demonstrations().remove(0);
    d.scene = SceneRef::Generated {
        family: "table_low".into(),
        seed: 0,
        index: SCENES as u64,
    };
    assert_eq!(
        d.replay_in(&mut env).unwrap_err().kind(),
        "scene_not_in_environment"
    );
    d.scene = SceneRef::Generated {
        family: "table_high".into(),
        seed: 0,
        index: 0,
    };
    assert_eq!(
        d.replay_in(&mut env).unwrap_err().kind(),
        "scene_not_in_environment"
    );
    d.scene = SceneRef::Generated {
        family: "table_low".into(),
        seed: 0,
        index: 0,
    };
    d.goal = 99;
    assert_eq!(d.replay_in(&mut env).unwrap_err().kind(), "goal_not_usable");
}

#[test]
fn a_demonstration_set_survives_its_file_and_replays_the_same() {
    let set = DemonstrationSet::new(witness_demonstrations());
    let back =
        DemonstrationSet::from_json(&set.to_json(), std::path::Path::new("demos.json")).unwrap();
    assert_eq!(back, set);
    let mut a = Env::new(config(), 1).unwrap();
    let mut b = Env::new(config(), 2).unwrap();
    let replays = set.replay_all_in(&mut a).unwrap();
    assert_eq!(replays.len(), SCENES);
    for (x, y) in replays.iter().zip(&back.demonstrations) {
        assert_eq!(*x, y.replay_in(&mut b).unwrap());
        assert!(x.reached());
    }
}
