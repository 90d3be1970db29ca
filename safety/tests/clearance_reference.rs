//! Arm-to-scene signed distances of the UR10 against the independent coal reference vectors of
//! `tools/reference/clearance_reference.py` (see `tools/reference/README.md`): 50 primitive
//! scenes x 25 configurations (`clearance_reference_primitives.json`, 1,250 cases) and 4 scenes
//! with convex mesh obstacles x 25 configurations (`clearance_reference_meshes.json`, 100 cases);
//! and, from `tools/reference/mesh_clearance_reference.py`, 6 scenes of closed non-convex mesh
//! obstacles x 25 configurations (`clearance_reference_concave.json`, 150 cases; see
//! `compare_concave` for what is compared there).
//!
//! The reference covers (robot link, obstacle) pairs only, with each link mesh replaced by its
//! convex hull, as prophet does. Per case this test checks
//! - every `"<link>|<obstacle>"` pair distance of the reference against prophet's
//!   [`CollisionWorld::active_pairs`] with an activation distance beyond every reference distance
//!   (minimum over a link's bodies), and that prophet reports no arm-scene pair the reference
//!   does not list;
//! - the reference minimum (the case's `clearance`) against the minimum of prophet's arm-scene
//!   pairs;
//! - [`CollisionWorld::clearance`], which also covers checked self pairs: when its witness is an
//!   obstacle its distance must match the reference minimum, and when it is a self pair it must
//!   not exceed it.
//!
//! Tolerances (from the issue): primitive obstacles 1e-6 m, convex mesh obstacles 1e-4 m.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use prophet_safety::shape::ShapeSpec;
use prophet_safety::{Body, CollisionWorld, PairDistance, Scene};
use serde_json::Value;

/// Tolerance of pairs with a box, sphere, cylinder or capsule obstacle (m).
const PRIMITIVE_TOL: f64 = 1e-6;
/// Tolerance of pairs with a convex mesh obstacle (m).
const MESH_TOL: f64 = 1e-4;
/// Activation distance of the per-pair query: beyond every distance in the reference files
/// (checked below), so every reference pair must be reported.
const ACTIVATION: f64 = 10.0;

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data")
}

fn kind(spec: &ShapeSpec) -> &'static str {
    match spec {
        ShapeSpec::Box { .. } => "box",
        ShapeSpec::Sphere { .. } => "sphere",
        ShapeSpec::Cylinder { .. } => "cylinder",
        ShapeSpec::Capsule { .. } => "capsule",
        ShapeSpec::Mesh { .. } => "mesh",
    }
}

fn tolerance(kind: &str) -> f64 {
    if kind == "mesh" {
        MESH_TOL
    } else {
        PRIMITIVE_TOL
    }
}

/// Worst difference of one group of compared distances, with where it happened.
#[derive(Debug, Default, Clone)]
struct Worst {
    n: usize,
    failures: usize,
    max_diff: f64,
    at: String,
}

impl Worst {
    fn add(&mut self, diff: f64, tol: f64, at: impl FnOnce() -> String) {
        self.n += 1;
        if diff > tol {
            self.failures += 1;
        }
        if self.n == 1 || diff > self.max_diff {
            self.max_diff = diff;
            self.at = at();
        }
    }
}

/// The comparison of one reference file.
#[derive(Debug, Default)]
struct Comparison {
    cases: usize,
    /// Per "<shape kind>/<penetrating|separated>" (by the reference sign) pair comparisons.
    pairs: BTreeMap<String, Worst>,
    /// Case minimum over arm-scene pairs (active_pairs) vs the reference clearance, per kind of
    /// the reference's closest obstacle.
    minimum: BTreeMap<String, Worst>,
    /// `clearance(q)` when its witness is an obstacle vs the reference clearance.
    clearance_obstacle: Worst,
    /// Cases where `clearance(q)` picked a self pair, and by how much it exceeded the reference
    /// minimum at worst (must be <= tolerance).
    clearance_self: Worst,
    /// Problems that are not numeric differences (missing or unknown pairs).
    structural: Vec<String>,
    /// Largest `prophet - coal` over all pairs (positive: prophet reports more clearance than
    /// the reference, the unsafe side), with where.
    max_excess: (f64, String),
}

