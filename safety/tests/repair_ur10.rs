//! Repair on real UR10 scenes: straight joint paths between collision-free configurations that
//! cut through an obstacle, repaired with `CollisionWorld` as the model and checked against its
//! certified segment check and dense clearance sampling.

use prophet_safety::repair::{repair, RepairSettings, RepairStatus};
use prophet_safety::{CollisionWorld, Scene};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

pub const MARGIN: f64 = 0.01;

/// A UR10 on a floor with `count` primitive obstacles placed in its workspace.
pub fn scene(rng: &mut ChaCha8Rng, seed: u64, count: usize) -> CollisionWorld {
    let urdf = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenes/robots/ur10/ur10.urdf"
    );
    let mut obstacles = vec![json!({
        "name": "floor",
        "pose": {"position": [0.0, 0.0, -0.06], "orientation": [0, 0, 0, 1]},
        "box": {"size": [3.0, 3.0, 0.1]}
    })];
    for i in 0..count {
        let radius = rng.random_range(0.45..1.0);
        let angle = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let position = [
            radius * angle.cos(),
            radius * angle.sin(),
            rng.random_range(0.15..0.9),
        ];
        let pose = json!({"position": position, "orientation": [0, 0, 0, 1]});
        let obstacle = match i % 3 {
            0 => json!({"name": format!("ball{i}"), "pose": pose,
                        "sphere": {"radius": rng.random_range(0.05..0.12)}}),
            1 => json!({"name": format!("box{i}"), "pose": pose,
                        "box": {"size": [rng.random_range(0.08..0.2), rng.random_range(0.08..0.2),
                                         rng.random_range(0.08..0.2)]}}),
            _ => json!({"name": format!("post{i}"), "pose": pose,
                        "cylinder": {"radius": rng.random_range(0.03..0.07),
                                     "length": rng.random_range(0.2..0.5)}}),
        };
        obstacles.push(obstacle);
    }
    let h = std::f64::consts::FRAC_PI_2;
    let home = json!([0.0, -h, h, -h, -h, 0.0]);
    let text = json!({
        "format": "prophet.scene/1",
        "name": format!("repair_ur10_{seed}"),
        "robot": {"urdf": urdf, "base": "base_link", "tip": "tool0",
                  "allowed_collisions": [["base_link", "floor"], ["base_link_inertia", "floor"]]},
        "start": home,
        "obstacles": obstacles,
        "goals": [{"joints": home}]
    })
    .to_string();
    let path = std::env::temp_dir().join(format!("prophet_repair_ur10_{seed}.json"));
    let scene = Scene::from_str(&text, &path).expect("generated scene is valid");
    CollisionWorld::from_scene(&scene).expect("world")
}

/// A configuration with clearance >= 0.015 m (the forearm and wrist 2 stay 0.018 m apart at
/// every configuration), joints within +-3.1 rad.
pub fn free_configuration(rng: &mut ChaCha8Rng, world: &CollisionWorld) -> Option<Vec<f64>> {
    let (lower, upper) = world.limits();
    for _ in 0..1000 {
        let q: Vec<f64> = (0..6)
            .map(|j| rng.random_range(lower[j].max(-3.1)..upper[j].min(3.1)))
            .collect();
        if world.clearance(&q).distance >= 0.015 {
            return Some(q);
        }
    }
    None
}

/// A straight path of 10 waypoints between free configurations whose straight segment is unsafe
/// and at most 2.5 rad long in every joint (a local repair problem, not a global plan).
/// The repair benchmark's UR10 case of `seed` (benches/repair.rs "ur10 20-waypoint window" and
/// examples/repair_profile.rs, which include this file): a 20-waypoint straight path (0.05 rad
/// largest joint motion per segment) in the seed's scene that is unsafe.
#[allow(dead_code)]
pub fn ur10_bench_case(seed: u64) -> (CollisionWorld, Vec<Vec<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let world = scene(&mut rng, seed, 2 + (seed as usize) % 4);
    loop {
        let a = free_configuration(&mut rng, &world).expect("free configuration");
        let direction: Vec<f64> = (0..6).map(|_| rng.random_range(-1.0..1.0)).collect();
        let largest = direction.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        let path: Vec<Vec<f64>> = (0..20)
            .map(|i| {
                let s = 0.05 * i as f64 / largest;
                a.iter().zip(&direction).map(|(x, d)| x + s * d).collect()
            })
            .collect();
        let (lower, upper) = world.limits();
        let b = &path[19];
        if (0..6).any(|j| b[j] < lower[j] || b[j] > upper[j])
            || world.clearance(b).distance < 0.015
            || world.segment_is_safe(&path[0], b, MARGIN).is_safe()
        {
            continue;
        }
        return (world, path);
    }
}

