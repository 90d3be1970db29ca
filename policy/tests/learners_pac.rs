//! PAC (paper eq. 1-8) over the base learners: eq. 3's selection, the delayed prophet updates
//! of eq. 8, and the (1 - d) mask of the prophet auxiliary loss.
#![cfg(feature = "train")]

use prophet_policy::algo::imitation::ImitationSettings;
use prophet_policy::algo::learner::act_one;
use prophet_policy::algo::pac::{select, Chosen, Pac, PacEvaluation, PacSettings};
use prophet_policy::algo::{Algo, ChaCha8Rng, Learner, LearnerSettings, SeedableRng};
use prophet_policy::memory::{Batch, Transition};
use rand::Rng;

/// Small networks; libtorch on one thread (its OpenMP pool spins badly on a loaded machine).
fn small() -> LearnerSettings {
    tch::set_num_threads(1);
    LearnerSettings {
        hidden: vec![16, 8],
        ..LearnerSettings::default()
    }
}

fn batch(rng: &mut ChaCha8Rng, n: usize, reached: f32) -> Batch {
    let mut u = |k: usize| -> Vec<f32> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
    Batch {
        obs: u(n * 4),
        action: u(n * 2),
        reward: u(n),
        next_obs: u(n * 4),
        terminated: vec![reached; n],
        reached: vec![reached; n],
        len: n,
        obs_dim: 4,
        action_dim: 2,
    }
}

fn tensors(learner: &dyn Learner, prefix: &str) -> Vec<(String, Vec<f32>)> {
    learner
        .named_tensors()
        .into_iter()
        .filter(|(n, _)| n.starts_with(prefix))
        .map(|(n, t)| {
            (
                n,
                Vec::<f32>::try_from(t.detach().contiguous().view([-1])).unwrap(),
            )
        })
        .collect()
}

#[test]
fn selection_prefers_the_larger_summed_value_and_the_original_on_ties() {
    assert_eq!(select(1.0, 2.0), Chosen::Prophet);
    assert_eq!(select(2.0, 1.0), Chosen::Original);
    assert_eq!(select(1.5, 1.5), Chosen::Original);
}

#[test]
fn exploring_actions_are_the_candidate_with_the_larger_summed_q() {
    for algo in Algo::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let pac = Pac::new(algo, 4, 2, &small(), PacSettings::default(), &mut rng).unwrap();
        let (mut from_original, mut from_prophet) = (0, 0);
        for _ in 0..200 {
            let obs: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut replay = rng.clone();
            let (a_o, a_p, s_o, s_p) = pac.candidates(&obs, &mut replay);
            let acted = pac.act(&obs, true, &mut rng);
            if s_p > s_o {
                assert_eq!(acted, a_p, "{algo}");
                from_prophet += 1;
            } else {
                assert_eq!(acted, a_o, "{algo}");
                from_original += 1;
            }
        }
        assert!(
            from_original > 0 && from_prophet > 0,
            "{algo}: both sets get chosen"
        );
        assert_eq!(pac.prophet_share(), (from_prophet, 200));
    }
}

#[test]
fn the_prophet_set_updates_on_every_n_f_th_update_only() {
    for algo in Algo::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let settings = PacSettings {
            prophet_every: 3,
            ..PacSettings::default()
        };
        let mut pac = Pac::new(algo, 4, 2, &small(), settings, &mut rng).unwrap();
        for k in 1..=9u64 {
            let before = tensors(&pac, "prophet.");
            let original_before = tensors(&pac, "critic.");
            pac.update(&batch(&mut rng, 16, 0.0), &mut rng);
            let changed = tensors(&pac, "prophet.") != before;
            assert_eq!(changed, k % 3 == 0, "{algo}: update {k}");
            assert_ne!(
                tensors(&pac, "critic."),
                original_before,
                "{algo}: original every time"
            );
            assert_eq!(pac.prophet_updates(), k / 3, "{algo}");
        }
    }
}

#[test]
fn the_auxiliary_loss_gives_no_gradient_where_the_goal_was_reached() {
    // With lambda1 = 0 the critics learn from L2 alone, masked by (1 - d): on a batch where
    // every transition reached the goal the critics must not move; where none did, they move.
    for algo in Algo::ALL {
        for (reached, moves) in [(1.0f32, false), (0.0, true)] {
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            let settings = PacSettings {
                lambda1: 0.0,
                lambda2: 1.0,
                prophet_every: 1,
                ..PacSettings::default()
            };
            let mut pac = Pac::new(algo, 4, 2, &small(), settings, &mut rng).unwrap();
            let b = batch(&mut rng, 16, reached);
            let before = (tensors(&pac, "critic."), tensors(&pac, "prophet.critic."));
            pac.update(&b, &mut rng);
            let after = (tensors(&pac, "critic."), tensors(&pac, "prophet.critic."));
            assert_eq!(
                before.0 != after.0,
                moves,
                "{algo}, reached {reached}: original critics"
            );
            assert_eq!(
                before.1 != after.1,
                moves,
                "{algo}, reached {reached}: prophet critics"
            );
        }
    }
}

