//! Seeded random corruptions of the shipped scene files, the way a hand edit, a buggy exporter
//! or a truncated copy would leave them: a value replaced by another of any JSON type (special
//! numbers among them: huge, tiny, negative, zero), a key removed or added, an array grown or
//! emptied, or the text cut or a byte changed.
//!
//! Reading never panics, and a refusal names its file. What is read is planned with a short
//! budget, and a trajectory that comes back starts at the scene's start, stays within the
//! joint limits and keeps the clearance at points every 1/20 of each segment by the world's
//! exact distance (not the certified bound the planner used).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::Duration;

use prophet_planner::{PlanStatus, Planner, PlannerSettings};
use prophet_safety::scene::Scene;
use prophet_safety::CollisionWorld;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

/// Scenes of robots with primitive or light mesh geometry, so that building thousands of
/// worlds stays quick.
const SCENES: [&str; 4] = [
    "scenes/lift_arm/lift_arm_table_post.json",
    "scenes/lift_arm/lift_arm_ball_two_goals.json",
    "scenes/ur10/ur10_table_medium_demo.json",
    "scenes/ur5/ur5_table_wall.json",
];

fn number(rng: &mut impl Rng) -> Value {
    match rng.random_range(0..10) {
        0 => json!(1e308),
        1 => json!(-1e308),
        2 => json!(0),
        3 => json!(-1),
        4 => json!(5e-324),
        5 => json!(1e-12),
        6 => json!(u64::MAX),
        7 => json!(-0.0),
        8 => json!(rng.random_range(-100.0..100.0)),
        _ => json!(rng.random_range(-3.0..3.0)),
    }
}

fn any_value(rng: &mut impl Rng, depth: usize) -> Value {
    match rng.random_range(0..9) {
        0 => Value::Null,
        1 => json!(rng.random_bool(0.5)),
        2 => json!(""),
        3 => json!(
            [
                "robots/none.urdf",
                "../../../etc/passwd",
                "table",
                "ü",
                "\u{0}"
            ][rng.random_range(0..5)]
        ),
        4 if depth < 2 => Value::Array(
            (0..rng.random_range(0..9))
                .map(|_| any_value(rng, depth + 1))
                .collect(),
        ),
        5 if depth < 2 => json!({"unexpected": any_value(rng, depth + 1)}),
        _ => number(rng),
    }
}

/// Every place in `v`: the JSON pointer of each value.
fn pointers(v: &Value, at: String, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => m
            .iter()
            .for_each(|(k, x)| pointers(x, format!("{at}/{k}"), out)),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .for_each(|(i, x)| pointers(x, format!("{at}/{i}"), out)),
        _ => {}
    }
    out.push(at);
}

fn mutate(rng: &mut impl Rng, v: &mut Value) {
    let mut all = Vec::new();
    pointers(v, String::new(), &mut all);
    let at = &all[rng.random_range(0..all.len())];
    let parent = at.rsplit_once('/').map_or("", |(p, _)| p).to_string();
    let key = at.rsplit('/').next().unwrap_or("").to_string();
    match rng.random_range(0..8) {
        // A number for a number, half the time: the kind of slip that passes a glance.
        0..=3 => {
            let numbers: Vec<&String> = all
                .iter()
                .filter(|p| v.pointer(p).is_some_and(Value::is_number))
                .collect();
            let at = match numbers.len() {
                0 => at.clone(),
                n => numbers[rng.random_range(0..n)].clone(),
            };
            if let Some(x) = v.pointer_mut(&at) {
                *x = number(rng);
            }
        }
        4 => {
            if let Some(x) = v.pointer_mut(at) {
                *x = any_value(rng, 0);
            }
        }
        5 => match v.pointer_mut(&parent) {
            Some(Value::Object(m)) => {
                m.remove(&key);
            }
            Some(Value::Array(a)) => {
                if let Ok(i) = key.parse::<usize>() {
                    if i < a.len() {
                        a.remove(i);
                    }
                }
            }
            _ => {}
        },
        6 => match v.pointer_mut(at) {
            Some(Value::Array(a)) if !a.is_empty() => {
                let x = a[rng.random_range(0..a.len())].clone();
                a.push(x);
            }
            Some(Value::Array(a)) => a.clear(),
            Some(Value::Object(m)) => {
                m.insert("extra".into(), any_value(rng, 0));
            }
            _ => {}
        },
        _ => {
            if let Some(Value::Array(a)) = v.pointer_mut(&parent) {
                a.clear();
            }
        }
    }
}

/// Cuts the text or changes one byte (keeping it UTF-8, as `read_to_string` would need).
fn damage_text(rng: &mut impl Rng, text: &str) -> String {
    let mut b = text.as_bytes().to_vec();
    let i = rng.random_range(0..b.len());
    if rng.random_bool(0.5) {
        b.truncate(i);
    } else {
        b[i] = b"{}[]\",:0-.eE \n"[rng.random_range(0..14)];
    }
    String::from_utf8(b).unwrap_or_default()
}

/// Case `i` of a file's corruptions: every fifth one cut or a byte changed, the others one to
/// three JSON mutations.
fn damage(rng: &mut impl Rng, text: &str, i: usize) -> String {
    if i % 5 == 4 {
        return damage_text(rng, text);
    }
    let mut v: Value = serde_json::from_str(text).unwrap();
    for _ in 0..rng.random_range(1..=3) {
        mutate(rng, &mut v);
    }
    serde_json::to_string_pretty(&v).unwrap()
}

