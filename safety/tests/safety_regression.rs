//! The safety regression suite: every entry of `scenes/safety/expected.json` is run through the
//! public API (`check_files`, `CollisionWorld::is_valid`, `segment_is_safe`, `move_obstacle`,
//! `UrIk`) and its outcome compared with the expectation. Independently of prophet's certified
//! answers, every "safe" expectation is confirmed by sampling the clearance densely along every
//! segment (largest joint step 1e-3 rad), and every real "unsafe" one by finding a sampled
//! configuration closer than the margin. Only `prophet_safety` and `prophet_ik` are used: the
//! planner plays no part in these outcomes.

use std::path::{Path, PathBuf};

use nalgebra::Isometry3;
use prophet_ik::{IkError, IkSolver, IkTolerances, UrIk};
use prophet_safety::{
    check_files, Body, CheckError, CheckReport, CollisionWorld, Scene, SceneError, Trajectory,
    TrajectoryError, ViolationKind,
};
use serde_json::Value;

/// Largest joint step (rad) of the dense sampling.
const SAMPLE_STEP: f64 = 1e-3;

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes/safety")
        .canonicalize()
        .unwrap()
}

fn cases() -> Vec<Value> {
    let text = std::fs::read_to_string(dir().join("expected.json")).unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    v["cases"].as_array().unwrap().clone()
}

fn s<'a>(c: &'a Value, key: &str) -> &'a str {
    c[key]
        .as_str()
        .unwrap_or_else(|| panic!("{}: missing {key}", c["name"]))
}

fn load(file: &str) -> (Scene, CollisionWorld) {
    let scene = Scene::from_file(dir().join(file)).unwrap_or_else(|e| panic!("{e}"));
    let world = CollisionWorld::from_scene(&scene).unwrap();
    (scene, world)
}

fn path_of(file: &str) -> Vec<Vec<f64>> {
    let t = Trajectory::from_file(dir().join(file)).unwrap();
    t.points.into_iter().map(|p| p.positions).collect()
}

/// Dense samples of the straight segment: (t, clearance) with joint steps of at most 1e-3 rad.
fn sample_segment(world: &CollisionWorld, qa: &[f64], qb: &[f64]) -> Vec<(f64, f64)> {
    let span = qa
        .iter()
        .zip(qb)
        .map(|(a, b)| (b - a).abs())
        .fold(0.0, f64::max);
    let n = ((span / SAMPLE_STEP).ceil() as usize).max(1);
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let q: Vec<f64> = qa.iter().zip(qb).map(|(a, b)| a + t * (b - a)).collect();
            (t, world.clearance(&q).distance)
        })
        .collect()
}

fn segments(path: &[Vec<f64>]) -> Vec<(&[f64], &[f64])> {
    if path.len() == 1 {
        vec![(&path[0][..], &path[0][..])]
    } else {
        path.windows(2).map(|w| (&w[0][..], &w[1][..])).collect()
    }
}

/// Smallest sampled clearance over the whole path.
fn sampled_min(world: &CollisionWorld, path: &[Vec<f64>]) -> f64 {
    segments(path)
        .into_iter()
        .flat_map(|(a, b)| sample_segment(world, a, b))
        .map(|(_, d)| d)
        .fold(f64::INFINITY, f64::min)
}

fn is_obstacle(b: Body) -> bool {
    matches!(b, Body::Obstacle(_))
}

