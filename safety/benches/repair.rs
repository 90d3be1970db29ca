//! Repair benchmarks: `cargo bench -p prophet-safety --bench repair`.
//!
//! "point robot 6-D, 20-waypoint window": a straight 20-waypoint path through a ball in a 6-D
//! joint space, 0.05 rad largest joint motion per segment (the default waypoint spacing, so no
//! waypoint is inserted before the SQP) and `window_padding = 19`, so the window is the whole
//! 20-waypoint path; cycles through 16 seeded scenes. The model is the analytic one of the
//! repair tests, so this measures the SQP and Clarabel alone.
//!
//! "ur10 20-waypoint window": the same on UR10 scenes of the repair tests (floor and 2-5
//! primitive obstacles, margin 0.01 m): a straight 20-waypoint path, 0.05 rad largest joint
//! motion per segment, between two configurations with clearance >= 0.015 m whose straight
//! segment is unsafe, `window_padding = 19`; cycles through 8 seeded cases. This includes the
//! world's distance queries, gradients and certified segment checks.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use prophet_safety::repair::{repair, RepairSettings, RepairStatus};
use rand::{Rng, SeedableRng};

#[path = "../tests/repair_models/mod.rs"]
mod repair_models;
use repair_models::{Ball, PointRobot};

#[allow(dead_code, unused_imports)]
#[path = "../tests/repair_ur10.rs"]
mod repair_ur10;

/// A 20-waypoint straight path through a ball of radius 0.2 centred near its middle.
fn point_robot_case(seed: u64) -> (PointRobot, Vec<Vec<f64>>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let dim = 6;
    let start: Vec<f64> = (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect();
    let direction: Vec<f64> = (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect();
    let largest = direction.iter().fold(0.0f64, |m, d| m.max(d.abs()));
    // 19 segments of 0.05 rad largest joint motion.
    let path: Vec<Vec<f64>> = (0..20)
        .map(|i| {
            let s = 0.05 * i as f64 / largest;
            start
                .iter()
                .zip(&direction)
                .map(|(a, d)| a + s * d)
                .collect()
        })
        .collect();
    let mut center = path[10].clone();
    center[0] += rng.random_range(-0.03..0.03);
    let robot = PointRobot {
        lower: vec![-3.0; dim],
        upper: vec![3.0; dim],
        balls: vec![Ball {
            center,
            radius: 0.2,
        }],
    };
    (robot, path)
}

fn repair_benches(c: &mut Criterion) {
    let settings = RepairSettings {
        window_padding: 19,
        ..RepairSettings::default()
    };
    let cases: Vec<_> = (0..16).map(point_robot_case).collect();
    for (robot, path) in &cases {
        let result = repair(robot, path, 0.02, &settings).unwrap();
        assert_eq!(result.status, RepairStatus::Repaired);
    }
    let mut i = 0;
    c.bench_function("repair point robot 6-D, 20-waypoint window", |b| {
        b.iter(|| {
            i = (i + 1) % cases.len();
            let (robot, path) = &cases[i];
            black_box(repair(robot, black_box(path), 0.02, &settings).unwrap())
        })
    });
}

fn ur10_benches(c: &mut Criterion) {
    let settings = RepairSettings {
        window_padding: 19,
        ..RepairSettings::default()
    };
    let cases: Vec<_> = repair_ur10::ur10_bench_cases(&settings)
        .into_iter()
        .map(|(seed, world, path, result)| {
            eprintln!(
                "ur10 case seed {seed}: {:?}, {} QP solves, {:?}",
                result.status, result.iterations, result.elapsed
            );
            (world, path)
        })
        .collect();
    let mut i = 0;
    c.bench_function("repair ur10 20-waypoint window", |b| {
        b.iter(|| {
            i = (i + 1) % cases.len();
            let (world, path) = &cases[i];
            black_box(repair(world, black_box(path), repair_ur10::MARGIN, &settings).unwrap())
        })
    });
}

criterion_group!(benches, repair_benches, ur10_benches);
criterion_main!(benches);
