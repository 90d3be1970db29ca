//! PAC (paper eq. 1-8) over the base learners: eq. 3's selection, the delayed prophet updates
//! of eq. 8, and the (1 - d) mask of the prophet auxiliary loss.
#![cfg(feature = "train")]

use prophet_policy::algo::pac::{select, Chosen, Pac, PacSettings};
use prophet_policy::algo::{Algo, ChaCha8Rng, Learner, LearnerSettings, SeedableRng};
use prophet_policy::memory::Batch;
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
fn deterministic_actions_and_the_checkpoint_actor_are_the_original_set() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let pac = Pac::new(Algo::Td3, 4, 2, &small(), PacSettings::default(), &mut rng).unwrap();
    let obs = [0.2f32, -0.1, 0.4, 0.3];
    let ours = pac.act(&obs, false, &mut rng);
    let original = prophet_policy::algo::learner::act_one(pac.original(), &obs, false, &mut rng);
    assert_eq!(ours, original);
    let names: Vec<String> = pac.named_tensors().into_iter().map(|(n, _)| n).collect();
    assert!(names.contains(&"actor.0.weight".to_owned()));
    assert!(names.contains(&"prophet.actor.0.weight".to_owned()));
    assert!(names.contains(&"prophet.critic.1.0.weight".to_owned()));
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
        let err = Pac::new(Algo::Td3, 4, 2, &small(), settings, &mut rng)
            .err()
            .expect(name);
        assert!(err.to_string().contains(name), "{err}");
    }
}