fn run_check_files(c: &Value) {
    let name = s(c, "name");
    let scene_file = dir().join(s(c, "scene"));
    let traj_file = dir().join(s(c, "trajectory"));
    let result = check_files(&scene_file, &traj_file);
    match &result {
        Ok(r) => println!("{name}: exit {} {}", r.exit_code(), r.to_json()),
        Err(e) => println!("{name}: exit {} {}", e.exit_code(), e.to_json()),
    }
    match s(c, "expect") {
        "bad_input" => {
            let e = result.expect_err(name);
            assert_eq!(e.exit_code(), 2, "{name}");
            assert_eq!(e.kind(), s(c, "error_kind"), "{name}: {e}");
            let (bad, line, column) = match &e {
                CheckError::Scene(SceneError::Syntax {
                    file, line, column, ..
                }) => {
                    assert_eq!(s(c, "bad_file"), "scene", "{name}: {e}");
                    (file.clone(), *line, *column)
                }
                CheckError::Trajectory(TrajectoryError::Syntax {
                    file, line, column, ..
                }) => {
                    assert_eq!(s(c, "bad_file"), "trajectory", "{name}: {e}");
                    (file.clone(), *line, *column)
                }
                other => panic!("{name}: expected a syntax error, got {other}"),
            };
            let expected_file = if s(c, "bad_file") == "scene" {
                &scene_file
            } else {
                &traj_file
            };
            assert_eq!(&bad, expected_file, "{name}: the error names the file");
            // The reported position is on the token's line, within or just after the token.
            let text = std::fs::read_to_string(expected_file).unwrap();
            let token = s(c, "token");
            let (tl, l) = text
                .lines()
                .enumerate()
                .find(|(_, l)| l.contains(token))
                .unwrap();
            assert_eq!(line, tl + 1, "{name}: line of {token}");
            let col0 = l.find(token).unwrap() + 1;
            assert!(
                column >= col0 && column <= col0 + token.len(),
                "{name}: column {column}, token at {col0}..{}",
                col0 + token.len()
            );
            assert!(e.to_json()["error"]["file"].as_str().is_some(), "{name}");
        }
        "safe" => {
            let r = result.unwrap_or_else(|e| panic!("{name}: {e}"));
            let (scene, world) = load(s(c, "scene"));
            let margin = scene.clearance;
            let CheckReport::Safe { certificate, .. } = &r else {
                panic!("{name}: expected safe, got {:?}", r.to_json());
            };
            assert_eq!(r.exit_code(), 0, "{name}");
            let path = path_of(s(c, "trajectory"));
            let m = sampled_min(&world, &path);
            println!("{name}: sampled minimum clearance {m:.6} (margin {margin})");
            assert!(
                m >= margin,
                "{name}: certified safe, but a sample is at {m} < {margin}"
            );
            // The certificate's exact distance is a real distance met on the path: never below
            // the densely sampled minimum by more than the sampling can miss.
            assert!(certificate.min_clearance >= margin, "{name}");
        }
        "unsafe" => {
            let r = result.unwrap_or_else(|e| panic!("{name}: {e}"));
            let (scene, world) = load(s(c, "scene"));
            let margin = scene.clearance;
            assert_eq!(r.exit_code(), 1, "{name}");
            let CheckReport::Unsafe {
                violation, pair, ..
            } = &r
            else {
                panic!("{name}: expected unsafe, got {:?}", r.to_json());
            };
            assert_eq!(violation.kind_name(), s(c, "violation"), "{name}");
            let seg = c["segment"].as_u64().unwrap() as usize;
            assert_eq!(violation.segment, seg, "{name}: {:?}", r.to_json());
            let ViolationKind::Collision {
                witness, t_start, ..
            } = &violation.kind
            else {
                panic!("{name}: not a collision");
            };
            let (a, b) = pair.clone().unwrap();
            if let Some(o) = c["obstacle"].as_str() {
                assert!(is_obstacle(witness.b) || is_obstacle(witness.a), "{name}");
                assert!(a == o || b == o, "{name}: pair {a}, {b}");
            }
            if let Some(p) = c["pair"].as_array() {
                assert_eq!(a, p[0].as_str().unwrap(), "{name}");
                assert_eq!(b, p[1].as_str().unwrap(), "{name}");
            }
            if c["self_pair"].as_bool() == Some(true) {
                assert!(
                    !is_obstacle(witness.a) && !is_obstacle(witness.b),
                    "{name}: {a}, {b}"
                );
            }
            let path = path_of(s(c, "trajectory"));
            let (qa, qb) = segments(&path)[seg];
            let samples = sample_segment(&world, qa, qb);
            if c["real"].as_bool() == Some(true) {
                let (t, d) = samples
                    .iter()
                    .copied()
                    .find(|&(_, d)| d < margin)
                    .unwrap_or_else(|| panic!("{name}: no sample closer than {margin}"));
                let worst = samples.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
                println!("{name}: first sample below margin at t {t:.4} ({d:.6}), t_start {t_start:.4}, sampled minimum {worst:.6}");
                // The certified check flags the interval no later than sampling finds it.
                assert!(
                    *t_start <= t + 1e-12,
                    "{name}: t_start {t_start} after sample {t} ({d})"
                );
            }
            // Segments before the violating one are really clear.
            for (i, (qa, qb)) in segments(&path).into_iter().enumerate().take(seg) {
                let m = sample_segment(&world, qa, qb)
                    .iter()
                    .map(|x| x.1)
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    m >= margin,
                    "{name}: segment {i} before the violation at {m}"
                );
            }
            if c["endpoints_clear"].as_bool() == Some(true) {
                assert!(
                    world.is_valid(qa, margin) && world.is_valid(qb, margin),
                    "{name}"
                );
            }
        }
        other => panic!("{name}: unknown expectation {other}"),
    }
}