impl Comparison {
    fn report(&self, label: &str) {
        eprintln!("{label}: {} cases", self.cases);
        for (k, w) in &self.pairs {
            eprintln!(
                "  pairs {k:<22} n={:>6} max|diff|={:.3e} failures(>{:.0e})={} worst at {}",
                w.n,
                w.max_diff,
                tolerance(k.split('/').next().unwrap()),
                w.failures,
                w.at
            );
        }
        for (k, w) in &self.minimum {
            eprintln!(
                "  case min (closest {k:<8}) n={:>5} max|diff|={:.3e} failures={} worst at {}",
                w.n, w.max_diff, w.failures, w.at
            );
        }
        let c = &self.clearance_obstacle;
        eprintln!(
            "  clearance(q), obstacle witness: n={} max|diff|={:.3e} failures={} worst at {}",
            c.n, c.max_diff, c.failures, c.at
        );
        let c = &self.clearance_self;
        eprintln!(
            "  clearance(q), self-pair witness: n={} max excess over reference={:.3e} failures={}",
            c.n, c.max_diff, c.failures
        );
        eprintln!(
            "  largest prophet - coal over all pairs: {:.3e} at {}",
            self.max_excess.0, self.max_excess.1
        );
        for s in self.structural.iter().take(20) {
            eprintln!("  structural: {s}");
        }
        if self.structural.len() > 20 {
            eprintln!("  ... {} structural problems in all", self.structural.len());
        }
    }

    fn failing_pair_kinds(&self) -> Vec<String> {
        self.pairs
            .iter()
            .filter(|(_, w)| w.failures > 0)
            .map(|(k, w)| format!("{k}: {} of {} (worst {:.3e})", w.failures, w.n, w.max_diff))
            .collect()
    }

    fn assert_within_tolerance(&self, label: &str) {
        assert!(self.structural.is_empty(), "{label}: {:?}", self.structural);
        let failing = self.failing_pair_kinds();
        assert!(failing.is_empty(), "{label}: pairs off: {failing:?}");
        for (k, w) in &self.minimum {
            assert_eq!(w.failures, 0, "{label}: case minimum, closest {k}: {w:?}");
        }
        assert_eq!(
            self.clearance_obstacle.failures, 0,
            "{label}: clearance(q): {:?}",
            self.clearance_obstacle
        );
        assert_eq!(
            self.clearance_self.failures, 0,
            "{label}: clearance(q) self pair above the arm-scene minimum: {:?}",
            self.clearance_self
        );
    }
}

