//! The arm environment: determinism under a seed, the observation layout, the three ways an
//! episode ends, the reward it pays, clamping, the complexity levels and the config's checks.

use prophet_policy::env::{Complexity, Env, EnvConfig, GoalChoice, GoalSet, SceneSource};
use prophet_policy::observation::observation_dim;
use prophet_policy::reward::{CorSettings, RewardInputs, RewardSettings};
use prophet_policy::{Environment, Outcome};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn config(family: &str, count: usize, max_clutter: Option<usize>) -> EnvConfig {
    EnvConfig {
        scenes: SceneSource::Generated {
            family: family.into(),
            seed: 11,
            count,
            max_clutter,
        },
        ..EnvConfig::default()
    }
}

/// Runs `episodes` episodes of seeded random actions and records everything the env returned.
fn rollout(env: &mut Env, episodes: usize, seed: u64) -> Vec<(Vec<f32>, f32, Outcome, usize)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for _ in 0..episodes {
        let obs = env.reset();
        out.push((obs, 0.0, Outcome::Running, env.scene_index()));
        for _ in 0..40 {
            let a: Vec<f32> = (0..env.action_dim())
                .map(|_| rng.random_range(-1.0..=1.0))
                .collect();
            let s = env.step(&a);
            let done = s.outcome.done();
            out.push((s.observation, s.reward, s.outcome, env.scene_index()));
            if done {
                break;
            }
        }
    }
    out
}

#[test]
fn equal_seeds_give_equal_episodes_and_other_seeds_other_ones() {
    let c = config("table_low", 4, None);
    let mut a = Env::new(c.clone(), 5).unwrap();
    let mut b = Env::new(c.clone(), 5).unwrap();
    let ra = rollout(&mut a, 6, 1);
    let rb = rollout(&mut b, 6, 1);
    assert_eq!(ra, rb);
    let mut other = Env::new(c, 6).unwrap();
    let ro = rollout(&mut other, 6, 1);
    assert_ne!(ra, ro);
}

#[test]
fn the_observation_has_the_documented_layout() {
    let mut env = Env::new(config("table_medium", 1, None), 0).unwrap();
    let obs = env.reset();
    // UR10 (6 joints), 7 links with geometry and the gripper's 3 boxes.
    assert_eq!(observation_dim(6, 10), 64);
    assert_eq!(env.observation_dim(), 64);
    assert_eq!(obs.len(), 64);
    let loaded = env.scene();
    let q = loaded.scene.start.clone();
    let (lo, hi) = loaded.world.limits();
    for i in 0..6 {
        let expected = (q[i] - 0.5 * (lo[i] + hi[i])) / (0.5 * (hi[i] - lo[i]));
        assert!((obs[i] as f64 - expected).abs() < 1e-6, "joint {i}");
    }
    let tcp = loaded.scene.chain.tcp_pose(&q);
    let goal = env.goal().pose;
    let dp = goal.translation.vector - tcp.translation.vector;
    for k in 0..3 {
        assert!((obs[6 + k] as f64 - dp[k]).abs() < 1e-6);
    }
    // The rotation vector's norm is the rotation angle (scaled by 1/pi).
    let r = (obs[9] as f64).hypot(obs[10] as f64).hypot(obs[11] as f64) * std::f64::consts::PI;
    assert!((r - tcp.rotation.angle_to(&goal.rotation)).abs() < 1e-5);
    // Joint offset to the nearest goal configuration, found here by brute force.
    let nearest = env
        .goal()
        .configurations
        .iter()
        .min_by(|a, b| {
            let d = |c: &Vec<f64>| c.iter().zip(&q).map(|(x, y)| (x - y).powi(2)).sum::<f64>();
            d(a).total_cmp(&d(b))
        })
        .unwrap()
        .clone();
    for i in 0..6 {
        let expected = (nearest[i] - q[i]) / std::f64::consts::PI;
        assert!((obs[12 + i] as f64 - expected).abs() < 1e-6);
    }
    // Per-body features: distance in [-1, 1], direction unit or zero.
    for b in 0..10 {
        let f = &obs[18 + 4 * b..22 + 4 * b];
        assert!((-1.0..=1.0).contains(&f[0]));
        let n = (f[1] * f[1] + f[2] * f[2] + f[3] * f[3]).sqrt();
        assert!(
            n.abs() < 1e-6 || (n - 1.0).abs() < 1e-5,
            "direction norm {n}"
        );
    }
    // The previous action is zero after a reset, and the action after a step.
    assert!(obs[58..].iter().all(|&v| v == 0.0));
    let a = [0.5, -0.25, 0.0, 1.0, -1.0, 0.125];
    let s = env.step(&a);
    assert_eq!(&s.observation[58..], &a);
}

