//! The backend-free actor (`prophet_policy::inference`, what the planner runs) against tch's
//! forward of the same trained-shape actor, through the checkpoint file the trainer writes:
//! every learner, the real layer widths, thousands of seeded observations, within 1e-5.
#![cfg(feature = "train")]

use prophet_policy::algo::{build, Algo, ChaCha8Rng, LearnerSettings};
use prophet_policy::checkpoint::{learner_arrays, write_checkpoint, PolicyManifest};
use prophet_policy::inference::Actor;
use prophet_policy::prior::ActionPrior;
use rand::{Rng, SeedableRng};

#[test]
fn the_backend_free_actor_reproduces_tch_on_every_learners_checkpoint() {
    tch::set_num_threads(1);
    // The UR10 environment's observation (64 values) and action (6) with the default widths.
    let (obs_dim, action_dim) = (64, 6);
    let plain = LearnerSettings::default();
    let with_prior = LearnerSettings {
        action_prior: Some(ActionPrior::joint_offset(
            action_dim,
            std::f64::consts::PI,
            &[0.05, 0.05, 0.05, 0.1, 0.1, 0.1],
        )),
        ..LearnerSettings::default()
    };
    let dir = std::env::temp_dir().join(format!("prophet-parity-{}", std::process::id()));
    for (algo, settings) in Algo::ALL
        .into_iter()
        .flat_map(|a| [(a, plain.clone()), (a, with_prior.clone())])
    {
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let learner = build(algo, obs_dim, action_dim, &settings, &mut rng).unwrap();
        if settings.action_prior.is_some() {
            // The prior starts the output layer at zero: give it weights, so that the test
            // compares the MLP's part as well as the prior's.
            tch::no_grad(|| {
                for (name, mut t) in learner.named_tensors() {
                    if name.starts_with("actor.") && !name.starts_with("actor.prior") {
                        let noise: Vec<f32> = (0..t.numel())
                            .map(|_| rng.random_range(-0.2..0.2))
                            .collect();
                        t.copy_(&tch::Tensor::from_slice(&noise).view(t.size().as_slice()));
                    }
                }
            });
        }
        let manifest = PolicyManifest {
            observation_dim: obs_dim,
            action_dim,
            hidden: settings.hidden.clone(),
            env: serde_json::Value::Null,
            algo: algo.to_string(),
            seed: 23,
            steps: 0,
            robot: None,
        };
        write_checkpoint(&dir, &learner_arrays(learner.as_ref()), &manifest).unwrap();
        let (actor, read) = Actor::load(&dir).unwrap();
        assert_eq!(actor.has_prior(), settings.action_prior.is_some(), "{algo}");
        assert_eq!(
            (read.observation_dim, read.action_dim, read.hidden.clone()),
            (obs_dim, action_dim, settings.hidden.clone()),
            "{algo}"
        );
        let mut worst = 0.0f32;
        let mut obs_rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..2_000 {
            // Observations are normalised to about [-1, 1]; go a little beyond.
            let mut obs: Vec<f32> = (0..obs_dim)
                .map(|_| obs_rng.random_range(-1.5..1.5))
                .collect();
            if let Some(prior) = &settings.action_prior {
                // Joint offsets within a few steps of the goal, where the prior's tanh is not
                // saturated (gains of 31-63 per observation unit).
                for v in &mut obs[prior.offset_start..prior.offset_start + action_dim] {
                    *v *= 0.02;
                }
            }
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

#[test]
fn an_untrained_actor_with_the_prior_is_the_straight_line_controller() {
    // mu(s) = k u / max(1, |u|_inf), u_j = offset_j * gain_j, before any learning, for every
    // learner's deterministic action (DDPG, TD3: the actor; SAC: tanh of its mean).
    tch::set_num_threads(1);
    let (obs_dim, action_dim) = (64, 6);
    let steps = [0.05, 0.05, 0.05, 0.1, 0.1, 0.1];
    let prior = ActionPrior::joint_offset(action_dim, std::f64::consts::PI, &steps);
    let settings = LearnerSettings {
        hidden: vec![32, 32],
        action_prior: Some(prior.clone()),
        ..LearnerSettings::default()
    };
    for algo in Algo::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let learner = build(algo, obs_dim, action_dim, &settings, &mut rng).unwrap();
        let mut worst = 0.0f64;
        for _ in 0..1_000 {
            let obs: Vec<f32> = (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
            // Offsets from a tenth of a step to several steps.
            let scale = 10f32.powf(rng.random_range(-2.5..-0.5));
            let mut obs = obs;
            for v in &mut obs[prior.offset_start..prior.offset_start + action_dim] {
                *v *= scale;
            }
            let u: Vec<f64> = (0..action_dim)
                .map(|j| obs[prior.offset_start + j] as f64 * prior.gains[j])
                .collect();
            let m = u.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            let got = learner.act(&obs, false, &mut rng);
            for (g, u) in got.iter().zip(&u) {
                worst = worst.max((*g as f64 - prior.speed * u / m).abs());
            }
        }
        assert!(worst < 1e-5, "{algo}: largest difference {worst:e}");
    }
}
