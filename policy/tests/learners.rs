//! The learners' parts against independent references: the soft update against its formula, the
//! actor's forward against a plain-Rust forward over the checkpoint's arrays, SAC's log-density
//! against the closed form, the critic loss's weighting and masking against their analytic
//! minimisers, TD3's policy delay, and reproducibility under a seed.
#![cfg(feature = "train")]

mod learners_point;

use learners_point::PointReach;
use prophet_policy::algo::actor::GaussianActor;
use prophet_policy::algo::{
    build, build_actor_critic as build_set, Algo, BatchTensors, ChaCha8Rng, CriticTarget,
    LearnerSettings,
};
use prophet_policy::checkpoint::{
    learner_arrays, read_arrays, read_manifest, write_checkpoint, NamedArray, PolicyManifest,
};
use prophet_policy::memory::Batch;
use prophet_policy::nn::{Mlp, OutputActivation, SoftUpdate};
use prophet_policy::train::{
    episodes_csv, evaluate_every_goal, train, CurvePoint, Evaluation, TrainReport, TrainSettings,
};
use prophet_policy::Environment;
use rand::{Rng, SeedableRng};
use tch::{nn::VarStore, Device, Kind, Tensor};

/// Small networks; libtorch on one thread (its OpenMP pool spins badly on a loaded machine).
fn small() -> LearnerSettings {
    tch::set_num_threads(1);
    LearnerSettings {
        hidden: vec![16, 8],
        ..LearnerSettings::default()
    }
}

fn random_batch(rng: &mut ChaCha8Rng, n: usize, obs_dim: usize, action_dim: usize) -> Batch {
    let mut uniform =
        |k: usize| -> Vec<f32> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let obs = uniform(n * obs_dim);
    let action = uniform(n * action_dim);
    let reward = uniform(n);
    let next_obs = uniform(n * obs_dim);
    let terminated = (0..n).map(|i| if i % 7 == 0 { 1.0 } else { 0.0 }).collect();
    let reached = (0..n)
        .map(|i| if i % 14 == 0 { 1.0 } else { 0.0 })
        .collect();
    Batch {
        obs,
        action,
        reward,
        next_obs,
        terminated,
        reached,
        len: n,
        obs_dim,
        action_dim,
    }
}

fn values(t: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t.detach().contiguous().view([-1])).unwrap()
}

/// The actor's forward pass from checkpoint arrays, in f64: ReLU hidden layers, tanh output.
fn reference_actor(arrays: &[NamedArray], obs: &[f32]) -> Vec<f64> {
    let layer = |i: usize, part: &str| {
        arrays
            .iter()
            .find(|a| a.name == format!("actor.{i}.{part}"))
            .cloned()
    };
    let mut x: Vec<f64> = obs.iter().map(|&v| f64::from(v)).collect();
    let mut i = 0;
    while let Some(w) = layer(i, "weight") {
        let b = layer(i, "bias").expect("every layer has a bias");
        let (out, inp) = (w.shape[0], w.shape[1]);
        assert_eq!(inp, x.len());
        let mut y: Vec<f64> = (0..out)
            .map(|r| {
                f64::from(b.data[r])
                    + (0..inp)
                        .map(|c| f64::from(w.data[r * inp + c]) * x[c])
                        .sum::<f64>()
            })
            .collect();
        i += 1;
        let last = layer(i, "weight").is_none();
        for v in &mut y {
            *v = if last { v.tanh() } else { v.max(0.0) };
        }
        x = y;
    }
    assert!(i >= 2, "the checkpoint holds the actor's layers");
    x
}

