//! The procedural scene generator: determinism, loadability through the real loader, valid
//! starts, goals with collision-free IK solutions (checked with UrIk, independent of the
//! generator's own witnesses), witness paths, documented obstacle counts, infeasible variants, and
//! the scenes shipped in `scenes/ur10/`.

use std::path::{Path, PathBuf};

use prophet_ik::pose::pose_error;
use prophet_ik::{IkError, IkSolver, IkTolerances, UrIk};
use prophet_safety::generate::{
    generate, segment_steps, write_scenes, write_scenes_with, Family, GenerateError,
    GeneratorSettings, Variant,
};
use prophet_safety::scene::GoalTarget;
use prophet_safety::{CollisionWorld, Scene};
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir()
        .join("prophet-generate-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Every pose goal has an IK solution that keeps the scene clearance; joint goals keep it.
fn assert_feasible(scene: &Scene, world: &CollisionWorld) {
    let name = scene.path.display();
    assert!(
        world.is_valid(&scene.start, scene.clearance),
        "{name}: start is not valid (clearance {:?})",
        world.clearance(&scene.start).distance
    );
    let ik = UrIk::new(scene.chain.clone(), IkTolerances::default()).unwrap();
    for (i, g) in scene.goals.iter().enumerate() {
        match &g.target {
            GoalTarget::Pose(p) => {
                let sols = ik.solve(p, Some(&scene.start)).unwrap_or_else(|e| {
                    panic!("{name}: goal {i} unreachable: {e}");
                });
                assert!(
                    sols.iter().any(|q| world.is_valid(q, scene.clearance)),
                    "{name}: goal {i}: none of {} IK solutions is collision-free",
                    sols.len()
                );
            }
            GoalTarget::Joints(q) => assert!(world.is_valid(q, scene.clearance)),
        }
    }
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn meta_path(scene: &Path) -> PathBuf {
    scene.with_extension("meta.json")
}

#[test]
fn equal_seeds_give_byte_identical_files_and_other_seeds_other_scenes() {
    let (a, b, c) = (tmp("det_a"), tmp("det_b"), tmp("det_c"));
    for family in Family::ALL {
        let pa = write_scenes(family, 3, 42, &a).unwrap();
        let pb = write_scenes(family, 3, 42, &b).unwrap();
        let pc = write_scenes(family, 3, 43, &c).unwrap();
        for ((x, y), z) in pa.iter().zip(&pb).zip(&pc) {
            assert_eq!(std::fs::read(x).unwrap(), std::fs::read(y).unwrap());
            assert_eq!(
                std::fs::read(meta_path(x)).unwrap(),
                std::fs::read(meta_path(y)).unwrap()
            );
            assert_ne!(std::fs::read(x).unwrap(), std::fs::read(z).unwrap());
        }
        // Scenes of one seed differ from each other.
        assert_ne!(
            std::fs::read(&pa[0]).unwrap(),
            std::fs::read(&pa[1]).unwrap()
        );
    }
}

#[test]
fn write_scenes_names_files_by_family_and_index() {
    let d = tmp("names");
    let paths = write_scenes(Family::Bin, 2, 5, &d).unwrap();
    assert_eq!(
        paths,
        vec![d.join("bin_0000.json"), d.join("bin_0001.json")]
    );
    assert!(d.join("bin_0001.meta.json").is_file());
    let scene = read_json(&paths[0]);
    assert_eq!(scene["name"], "bin_0000");
    assert_eq!(scene["format"], "prophet.scene/1");
    let meta = read_json(&meta_path(&paths[0]));
    assert_eq!(meta["format"], "prophet.scene-meta/1");
    assert_eq!(meta["scene"], "bin_0000.json");
    assert_eq!(meta["family"], "bin");
    assert_eq!(meta["seed"], 5);
    // The URDF path is relative to the output folder and resolves to the shipped UR10.
    let urdf = scene["robot"]["urdf"].as_str().unwrap();
    assert!(!Path::new(urdf).is_absolute(), "{urdf}");
    assert_eq!(
        d.join(urdf).canonicalize().unwrap(),
        repo()
            .join("scenes/robots/ur10/ur10.urdf")
            .canonicalize()
            .unwrap()
    );
}

#[test]
fn every_generated_scene_loads_with_a_valid_start_and_collision_free_ik_for_every_goal() {
    let d = tmp("feasible");
    for family in Family::ALL {
        let paths = write_scenes(family, 50, 2024, &d).unwrap();
        assert_eq!(paths.len(), 50);
        for path in &paths {
            let scene = Scene::from_file(path).unwrap_or_else(|e| panic!("{e}"));
            let world = CollisionWorld::from_scene(&scene).unwrap();
            assert!((1..=3).contains(&scene.goals.len()));
            assert!(scene
                .goals
                .iter()
                .all(|g| matches!(g.target, GoalTarget::Pose(_))));
            assert_feasible(&scene, &world);
            // The robot base stands on the table: nothing but the table reaches below its top.
            for o in world.obstacles().iter().filter(|o| o.name != "table") {
                assert!(
                    o.aabb.mins.z >= -1e-6,
                    "{}: {} below the table",
                    path.display(),
                    o.name
                );
            }
        }
    }
}

#[test]
fn witnesses_reproduce_their_goal_poses_and_their_paths_are_collision_free() {
    let d = tmp("witness");
    for family in Family::ALL {
        for path in write_scenes(family, 20, 7, &d).unwrap() {
            let scene = Scene::from_file(&path).unwrap();
            let world = CollisionWorld::from_scene(&scene).unwrap();
            let meta = read_json(&meta_path(&path));
            let witnesses = meta["witnesses"].as_array().unwrap();
            assert_eq!(witnesses.len(), scene.goals.len());
            for (i, w) in witnesses.iter().enumerate() {
                assert_eq!(w["goal"], i);
                let q: Vec<f64> = serde_json::from_value(w["joints"].clone()).unwrap();
                let GoalTarget::Pose(goal) = &scene.goals[i].target else {
                    panic!("pose goal expected")
                };
                let (dp, dr) = pose_error(&scene.chain.tcp_pose(&q), goal);
                assert!(
                    dp < 1e-9 && dr < 1e-9,
                    "{}: goal {i}: {dp} m {dr} rad",
                    path.display()
                );
                assert!(world.is_valid(&q, scene.clearance));
                let waypoints: Vec<Vec<f64>> = serde_json::from_value(w["path"].clone()).unwrap();
                assert_eq!(waypoints.first().unwrap(), &scene.start);
                assert_eq!(waypoints.last().unwrap(), &q);
                // Re-checked twice as densely as the generator sampled it.
                for seg in waypoints.windows(2) {
                    let n = segment_steps(&seg[0], &seg[1], 0.005);
                    for k in 0..=n {
                        let t = k as f64 / n as f64;
                        let x: Vec<f64> = seg[0]
                            .iter()
                            .zip(&seg[1])
                            .map(|(a, b)| a + t * (b - a))
                            .collect();
                        assert!(
                            world.is_valid(&x, scene.clearance),
                            "{}: goal {i}: witness path collides at {x:?}",
                            path.display()
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn families_differ_in_obstacle_count_as_documented() {
    let d = tmp("counts");
    let expected = [
        (Family::TableLow, 2, 3),
        (Family::TableMedium, 5, 7),
        (Family::TableHigh, 10, 14),
        (Family::Shelf, 0, 2),
        (Family::Bin, 0, 2),
        (Family::Window, 0, 0),
    ];
    for (family, lo, hi) in expected {
        let mut seen = std::collections::BTreeSet::new();
        for path in write_scenes(family, 30, 99, &d).unwrap() {
            let scene = Scene::from_file(&path).unwrap();
            let clutter = scene
                .obstacles
                .iter()
                .filter(|o| o.name.starts_with("clutter_"))
                .count();
            let fixtures = scene.obstacles.len() - clutter;
            assert!(
                (lo..=hi).contains(&clutter),
                "{family}: {clutter} clutter obstacles"
            );
            let meta = read_json(&meta_path(&path));
            assert_eq!(meta["clutter"], clutter);
            assert_eq!(meta["fixtures"], fixtures);
            let boards = scene
                .obstacles
                .iter()
                .filter(|o| o.name.starts_with("shelf_board_"))
                .count();
            match family {
                Family::Shelf => {
                    assert!((2..=3).contains(&boards));
                    assert_eq!(fixtures, 1 + boards + 3);
                }
                Family::Bin => assert_eq!(fixtures, 6),
                Family::Window => assert_eq!(fixtures, 5),
                _ => assert_eq!(fixtures, 1),
            }
            seen.insert(clutter);
        }
        // The whole documented range is used.
        assert_eq!(seen.first(), Some(&lo), "{family}");
        assert_eq!(seen.last(), Some(&hi), "{family}");
    }
}

#[test]
fn goal_in_collision_variant_has_no_collision_free_ik_solution_and_a_valid_start() {
    let d = tmp("in_collision");
    let settings = GeneratorSettings {
        variant: Variant::GoalInCollision,
        ..GeneratorSettings::default()
    };
    for family in [Family::TableMedium, Family::Shelf, Family::Bin] {
        for path in write_scenes_with(family, 10, 3, &d, &settings).unwrap() {
            let scene = Scene::from_file(&path).unwrap();
            let world = CollisionWorld::from_scene(&scene).unwrap();
            assert!(world.is_valid(&scene.start, scene.clearance));
            let ik = UrIk::new(scene.chain.clone(), IkTolerances::default()).unwrap();
            for g in &scene.goals {
                let GoalTarget::Pose(p) = &g.target else {
                    panic!()
                };
                let sols = ik.solve(p, None).unwrap();
                assert!(!sols.is_empty());
                assert!(sols.iter().all(|q| !world.is_valid(q, scene.clearance)));
            }
            let meta = read_json(&meta_path(&path));
            assert_eq!(meta["variant"], "goal_in_collision");
            assert!(meta["witnesses"].as_array().unwrap().is_empty());
        }
    }
}

#[test]
fn goal_unreachable_variant_is_unreachable_for_the_analytic_ik() {
    let d = tmp("unreachable");
    let settings = GeneratorSettings {
        variant: Variant::GoalUnreachable,
        ..GeneratorSettings::default()
    };
    for family in [Family::TableLow, Family::Window] {
        for path in write_scenes_with(family, 10, 4, &d, &settings).unwrap() {
            let scene = Scene::from_file(&path).unwrap();
            let world = CollisionWorld::from_scene(&scene).unwrap();
            assert!(world.is_valid(&scene.start, scene.clearance));
            let ik = UrIk::new(scene.chain.clone(), IkTolerances::default()).unwrap();
            for g in &scene.goals {
                let GoalTarget::Pose(p) = &g.target else {
                    panic!()
                };
                assert!(matches!(
                    ik.solve(p, None),
                    Err(IkError::Unreachable { .. })
                ));
            }
        }
    }
}

#[test]
fn settings_out_of_range_are_rejected_before_any_work() {
    let d = tmp("settings");
    let cases: Vec<GeneratorSettings> = vec![
        GeneratorSettings {
            clearance: -0.01,
            ..Default::default()
        },
        GeneratorSettings {
            clearance: f64::NAN,
            ..Default::default()
        },
        GeneratorSettings {
            margin: -1.0,
            ..Default::default()
        },
        GeneratorSettings {
            path_step: 0.0,
            ..Default::default()
        },
        GeneratorSettings {
            approach_step: f64::INFINITY,
            ..Default::default()
        },
        GeneratorSettings {
            max_approach_jump: -0.1,
            ..Default::default()
        },
        GeneratorSettings {
            min_goal_distance: f64::NAN,
            ..Default::default()
        },
        GeneratorSettings {
            max_goals: 0,
            ..Default::default()
        },
        GeneratorSettings {
            max_goals: 4,
            ..Default::default()
        },
        GeneratorSettings {
            max_attempts: 0,
            ..Default::default()
        },
        GeneratorSettings {
            obstacle_attempts: 0,
            ..Default::default()
        },
    ];
    assert!(GeneratorSettings::default().validate().is_ok());
    for s in cases {
        let e = generate(Family::TableLow, 0, 0, &d, &s).unwrap_err();
        assert_eq!(e.kind(), "invalid_settings", "{s:?}");
        assert!(write_scenes_with(Family::TableLow, 1, 0, &d, &s).is_err());
    }
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0, "nothing written");
}

#[test]
fn family_names_round_trip_and_unknown_names_are_errors() {
    for f in Family::ALL {
        assert_eq!(f.name().parse::<Family>().unwrap(), f);
        assert_eq!(f.to_string(), f.name());
    }
    let e = "table_extreme".parse::<Family>().unwrap_err();
    assert!(matches!(e, GenerateError::UnknownFamily { .. }));
    assert_eq!(e.kind(), "unknown_family");
}

#[test]
fn a_missing_urdf_is_an_io_error() {
    let d = tmp("missing_urdf");
    let s = GeneratorSettings {
        urdf: d.join("nope.urdf"),
        ..Default::default()
    };
    assert_eq!(
        generate(Family::Bin, 0, 0, &d, &s).unwrap_err().kind(),
        "io"
    );
}

#[test]
fn every_shipped_ur10_scene_loads_and_is_feasible() {
    let dir = repo().join("scenes/ur10");
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.ends_with(".json") && !n.ends_with(".meta.json")
        })
        .collect();
    scenes.sort();
    assert!(scenes.len() >= 13, "{} shipped scenes", scenes.len());
    assert!(scenes.contains(&dir.join("ur10_table_medium_demo.json")));
    for path in &scenes {
        let scene = Scene::from_file(path).unwrap_or_else(|e| panic!("{e}"));
        let world = CollisionWorld::from_scene(&scene).unwrap();
        assert_feasible(&scene, &world);
    }
}

#[test]
fn shipped_generated_scenes_are_what_the_generator_writes_for_their_seed() {
    let dir = repo().join("scenes/ur10");
    let mut checked = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if !p.to_string_lossy().ends_with(".meta.json") {
            continue;
        }
        let meta = read_json(&p);
        let family: Family = meta["family"].as_str().unwrap().parse().unwrap();
        let (seed, index) = (
            meta["seed"].as_u64().unwrap(),
            meta["index"].as_u64().unwrap(),
        );
        // Same depth below the repository as scenes/ur10, so the relative URDF path matches.
        let g = generate(family, seed, index, &dir, &GeneratorSettings::default()).unwrap();
        let shipped = std::fs::read_to_string(dir.join(meta["scene"].as_str().unwrap())).unwrap();
        assert_eq!(g.scene_json(), shipped, "{}", p.display());
        // The witnesses (IK joints, paths) are computed: compare them as numbers, so that a
        // change in the last bits of the kinematics does not count as a different scene.
        let made: serde_json::Value = serde_json::from_str(&g.meta_json()).unwrap();
        assert_json_close(&made, &meta, 1e-9, &p.display().to_string());
        checked += 1;
    }
    assert!(checked >= 12, "{checked} generated scenes checked");
}

/// `a` and `b` have the same structure, equal strings and booleans, and numbers within `tol`.
fn assert_json_close(a: &serde_json::Value, b: &serde_json::Value, tol: f64, at: &str) {
    use serde_json::Value;
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!((x - y).abs() <= tol, "{at}: {x} vs {y}");
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}: array lengths");
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                assert_json_close(x, y, tol, &format!("{at}[{i}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            let keys = |m: &serde_json::Map<String, Value>| m.keys().cloned().collect::<Vec<_>>();
            assert_eq!(keys(x), keys(y), "{at}: keys");
            for (k, v) in x {
                assert_json_close(v, &y[k], tol, &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

/// Writes the generated scenes shipped in `scenes/ur10/` (2 per family, seed 1). Run by hand:
/// `cargo test -p prophet-safety --test generate regenerate_shipped_scenes -- --ignored`.
#[test]
#[ignore = "writes into scenes/ur10; run by hand to regenerate the shipped scenes"]
fn regenerate_shipped_scenes() {
    let dir = repo().join("scenes/ur10");
    for family in Family::ALL {
        write_scenes(family, 2, 1, &dir).unwrap();
    }
}