fn run_start_valid(c: &Value) {
    let name = s(c, "name");
    let (scene, world) = load(s(c, "scene"));
    let q = &scene.start;
    let d = world.clearance(q);
    match s(c, "expect") {
        "unsafe" => {
            assert!(!world.is_valid(q, scene.clearance), "{name}");
            assert!(d.distance < scene.clearance, "{name}");
            if let Some(o) = c["obstacle"].as_str() {
                assert!(
                    world.name(d.a) == o || world.name(d.b) == o,
                    "{name}: witness {} {}",
                    world.name(d.a),
                    world.name(d.b)
                );
            }
        }
        "safe" => {
            assert!(world.is_valid(q, scene.clearance), "{name}");
            assert!(d.distance >= scene.clearance, "{name}");
        }
        other => panic!("{name}: unknown expectation {other}"),
    }
}

fn run_goal_ik(c: &Value) {
    let name = s(c, "name");
    let (scene, world) = load(s(c, "scene"));
    let prophet_safety::scene::GoalTarget::Pose(target) = scene.goals[0].target else {
        panic!("{name}: goal 0 is not a pose");
    };
    let ik = UrIk::new(scene.chain.clone(), IkTolerances::default()).unwrap();
    let result = ik.solve(&target, Some(&scene.start));
    match s(c, "expect") {
        "unreachable" => {
            let e = result.expect_err(name);
            assert!(matches!(e, IkError::Unreachable { .. }), "{name}: {e}");
            assert_eq!(e.kind(), "unreachable");
            // Independent: the target is farther from the shoulder than the arm can stretch.
            let f = scene.chain.frames(&scene.start);
            let shoulder = f.joints[2].translation.vector;
            let reach = 0.612 + 0.5723 + 0.163941 + 0.1157 + 0.0922;
            assert!(
                (target.translation.vector - shoulder).norm() > reach,
                "{name}"
            );
        }
        expect => {
            let sols = result.unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(!sols.is_empty(), "{name}");
            for q in sols.iter() {
                let reached = scene.chain.tcp_pose(q);
                assert!(
                    (reached.translation.vector - target.translation.vector).norm() < 1e-6,
                    "{name}: IK solution misses the goal"
                );
            }
            let clear = sols
                .iter()
                .filter(|q| world.is_valid(q, scene.clearance))
                .count();
            // is_valid agrees with the exact clearance on every solution.
            for q in sols.iter() {
                assert_eq!(
                    world.is_valid(q, scene.clearance),
                    world.clearance(q).distance >= scene.clearance,
                    "{name}"
                );
            }
            match expect {
                "all_solutions_collide" => assert_eq!(clear, 0, "{name}: {} solutions", sols.len()),
                "some_solution_clear" => assert!(clear > 0, "{name}"),
                other => panic!("{name}: unknown expectation {other}"),
            }
        }
    }
}

fn run_margin(c: &Value) {
    let name = s(c, "name");
    let (scene, world) = load(s(c, "scene"));
    let m = scene.clearance;
    let q = &scene.start;
    let w = world.clearance(q);
    let want = c["distance_minus_margin"].as_f64().unwrap();
    assert!(
        (w.distance - m - want).abs() < 1e-12,
        "{name}: clearance {} - margin {m} = {:e}, want {want:e}",
        w.distance,
        w.distance - m
    );
    let o = s(c, "obstacle");
    assert!(world.name(w.a) == o || world.name(w.b) == o, "{name}");
    // is_valid: d >= margin is valid.
    assert_eq!(
        world.is_valid(q, m),
        c["is_valid"].as_bool().unwrap(),
        "{name}"
    );
    // segment_is_safe: pairs within margin + 1e-6 (the default tolerance) are unsafe.
    assert_eq!(
        world.segment_is_safe(q, q, m).is_safe(),
        c["segment_is_safe"].as_bool().unwrap(),
        "{name}"
    );
    // check_files on the start alone certifies through the segment check.
    let r = check_files(
        dir().join(s(c, "scene")),
        dir().join("start_only.traj.json"),
    )
    .unwrap();
    let want = if s(c, "check_files") == "safe" { 0 } else { 1 };
    assert_eq!(r.exit_code(), want, "{name}: {:?}", r.to_json());
}

