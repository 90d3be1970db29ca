//! [`CollisionWorld::link_features`] (bound-ordered search with early stop) against the
//! straightforward all-pairs computation: every (body, obstacle) pair distance from
//! [`CollisionWorld::active_pairs`] with an activation distance beyond every pair, minimum over
//! each link's (or attachment's) bodies.
//!
//! Scenes: generated `table_low`, `table_medium`, `table_high` and `shelf` scenes (3 of each,
//! seed 21), 200 seeded random configurations each (2,400 in all; many penetrate the table or
//! shelf, so negative distances are covered). Per feature body: the nearest obstacle must be
//! the same one, the distance within 1e-9 m and the direction within 1e-9; beyond the range the
//! feature must say so (distance = range, no obstacle, zero direction).
//!
//! The warm-started search ([`CollisionWorld::link_features_warm`], used by the policy's
//! observation) against the cold one along seeded random walks of environment-sized steps
//! (with jumps to random configurations, so that stale warm starts are covered), and
//! [`CollisionWorld::link_features_and_validity`] against `is_valid` plus the features'
//! minimum (what the environment used to compute with two queries).

mod common;

use common::random_q;
use nalgebra::{Isometry3, Vector3};
use prophet_safety::features::FEATURE_RANGE;
use prophet_safety::generate::{default_urdf, generate, Family, GeneratorSettings};
use prophet_safety::{Body, CollisionWorld, FeatureWarmStart, LinkFeature, PairDistance, Scene};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TOL: f64 = 1e-9;
/// Beyond every pair distance of these scenes (the UR10 reaches 1.3 m; scenes are within 2 m).
const ALL_PAIRS: f64 = 1e3;

fn world(family: Family, index: u64) -> CollisionWorld {
    let urdf = default_urdf();
    let dir = urdf.parent().expect("urdf folder").to_path_buf();
    let g = generate(family, 21, index, &dir, &GeneratorSettings::default()).expect("scene");
    let path = dir.join(format!("{}.json", g.scene.name));
    let scene = Scene::from_str(&g.scene_json(), &path).expect("valid scene");
    CollisionWorld::from_scene(&scene).expect("world")
}

/// The reference features: per owner (body order), the closest obstacle pair of all pairs.
fn reference(
    world: &CollisionWorld,
    q: &[f64],
    range: f64,
    pairs: &mut Vec<PairDistance>,
) -> Vec<LinkFeature> {
    let mut out: Vec<LinkFeature> = Vec::new();
    for b in world.bodies() {
        if out.last().map(|f| f.body) != Some(b.owner) {
            out.push(LinkFeature {
                body: b.owner,
                distance: range,
                direction: Vector3::zeros(),
                obstacle: None,
            });
        }
    }
    world.active_pairs(q, ALL_PAIRS, pairs);
    for p in pairs.iter() {
        let w = &p.witness;
        if !matches!(w.b, Body::Obstacle(_)) {
            continue;
        }
        let f = out
            .iter_mut()
            .find(|f| f.body == w.a)
            .expect("a pair's robot body has a feature");
        if w.distance < f.distance {
            f.distance = w.distance;
            f.direction = w.normal;
            f.obstacle = Some(w.b);
        }
    }
    out
}

fn compare(
    world: &CollisionWorld,
    q: &[f64],
    range: f64,
    got: &[LinkFeature],
    want: &[LinkFeature],
) {
    assert_eq!(got.len(), want.len(), "feature count at {q:?}");
    for (g, w) in got.iter().zip(want) {
        assert_eq!(g.body, w.body, "body order at {q:?}");
        let name = world.name(g.body);
        assert_eq!(
            g.obstacle, w.obstacle,
            "nearest obstacle of {name} at {q:?} (range {range}): got {g:?}, want {w:?}"
        );
        assert!(
            (g.distance - w.distance).abs() <= TOL,
            "distance of {name} at {q:?}: got {}, want {}",
            g.distance,
            w.distance
        );
        assert!(
            (g.direction - w.direction).norm() <= TOL,
            "direction of {name} at {q:?}: got {:?}, want {:?}",
            g.direction,
            w.direction
        );
        if w.obstacle.is_none() {
            assert_eq!(g.distance, range);
            assert_eq!(g.direction, Vector3::zeros());
        }
    }
}

/// The generated families the feature tests run in (three scenes each).
const FAMILIES: [Family; 4] = [
    Family::TableLow,
    Family::TableMedium,
    Family::TableHigh,
    Family::Shelf,
];

fn check_families(range: Option<f64>, per_scene: usize) -> (usize, usize) {
    let (mut cases, mut near) = (0usize, 0usize);
    let mut pairs = Vec::new();
    let mut got = Vec::new();
    for family in FAMILIES {
        for index in 0..3 {
            let world = world(family, index);
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + index);
            for _ in 0..per_scene {
                let q = random_q(&mut rng, &world);
                let r = range.unwrap_or(FEATURE_RANGE);
                match range {
                    Some(r) => world.link_features_within(&q, r, &mut got),
                    None => world.link_features(&q, &mut got),
                }
                let want = reference(&world, &q, r, &mut pairs);
                compare(&world, &q, r, &got, &want);
                cases += 1;
                near += want.iter().filter(|f| f.obstacle.is_some()).count();
            }
        }
    }
    (cases, near)
}