#[test]
fn the_step_limit_truncates_at_n_step_and_pays_cor() {
    let mut env = Env::new(config("table_low", 1, None), 0).unwrap();
    env.reset();
    let start = env.scene().scene.start.clone();
    let cor = CorSettings::default();
    let zero = [0.0f32; 6];
    for t in 0..300 {
        let s = env.step(&zero);
        assert_eq!(env.joints(), &start[..]);
        let m = env.measured().unwrap();
        let tcp = env.scene().scene.chain.tcp_pose(&start);
        let goal = env.goal().pose;
        let expected = cor.reward(&RewardInputs {
            position_error: (goal.translation.vector - tcp.translation.vector).norm(),
            rotation_error: tcp.rotation.angle_to(&goal.rotation),
            min_obstacle_distance: m.min_obstacle_distance,
            t_step: t,
            reached: false,
            collided: false,
        });
        assert!((s.reward as f64 - expected).abs() < 1e-5, "step {t}");
        if t < 299 {
            assert_eq!(s.outcome, Outcome::Running, "step {t}");
        } else {
            assert_eq!(s.outcome, Outcome::TimeLimit);
            assert!(s.outcome.truncated() && !s.outcome.terminated());
        }
    }
}

#[test]
fn moving_straight_to_the_nearest_ik_goal_reaches_it() {
    // Scenes with the table only; a joint-space straight line to the nearest IK configuration.
    let mut env = Env::new(config("table_low", 6, Some(0)), 0).unwrap();
    let mut reached = 0;
    for index in 0..6 {
        env.reset_to(index, 0).unwrap();
        let target = env.goal().configurations[env.goal().nearest(env.joints())].clone();
        let steps = target
            .iter()
            .zip(env.joints())
            .map(|(g, q)| ((g - q).abs() / 0.05).ceil() as usize)
            .max()
            .unwrap();
        let mut last = Outcome::Running;
        let mut taken = 0;
        while !last.done() {
            let a: Vec<f32> = target
                .iter()
                .zip(env.joints())
                .map(|(g, q)| ((g - q) / 0.05).clamp(-1.0, 1.0) as f32)
                .collect();
            last = env.step(&a).outcome;
            taken += 1;
        }
        let q = env.joints().to_vec();
        let loaded = env.scene();
        match last {
            Outcome::Reached => {
                reached += 1;
                assert!(taken <= steps);
                let tcp = loaded.scene.chain.tcp_pose(&q);
                let goal = env.goal().pose;
                assert!((tcp.translation.vector - goal.translation.vector).norm() <= 0.02);
                assert!(tcp.rotation.angle_to(&goal.rotation) <= 0.1);
                assert!(loaded.world.clearance(&q).distance >= 0.0);
            }
            Outcome::Collided => {
                assert!(loaded.world.clearance(&q).distance < 0.0, "scene {index}");
            }
            other => panic!("scene {index}: {other:?} after {taken} steps"),
        }
    }
    assert!(reached >= 3, "only {reached} of 6 straight lines reached");
}

#[test]
fn driving_into_the_table_ends_in_a_collision() {
    let mut env = Env::new(config("table_low", 1, Some(0)), 0).unwrap();
    env.reset();
    // Shoulder lift and elbow both down at full speed: the arm folds onto the table.
    let mut outcome = Outcome::Running;
    let mut steps = 0;
    let a = [0.0, 1.0, 1.0, 0.0, 0.0, 0.0];
    while !outcome.done() {
        outcome = env.step(&a).outcome;
        steps += 1;
    }
    assert_eq!(outcome, Outcome::Collided, "after {steps} steps");
    assert!(outcome.terminated());
    let loaded = env.scene();
    assert!(loaded.world.clearance(env.joints()).distance < 0.0);
    // One step earlier (undo the last increment) it was still clear.
    let prev: Vec<f64> = env
        .joints()
        .iter()
        .zip(a)
        .map(|(q, a)| q - a as f64 * 0.05)
        .collect();
    assert!(loaded.world.clearance(&prev).distance >= 0.0);
}