fn compare_file(file: &str) -> Comparison {
    let dir = data_dir();
    let text = std::fs::read_to_string(dir.join(file)).unwrap();
    let doc: Value = serde_json::from_str(&text).unwrap();
    let cases = doc["cases"].as_array().unwrap();
    let mut worlds: HashMap<String, CollisionWorld> = HashMap::new();
    let mut out = Comparison::default();
    let mut active: Vec<PairDistance> = Vec::new();
    for (ci, case) in cases.iter().enumerate() {
        let scene_rel = case["scene"].as_str().unwrap();
        let world = worlds.entry(scene_rel.to_string()).or_insert_with(|| {
            let scene = Scene::from_file(dir.join(scene_rel))
                .unwrap_or_else(|e| panic!("{scene_rel}: {e}"));
            CollisionWorld::from_scene(&scene).unwrap_or_else(|e| panic!("{scene_rel}: {e}"))
        });
        let q: Vec<f64> = case["q"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let reference: BTreeMap<&str, f64> = case["pairs"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.as_str(), v.as_f64().unwrap()))
            .collect();
        let ref_min = case["clearance"].as_f64().unwrap();
        let where_ = |extra: &str| format!("case {ci} ({scene_rel}) {extra}");
        out.cases += 1;

        // Prophet's arm-scene pairs, minimum over each link's bodies.
        world.active_pairs(&q, ACTIVATION, &mut active);
        let mut prophet: BTreeMap<String, f64> = BTreeMap::new();
        for p in &active {
            let w = &p.witness;
            if !matches!(w.b, Body::Obstacle(_)) {
                continue; // self pair
            }
            let key = format!("{}|{}", world.name(w.a), world.name(w.b));
            let d = prophet.entry(key).or_insert(f64::INFINITY);
            *d = d.min(w.distance);
        }
        let kind_of = |obstacle: &str| {
            world
                .obstacles()
                .iter()
                .find(|o| o.name == obstacle)
                .map(|o| kind(&o.spec))
                .unwrap_or_else(|| panic!("{scene_rel}: no obstacle {obstacle}"))
        };
        for (key, &d_ref) in &reference {
            let obstacle = key.split('|').nth(1).unwrap();
            let k = kind_of(obstacle);
            let group = format!(
                "{k}/{}",
                if d_ref < 0.0 {
                    "penetrating"
                } else {
                    "separated"
                }
            );
            match prophet.get(*key) {
                Some(&d) => {
                    if d - d_ref > out.max_excess.0 || out.max_excess.1.is_empty() {
                        out.max_excess = (d - d_ref, where_(key));
                    }
                    let diff = (d - d_ref).abs();
                    out.pairs
                        .entry(group)
                        .or_default()
                        .add(diff, tolerance(k), || {
                            where_(&format!("{key}: prophet {d:.12} coal {d_ref:.12}"))
                        });
                }
                None if d_ref < ACTIVATION - tolerance(k) => out
                    .structural
                    .push(where_(&format!("{key} (coal {d_ref}) not reported"))),
                None => {}
            }
        }
        for key in prophet.keys() {
            if !reference.contains_key(key.as_str()) {
                out.structural
                    .push(where_(&format!("{key} reported but not in the reference")));
            }
        }

        // The case minimum over arm-scene pairs.
        let closest = case["obstacle"].as_str().unwrap();
        let k = kind_of(closest);
        let tol = tolerance(k);
        let min = prophet.values().copied().fold(f64::INFINITY, f64::min);
        out.minimum
            .entry(k.to_string())
            .or_default()
            .add((min - ref_min).abs(), tol, || {
                where_(&format!(
                    "closest {}|{closest}: prophet {min:.12} coal {ref_min:.12}",
                    case["link"].as_str().unwrap()
                ))
            });

        // clearance(q): arm-scene and self pairs.
        let w = world.clearance(&q);
        match w.b {
            Body::Obstacle(_) => {
                out.clearance_obstacle
                    .add((w.distance - ref_min).abs(), tol, || {
                        where_(&format!(
                            "{}|{}: prophet {:.12} coal {ref_min:.12}",
                            world.name(w.a),
                            world.name(w.b),
                            w.distance
                        ))
                    })
            }
            _ => out
                .clearance_self
                .add((w.distance - ref_min).max(0.0), tol, || {
                    where_(&format!(
                        "self {}|{}: {:.12} vs coal arm-scene minimum {ref_min:.12}",
                        world.name(w.a),
                        world.name(w.b),
                        w.distance
                    ))
                }),
        }
    }
    out
}

#[test]
fn reference_files_cover_more_than_a_thousand_cases_within_the_activation_distance() {
    let mut total = 0;
    for file in [
        "clearance_reference_primitives.json",
        "clearance_reference_meshes.json",
    ] {
        let doc: Value =
            serde_json::from_str(&std::fs::read_to_string(data_dir().join(file)).unwrap()).unwrap();
        for case in doc["cases"].as_array().unwrap() {
            total += 1;
            for (k, v) in case["pairs"].as_object().unwrap() {
                let d = v.as_f64().unwrap();
                assert!(d.abs() < ACTIVATION, "{file}: {k} = {d}");
            }
        }
    }
    assert_eq!(total, 1_350);
}