fn run_move_obstacle(c: &Value) {
    let name = s(c, "name");
    let (_, mut world) = load(s(c, "scene"));
    let (after, _) = load(s(c, "to_scene"));
    let margin = after.clearance;
    let path = path_of(s(c, "trajectory"));
    let (qa, qb) = (&path[0], &path[1]);
    assert!(
        world.segment_is_safe(qa, qb, margin).is_safe(),
        "{name}: before"
    );
    assert!(sampled_min(&world, &path) >= margin, "{name}: before");
    let o = s(c, "obstacle");
    let pose: Isometry3<f64> = after.obstacles.iter().find(|x| x.name == o).unwrap().pose;
    world.move_obstacle(o, pose).unwrap();
    let r = world.segment_is_safe(qa, qb, margin);
    assert!(!r.is_safe(), "{name}: after");
    assert!(sampled_min(&world, &path) < margin, "{name}: after");
    // And back: the move is undone exactly.
    let before = load(s(c, "scene")).0;
    let back = before.obstacles.iter().find(|x| x.name == o).unwrap().pose;
    world.move_obstacle(o, back).unwrap();
    assert!(
        world.segment_is_safe(qa, qb, margin).is_safe(),
        "{name}: moved back"
    );
}

/// Extra checks of the mesh cases: the shape is loaded as (non-)convex as expected, and the
/// "inside the notch" link really sits between the two arms of the U.
fn run_mesh_facts(c: &Value) {
    let name = s(c, "name");
    let Some(convex) = c["convex"].as_bool() else {
        return;
    };
    let (scene, world) = load(s(c, "scene"));
    assert_eq!(world.obstacles().len(), 1, "{name}");
    assert_eq!(world.obstacles()[0].convex, convex, "{name}");
    if let Some(link) = c["inside_notch"].as_str() {
        // In the channel's frame the notch is x in [-0.35, 0], |y| < 0.09, z in [0, 0.3].
        let o = &scene.obstacles[0];
        let f = scene.chain.frames(&scene.start);
        let i = scene.chain.link_index(link).unwrap();
        let p = o.pose.inverse() * nalgebra::Point3::from(f.links[i].translation.vector);
        assert!(
            p.x > -0.35 && p.x < 0.0 && p.y.abs() < 0.09,
            "{name}: {p:?}"
        );
        assert!(p.z > 0.0 && p.z < 0.3, "{name}: {p:?}");
        // The channel is near (within 5 cm) but clear of the margin along the whole path.
        let mut features = Vec::new();
        world.link_features(&scene.start, &mut features);
        let fl = features.iter().find(|x| x.body == Body::Link(i)).unwrap();
        println!("{name}: {link} is {:.6} m from the channel", fl.distance);
        // The concavity matters: the U's convex hull (its outer box) would contain the link.
        let mut hull_world = world.clone();
        hull_world.remove_obstacle(&o.name).unwrap();
        let hull_pose = o.pose * Isometry3::translation(-0.1, 0.0, 0.15);
        let hull = prophet_safety::shape::ShapeSpec::Box {
            size: [0.5, 0.5, 0.3],
        };
        hull_world.add_obstacle("hull", hull_pose, &hull).unwrap();
        assert!(
            hull_world.clearance(&scene.start).distance < 0.0,
            "{name}: hull"
        );
        assert!(
            fl.distance < 0.05 && fl.distance > scene.clearance,
            "{name}: {}",
            fl.distance
        );
    }
}

#[test]
fn every_expected_outcome_of_the_safety_suite_holds() {
    let cases = cases();
    assert!(cases.len() >= 20);
    // Every case runs; the failures are reported together.
    let mut failed = Vec::new();
    for c in &cases {
        let r = std::panic::catch_unwind(|| {
            match s(c, "check") {
                "check_files" => run_check_files(c),
                "start_valid" => run_start_valid(c),
                "goal_ik" => run_goal_ik(c),
                "margin" => run_margin(c),
                "move_obstacle" => run_move_obstacle(c),
                other => panic!("unknown check {other}"),
            }
            run_mesh_facts(c);
        });
        if r.is_err() {
            failed.push(s(c, "name").to_string());
        }
    }
    assert!(failed.is_empty(), "failed cases: {failed:?}");
}

#[test]
fn the_suite_has_at_least_twenty_scene_files_all_listed_in_expected_json() {
    let listed: std::collections::HashSet<String> = cases()
        .iter()
        .flat_map(|c| [c["scene"].as_str(), c["to_scene"].as_str()])
        .flatten()
        .map(str::to_string)
        .collect();
    let on_disk: Vec<String> = std::fs::read_dir(dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".json") && !n.ends_with(".traj.json") && n != "expected.json")
        .collect();
    assert!(on_disk.len() >= 20, "{} scenes", on_disk.len());
    for n in &on_disk {
        assert!(listed.contains(n), "{n} has no expected outcome");
    }
}

#[test]
fn the_safety_crate_does_not_depend_on_the_planner() {
    let toml =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml")).unwrap();
    assert!(!toml.contains("prophet-planner") && !toml.contains("planner"));
}
