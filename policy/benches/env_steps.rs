//! Environment steps on the UR10 with 10 obstacles (a generated `table_high` scene, seed 11,
//! index 0, cut to the table and 9 clutter obstacles), observation and COR reward included,
//! with seeded random actions (seed 3) and a reset whenever an episode ends (issue 5: at least
//! 100,000 steps/s per core, i.e. at most 10 us a step). The parts of a step are measured
//! alone at the configurations such a run visits: TCP forward kinematics, the per-body
//! obstacle features (cold, as `link_features`; warm-started along the run, as the observation
//! computes them; and warm together with the validity check, as a step does), the early-exit
//! validity check, the observation assembly and the reward.
//!
//! Besides criterion's wall-clock time, each case prints `cpu time per call`: the time the
//! benchmark thread ran on a CPU (Linux `/proc/thread-self/schedstat`, tick-updated, so read
//! over about two seconds of calls), which other processes taking the cores do not inflate.

use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use prophet_policy::env::{Env, EnvConfig, SceneSource};
use prophet_policy::observation::{build_observation, ObservationInputs, ObservationSettings};
use prophet_policy::reward::{CorSettings, RewardInputs};
use prophet_policy::Environment;
use prophet_safety::features::FEATURE_RANGE;
use prophet_safety::FeatureWarmStart;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Nanoseconds this thread has run on a CPU.
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .expect("Linux /proc/thread-self/schedstat")
}

/// `PROPHET_BENCH_CALLS=N`: every [`report`] makes exactly N calls (instead of about two
/// seconds' worth) and criterion's own measurement is skipped, so that instruction counts
/// (`valgrind --tool=callgrind`) of a run are reproducible.
fn fixed_calls() -> Option<u64> {
    std::env::var("PROPHET_BENCH_CALLS").ok().map(|v| {
        v.parse()
            .expect("PROPHET_BENCH_CALLS must be a number of calls")
    })
}

/// Runs `f` for about two seconds of wall time (or [`fixed_calls`] times) and prints the cpu
/// and wall time per call. `PROPHET_BENCH_ONLY=NAME` skips every other case (for
/// `valgrind --tool=callgrind --toggle-collect='*report*'`: one case's instructions alone).
#[inline(never)]
fn report(name: &str, mut f: impl FnMut()) {
    if std::env::var("PROPHET_BENCH_ONLY").is_ok_and(|only| only != name) {
        return;
    }
    let (t0, c0) = (Instant::now(), cpu_ns());
    let mut n = 0u64;
    let fixed = fixed_calls();
    if let Some(calls) = fixed {
        while n < calls {
            f();
            n += 1;
        }
    }
    while fixed.is_none() && t0.elapsed().as_secs_f64() < 2.0 {
        for _ in 0..100 {
            f();
        }
        n += 100;
    }
    let wall = t0.elapsed().as_secs_f64() * 1e6 / n as f64;
    let cpu = (cpu_ns() - c0) as f64 * 1e-3 / n as f64;
    println!(
        "{name}: cpu time per call {cpu:.3} us ({:.0} per cpu-second), wall {wall:.3} us ({n} calls)",
        1e6 / cpu
    );
}

fn env() -> Env {
    let config = EnvConfig {
        scenes: SceneSource::Generated {
            family: "table_high".into(),
            seed: 11,
            count: 1,
            max_clutter: Some(9),
        },
        ..EnvConfig::default()
    };
    let mut env = Env::new(config, 0).expect("bench env");
    env.reset();
    assert_eq!(env.scene().scene.obstacles.len(), 10);
    env
}

fn steps(c: &mut Criterion) {
    let mut env = env();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let actions: Vec<Vec<f32>> = (0..4096)
        .map(|_| (0..6).map(|_| rng.random_range(-1.0..=1.0)).collect())
        .collect();
    let mut k = 0usize;
    let mut ended = 0u64;
    let mut step = || {
        let s = env.step(&actions[k % actions.len()]);
        k += 1;
        if s.outcome.done() {
            ended += 1;
            env.reset();
        }
        std::hint::black_box(s);
    };
    if fixed_calls().is_none() {
        c.bench_function("env_step/ur10_10_obstacles", |b| b.iter(&mut step));
    }
    report("env_step/ur10_10_obstacles", &mut step);
    println!("env_step: {ended} episodes ended in {k} steps");

    // The parts, at configurations visited by the run above.
    let mut env = self::env();
    let mut qs = Vec::new();
    for a in actions.iter().cycle().take(2000) {
        let s = env.step(a);
        qs.push(env.joints().to_vec());
        if s.outcome.done() {
            env.reset();
        }
    }
    let loaded = env.scene();
    let world = &loaded.world;
    let goal = env.goal().clone();
    let mut i = 0usize;
    let mut next = || {
        i = (i + 1) % qs.len();
        &qs[i]
    };
    report("env_part/tcp_pose", || {
        std::hint::black_box(world.chain().tcp_pose(next()));
    });
    let mut features = Vec::new();
    report("env_part/link_features", || {
        world.link_features(next(), &mut features);
        std::hint::black_box(&features);
    });
    // The warm-started search the observation uses, over the same consecutive configurations.
    let mut warm = FeatureWarmStart::new();
    report("env_part/link_features_warm", || {
        world.link_features_warm(next(), FEATURE_RANGE, &mut warm, &mut features);
        std::hint::black_box(&features);
    });
    report("env_part/link_features_and_validity", || {
        std::hint::black_box(world.link_features_and_validity(
            next(),
            FEATURE_RANGE,
            0.0,
            &mut warm,
            &mut features,
        ));
    });
    report("env_part/is_valid", || {
        std::hint::black_box(world.is_valid(next(), 0.0));
    });
    report("env_part/clearance", || {
        std::hint::black_box(world.clearance(next()));
    });
    let q = qs[0].clone();
    world.link_features(&q, &mut features);
    let tcp = world.chain().tcp_pose(&q);
    let (lower, upper) = world.limits();
    let settings = ObservationSettings::default();
    let previous = [0.1f32; 6];
    let mut out = Vec::with_capacity(64);
    report("env_part/build_observation", || {
        build_observation(
            &settings,
            &ObservationInputs {
                q: &q,
                lower,
                upper,
                tcp: &tcp,
                goal: &goal.pose,
                nearest_goal: &goal.configurations[goal.nearest(&q)],
                features: &features,
                previous_action: &previous,
            },
            &mut out,
        );
        std::hint::black_box(&out);
    });
    let cor = CorSettings::default();
    let mut t = 0usize;
    report("env_part/cor_reward", || {
        t = (t + 1) % 300;
        std::hint::black_box(cor.reward(&std::hint::black_box(RewardInputs {
            position_error: 0.4,
            rotation_error: 0.3,
            min_obstacle_distance: 0.04,
            t_step: t,
            reached: false,
            collided: false,
        })));
    });
}

criterion_group!(benches, steps);
criterion_main!(benches);
