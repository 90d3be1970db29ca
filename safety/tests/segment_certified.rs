//! The certified segment check never misses a configuration that dense sampling finds too close,
//! and its false alarms are counted and printed.

mod common;

use common::*;
use prophet_safety::{Body, CollisionWorld, SegmentCheck};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Largest joint step of the dense sampling (rad).
const DENSE_STEP: f64 = 1e-4;

/// Whether dense sampling (at most `DENSE_STEP` rad per joint between samples, both ends
/// included) finds a configuration closer than `margin`, and the first such `t`.
fn dense_first_unsafe(world: &CollisionWorld, qa: &[f64], qb: &[f64], margin: f64) -> Option<f64> {
    let span = qa
        .iter()
        .zip(qb)
        .map(|(a, b)| (b - a).abs())
        .fold(0.0, f64::max);
    let n = (span / DENSE_STEP).ceil().max(1.0) as usize;
    let mut q = qa.to_vec();
    for i in 0..=n {
        let t = i as f64 / n as f64;
        for k in 0..q.len() {
            q[k] = qa[k] + t * (qb[k] - qa[k]);
        }
        if !world.is_valid(&q, margin) {
            return Some(t);
        }
    }
    None
}

#[derive(Default, Debug)]
struct Tally {
    segments: usize,
    dense_unsafe: usize,
    certified_unsafe: usize,
    misses: usize,
    false_alarms: usize,
    late_start: usize,
    /// Certified-unsafe segments whose witness is a non-convex mesh obstacle.
    mesh_unsafe: usize,
}

impl Tally {
    /// The counts of several runs added up.
    fn total(tallies: Vec<Tally>) -> Tally {
        let mut t = Tally::default();
        for x in tallies {
            t.segments += x.segments;
            t.dense_unsafe += x.dense_unsafe;
            t.certified_unsafe += x.certified_unsafe;
            t.misses += x.misses;
            t.false_alarms += x.false_alarms;
            t.late_start += x.late_start;
            t.mesh_unsafe += x.mesh_unsafe;
        }
        t
    }
}

fn run(seed: u64, scenes: usize, per_scene: usize) -> Tally {
    run_in(seed, scenes, per_scene, |sc| {
        random_world(
            &format!("seg_{seed}_{sc}"),
            seed * 1000 + sc as u64,
            40,
            0.3,
        )
    })
}

/// A scene of `meshes` closed non-convex meshes (the U channel, L bracket and plus prism of the
/// coal reference, `tools/reference/mesh_clearance_reference.py`) at random poses in the UR10's
/// workspace shell, and `primitives` random primitives.
fn non_convex_world(name: &str, seed: u64, meshes: usize, primitives: usize) -> CollisionWorld {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dir = repo().join("safety/tests/data/clearance_scenes/meshes");
    let mut obstacles = random_obstacles(&mut rng, primitives, 0.25);
    for i in 0..meshes {
        let (r, th, z) = (
            rng.random_range(0.35..1.2),
            rng.random_range(-3.14..3.14),
            rng.random_range(-0.2..1.2),
        );
        let file = dir.join(format!("concave_{}.stl", i % 3));
        obstacles.push(serde_json::json!({
            "name": format!("mesh{i}"),
            "pose": {"position": [r * f64::cos(th), r * f64::sin(th), z], "orientation": random_quat(&mut rng)},
            "mesh": {"path": file.display().to_string()}
        }));
    }
    let world = CollisionWorld::from_scene(&load(name, &ur10_scene(obstacles))).unwrap();
    assert_eq!(
        world
            .obstacles()
            .iter()
            .filter(|o| !o.convex && o.solid)
            .count(),
        meshes,
        "every mesh is a closed non-convex mesh"
    );
    world
}

