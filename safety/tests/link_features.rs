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

mod common;

use common::random_q;
use nalgebra::Vector3;
use prophet_safety::features::FEATURE_RANGE;
use prophet_safety::generate::{default_urdf, generate, Family, GeneratorSettings};
use prophet_safety::{Body, CollisionWorld, LinkFeature, PairDistance, Scene};
use rand::SeedableRng;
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

fn check_families(range: Option<f64>, per_scene: usize) -> (usize, usize) {
    let (mut cases, mut near) = (0usize, 0usize);
    let mut pairs = Vec::new();
    let mut got = Vec::new();
    for family in [
        Family::TableLow,
        Family::TableMedium,
        Family::TableHigh,
        Family::Shelf,
    ] {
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