#[test]
fn soft_update_moves_every_target_parameter_a_tau_fraction_towards_the_online_one() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let online = VarStore::new(Device::Cpu);
    let _net = Mlp::new(&online.root(), &[3, 5, 2], OutputActivation::Tanh, &mut rng);
    let target = VarStore::new(Device::Cpu);
    let _target_net = Mlp::new(&target.root(), &[3, 5, 2], OutputActivation::Tanh, &mut rng);
    let sync = SoftUpdate::new(&online, &target);
    // After construction the target is a copy.
    for (name, t) in target.variables() {
        assert_eq!(values(&t), values(&online.variables()[&name]), "{name}");
    }
    // Move the online network, then update with tau = 0.25.
    tch::no_grad(|| {
        for (_, mut t) in online.variables() {
            let shifted = &t * 2.0 + 0.5;
            t.copy_(&shifted);
        }
    });
    let before: Vec<(String, Vec<f32>)> = target
        .variables()
        .into_iter()
        .map(|(n, t)| (n, values(&t)))
        .collect();
    sync.update(0.25);
    let online_vars = online.variables();
    let target_vars = target.variables();
    for (name, old) in before {
        let new = values(&target_vars[&name]);
        let src = values(&online_vars[&name]);
        for k in 0..old.len() {
            let expected = 0.25 * src[k] + 0.75 * old[k];
            assert!((new[k] - expected).abs() < 1e-6, "{name}[{k}]");
        }
    }
}