#[test]
fn deterministic_actions_are_eq_3_over_both_deterministic_actions() {
    for algo in Algo::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let pac = Pac::new(algo, 4, 2, &small(), PacSettings::default(), &mut rng).unwrap();
        let (mut from_original, mut from_prophet) = (0, 0);
        for _ in 0..200 {
            let obs: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
            let ours = pac.act(&obs, false, &mut rng);
            let a_o = act_one(pac.original(), &obs, false, &mut rng);
            let a_p = act_one(pac.prophet(), &obs, false, &mut rng);
            // The summed value of each, computed here from the two sets' own critics.
            let score = |a: &[f32]| {
                let x = tch::Tensor::from_slice(&obs).view([1, 4]);
                let a = tch::Tensor::from_slice(a).view([1, 2]);
                (pac.original().q_value(&x, &a) + pac.prophet().q_value(&x, &a))
                    .double_value(&[0, 0])
            };
            if score(&a_p) > score(&a_o) {
                assert_eq!(ours, a_p, "{algo}");
                from_prophet += 1;
            } else {
                assert_eq!(ours, a_o, "{algo}");
                from_original += 1;
            }
        }
        assert!(from_original > 0 && from_prophet > 0, "{algo}");
    }
}

#[test]
fn deterministic_actions_can_be_either_sets_alone_and_the_checkpoint_holds_both() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let settings = PacSettings {
        evaluation: PacEvaluation::Original,
        ..PacSettings::default()
    };
    let mut pac = Pac::new(Algo::Td3, 4, 2, &small(), settings, &mut rng).unwrap();
    for _ in 0..20 {
        let obs: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
        let ours = pac.act(&obs, false, &mut rng);
        assert_eq!(ours, act_one(pac.original(), &obs, false, &mut rng));
    }
    pac.set_evaluation(PacEvaluation::Prophet);
    for _ in 0..20 {
        let obs: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
        let ours = pac.act(&obs, false, &mut rng);
        assert_eq!(ours, act_one(pac.prophet(), &obs, false, &mut rng));
    }
    let names: Vec<String> = pac.named_tensors().into_iter().map(|(n, _)| n).collect();
    assert!(names.contains(&"actor.0.weight".to_owned()));
    assert!(names.contains(&"prophet.actor.0.weight".to_owned()));
    assert!(names.contains(&"prophet.critic.1.0.weight".to_owned()));
}

/// Synthetic demonstrations: 12 episodes of 25 steps on 4-D observations (three random
/// components and the step's place in the episode, so that the return is a function of the
/// observation), the expert's action `a = (0.8 s_0, -0.5 s_1 + 0.3 s_2)`, reward -1 per step,
/// the last step terminated.
fn demonstrations(rng: &mut ChaCha8Rng) -> Vec<Vec<Transition>> {
    (0..12)
        .map(|_| {
            (0..25)
                .map(|t| {
                    let mut obs: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
                    obs[3] = t as f32 / 12.0 - 1.0;
                    let action = vec![0.8 * obs[0], -0.5 * obs[1] + 0.3 * obs[2]];
                    let next_obs: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
                    Transition {
                        obs,
                        action,
                        reward: -1.0,
                        next_obs,
                        terminated: t == 24,
                        reached: t == 24,
                    }
                })
                .collect()
        })
        .collect()
}

#[test]
fn the_prophet_initialisation_clones_the_demonstrated_actions_and_fits_their_returns() {
    tch::set_num_threads(1);
    let learner = LearnerSettings {
        hidden: vec![64, 64],
        ..LearnerSettings::default()
    };
    let imitation = ImitationSettings {
        actor_steps: 1_500,
        critic_steps: 1_500,
        batch_size: 64,
        // These observations end with state, not a previous action.
        mask_previous_action: false,
    };
    for algo in Algo::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let demos = demonstrations(&mut rng);
        let mut pac = Pac::new(algo, 4, 2, &learner, PacSettings::default(), &mut rng).unwrap();
        let original_before = tensors(&pac, "actor.");
        let report = pac
            .initialise_prophet(&demos, &imitation, &mut rng)
            .unwrap();
        assert_eq!(report.transitions, 300);
        assert!(
            report.actor_loss_after < 0.05 * report.actor_loss_before,
            "{algo}: {report:?}"
        );
        // The prophet reproduces the expert's actions on the demonstrated states.
        let mut worst = 0.0f32;
        for t in demos.iter().flatten() {
            let a = act_one(pac.prophet(), &t.obs, false, &mut rng);
            for (x, y) in a.iter().zip(&t.action) {
                worst = worst.max((x - y).abs());
            }
        }
        assert!(worst < 0.15, "{algo}: worst action error {worst}");
        // Its critic fits the discounted returns, written out: G_t = -(1 - g^(25 - t)) / (1 - g).
        let gamma = learner.gamma;
        let mut abs_error = 0.0;
        for episode in &demos {
            for (t, tr) in episode.iter().enumerate() {
                let g = -(1.0 - gamma.powi(25 - t as i32)) / (1.0 - gamma);
                let x = tch::Tensor::from_slice(&tr.obs).view([1, 4]);
                let a = tch::Tensor::from_slice(&tr.action).view([1, 2]);
                abs_error += (pac.prophet().q_value(&x, &a).double_value(&[0, 0]) - g).abs();
            }
        }
        let mean_abs_error = abs_error / 300.0;
        // The returns range over [-15.4, -1]; a fit within 1.5 on average is far from the
        // untrained critic (whose outputs are near 0: error about 8).
        assert!(
            mean_abs_error < 1.5,
            "{algo}: mean |Q - G| {mean_abs_error}"
        );
        assert!(report.critic_loss_after < 0.1 * report.critic_loss_before);
        // The original set is left alone.
        assert_eq!(tensors(&pac, "actor."), original_before, "{algo}");
    }
}