#[test]
fn link_features_equal_the_all_pairs_minimum_in_generated_scenes() {
    let (cases, near) = check_families(None, 200);
    assert_eq!(cases, 2400);
    // The comparison is not vacuous: most bodies have an obstacle within range.
    assert!(
        near > cases * 5,
        "{near} features within range in {cases} cases"
    );
}

#[test]
fn a_shorter_feature_range_reports_only_the_obstacles_within_it() {
    let (cases, near) = check_families(Some(0.3), 50);
    assert_eq!(cases, 600);
    assert!(near > 0, "no feature within 0.3 m in {cases} cases");
}

/// Warm against cold features within this (m, and for the unit directions).
const WARM_TOL: f64 = 1e-6;

/// Walks `steps` configurations from a random start: each joint moves by at most 0.05 rad (the
/// environment's default step) per step, and every 60th step jumps to a random configuration.
fn walk(world: &CollisionWorld, rng: &mut ChaCha8Rng, steps: usize) -> Vec<Vec<f64>> {
    let (lower, upper) = world.limits();
    let mut q = random_q(rng, world);
    let mut out = Vec::with_capacity(steps);
    for k in 0..steps {
        if k % 60 == 59 {
            q = random_q(rng, world);
        } else {
            for i in 0..q.len() {
                let lo = if lower[i].is_finite() {
                    lower[i]
                } else {
                    -10.0
                };
                let hi = if upper[i].is_finite() { upper[i] } else { 10.0 };
                q[i] = (q[i] + rng.random_range(-0.05..=0.05)).clamp(lo, hi);
            }
        }
        out.push(q.clone());
    }
    out
}

/// The distance and direction of a feature as bits (`==` would take -0 for 0).
fn bits(f: &LinkFeature) -> [u64; 4] {
    let d = f.direction;
    [f.distance, d.x, d.y, d.z].map(f64::to_bits)
}

#[test]
fn warm_started_features_and_validity_equal_the_cold_queries_along_random_walks() {
    let (mut cases, mut near, mut invalid) = (0usize, 0usize, [0usize; 3]);
    let (mut cold, mut warm_out) = (Vec::new(), Vec::new());
    let mut max_err: f64 = 0.0;
    for family in FAMILIES {
        for index in 0..3 {
            let world = world(family, index);
            // The same world with its first obstacle moved by 1 cm: queried now and then with
            // the same warm start, so that remembered features must notice the other scene.
            let mut moved = world.clone();
            let first = &world.obstacles()[0];
            let shifted = Isometry3::translation(0.01, 0.0, 0.0) * first.pose;
            moved.move_obstacle(&first.name, shifted).expect("obstacle");
            let mut rng = ChaCha8Rng::seed_from_u64(7000 + index);
            let mut warm = FeatureWarmStart::new();
            for (k, q) in walk(&world, &mut rng, 500).iter().enumerate() {
                let world = if k % 7 == 3 { &moved } else { &world };
                world.link_features_within(q, FEATURE_RANGE, &mut cold);
                let min = cold
                    .iter()
                    .map(|f| f.distance)
                    .fold(f64::INFINITY, f64::min);
                // Alternate the two warm entry points; margin 2.5 >= range takes the full
                // validity search.
                let m = k % 3;
                let margin = [0.0, 0.02, 2.5][m];
                if k % 2 == 0 {
                    let valid = world.link_features_and_validity(
                        q,
                        FEATURE_RANGE,
                        margin,
                        &mut warm,
                        &mut warm_out,
                    );
                    let want = min >= margin && world.is_valid(q, margin);
                    assert_eq!(valid, want, "validity at margin {margin} at {q:?}");
                    invalid[m] += usize::from(!want);
                } else {
                    world.link_features_warm(q, FEATURE_RANGE, &mut warm, &mut warm_out);
                }
                assert_eq!(warm_out.len(), cold.len());
                for (g, w) in warm_out.iter().zip(&cold) {
                    let name = world.name(g.body);
                    assert_eq!(g.body, w.body);
                    assert_eq!(
                        g.obstacle, w.obstacle,
                        "nearest obstacle of {name} at {q:?}"
                    );
                    let err = (g.distance - w.distance)
                        .abs()
                        .max((g.direction - w.direction).norm());
                    assert!(err <= WARM_TOL, "{name} at {q:?}: warm {g:?}, cold {w:?}");
                    max_err = max_err.max(err);
                    // Bit for bit, in fact: only the order of the visit differs.
                    assert_eq!(bits(g), bits(w), "{name} at {q:?}: warm {g:?}, cold {w:?}");
                }
                cases += 1;
                near += cold.iter().filter(|f| f.obstacle.is_some()).count();
            }
        }
    }
    eprintln!("warm vs cold: {cases} configurations, largest difference {max_err:e}");
    assert_eq!(cases, 6000);
    assert!(near > cases * 5, "{near} features within range");
    // Both answers of the validity check occur at each margin.
    assert!(invalid.iter().all(|&n| n > 0 && n < 1000), "{invalid:?}");
}