#[test]
fn actions_are_clamped_to_the_unit_box() {
    let c = config("table_low", 1, None);
    let mut a = Env::new(c.clone(), 3).unwrap();
    let mut b = Env::new(c, 3).unwrap();
    a.reset();
    b.reset();
    let sa = a.step(&[5.0, -7.0, 0.5, f32::NAN, 1.0, -1.0]);
    let sb = b.step(&[1.0, -1.0, 0.5, 0.0, 1.0, -1.0]);
    assert_eq!(sa, sb);
    assert_eq!(a.joints(), b.joints());
}

#[test]
fn the_sparse_reward_pays_only_at_the_end() {
    let mut c = config("table_low", 1, Some(0));
    c.reward = RewardSettings::Sparse(Default::default());
    let mut env = Env::new(c, 0).unwrap();
    env.reset();
    let a = [0.0, 1.0, 1.0, 0.0, 0.0, 0.0];
    loop {
        let s = env.step(&a);
        if s.outcome.done() {
            assert_eq!(s.outcome, Outcome::Collided);
            assert_eq!(s.reward, -1.0);
            break;
        }
        assert_eq!(s.reward, 0.0);
    }
}

#[test]
fn complexity_levels_use_the_table_families_and_their_clutter() {
    for (level, family, (lo, hi)) in [
        (Complexity::Low, "table_low", (2, 3)),
        (Complexity::Medium, "table_medium", (5, 7)),
        (Complexity::High, "table_high", (10, 14)),
    ] {
        assert_eq!(level.family().name(), family);
        let c = EnvConfig {
            scenes: SceneSource::complexity(level, 2, 2),
            ..EnvConfig::default()
        };
        let mut env = Env::new(c, 0).unwrap();
        env.preload().unwrap();
        for i in 0..2 {
            env.reset_to(i, 0).unwrap();
            // The table fixture plus the clutter.
            let n = env.scene().scene.obstacles.len() - 1;
            assert!((lo..=hi).contains(&n), "{family}: {n} clutter obstacles");
        }
    }
    // max_clutter cuts the clutter and keeps the fixtures.
    let mut env = Env::new(config("table_high", 1, Some(4)), 0).unwrap();
    env.reset();
    assert_eq!(env.scene().scene.obstacles.len(), 5);
}

#[test]
fn the_config_round_trips_through_json_and_rejects_bad_fields() {
    let c = EnvConfig {
        max_joint_step: vec![0.1, 0.1, 0.1, 0.2, 0.2, 0.2],
        ..config("table_high", 7, Some(9))
    };
    let text = serde_json::to_string(&c).unwrap();
    let back: EnvConfig = serde_json::from_str(&text).unwrap();
    assert_eq!(back, c);
    assert!(serde_json::from_str::<EnvConfig>(r#"{"max_step": 3}"#).is_err());
    let defaults: EnvConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(defaults, EnvConfig::default());
    assert_eq!(defaults.max_steps, 300);

    let bad = |c: EnvConfig| Env::new(c, 0).unwrap_err();
    let e = bad(EnvConfig {
        max_joint_step: vec![0.1, 0.1],
        ..config("table_low", 1, None)
    });
    assert_eq!(e.kind(), "invalid_config");
    assert!(e.to_string().contains("max_joint_step"));
    assert_eq!(bad(config("forest", 1, None)).kind(), "invalid_config");
    assert_eq!(bad(config("table_low", 0, None)).kind(), "invalid_config");
    assert_eq!(
        bad(EnvConfig {
            position_tolerance: 0.0,
            ..config("table_low", 1, None)
        })
        .kind(),
        "invalid_config"
    );
    let e = bad(EnvConfig {
        scenes: SceneSource::Files {
            paths: vec!["/nonexistent/scene.json".into()],
        },
        ..EnvConfig::default()
    });
    assert_eq!(e.kind(), "scene");
}

#[test]
fn scene_files_work_as_a_source() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = root.join("scenes");
    let mut files: Vec<_> = std::fs::read_dir(dir.join("ur10"))
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.extension().is_some_and(|x| x == "json")
                && !p.to_string_lossy().ends_with(".meta.json")
                && p.to_string_lossy().contains("table_")
        })
        .collect();
    files.sort();
    files.truncate(2);
    assert!(
        !files.is_empty(),
        "no generated table scenes under {}",
        dir.display()
    );
    let c = EnvConfig {
        scenes: SceneSource::Files { paths: files },
        ..EnvConfig::default()
    };
    let mut env = Env::new(c, 0).unwrap();
    let obs = env.reset();
    assert_eq!(obs.len(), 64);
    let s = env.step(&[0.0; 6]);
    assert_eq!(s.outcome, Outcome::Running);
}

