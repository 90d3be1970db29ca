//! UR10 clearance against 30 and 300 primitive obstacles, a certified segment of 0.2 rad
//! largest joint motion in a 30-obstacle scene, and the per-body obstacle features of the
//! policy's observation in the environment benchmark's scene (generated `table_high`, seed 11,
//! index 0, cut to the table and 9 clutter obstacles). Seeds are fixed; configurations are drawn
//! collision-free at margin 0 so that the queries do the full work.

#[path = "../tests/common/mod.rs"]
mod common;

use common::*;
use criterion::{criterion_group, criterion_main, Criterion};
use prophet_safety::generate::{default_urdf, generate, Family, GeneratorSettings};
use prophet_safety::{CollisionWorld, Scene};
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

/// The environment benchmark's scene: `table_high` seed 11 index 0, the table and 9 clutter
/// obstacles (as `prophet_policy::env` cuts it with `max_clutter: Some(9)`).
fn env_bench_world() -> CollisionWorld {
    let urdf = default_urdf();
    let dir = urdf.parent().expect("urdf folder").to_path_buf();
    let mut g = generate(
        Family::TableHigh,
        11,
        0,
        &dir,
        &GeneratorSettings::default(),
    )
    .expect("generated scene");
    g.scene
        .obstacles
        .truncate(g.meta.fixtures + g.meta.clutter.min(9));
    let path = dir.join(format!("{}.json", g.scene.name));
    let scene = Scene::from_str(&g.scene_json(), &path).expect("scene");
    assert_eq!(scene.obstacles.len(), 10);
    CollisionWorld::from_scene(&scene).expect("world")
}

fn bench(c: &mut Criterion) {
    for count in [30usize, 300] {
        let world = random_world(&format!("bench_{count}"), 100 + count as u64, count, 0.15);
        let qs = valid_configs(&world, 5, 256);
        let mut i = 0;
        c.bench_function(&format!("ur10_clearance_{count}_obstacles"), |b| {
            b.iter(|| {
                i = (i + 1) % qs.len();
                black_box(world.clearance(black_box(&qs[i])))
            })
        });
        let mut i = 0;
        c.bench_function(&format!("ur10_is_valid_{count}_obstacles"), |b| {
            b.iter(|| {
                i = (i + 1) % qs.len();
                black_box(world.is_valid(black_box(&qs[i]), 0.01))
            })
        });
    }
    let world = random_world("bench_seg", 130, 30, 0.15);
    let qs = valid_configs(&world, 6, 256);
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
    let mut i = 0;
    c.bench_function("ur10_certified_segment_0.2rad_30_obstacles", |b| {
        b.iter(|| {
            i = (i + 1) % segs.len();
            black_box(world.segment_is_safe(black_box(&segs[i].0), black_box(&segs[i].1), 0.01))
        })
    });
}

fn bench_features(c: &mut Criterion) {
    let world = env_bench_world();
    let qs = valid_configs(&world, 7, 256);
    let mut out = Vec::new();
    let mut i = 0;
    c.bench_function("ur10_link_features_table_high_10_obstacles", |b| {
        b.iter(|| {
            i = (i + 1) % qs.len();
            world.link_features(black_box(&qs[i]), &mut out);
            black_box(&out);
        })
    });
}

criterion_group!(benches, bench, bench_features);
criterion_main!(benches);