/// Every point at 1/20 of each segment between consecutive `positions` keeps `clearance` by the
/// world's exact distance.
fn assert_clear_along(world: &CollisionWorld, positions: &[Vec<f64>], clearance: f64, what: &str) {
    for w in positions.windows(2) {
        for k in 0..=20 {
            let t = k as f64 / 20.0;
            let q: Vec<f64> = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| a + t * (b - a))
                .collect();
            let c = world.clearance(&q);
            assert!(
                c.distance >= clearance - 1e-9,
                "{what}: {} m between {} and {} at {q:?} (clearance {clearance})",
                c.distance,
                world.name(c.a),
                world.name(c.b),
            );
        }
    }
}

fn check_trajectory(s: &Scene, world: &CollisionWorld, r: &prophet_planner::PlanResult) {
    let traj = r
        .trajectory
        .as_ref()
        .expect("a solved plan has a trajectory");
    assert_eq!(traj.points[0].positions, s.start);
    for p in &traj.points {
        world.chain().validate_joints(&p.positions).unwrap();
    }
    let positions: Vec<Vec<f64>> = traj.points.iter().map(|p| p.positions.clone()).collect();
    assert_clear_along(world, &positions, s.clearance, &s.name);
}

#[test]
fn corrupted_scene_files_are_read_or_refused_naming_the_file_and_what_is_read_plans_safely() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_5ce0);
    let settings = PlannerSettings {
        time_limit: Duration::from_millis(30),
        ..PlannerSettings::default()
    };
    let (mut refused, mut read, mut no_world, mut solved) = (0, 0, 0, 0);
    let mut kinds = std::collections::BTreeMap::new();
    for i in 0..3_000 {
        let rel = SCENES[i % SCENES.len()];
        let path = repo(rel);
        let text = std::fs::read_to_string(&path).unwrap();
        let damaged = damage(&mut rng, &text, i);
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let s = match Scene::from_str(&damaged, &path) {
                Ok(s) => s,
                Err(e) => {
                    assert_eq!(e.file(), path.as_path(), "case {i}: {e}");
                    *kinds.entry(e.kind()).or_insert(0) += 1;
                    refused += 1;
                    return;
                }
            };
            read += 1;
            let world = match CollisionWorld::from_scene(&s) {
                Ok(w) => w,
                Err(e) => {
                    *kinds.entry(e.kind()).or_insert(0) += 1;
                    no_world += 1;
                    return;
                }
            };
            let planner = Planner::new(world.chain(), settings.clone()).unwrap();
            match planner.plan(&world, &s.start, &s.goals, s.clearance) {
                Ok(r) if r.status == PlanStatus::Solved => {
                    check_trajectory(&s, &world, &r);
                    solved += 1;
                }
                Ok(_) => {}
                Err(e) => panic!("case {i}: a read scene's plan failed with {e}"),
            }
        }));
        if let Err(p) = outcome {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            panic!("case {i} ({rel}) panicked: {msg}\n--- scene ---\n{damaged}");
        }
    }
    println!(
        "refused {refused}, read {read} (no world {no_world}, solved {solved}); refusals {kinds:?}"
    );
    assert!(
        refused > 500 && read > 500 && solved > 300,
        "{refused} {read} {solved}"
    );
}

/// A trajectory a plan wrote, then corrupted as the scene files above: reading, validation and
/// certification never panic, refusals name the file, and what `prophet check` would call safe
/// keeps the clearance at 1/20 of each segment by the exact distance, within the limits.
#[test]
fn corrupted_trajectory_files_are_refused_or_certified_and_what_is_certified_is_clear() {
    use prophet_safety::certify::certify_trajectory;
    use prophet_safety::trajectory::{Trajectory, TrajectoryPoint};

    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_7a1e);
    let (mut refused, mut unsafe_, mut safe) = (0, 0, 0);
    for rel in SCENES {
        let path = repo(rel);
        let s = Scene::from_file(&path).unwrap();
        let world = CollisionWorld::from_scene(&s).unwrap();
        let planner = Planner::new(world.chain(), PlannerSettings::default()).unwrap();
        let r = planner
            .plan(&world, &s.start, &s.goals, s.clearance)
            .unwrap();
        assert_eq!(r.status, PlanStatus::Solved, "{rel}: {:?}", r.status);
        let mut written = Trajectory::from_path(world.chain(), &[]);
        written.points = r
            .trajectory
            .as_ref()
            .unwrap()
            .points
            .iter()
            .map(|p| TrajectoryPoint {
                positions: p.positions.clone(),
                velocities: Some(p.velocities.clone()),
                accelerations: Some(p.accelerations.clone()),
                time_from_start: Some(p.time),
            })
            .collect();
        let text = written.to_json();
        let traj_path = path.with_extension("traj.json");
        for i in 0..400 {
            let damaged = damage(&mut rng, &text, i);
            let t = match Trajectory::from_str(&damaged, &traj_path).and_then(|t| {
                t.validate(world.chain(), Some(&s.start), &traj_path)
                    .map(|()| t)
            }) {
                Ok(t) => t,
                Err(e) => {
                    assert_eq!(e.file(), traj_path.as_path(), "{rel} case {i}: {e}");
                    refused += 1;
                    continue;
                }
            };
            if certify_trajectory(&world, &t, s.clearance).is_err() {
                unsafe_ += 1;
                continue;
            }
            safe += 1;
            for p in &t.points {
                world.chain().validate_joints(&p.positions).unwrap();
            }
            let positions: Vec<Vec<f64>> = t.points.iter().map(|p| p.positions.clone()).collect();
            assert_clear_along(
                &world,
                &positions,
                s.clearance,
                &format!("{rel} case {i}: certified\n{damaged}\n"),
            );
        }
    }
    println!("refused {refused}, unsafe {unsafe_}, certified {safe}");
    assert!(
        refused > 200 && unsafe_ > 50 && safe > 200,
        "{refused} {unsafe_} {safe}"
    );
}
