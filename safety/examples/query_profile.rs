//! Fixed-count runs of the benchmarked queries, for instruction counts under callgrind:
//! `valgrind --tool=callgrind target/release/examples/query_profile clearance30 2000`.
//! Kinds: clearance30, clearance300, valid30, valid300, segment30 (and segment30safe,
//! segment30unsafe: only the segments of that outcome). The scenes and configurations are the
//! ones of `benches/clearance.rs`.

#[path = "../tests/common/mod.rs"]
mod common;

use common::*;
use prophet_safety::CollisionWorld;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn valid_configs(world: &CollisionWorld, seed: u64, n: usize) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    while out.len() < n {
        let q = random_q(&mut rng, world);
        if world.is_valid(&q, 0.0) {
            out.push(q);
        }
    }
    out
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let kind = args.get(1).map(String::as_str).unwrap_or("clearance30");
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let count = if kind.ends_with("300") { 300 } else { 30 };
    let world = if kind.starts_with("segment") {
        random_world("bench_seg", 130, 30, 0.15)
    } else {
        random_world(&format!("bench_{count}"), 100 + count as u64, count, 0.15)
    };
    let qs = valid_configs(&world, if kind.starts_with("segment") { 6 } else { 5 }, 256);
    let start = std::time::Instant::now();
    let mut acc = 0.0;
    match kind {
        "clearance30" | "clearance300" => {
            for i in 0..n {
                acc += black_box(world.clearance(&qs[i % qs.len()])).distance;
            }
        }
        "valid30" | "valid300" => {
            for i in 0..n {
                acc += black_box(world.is_valid(&qs[i % qs.len()], 0.01)) as u8 as f64;
            }
        }
        "segment30" | "segment30safe" | "segment30unsafe" => {
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            let segs: Vec<(Vec<f64>, Vec<f64>)> = qs
                .iter()
                .map(|qa| {
                    let dir: Vec<f64> = (0..6).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let m = dir.iter().fold(0.0f64, |a, b| a.max(b.abs()));
                    (
                        qa.clone(),
                        qa.iter().zip(&dir).map(|(a, d)| a + 0.2 * d / m).collect(),
                    )
                })
                .collect();
            let segs: Vec<_> = segs
                .into_iter()
                .filter(|(a, b)| match kind {
                    "segment30safe" => world.segment_is_safe(a, b, 0.01).is_safe(),
                    "segment30unsafe" => !world.segment_is_safe(a, b, 0.01).is_safe(),
                    _ => true,
                })
                .collect();
            for i in 0..n {
                let (a, b) = &segs[i % segs.len()];
                acc += black_box(world.segment_is_safe(a, b, 0.01)).is_safe() as u8 as f64;
            }
        }
        other => panic!("unknown kind {other}"),
    }
    let el = start.elapsed();
    println!(
        "{kind}: {n} calls, {:.3} us/call (checksum {acc:.6})",
        el.as_secs_f64() * 1e6 / n as f64
    );
}