// With parry3d-f64 0.31.1 used directly this failed (measured): 317 of 16,750 separated capsule
// pairs (worst 1.52e-5 m) and 426 of 17,720 separated cylinder pairs (worst 1.20e-5 m) were too
// LARGE (unsafe side), GJK stalling on parry's absolute duplicate-point tolerance. `narrow.rs`
// now runs GJK on cores grown by radii, on shapes scaled by 1024, and reports the support-gap
// lower bound along the normal.
#[test]
fn primitive_obstacle_distances_match_coal_to_a_micrometre() {
    let c = compare_file("clearance_reference_primitives.json");
    c.report("primitives");
    assert_eq!(c.cases, 1_250);
    c.assert_within_tolerance("primitives");
}

// With parry3d-f64 0.31.1 used directly this failed (measured): 1 of 18 penetrating convex-mesh
// pairs was off by 2.26e-4 m (case 65, wrist_2_link|mesh_2: parry's EPA -0.052158, coal
// -0.052384; EPA stopped on a face plane short of the support depth along its own normal, which
// is what `narrow.rs` now reports), plus the GJK stall of the primitive test.
#[test]
fn convex_mesh_obstacle_distances_match_coal_to_a_tenth_of_a_millimetre() {
    let c = compare_file("clearance_reference_meshes.json");
    c.report("meshes");
    assert_eq!(c.cases, 100);
    c.assert_within_tolerance("meshes");
}

/// The comparison of `clearance_reference_concave.json` (closed non-convex mesh obstacles,
/// `tools/reference/mesh_clearance_reference.py`): coal's BVH distance is a distance to the
/// mesh SURFACE (minimum over triangles), so
/// - separated pairs (coal reports no collision and the link is not inside the mesh) must match
///   to [`MESH_TOL`];
/// - colliding pairs (coal.collide) must be reported at distance <= 0 (prophet's value is the
///   deepest per-triangle lower bound; coal's the deepest per-triangle EPA depth: their
///   difference is printed, not asserted, since neither is a depth into the volume);
/// - pairs with the link entirely inside the mesh (coal: positive surface distance; the
///   reference's own ray-parity test says inside) must be reported negative.
#[derive(Debug, Default)]
struct ConcaveComparison {
    cases: usize,
    separated: Worst,
    colliding: Worst,
    colliding_not_negative: Vec<String>,
    inside: usize,
    inside_not_negative: Vec<String>,
    case_minimum: Worst,
    structural: Vec<String>,
    max_excess: (f64, String),
}

