//! Fixed-count runs of the benchmarked queries, for instruction counts under callgrind:
//! `valgrind --tool=callgrind target/release/examples/query_profile clearance30 2000`.
//! Kinds: clearance30, clearance300, valid30, valid300, segment30 (and segment30safe,
//! segment30unsafe: only the segments of that outcome); dump30 and dump300 print every query's
//! numbers instead (to compare two builds). The scenes and configurations are the ones of
//! `benches/clearance.rs`.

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
        // Not a profile: every number the queries give at the configurations (clearance with
        // witness, validity at several margins, per-link features with and without validity,
        // the gradient), one per line, to compare two builds' numerics.
        "dump30" | "dump300" => {
            use prophet_safety::FeatureWarmStart;
            let mut feats = Vec::new();
            let mut warm = FeatureWarmStart::new();
            // Configurations near collision too: from every valid one, 0.3 rad towards the next.
            let mut all = qs.clone();
            for k in 0..qs.len() {
                let (a, b) = (&qs[k], &qs[(k + 1) % qs.len()]);
                all.push(a.iter().zip(b).map(|(x, y)| x + 0.3 * (y - x)).collect());
            }
            for q in &all {
                let w = world.clearance(q);
                println!(
                    "clearance {:?} {:?} {:.17e} {:?} {:?} {:?}",
                    w.a, w.b, w.distance, w.point_a, w.point_b, w.normal
                );
                let (g, grad) = world.clearance_gradient(q);
                println!("gradient {:.17e} {grad:?}", g.distance);
                for m in [0.0, 0.01, 0.05] {
                    println!("valid {m} {}", world.is_valid(q, m));
                }
                world.link_features(q, &mut feats);
                for f in &feats {
                    println!(
                        "feature {:?} {:.17e} {:?} {:?}",
                        f.body, f.distance, f.direction, f.obstacle
                    );
                }
                let v = world.link_features_and_validity(q, 0.3, 0.01, &mut warm, &mut feats);
                println!("features_and_validity {v}");
                for f in &feats {
                    println!(
                        "feature_warm {:?} {:.17e} {:?} {:?}",
                        f.body, f.distance, f.direction, f.obstacle
                    );
                }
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
