//! Acceptance: TD3 learns the small reaching task to at least 90 % deterministic success within
//! a fixed step budget, for three seeds.
#![cfg(feature = "train")]

mod learners_point;

use learners_point::PointReach;
use prophet_policy::algo::{build, Algo, ChaCha8Rng, LearnerSettings};
use prophet_policy::train::{evaluate, train, TrainSettings};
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