#[test]
fn with_the_previous_action_masked_the_clone_follows_the_state_not_its_last_action() {
    // Observations (x0, x1, previous action): the expert's action (0.8 x0, -0.5 x1) changes
    // slowly, so the previous action alone predicts it well on the demonstrations (the copycat
    // shortcut). Masked, the clone must use x.
    tch::set_num_threads(1);
    let learner = LearnerSettings {
        hidden: vec![64, 64],
        ..LearnerSettings::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let demos: Vec<Vec<Transition>> = (0..10)
        .map(|_| {
            let (mut x0, mut x1): (f32, f32) =
                (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
            let mut previous = [0.0f32, 0.0];
            (0..30)
                .map(|_| {
                    x0 = (x0 + rng.random_range(-0.02..0.02)).clamp(-1.0, 1.0);
                    x1 = (x1 + rng.random_range(-0.02..0.02)).clamp(-1.0, 1.0);
                    let action = vec![0.8 * x0, -0.5 * x1];
                    let obs = vec![x0, x1, previous[0], previous[1]];
                    previous = [action[0], action[1]];
                    Transition {
                        obs: obs.clone(),
                        action,
                        reward: -1.0,
                        next_obs: obs,
                        terminated: false,
                        reached: false,
                    }
                })
                .collect()
        })
        .collect();
    let mut pac = Pac::new(Algo::Td3, 4, 2, &learner, PacSettings::default(), &mut rng).unwrap();
    let imitation = ImitationSettings {
        actor_steps: 2_000,
        critic_steps: 10,
        batch_size: 64,
        mask_previous_action: true,
    };
    pac.initialise_prophet(&demos, &imitation, &mut rng)
        .unwrap();
    // Fresh states with previous-action inputs that disagree with the state.
    let mut worst = 0.0f32;
    for _ in 0..200 {
        let (x0, x1) = (
            rng.random_range(-0.9f32..0.9),
            rng.random_range(-0.9f32..0.9),
        );
        let obs = [
            x0,
            x1,
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ];
        let a = act_one(pac.prophet(), &obs, false, &mut rng);
        worst = worst
            .max((a[0] - 0.8 * x0).abs())
            .max((a[1] + 0.5 * x1).abs());
    }
    assert!(worst < 0.2, "worst action error {worst}");
}

#[test]
fn the_prophet_initialisation_rejects_missing_or_mismatched_demonstrations() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut pac = Pac::new(Algo::Td3, 3, 2, &small(), PacSettings::default(), &mut rng).unwrap();
    let e = pac
        .initialise_prophet(&[], &ImitationSettings::default(), &mut rng)
        .unwrap_err();
    assert_eq!(e.kind(), "demonstrations");
    let demos = demonstrations(&mut rng); // 4-D observations, the learner takes 3
    let e = pac
        .initialise_prophet(&demos, &ImitationSettings::default(), &mut rng)
        .unwrap_err();
    assert_eq!(e.kind(), "demonstrations");
}

#[test]
fn an_update_counts_the_policy_updates_of_both_sets() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let settings = PacSettings {
        prophet_every: 2,
        ..PacSettings::default()
    };
    // DDPG's actor steps on every update: 1 on odd updates, 2 (with the prophet's) on even.
    let mut pac = Pac::new(Algo::Ddpg, 4, 2, &small(), settings, &mut rng).unwrap();
    let counts: Vec<u32> = (0..6)
        .map(|_| {
            pac.update(&batch(&mut rng, 8, 0.0), &mut rng)
                .policy_updates
        })
        .collect();
    assert_eq!(counts, [1, 2, 1, 2, 1, 2]);
}

#[test]
fn pac_settings_validation_names_the_bad_setting() {
    for (settings, name) in [
        (
            PacSettings {
                prophet_every: 0,
                ..PacSettings::default()
            },
            "prophet_every",
        ),
        (
            PacSettings {
                lambda2: -1.0,
                ..PacSettings::default()
            },
            "lambda2",
        ),
        (
            PacSettings {
                lambda1: f64::NAN,
                ..PacSettings::default()
            },
            "lambda1",
        ),
    ] {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        // `Pac` holds networks and has no Debug, so not `expect_err`.
        #[allow(clippy::err_expect)]
        let err = Pac::new(Algo::Td3, 4, 2, &small(), settings, &mut rng)
            .err()
            .expect(name);
        assert!(err.to_string().contains(name), "{err}");
    }
}