/// The repair benchmark's eight UR10 cases: the first eight seeds (from 1) whose
/// [`ur10_bench_case`] `settings` repair, with the seed and that first repair's result.
#[allow(dead_code)]
pub fn ur10_bench_cases(
    settings: &RepairSettings,
) -> Vec<(
    u64,
    CollisionWorld,
    Vec<Vec<f64>>,
    prophet_safety::repair::RepairResult,
)> {
    let mut cases = Vec::new();
    let mut seed = 0;
    while cases.len() < 8 {
        seed += 1;
        let (world, path) = ur10_bench_case(seed);
        let result = repair(&world, &path, MARGIN, settings).expect("repair");
        if result.status == RepairStatus::Repaired {
            cases.push((seed, world, path, result));
        }
    }
    cases
}

fn unsafe_path(rng: &mut ChaCha8Rng, world: &CollisionWorld) -> Option<Vec<Vec<f64>>> {
    for _ in 0..200 {
        let a = free_configuration(rng, world)?;
        let b: Vec<f64> = {
            let mut b = free_configuration(rng, world)?;
            for (x, y) in b.iter_mut().zip(&a) {
                *x = y + (*x - y).clamp(-1.2, 1.2);
            }
            b
        };
        if world.clearance(&b).distance < 0.015 || world.segment_is_safe(&a, &b, MARGIN).is_safe() {
            continue;
        }
        let path = (0..10)
            .map(|i| {
                let t = i as f64 / 9.0;
                a.iter().zip(&b).map(|(x, y)| x + t * (y - x)).collect()
            })
            .collect();
        return Some(path);
    }
    None
}

/// Independent of the repair: the world's certified check on every segment, and its exact
/// clearance at 200 points of every segment.
fn assert_certified(world: &CollisionWorld, input: &[Vec<f64>], out: &[Vec<f64>], label: &str) {
    assert_eq!(out.first(), input.first(), "{label}: start moved");
    assert_eq!(out.last(), input.last(), "{label}: goal moved");
    let (lower, upper) = world.limits();
    for q in out {
        for j in 0..6 {
            assert!(
                q[j] >= lower[j] && q[j] <= upper[j],
                "{label}: {q:?} outside limits"
            );
        }
    }
    for (k, w) in out.windows(2).enumerate() {
        assert!(
            world.segment_is_safe(&w[0], &w[1], MARGIN).is_safe(),
            "{label}: segment {k} not certified"
        );
        for i in 0..=200 {
            let t = i as f64 / 200.0;
            let q: Vec<f64> = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| a + t * (b - a))
                .collect();
            let d = world.clearance(&q).distance;
            assert!(
                d >= MARGIN,
                "{label}: segment {k} at t {t} has clearance {d}"
            );
        }
    }
}

#[test]
fn unsafe_ur10_paths_through_obstacles_are_repaired_into_certified_paths_or_fail_without_a_path() {
    let settings = RepairSettings::default();
    let cases = 60;
    let (mut repaired, mut failed) = (0, 0);
    let mut iterations = Vec::new();
    let mut millis = Vec::new();
    let mut generated = 0;
    let mut seed = 0;
    while generated < cases {
        seed += 1;
        assert!(
            seed < 20 * cases as u64,
            "could not generate {cases} unsafe paths"
        );
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let world = scene(&mut rng, seed, 2 + (seed as usize) % 4);
        let Some(path) = unsafe_path(&mut rng, &world) else {
            continue;
        };
        generated += 1;
        let label = format!("seed {seed}");
        let result = repair(&world, &path, MARGIN, &settings).expect("valid input");
        match (&result.status, &result.path) {
            (RepairStatus::Repaired, Some(out)) => {
                assert_certified(&world, &path, out, &label);
                repaired += 1;
                iterations.push(result.iterations);
                millis.push(result.elapsed.as_secs_f64() * 1e3);
            }
            (
                RepairStatus::Infeasible { .. }
                | RepairStatus::MaxIterations
                | RepairStatus::MaxTime,
                None,
            ) => {
                eprintln!(
                    "{label}: {:?} after {} QP solves",
                    result.status, result.iterations
                );
                failed += 1;
            }
            (status, path) => panic!("{label}: status {status:?} with path {path:?}"),
        }
    }
    iterations.sort_unstable();
    millis.sort_by(f64::total_cmp);
    eprintln!(
        "UR10: repaired {repaired} of {cases}, failed {failed}; QP solves median {}, time median {:.1} ms (test profile, not a benchmark)",
        iterations.get(iterations.len() / 2).copied().unwrap_or(0),
        millis.get(millis.len() / 2).copied().unwrap_or(0.0)
    );
    assert_eq!(repaired + failed, cases);
    // Not every generated scene is provably solvable for a local method; 57 of 60 were
    // repaired when this was written.
    assert!(
        repaired * 10 >= cases * 9,
        "only {repaired} of {cases} repaired"
    );
}