/// The observation and the collision decision of every step against the cold queries they
/// replaced (the safety crate's `link_features` into `build_observation`, and
/// `min distance < margin || !is_valid`): seeded random actions in generated table_low, medium
/// and high scenes, margins 0 and 0.02 m, 3,000 steps in all. The warm-started search may only
/// change the cost, not a value (the tolerance 1e-6 is far above what it changes: nothing).
#[test]
fn warm_started_steps_observe_what_the_cold_queries_observe() {
    use prophet_policy::observation::{build_observation, ObservationInputs};
    use prophet_safety::features::FEATURE_RANGE;
    let (mut steps, mut collided, mut near) = (0usize, 0usize, 0usize);
    let (mut features, mut want) = (Vec::new(), Vec::new());
    for (k, family) in ["table_low", "table_medium", "table_high"]
        .iter()
        .enumerate()
    {
        for margin in [0.0, 0.02] {
            let c = EnvConfig {
                collision_margin: margin,
                ..config(family, 3, None)
            };
            let mut env = Env::new(c, 40 + k as u64).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(90 + k as u64);
            env.reset();
            for _ in 0..500 {
                let a: Vec<f32> = (0..env.action_dim())
                    .map(|_| rng.random_range(-1.0..=1.0))
                    .collect();
                let s = env.step(&a);
                let loaded = env.scene();
                let world = &loaded.world;
                let q = env.joints();
                world.link_features(q, &mut features);
                let (lower, upper) = world.limits();
                let goal = env.goal();
                let previous: Vec<f32> = a.iter().map(|v| v.clamp(-1.0, 1.0)).collect();
                build_observation(
                    &env.config().observation,
                    &ObservationInputs {
                        q,
                        lower,
                        upper,
                        tcp: &world.chain().tcp_pose(q),
                        goal: &goal.pose,
                        nearest_goal: &goal.configurations[goal.nearest(q)],
                        features: &features,
                        previous_action: &previous,
                    },
                    &mut want,
                );
                assert_eq!(s.observation.len(), want.len());
                for (i, (g, w)) in s.observation.iter().zip(&want).enumerate() {
                    assert!(
                        (g - w).abs() <= 1e-6,
                        "observation[{i}] at {q:?}: {g} (warm) vs {w} (cold)"
                    );
                }
                let min = features
                    .iter()
                    .map(|f| f.distance)
                    .fold(FEATURE_RANGE, f64::min);
                let old = min < margin || !world.is_valid(q, margin);
                assert_eq!(s.outcome == Outcome::Collided, old, "collision at {q:?}");
                collided += usize::from(old);
                near += features.iter().filter(|f| f.obstacle.is_some()).count();
                steps += 1;
                if s.outcome.done() {
                    env.reset();
                }
            }
        }
    }
    assert_eq!(steps, 3000);
    assert!(
        collided > 0 && near > steps * 5,
        "{collided} collisions, {near} near features"
    );
}