fn run_in(
    seed: u64,
    scenes: usize,
    per_scene: usize,
    make: impl Fn(usize) -> CollisionWorld,
) -> Tally {
    let mut tally = Tally::default();
    for sc in 0..scenes {
        let world = make(sc);
        let mut rng = ChaCha8Rng::seed_from_u64(seed * 7919 + sc as u64);
        for _ in 0..per_scene {
            let qa = random_q(&mut rng, &world);
            let len = rng.random_range(0.05..0.25);
            let dir: Vec<f64> = (0..qa.len()).map(|_| rng.random_range(-1.0..1.0)).collect();
            let m = dir.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            let qb: Vec<f64> = qa.iter().zip(&dir).map(|(a, d)| a + d / m * len).collect();
            let margin = [0.0, 0.01, 0.03][rng.random_range(0..3)];
            let dense = dense_first_unsafe(&world, &qa, &qb, margin);
            let cert = world.segment_is_safe(&qa, &qb, margin);
            tally.segments += 1;
            match (&dense, &cert) {
                (
                    Some(t),
                    SegmentCheck::Unsafe {
                        t_start, witness, ..
                    },
                ) => {
                    tally.dense_unsafe += 1;
                    tally.certified_unsafe += 1;
                    if matches!(witness.b, Body::Obstacle(o) if !world.obstacles()[o].convex) {
                        tally.mesh_unsafe += 1;
                    }
                    // The certified interval starts no later than the first sampled violation.
                    if *t_start > *t + 1e-12 {
                        tally.late_start += 1;
                    }
                }
                (Some(_), SegmentCheck::Safe { .. }) => {
                    tally.dense_unsafe += 1;
                    tally.misses += 1;
                    eprintln!("MISS: qa {qa:?} qb {qb:?} margin {margin}");
                }
                (None, SegmentCheck::Unsafe { .. }) => {
                    tally.certified_unsafe += 1;
                    tally.false_alarms += 1;
                }
                (None, SegmentCheck::Safe { .. }) => {}
            }
        }
    }
    tally
}