fn compare_concave(file: &str) -> ConcaveComparison {
    let dir = data_dir();
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(file)).unwrap()).unwrap();
    let mut worlds: HashMap<String, CollisionWorld> = HashMap::new();
    let mut out = ConcaveComparison::default();
    let mut active: Vec<PairDistance> = Vec::new();
    for (ci, case) in doc["cases"].as_array().unwrap().iter().enumerate() {
        let scene_rel = case["scene"].as_str().unwrap();
        let world = worlds.entry(scene_rel.to_string()).or_insert_with(|| {
            let scene = Scene::from_file(dir.join(scene_rel)).unwrap();
            let world = CollisionWorld::from_scene(&scene).unwrap();
            assert!(
                world.obstacles().iter().all(|o| !o.convex && o.solid),
                "{scene_rel}: every obstacle is a closed non-convex mesh"
            );
            world
        });
        let q: Vec<f64> = case["q"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let listed = |field: &str| -> Vec<String> {
            case[field]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap().to_string())
                .collect()
        };
        let (colliding, inside) = (listed("colliding"), listed("inside"));
        out.cases += 1;
        world.active_pairs(&q, ACTIVATION, &mut active);
        let mut prophet: BTreeMap<String, f64> = BTreeMap::new();
        for p in &active {
            let w = &p.witness;
            if matches!(w.b, Body::Obstacle(_)) {
                let key = format!("{}|{}", world.name(w.a), world.name(w.b));
                let d = prophet.entry(key).or_insert(f64::INFINITY);
                *d = d.min(w.distance);
            }
        }
        let where_ = |extra: &str| format!("case {ci} ({scene_rel}) {extra}");
        let mut separated_min = f64::INFINITY;
        let mut prophet_separated_min = f64::INFINITY;
        for (key, v) in case["pairs"].as_object().unwrap() {
            let d_ref = v.as_f64().unwrap();
            let Some(&d) = prophet.get(key) else {
                out.structural
                    .push(where_(&format!("{key} (coal {d_ref}) not reported")));
                continue;
            };
            let at = || where_(&format!("{key}: prophet {d:.12} coal {d_ref:.12}"));
            if inside.contains(key) {
                out.inside += 1;
                if d >= 0.0 {
                    out.inside_not_negative.push(at());
                }
            } else if colliding.contains(key) {
                out.colliding.add((d - d_ref).abs(), f64::INFINITY, at);
                if d > 1e-9 {
                    out.colliding_not_negative.push(at());
                }
            } else {
                out.separated.add((d - d_ref).abs(), MESH_TOL, at);
                if d - d_ref > out.max_excess.0 || out.max_excess.1.is_empty() {
                    out.max_excess = (d - d_ref, at());
                }
                separated_min = separated_min.min(d_ref);
                prophet_separated_min = prophet_separated_min.min(d);
            }
        }
        for key in prophet.keys() {
            if case["pairs"].get(key).is_none() {
                out.structural
                    .push(where_(&format!("{key} reported but not in the reference")));
            }
        }
        if colliding.is_empty() && inside.is_empty() {
            out.case_minimum.add(
                (prophet_separated_min - separated_min).abs(),
                MESH_TOL,
                || {
                    where_(&format!(
                        "prophet {prophet_separated_min:.12} coal {separated_min:.12}"
                    ))
                },
            );
        }
    }
    out
}

// Distances to non-convex meshes come from the certified narrow phase per triangle
// (`narrow::contact_mesh`); before it they were parry's `contact` on the TriMesh, outside the
// lower-bound correction, and had no reference.
#[test]
fn non_convex_mesh_obstacle_distances_match_coal_to_a_tenth_of_a_millimetre() {
    let c = compare_concave("clearance_reference_concave.json");
    eprintln!(
        "non-convex meshes: {} cases; separated pairs n={} max|diff|={:.3e} failures(>{MESH_TOL:.0e})={} worst at {}",
        c.cases, c.separated.n, c.separated.max_diff, c.separated.failures, c.separated.at
    );
    eprintln!(
        "  largest prophet - coal over separated pairs: {:.3e} at {}",
        c.max_excess.0, c.max_excess.1
    );
    eprintln!(
        "  colliding pairs n={} (not negative: {}), |prophet - coal| per-triangle depth at most {:.3e} at {}",
        c.colliding.n,
        c.colliding_not_negative.len(),
        c.colliding.max_diff,
        c.colliding.at
    );
    eprintln!(
        "  links entirely inside a mesh: {} (not negative: {})",
        c.inside,
        c.inside_not_negative.len()
    );
    eprintln!(
        "  case minimum over separated pairs (cases without contact) n={} max|diff|={:.3e}",
        c.case_minimum.n, c.case_minimum.max_diff
    );
    assert_eq!(c.cases, 150);
    assert!(c.structural.is_empty(), "{:?}", c.structural);
    assert!(c.separated.n > 1_000 && c.colliding.n > 10, "{c:?}");
    assert_eq!(c.separated.failures, 0, "{:?}", c.separated);
    assert_eq!(c.case_minimum.failures, 0, "{:?}", c.case_minimum);
    assert!(
        c.colliding_not_negative.is_empty(),
        "{:?}",
        c.colliding_not_negative
    );
    assert!(
        c.inside_not_negative.is_empty(),
        "{:?}",
        c.inside_not_negative
    );
}
