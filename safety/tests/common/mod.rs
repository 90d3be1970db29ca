//! Helpers shared by the safety tests and benches: scene files written to a temp folder,
//! seeded random primitive obstacles around the UR10.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use prophet_safety::{CollisionWorld, Scene};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .unwrap()
}

pub fn ur10_urdf() -> String {
    repo()
        .join("scenes/robots/ur10/ur10.urdf")
        .display()
        .to_string()
}

pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join("prophet-safety-tests").join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes `scene` to a temp file and loads it.
pub fn load(name: &str, scene: &Value) -> Scene {
    let path = tmp(name).join("scene.json");
    std::fs::write(&path, serde_json::to_string_pretty(scene).unwrap()).unwrap();
    Scene::from_file(&path).unwrap_or_else(|e| panic!("{e}"))
}

pub fn ur10_scene(obstacles: Vec<Value>) -> Value {
    json!({
        "format": "prophet.scene/1",
        "name": "test",
        "robot": {"urdf": ur10_urdf(), "base": "base_link", "tip": "tool0"},
        "start": [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0],
        "obstacles": obstacles,
        "goals": [{"joints": [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]}]
    })
}

/// A random unit quaternion [x, y, z, w].
pub fn random_quat(rng: &mut ChaCha8Rng) -> [f64; 4] {
    loop {
        let v: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n > 0.1 && n < 1.0 {
            return v.map(|x| x / n);
        }
    }
}

/// `count` random primitives (box, sphere, cylinder, capsule) in the UR10's workspace shell,
/// at least `keep_out` from the base axis so that the base is clear.
pub fn random_obstacles(rng: &mut ChaCha8Rng, count: usize, size: f64) -> Vec<Value> {
    (0..count)
        .map(|i| {
            let (r, th, z) = (
                rng.random_range(0.35..1.3),
                rng.random_range(-3.14..3.14),
                rng.random_range(-0.3..1.3),
            );
            let pose = json!({"position": [r * f64::cos(th), r * f64::sin(th), z], "orientation": random_quat(rng)});
            let s = size * rng.random_range(0.3..1.0);
            let l = size * rng.random_range(0.3..2.0);
            let shape = match rng.random_range(0..4) {
                0 => json!({"box": {"size": [s, l, size * rng.random_range(0.3..1.0)]}}),
                1 => json!({"sphere": {"radius": 0.5 * s}}),
                2 => json!({"cylinder": {"radius": 0.5 * s, "length": l}}),
                _ => json!({"capsule": {"radius": 0.5 * s, "length": l}}),
            };
            let mut o = json!({"name": format!("o{i}"), "pose": pose});
            for (k, v) in shape.as_object().unwrap() {
                o[k] = v.clone();
            }
            o
        })
        .collect()
}

pub fn random_world(name: &str, seed: u64, count: usize, size: f64) -> CollisionWorld {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let obstacles = random_obstacles(&mut rng, count, size);
    let scene = load(name, &ur10_scene(obstacles));
    CollisionWorld::from_scene(&scene).unwrap()
}

pub fn random_q(rng: &mut ChaCha8Rng, world: &CollisionWorld) -> Vec<f64> {
    let (lo, hi) = world.limits();
    lo.iter()
        .zip(hi)
        .map(|(&l, &h)| rng.random_range(l.max(-3.14)..h.min(3.14)))
        .collect()
}
