//! The backend-free actor (`prophet_policy::inference`, what the planner runs) against tch's
//! forward of the same trained-shape actor, through the checkpoint file the trainer writes:
//! every learner, the real layer widths, thousands of seeded observations, within 1e-5.
#![cfg(feature = "train")]

use prophet_policy::algo::{build, Algo, ChaCha8Rng, LearnerSettings};
use prophet_policy::checkpoint::{learner_arrays, write_checkpoint, PolicyManifest};
use prophet_policy::inference::Actor;
use rand::{Rng, SeedableRng};

#[test]
fn the_backend_free_actor_reproduces_tch_on_every_learners_checkpoint() {
    tch::set_num_threads(1);
    // The UR10 environment's observation (64 values) and action (6) with the default widths.
    let (obs_dim, action_dim) = (64, 6);
    let settings = LearnerSettings::default();
    let dir = std::env::temp_dir().join(format!("prophet-parity-{}", std::process::id()));
    for algo in Algo::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let learner = build(algo, obs_dim, action_dim, &settings, &mut rng).unwrap();
        let manifest = PolicyManifest {
            observation_dim: obs_dim,
            action_dim,
            hidden: settings.hidden.clone(),
            env: serde_json::Value::Null,
            algo: algo.to_string(),
            seed: 23,
            steps: 0,
        };
        write_checkpoint(&dir, &learner_arrays(learner.as_ref()), &manifest).unwrap();
        let (actor, read) = Actor::load(&dir).unwrap();
        assert_eq!(
            (read.observation_dim, read.action_dim, read.hidden.clone()),
            (obs_dim, action_dim, settings.hidden.clone()),
            "{algo}"
        );
        let mut worst = 0.0f32;
        let mut obs_rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..2_000 {
            // Observations are normalised to about [-1, 1]; go a little beyond.
            let obs: Vec<f32> = (0..obs_dim)
                .map(|_| obs_rng.random_range(-1.5..1.5))
                .collect();
            let reference = learner.act(&obs, false, &mut obs_rng);
            let ours = actor.act(&obs);
            assert_eq!(ours.len(), action_dim);
            for (a, r) in ours.iter().zip(&reference) {
                worst = worst.max((a - r).abs());
            }
        }
        assert!(worst <= 1e-5, "{algo}: largest difference {worst:e}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
