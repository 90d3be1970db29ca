//! Training throughput: gradient updates per second of each learner at the paper's sizes
//! (two hidden layers of 256, batch 256, 6 joint actions), and one exploring action.
//!
//! `cargo bench -p prophet-policy --features train --bench train_updates` (after
//! `source scripts/libtorch.sh`); criterion's `thrpt` line is updates (or actions) per second. libtorch runs on one thread (`tch::set_num_threads(1)`), the
//! setting `prophet train` uses, so the numbers are per core.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use prophet_policy::algo::{build, Algo, ChaCha8Rng, LearnerSettings};
use prophet_policy::memory::Batch;
use rand::{Rng, SeedableRng};

/// Observation width of the UR10 arm environment with the generated scenes' gripper
/// (`observation.rs`: 6 joints, 10 bodies, 64 values).
const OBS_DIM: usize = 64;
const ACTION_DIM: usize = 6;
const BATCH: usize = 256;

fn batch(rng: &mut ChaCha8Rng) -> Batch {
    let mut u = |k: usize| -> Vec<f32> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
    Batch {
        obs: u(BATCH * OBS_DIM),
        action: u(BATCH * ACTION_DIM),
        reward: u(BATCH),
        next_obs: u(BATCH * OBS_DIM),
        terminated: vec![0.0; BATCH],
        reached: vec![0.0; BATCH],
        len: BATCH,
        obs_dim: OBS_DIM,
        action_dim: ACTION_DIM,
    }
}

fn updates(c: &mut Criterion) {
    tch::set_num_threads(1);
    let mut group = c.benchmark_group("train_update");
    group.sample_size(30);
    // One update per iteration: criterion prints `thrpt` in updates per second.
    group.throughput(Throughput::Elements(1));
    for algo in Algo::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut learner = build(
            algo,
            OBS_DIM,
            ACTION_DIM,
            &LearnerSettings::default(),
            &mut rng,
        )
        .unwrap();
        let b = batch(&mut rng);
        group.bench_function(algo.name(), |bench| {
            bench.iter(|| learner.update(&b, &mut rng))
        });
    }
    group.finish();
}

fn acting(c: &mut Criterion) {
    tch::set_num_threads(1);
    let mut group = c.benchmark_group("train_act");
    group.throughput(Throughput::Elements(1));
    for algo in Algo::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let learner = build(
            algo,
            OBS_DIM,
            ACTION_DIM,
            &LearnerSettings::default(),
            &mut rng,
        )
        .unwrap();
        let obs: Vec<f32> = (0..OBS_DIM).map(|_| rng.random_range(-1.0..1.0)).collect();
        group.bench_function(algo.name(), |bench| {
            bench.iter(|| learner.act(&obs, true, &mut rng))
        });
    }
    group.finish();
}

criterion_group!(benches, updates, acting);
criterion_main!(benches);
