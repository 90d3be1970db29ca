//! Backend-free actor forward pass, one sample: the 64-256-256-6 actor of the UR10 environment
//! (issue 5: at most 5 us). Seeded random weights (seed 1) and observation (seed 2).
//!
//! Besides criterion's wall-clock time, each size prints `cpu time per call`: the time the
//! benchmark thread ran on a CPU (Linux `/proc/thread-self/schedstat`, tick-updated, so read
//! over about two seconds of calls), which other processes taking the cores do not inflate.
//! `act_with` runs the build chosen for this CPU (AVX2 + FMA where present); the `/portable`
//! line is `act_portable_with`, the baseline-target build, for comparison.

use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use prophet_policy::inference::{Actor, Dense, Scratch};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn actor(widths: &[usize], seed: u64) -> Actor {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Actor::new(
        widths
            .windows(2)
            .map(|w| {
                let s = 1.0 / (w[0] as f32).sqrt();
                let weight: Vec<f32> = (0..w[0] * w[1]).map(|_| rng.random_range(-s..s)).collect();
                let bias: Vec<f32> = (0..w[1]).map(|_| rng.random_range(-0.1..0.1)).collect();
                Dense::from_rows(w[0], w[1], &weight, &bias)
            })
            .collect(),
    )
}

/// Nanoseconds this thread has run on a CPU.
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .expect("Linux /proc/thread-self/schedstat")
}

/// Runs `f` for about two seconds of wall time; returns (wall us, cpu us, calls).
fn cpu_per_call(mut f: impl FnMut()) -> (f64, f64, u64) {
    let (t0, c0) = (Instant::now(), cpu_ns());
    let mut n = 0u64;
    while t0.elapsed().as_secs_f64() < 2.0 {
        for _ in 0..1000 {
            f();
        }
        n += 1000;
    }
    let wall = t0.elapsed().as_secs_f64() * 1e6 / n as f64;
    let cpu = (cpu_ns() - c0) as f64 * 1e-3 / n as f64;
    (wall, cpu, n)
}

fn forward(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for widths in [vec![64, 256, 256, 6], vec![64, 64, 64, 6]] {
        let actor = actor(&widths, 1);
        let obs: Vec<f32> = (0..widths[0])
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let mut action = vec![0.0f32; 6];
        let mut scratch = Scratch::default();
        let name = format!(
            "actor_forward/{}",
            widths
                .iter()
                .map(|w| w.to_string())
                .collect::<Vec<_>>()
                .join("-")
        );
        c.bench_function(&format!("{name}/wall"), |b| {
            b.iter(|| {
                actor.act_with(std::hint::black_box(&obs), &mut action, &mut scratch);
                std::hint::black_box(&action);
            })
        });
        let (wall, cpu, n) = cpu_per_call(|| {
            actor.act_with(std::hint::black_box(&obs), &mut action, &mut scratch);
            std::hint::black_box(&action);
        });
        println!("{name}: cpu time per call {cpu:.3} us, wall {wall:.3} us ({n} calls)");
        let (wall, cpu, n) = cpu_per_call(|| {
            actor.act_portable_with(std::hint::black_box(&obs), &mut action, &mut scratch);
            std::hint::black_box(&action);
        });
        println!("{name}/portable: cpu time per call {cpu:.3} us, wall {wall:.3} us ({n} calls)");
    }
}

criterion_group!(benches, forward);
criterion_main!(benches);
