//! Acceptance: TD3 learns the small reaching task to at least 90 % deterministic success within
//! a fixed step budget, for three seeds.
#![cfg(feature = "train")]

mod learners_point;

use learners_point::PointReach;
use prophet_policy::algo::{build, Algo, ChaCha8Rng, LearnerSettings};
use prophet_policy::train::{evaluate, run_episode, train, TrainSettings};
use prophet_policy::Environment;
use rand::SeedableRng;

/// Environment steps per run (at least 160 episodes of at most 50 steps).
const STEP_BUDGET: u64 = 8_000;

fn settings(seed: u64) -> (LearnerSettings, TrainSettings) {
    let learner = LearnerSettings {
        hidden: vec![64, 64],
        ..LearnerSettings::default()
    };
    let train = TrainSettings {
        steps: STEP_BUDGET,
        warmup_steps: 500,
        eval_every: 0,
        eval_episodes: 20,
        seed,
        ..TrainSettings::default()
    };
    (learner, train)
}

#[test]
fn td3_reaches_ninety_percent_success_on_point_reaching_for_three_seeds() {
    tch::set_num_threads(1);
    let mut rates = Vec::new();
    for seed in [1u64, 2, 3] {
        let (learner_settings, train_settings) = settings(seed);
        let mut env = PointReach::new(seed);
        let mut init_rng = ChaCha8Rng::seed_from_u64(seed);
        let mut learner = build(
            Algo::Td3,
            env.observation_dim(),
            env.action_dim(),
            &learner_settings,
            &mut init_rng,
        )
        .unwrap();
        train(
            learner.as_mut(),
            &mut env,
            &mut || Box::new(PointReach::new(1000 + seed)),
            &train_settings,
            &mut |_| {},
        )
        .unwrap();
        // Held-out goals: an environment seed never used in training.
        let mut held_out = PointReach::new(10_000 + seed);
        let mut eval_rng = ChaCha8Rng::seed_from_u64(0);
        let result = evaluate(learner.as_ref(), &mut held_out, 100, &mut eval_rng);
        rates.push((seed, result.success_rate()));
    }
    eprintln!("td3 success on 100 held-out episodes after {STEP_BUDGET} steps: {rates:?}");
    for (seed, rate) in rates {
        assert!(rate >= 0.9, "seed {seed}: success {rate} < 0.9");
    }
}

#[test]
fn an_untrained_actor_rarely_reaches_the_goal() {
    // The bar above means something only if the task is not solved by chance.
    let env_seed = 10_001;
    let mut held_out = PointReach::new(env_seed);
    let mut init_rng = ChaCha8Rng::seed_from_u64(1);
    let learner = build(
        Algo::Td3,
        held_out.observation_dim(),
        held_out.action_dim(),
        &settings(1).0,
        &mut init_rng,
    )
    .unwrap();
    let mut eval_rng = ChaCha8Rng::seed_from_u64(0);
    let result = evaluate(learner.as_ref(), &mut held_out, 100, &mut eval_rng);
    assert!(
        result.success_rate() < 0.5,
        "untrained success {}",
        result.success_rate()
    );
}

/// The arm task: the UR10 with the generated gripper over the bare table of generated
/// `table_low` scenes (clutter cut to none: `max_clutter = Some(0)`), the scene's start, one of
/// its goals, joint steps of up to 0.5 rad, episodes of at most 20 steps, and a loose goal
/// tolerance (5 cm, 0.5 rad). COR reward and collision with the table (or itself) as in every
/// environment. Not yet learned by TD3 within a CI budget (issue 5, session 3, 2 x 64 hidden,
/// training scenes of seed 31: 0 % for seeds 1-3 after 8,000 steps at lr 1e-3, every episode
/// ending at the time limit; 9 % for seed 1 after 15,000 steps with a 10 cm / 1 rad
/// tolerance); the test below checks only that the task is solvable and not solved by chance.
mod arm {
    use prophet_policy::env::{Env, EnvConfig, SceneSource};

    /// Held-out evaluation scenes (training would use another generator seed, e.g. 31).
    pub const HELD_OUT_SEED: u64 = 131;

    pub fn config(scene_seed: u64) -> EnvConfig {
        EnvConfig {
            scenes: SceneSource::Generated {
                family: "table_low".into(),
                seed: scene_seed,
                count: 16,
                max_clutter: Some(0),
            },
            max_joint_step: vec![0.5],
            max_steps: 20,
            position_tolerance: 0.05,
            orientation_tolerance: 0.5,
            ..EnvConfig::default()
        }
    }

    pub fn env(scene_seed: u64, seed: u64) -> Env {
        Env::new(config(scene_seed), seed).expect("arm environment")
    }
}

/// Success of `policy` (observation -> action) over `episodes` held-out episodes of the arm.
fn arm_success(policy: &mut dyn FnMut(&[f32]) -> Vec<f32>, episodes: usize) -> f64 {
    let mut env = arm::env(arm::HELD_OUT_SEED, 0);
    let mut reached = 0;
    for _ in 0..episodes {
        let obs = env.reset();
        if run_episode(&mut env, obs, policy).outcome == prophet_policy::Outcome::Reached {
            reached += 1;
        }
    }
    reached as f64 / episodes as f64
}

#[test]
fn the_arm_task_is_solvable_by_joint_offset_control_and_not_by_chance() {
    // Observation slice [n+6, 2n+6) is (q_goal - q) / pi: the action that moves there.
    let dof = 6;
    let mut controller = |obs: &[f32]| -> Vec<f32> {
        (0..dof)
            .map(|i| (obs[dof + 6 + i] * std::f32::consts::PI / 0.5).clamp(-1.0, 1.0))
            .collect()
    };
    let solved = arm_success(&mut controller, 100);
    let env = arm::env(arm::HELD_OUT_SEED, 0);
    let mut init_rng = ChaCha8Rng::seed_from_u64(1);
    let learner = build(
        Algo::Td3,
        env.observation_dim(),
        env.action_dim(),
        &settings(1).0,
        &mut init_rng,
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let untrained = arm_success(&mut |obs| learner.act(obs, false, &mut rng), 100);
    eprintln!("arm task: joint-offset controller {solved}, untrained actor {untrained}");
    assert!(solved >= 0.95, "the controller reaches only {solved}");
    assert!(untrained < 0.3, "an untrained actor reaches {untrained}");
}