/// `DirectFirst` keeps, of each goal's collision-free IK configurations, those whose straight
/// joint segment from the start is certified, when there are any: a subset of `Nearest`'s, and
/// every kept segment is clear of the scene clearance at 2,000 samples (an independent check of
/// what the certified check promised). Over 30 scenes both kinds of goal occur.
#[test]
fn direct_first_aims_at_configurations_the_straight_line_reaches() {
    let count = 30;
    let mut nearest = Env::new(
        EnvConfig {
            goal_choice: GoalChoice::Nearest,
            ..config("table_medium", count, None)
        },
        0,
    )
    .unwrap();
    let mut direct = Env::new(config("table_medium", count, None), 0).unwrap();
    assert_eq!(direct.config().goal_choice, GoalChoice::DirectFirst);
    let (mut narrowed, mut kept_all) = (0, 0);
    for index in 0..count {
        nearest.reset_to(index, 0).unwrap();
        direct.reset_to(index, 0).unwrap();
        let (all, chosen) = (nearest.scene(), direct.scene());
        assert_eq!(all.goals.len(), chosen.goals.len());
        let (start, margin) = (&all.scene.start, all.scene.clearance);
        for ((ga, a), (gc, c)) in all.goals.iter().zip(&chosen.goals) {
            assert_eq!(ga, gc);
            assert!(c
                .configurations
                .iter()
                .all(|q| a.configurations.contains(q)));
            if c.configurations.len() == a.configurations.len() {
                kept_all += 1;
                continue;
            }
            narrowed += 1;
            for q in &c.configurations {
                for k in 0..=2000 {
                    let t = k as f64 / 2000.0;
                    let p: Vec<f64> = start.iter().zip(q).map(|(s, g)| s + t * (g - s)).collect();
                    let d = chosen.world.clearance(&p).distance;
                    assert!(
                        d >= margin - 1e-9,
                        "scene {index}: {d} < {margin} at t = {t}"
                    );
                }
            }
        }
    }
    assert!(
        narrowed > 0 && kept_all > 0,
        "narrowed {narrowed}, kept all {kept_all}"
    );
}

/// Whether the straight joint segment from `start` to `q` stays at least `margin` from
/// everything at 2,000 evenly spaced samples (an independent, sampled look).
fn line_is_clear_when_sampled(
    world: &prophet_safety::CollisionWorld,
    start: &[f64],
    q: &[f64],
    margin: f64,
) -> bool {
    (0..=2000).all(|k| {
        let t = k as f64 / 2000.0;
        let p: Vec<f64> = start.iter().zip(q).map(|(s, g)| s + t * (g - s)).collect();
        world.clearance(&p).distance >= margin - 1e-9
    })
}

#[test]
fn episodes_of_the_goal_set_without_straight_line_only_draw_goals_no_straight_line_reaches() {
    let count = 60;
    let mut all = Env::new(
        EnvConfig {
            goal_choice: GoalChoice::Nearest,
            ..config("table_medium", count, None)
        },
        3,
    )
    .unwrap();
    // The flags: a goal marked as having a straight line has one that is clear when sampled.
    let (mut with_line, mut without_line) = (0, 0);
    for index in 0..count {
        all.reset_to(index, 0).unwrap();
        let loaded = all.scene();
        assert_eq!(loaded.straight_line.len(), loaded.goals.len());
        for ((_, goal), &line) in loaded.goals.iter().zip(&loaded.straight_line) {
            if line {
                with_line += 1;
                assert!(goal
                    .configurations
                    .iter()
                    .any(|q| line_is_clear_when_sampled(
                        &loaded.world,
                        &loaded.scene.start,
                        q,
                        loaded.scene.clearance
                    )));
            } else {
                without_line += 1;
            }
        }
    }
    assert!(
        with_line > 0 && without_line > 0,
        "{with_line} / {without_line}"
    );
    // Draws: every episode's goal is one without a straight line, whatever the scene drawn.
    let mut hard = Env::new(
        EnvConfig {
            goal_set: GoalSet::WithoutStraightLine,
            ..config("table_medium", count, None)
        },
        11,
    )
    .unwrap();
    let mut scenes_seen = std::collections::BTreeSet::new();
    for _ in 0..300 {
        Environment::reset(&mut hard);
        let loaded = hard.scene();
        assert!(!loaded.straight_line[hard.goal_index()]);
        scenes_seen.insert(hard.scene_index());
        // The same goal in the environment of every goal: no configuration is reached by a
        // certified straight segment.
        all.reset_to(hard.scene_index(), hard.goal_index()).unwrap();
        let start = &all.scene().scene.start;
        assert!(all.goal().configurations.iter().all(|q| !all
            .scene()
            .world
            .segment_is_safe(start, q, all.scene().scene.clearance)
            .is_safe()));
    }
    assert!(scenes_seen.len() > 1, "draws cover several scenes");
}