#[test]
fn certified_segments_never_miss_a_densely_sampled_violation() {
    // 10,000 segments (0.05-0.25 rad largest joint motion) over 20 seeded scenes of 40 random
    // primitives, on two threads.
    let tallies: Vec<Tally> = std::thread::scope(|s| {
        let h: Vec<_> = (0..2u64)
            .map(|seed| s.spawn(move || run(seed + 1, 10, 500)))
            .collect();
        h.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let t = Tally::total(tallies);
    let dense_safe = t.segments - t.dense_unsafe;
    println!(
        "segments {}, dense-unsafe {}, certified-unsafe {}, misses {}, false alarms {} ({:.2} % of the {} densely safe segments), late interval starts {}",
        t.segments,
        t.dense_unsafe,
        t.certified_unsafe,
        t.misses,
        t.false_alarms,
        100.0 * t.false_alarms as f64 / dense_safe.max(1) as f64,
        dense_safe,
        t.late_start
    );
    assert!(t.segments >= 10_000);
    assert!(
        t.dense_unsafe > 500,
        "the scenes must be cluttered enough to test anything"
    );
    assert_eq!(t.misses, 0, "{t:?}");
    assert_eq!(t.late_start, 0, "{t:?}");
}

#[test]
fn certified_segments_never_miss_a_densely_sampled_violation_near_non_convex_meshes() {
    // 2,000 segments over 8 seeded scenes of 6 closed non-convex meshes and 4 primitives.
    let tallies: Vec<Tally> = std::thread::scope(|s| {
        let h: Vec<_> = (0..2u64)
            .map(|seed| {
                s.spawn(move || {
                    run_in(seed + 11, 4, 250, |sc| {
                        non_convex_world(
                            &format!("seg_mesh_{seed}_{sc}"),
                            seed * 1000 + sc as u64 + 500,
                            6,
                            4,
                        )
                    })
                })
            })
            .collect();
        h.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let t = Tally::total(tallies);
    let dense_safe = t.segments - t.dense_unsafe;
    println!(
        "non-convex meshes: segments {}, dense-unsafe {} ({} with a mesh witness), certified-unsafe {}, misses {}, false alarms {} ({:.2} % of the {} densely safe segments), late interval starts {}",
        t.segments,
        t.dense_unsafe,
        t.mesh_unsafe,
        t.certified_unsafe,
        t.misses,
        t.false_alarms,
        100.0 * t.false_alarms as f64 / dense_safe.max(1) as f64,
        dense_safe,
        t.late_start
    );
    assert!(t.segments >= 2_000);
    assert!(
        t.dense_unsafe > 100 && t.mesh_unsafe > 50,
        "the scenes must be cluttered enough to test anything: {t:?}"
    );
    assert_eq!(t.misses, 0, "{t:?}");
    assert_eq!(t.late_start, 0, "{t:?}");
}

#[test]
fn a_segment_with_clear_ends_through_an_obstacle_is_unsafe() {
    // A ball on the path of the shoulder_pan sweep of the stretched arm, clear at both ends.
    let scene = load(
        "seg_corner",
        &ur10_scene(vec![
            serde_json::json!({"name": "ball", "pose": {"position": [0.0, 1.0, 0.05], "orientation": [0, 0, 0, 1]}, "sphere": {"radius": 0.05}}),
        ]),
    );
    let world = CollisionWorld::from_scene(&scene).unwrap();
    let qa = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let qb = [3.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert!(world.is_valid(&qa, 0.01) && world.is_valid(&qb, 0.01));
    match world.segment_is_safe(&qa, &qb, 0.01) {
        SegmentCheck::Unsafe {
            t_start,
            t_end,
            witness,
        } => {
            assert!(
                t_start > 0.0 && t_start < t_end && t_end < 1.0,
                "{t_start} {t_end}"
            );
            assert_eq!(world.name(witness.b), "ball");
            assert!(dense_first_unsafe(&world, &qa, &qb, 0.01).unwrap() >= t_start);
        }
        s => panic!("{s:?}"),
    }
    // Far above the sweep the same motion is safe.
    let mut far = world.clone();
    far.move_obstacle("ball", nalgebra::Isometry3::translation(0.0, 1.0, 1.5))
        .unwrap();
    assert!(far.segment_is_safe(&qa, &qb, 0.01).is_safe());
}

#[test]
fn an_unsafe_interval_ends_at_a_valid_configuration_right_after_an_invalid_one() {
    // The end of the interval is searched with galloping steps and refined to the 1e-3
    // resolution: t_end is valid (or 1), and within 1e-3 before it a configuration is invalid.
    let world = random_world("seg_end", 77, 40, 0.3);
    let mut rng = ChaCha8Rng::seed_from_u64(78);
    let (mut ended, mut checked) = (0, 0);
    while checked < 300 {
        let qa = random_q(&mut rng, &world);
        let dir: Vec<f64> = (0..qa.len()).map(|_| rng.random_range(-1.0..1.0)).collect();
        let m = dir.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let qb: Vec<f64> = qa.iter().zip(&dir).map(|(a, d)| a + d / m * 0.4).collect();
        let margin = 0.01;
        let SegmentCheck::Unsafe { t_start, t_end, .. } = world.segment_is_safe(&qa, &qb, margin)
        else {
            continue;
        };
        checked += 1;
        let at =
            |t: f64| -> Vec<f64> { qa.iter().zip(&qb).map(|(a, b)| a + t * (b - a)).collect() };
        assert!(t_start < t_end && t_end <= 1.0, "{t_start} {t_end}");
        if t_end == 1.0 {
            continue;
        }
        ended += 1;
        assert!(
            world.is_valid(&at(t_end), margin),
            "t_end {t_end} is not valid"
        );
        let invalid_before = (1..=100).any(|k| {
            let t = t_end - 1e-3 * k as f64 / 100.0;
            t >= t_start && !world.is_valid(&at(t), margin)
        });
        assert!(
            invalid_before,
            "no invalid configuration within 1e-3 before t_end {t_end}"
        );
    }
    assert!(
        ended >= 20,
        "{ended} of {checked} unsafe intervals end before 1"
    );
}