#[test]
fn every_actor_checkpoint_matches_a_plain_forward_over_its_arrays() {
    let dir = std::env::temp_dir().join(format!("prophet-learners-ckpt-{}", std::process::id()));
    for algo in Algo::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let learner = build(algo, 6, 3, &small(), &mut rng).unwrap();
        let arrays = learner_arrays(learner.as_ref());
        let manifest = PolicyManifest {
            observation_dim: 6,
            action_dim: 3,
            hidden: small().hidden,
            env: serde_json::Value::Null,
            algo: algo.to_string(),
            seed: 11,
            steps: 0,
            robot: None,
        };
        write_checkpoint(&dir, &arrays, &manifest).unwrap();
        let read = read_arrays(&dir.join("policy.safetensors")).unwrap();
        assert_eq!(read, {
            let mut sorted = arrays.clone();
            sorted.sort_by(|a, b| a.name.cmp(&b.name));
            sorted
        });
        assert_eq!(read_manifest(&dir).unwrap(), manifest);
        let shapes: Vec<(&str, &[usize])> = read
            .iter()
            .filter(|a| a.name.starts_with("actor."))
            .map(|a| (a.name.as_str(), a.shape.as_slice()))
            .collect();
        assert_eq!(
            shapes,
            vec![
                ("actor.0.bias", &[16][..]),
                ("actor.0.weight", &[16, 6][..]),
                ("actor.1.bias", &[8][..]),
                ("actor.1.weight", &[8, 16][..]),
                ("actor.2.bias", &[3][..]),
                ("actor.2.weight", &[3, 8][..]),
            ],
            "{algo}"
        );
        let mut obs_rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..50 {
            let obs: Vec<f32> = (0..6).map(|_| obs_rng.random_range(-2.0..2.0)).collect();
            let ours = learner.act(&obs, false, &mut obs_rng);
            let reference = reference_actor(&read, &obs);
            for (a, r) in ours.iter().zip(&reference) {
                assert!((f64::from(*a) - r).abs() < 1e-5, "{algo}: {a} vs {r}");
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sac_log_density_is_the_tanh_squashed_gaussian_density() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let actor = GaussianActor::new(4, &[12], 2, 3e-4, None, &mut rng);
    let obs = Tensor::from_slice(&[0.3f32, -0.2, 0.8, 0.1, -0.5, 0.4, 0.0, 0.9]).view([2, 4]);
    let sample = tch::no_grad(|| actor.sample(&obs, &mut rng));
    let features = actor.net.features(&obs);
    let mean = values(&actor.net.head(&features, &obs));
    let log_std = values(&tch::nn::Module::forward(&actor.log_std, &features));
    let action = values(&sample.action);
    let log_prob = values(&sample.log_prob);
    #[allow(clippy::needless_range_loop)] // row and k index the flat batch
    for row in 0..2 {
        let mut expected = 0.0f64;
        for k in 0..2 {
            let i = row * 2 + k;
            let a = f64::from(action[i]);
            let u = a.atanh();
            let sigma = f64::from(log_std[i]).exp();
            let z = (u - f64::from(mean[i])) / sigma;
            expected += -0.5 * z * z
                - sigma.ln()
                - 0.5 * (2.0 * std::f64::consts::PI).ln()
                - (1.0 - a * a).ln();
        }
        assert!(
            (f64::from(log_prob[row]) - expected).abs() < 1e-3,
            "row {row}: {} vs {expected}",
            log_prob[row]
        );
    }
}

#[test]
fn critic_steps_fit_the_weighted_targets_and_a_zero_mask_drops_a_target() {
    // Q minimises sum_k w_k mean(mask_k (Q - y_k)^2): with y = +1 and y = -1 weighted 1 : 3 the
    // minimiser is (1 - 3) / 4 = -0.5; masking the second target out leaves +1.
    for (mask_value, expected) in [(1.0f32, -0.5f32), (0.0, 1.0)] {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let fast = LearnerSettings {
            critic_lr: 3e-3,
            ..small()
        };
        let mut set = build_set(Algo::Ddpg, 3, 2, &fast, &mut rng).unwrap();
        let batch = BatchTensors::from_batch(&random_batch(&mut rng, 32, 3, 2));
        let plus = Tensor::ones([32, 1], (Kind::Float, Device::Cpu));
        let minus = -&plus;
        let mask = Tensor::full([32, 1], f64::from(mask_value), (Kind::Float, Device::Cpu));
        for _ in 0..1500 {
            set.critic_step(
                &batch,
                &[
                    CriticTarget {
                        weight: 1.0,
                        value: &plus,
                        mask: None,
                    },
                    CriticTarget {
                        weight: 3.0,
                        value: &minus,
                        mask: Some(&mask),
                    },
                ],
            );
        }
        let q = values(&set.q_value(&batch.obs, &batch.action));
        for v in q {
            assert!(
                (v - expected).abs() < 0.02,
                "mask {mask_value}: Q = {v}, expected {expected}"
            );
        }
    }
}

#[test]
fn td3_steps_its_actor_on_every_second_update_and_the_others_on_every_update() {
    let mut batch_rng = ChaCha8Rng::seed_from_u64(4);
    let batch = random_batch(&mut batch_rng, 16, 3, 2);
    for (algo, pattern) in [
        (Algo::Td3, [false, true, false, true, false, true]),
        (Algo::Ddpg, [true; 6]),
        (Algo::Sac, [true; 6]),
    ] {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut learner = build(algo, 3, 2, &small(), &mut rng).unwrap();
        let stepped: Vec<bool> = (0..6)
            .map(|_| learner.update(&batch, &mut rng).actor_loss.is_some())
            .collect();
        assert_eq!(stepped, pattern, "{algo}");
    }
}

#[test]
fn the_same_seed_gives_the_same_networks_and_the_same_updates() {
    for algo in Algo::ALL {
        let run = |seed: u64| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut learner = build(algo, 4, 2, &small(), &mut rng).unwrap();
            let mut batch_rng = ChaCha8Rng::seed_from_u64(100);
            for _ in 0..20 {
                let batch = random_batch(&mut batch_rng, 32, 4, 2);
                learner.update(&batch, &mut rng);
            }
            let obs = [0.1f32, -0.4, 0.7, 0.2];
            (
                learner.act(&obs, false, &mut rng),
                learner.act(&obs, true, &mut rng),
            )
        };
        assert_eq!(run(21), run(21), "{algo}");
        assert_ne!(
            run(21).0,
            run(22).0,
            "{algo}: different seeds, different actors"
        );
    }
}

#[test]
fn a_training_run_is_reproduced_by_its_seeds() {
    tch::set_num_threads(1);
    let run = || {
        let mut env = PointReach::new(3);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut learner = build(Algo::Sac, 4, 2, &small(), &mut rng).unwrap();
        let settings = TrainSettings {
            steps: 400,
            batch_size: 32,
            warmup_steps: 100,
            eval_every: 200,
            eval_episodes: 3,
            seed: 3,
            ..TrainSettings::default()
        };
        let mut seen = 0u64;
        let report = train(
            learner.as_mut(),
            &mut env,
            &mut || Box::new(PointReach::new(99)),
            &settings,
            &mut |p| seen = p.step,
        )
        .unwrap();
        assert_eq!(seen, 400);
        assert_eq!(report.updates, 300);
        let curve: Vec<_> = report
            .curve
            .iter()
            .map(|p| {
                (
                    p.step,
                    p.episodes,
                    p.updates,
                    p.train_success,
                    p.eval_success,
                    p.eval_return,
                )
            })
            .collect();
        (curve, learner.act(&[0.0, 0.0, 0.5, 0.5], false, &mut rng))
    };
    let first = run();
    assert_eq!(first.0.len(), 2, "evaluations at steps 200 and 400");
    assert_eq!(first, run());
}

#[test]
fn settings_validation_names_the_bad_setting() {
    let cases: Vec<(LearnerSettings, &str)> = vec![
        (
            LearnerSettings {
                hidden: vec![],
                ..small()
            },
            "hidden",
        ),
        (
            LearnerSettings {
                actor_lr: 0.0,
                ..small()
            },
            "actor_lr",
        ),
        (
            LearnerSettings {
                critic_lr: f64::NAN,
                ..small()
            },
            "critic_lr",
        ),
        (
            LearnerSettings {
                gamma: 1.0,
                ..small()
            },
            "gamma",
        ),
        (
            LearnerSettings {
                tau: 0.0,
                ..small()
            },
            "tau",
        ),
        (
            LearnerSettings {
                policy_delay: 0,
                ..small()
            },
            "policy_delay",
        ),
        (
            LearnerSettings {
                exploration_noise: -0.1,
                ..small()
            },
            "exploration_noise",
        ),
    ];
    for (settings, name) in cases {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let err = build(Algo::Td3, 3, 2, &settings, &mut rng)
            .err()
            .expect(name);
        assert_eq!(err.kind(), "invalid_setting");
        assert!(err.to_string().contains(name), "{err}");
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    assert_eq!(
        build(Algo::Td3, 0, 2, &small(), &mut rng)
            .err()
            .unwrap()
            .kind(),
        "zero_dimension"
    );
    assert_eq!("TD3".parse::<Algo>().unwrap(), Algo::Td3);
    assert_eq!("ppo".parse::<Algo>().err().unwrap().kind(), "unknown_algo");
}

#[test]
fn training_refuses_an_environment_of_other_dimensions() {
    let mut env = PointReach::new(0);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut learner = build(Algo::Td3, 5, 2, &small(), &mut rng).unwrap();
    let err = train(
        learner.as_mut(),
        &mut env,
        &mut || Box::new(PointReach::new(1)),
        &TrainSettings::default(),
        &mut |_| {},
    )
    .err()
    .unwrap();
    assert_eq!(err.kind(), "dimension_mismatch");
    let _ = env.observation_dim();
}

#[test]
fn the_episode_log_holds_every_ended_episode_in_order_and_its_csv_one_line_each() {
    tch::set_num_threads(1);
    let mut env = PointReach::new(4);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut learner = build(Algo::Td3, 4, 2, &small(), &mut rng).unwrap();
    let settings = TrainSettings {
        steps: 600,
        batch_size: 32,
        warmup_steps: 100,
        eval_every: 300,
        eval_episodes: 2,
        seed: 4,
        ..TrainSettings::default()
    };
    let report = train(
        learner.as_mut(),
        &mut env,
        &mut || Box::new(PointReach::new(98)),
        &settings,
        &mut |_| {},
    )
    .unwrap();
    let log = &report.episode_log;
    assert_eq!(log.len() as u64, report.episodes);
    assert!(!log.is_empty());
    let mut previous_end = 0;
    for (i, e) in log.iter().enumerate() {
        assert_eq!(e.episode, i as u64 + 1);
        // Episodes follow each other: each starts the step after the previous one ended.
        assert_eq!(e.end_step, previous_end + e.length, "episode {}", e.episode);
        previous_end = e.end_step;
    }
    assert!(previous_end <= 600);
    let csv = episodes_csv(log);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "episode,end_step,length,outcome,success,return");
    assert_eq!(lines.len(), log.len() + 1);
    let successes = lines[1..]
        .iter()
        .filter(|l| l.split(',').nth(4) == Some("1"))
        .count();
    let reached = log
        .iter()
        .filter(|e| e.outcome == prophet_policy::Outcome::Reached)
        .count();
    assert_eq!(successes, reached);
    // TD3 steps its actor on every second of the 500 updates.
    assert_eq!(report.updates, 500);
    assert_eq!(report.policy_updates, 250);
    assert_eq!(
        report.policy_updates_per_1000_steps(600),
        250.0 * 1000.0 / 600.0
    );
}

#[test]
fn steps_to_a_level_is_the_first_evaluation_at_or_above_it() {
    let point = |step: u64, eval_success: f64| CurvePoint {
        step,
        episodes: 0,
        updates: 0,
        train_success: 0.0,
        eval_success,
        eval_return: 0.0,
        seconds: 0.0,
    };
    let report = TrainReport {
        curve: vec![
            point(1000, 0.5),
            point(2000, 0.95),
            point(3000, 0.85),
            point(4000, 0.9),
        ],
        episode_log: Vec::new(),
        episodes: 0,
        updates: 0,
        policy_updates: 0,
        seconds: 0.0,
        final_evaluation: Evaluation {
            episodes: 1,
            reached: 0,
            collided: 0,
            mean_return: 0.0,
            mean_length: 0.0,
        },
    };
    assert_eq!(report.steps_to(0.9), Some(2000));
    assert_eq!(report.steps_to(0.96), None);
}

#[test]
fn the_goal_sweep_runs_one_episode_per_feasible_goal_of_every_scene() {
    use prophet_policy::env::{Env, EnvConfig, SceneSource};
    let config = EnvConfig {
        scenes: SceneSource::Generated {
            family: "table_low".into(),
            seed: 5,
            count: 4,
            max_clutter: None,
        },
        ..EnvConfig::default()
    };
    // The reference: every scene's usable goals counted and run here, one by one, with the
    // same straight-line policy (the joint offset to the nearest IK goal, observation [12, 18)).
    let straight = |obs: &[f32]| -> Vec<f32> {
        obs[12..18]
            .iter()
            .map(|o| (o * std::f32::consts::PI / 0.05).clamp(-1.0, 1.0))
            .collect()
    };
    let mut env = Env::new(config.clone(), 0).unwrap();
    let (mut goals, mut reached, mut collided) = (0, 0, 0);
    for index in 0..4 {
        env.reset_to(index, 0).unwrap();
        for goal in 0..env.scene().goals.len() {
            let mut obs = env.reset_to(index, goal).unwrap();
            goals += 1;
            loop {
                let s = env.step(&straight(&obs));
                obs = s.observation;
                match s.outcome {
                    prophet_policy::Outcome::Running => {}
                    prophet_policy::Outcome::Reached => {
                        reached += 1;
                        break;
                    }
                    prophet_policy::Outcome::Collided => {
                        collided += 1;
                        break;
                    }
                    prophet_policy::Outcome::TimeLimit => break,
                }
            }
        }
    }
    let mut env = Env::new(config, 1).unwrap();
    let sweep = evaluate_every_goal(&mut env, &mut |o| straight(o)).unwrap();
    assert_eq!(sweep.scenes, 4);
    assert_eq!(
        (sweep.goals, sweep.reached, sweep.collided),
        (goals, reached, collided)
    );
    assert_eq!(
        sweep.goals,
        sweep.reached + sweep.collided + sweep.time_limit
    );
    assert!(sweep.reached > 0);
    // Standing still reaches nothing.
    let still = evaluate_every_goal(&mut env, &mut |_| vec![0.0; 6]).unwrap();
    assert_eq!((still.goals, still.reached), (goals, 0));
}
