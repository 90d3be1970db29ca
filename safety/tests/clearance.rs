//! Clearance, validity and gradients against analytic cases and finite differences.

mod common;

use common::*;
use nalgebra::{Point3, Vector3};
use prophet_safety::{Body, CollisionWorld, Scene};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

/// A one-joint arm: a sphere of radius 0.1 at (1, 0, 0.5) in the frame of a joint about z.
const BALL_ARM: &str = r#"<robot name="ball_arm">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" velocity="1" effort="1"/>
  </joint>
  <link name="arm">
    <collision><origin xyz="1 0 0" rpy="0 0 0"/><geometry><sphere radius="0.1"/></geometry></collision>
  </link>
  <joint name="tip_joint" type="fixed"><parent link="arm"/><child link="tip"/><origin xyz="1 0 0"/></joint>
  <link name="tip"/>
</robot>"#;

fn ball_arm_world(name: &str, obstacles: serde_json::Value) -> CollisionWorld {
    let dir = tmp(name);
    std::fs::write(dir.join("ball_arm.urdf"), BALL_ARM).unwrap();
    let scene = json!({
        "format": "prophet.scene/1", "name": name,
        "robot": {"urdf": "ball_arm.urdf", "base": "base", "tip": "tip"},
        "start": [0.0], "obstacles": obstacles, "goals": [{"joints": [0.0]}]
    });
    let path = dir.join("scene.json");
    std::fs::write(&path, scene.to_string()).unwrap();
    CollisionWorld::from_scene(&Scene::from_file(&path).unwrap()).unwrap()
}

fn ball_center(q: f64) -> Point3<f64> {
    Point3::new(q.cos(), q.sin(), 0.5)
}

#[test]
fn sphere_to_sphere_distance_is_centre_distance_minus_radii() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for case in 0..200 {
        let c = [
            rng.random_range(-1.5..1.5),
            rng.random_range(-1.5..1.5),
            rng.random_range(0.0..1.0),
        ];
        let r = rng.random_range(0.05..0.3);
        let w = ball_arm_world(
            "s2s",
            json!([{"name": "ball", "pose": {"position": c, "orientation": [0, 0, 0, 1]}, "sphere": {"radius": r}}]),
        );
        let q = rng.random_range(-3.0..3.0);
        let expected = (ball_center(q) - Point3::from(c)).norm() - 0.1 - r;
        let wit = w.clearance(&[q]);
        assert!(
            (wit.distance - expected).abs() < 1e-9,
            "case {case}: {} vs {expected}",
            wit.distance
        );
        assert_eq!(wit.a, Body::Link(1));
        assert_eq!(wit.b, Body::Obstacle(0));
        // The witness points lie on the two spheres, the normal points from a to b.
        assert!(((wit.point_a - ball_center(q)).norm() - 0.1).abs() < 1e-9);
        assert!(((wit.point_b - Point3::from(c)).norm() - r).abs() < 1e-9);
        if expected > 1e-6 {
            assert!((wit.point_b - wit.point_a - wit.normal * wit.distance).norm() < 1e-9);
        }
        assert_eq!(w.is_valid(&[q], 0.0), expected >= 0.0);
    }
}

#[test]
fn sphere_to_box_distance_is_distance_to_the_nearest_face_edge_or_corner() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let half = [0.2, 0.3, 0.1];
    let w = ball_arm_world(
        "s2b",
        json!([{"name": "crate", "pose": {"position": [0, 0, 0.5], "orientation": [0, 0, 0, 1]},
                "box": {"size": [0.4, 0.6, 0.2]}}]),
    );
    for _ in 0..500 {
        let q = rng.random_range(-3.0..3.0);
        let c = ball_center(q);
        let d: f64 = (0..3)
            .map(|k| {
                let p = [c.x, c.y, c.z - 0.5][k];
                (p.abs() - half[k]).max(0.0).powi(2)
            })
            .sum::<f64>()
            .sqrt();
        let wit = w.clearance(&[q]);
        assert!(
            (wit.distance - (d - 0.1)).abs() < 1e-9,
            "{} vs {}",
            wit.distance,
            d - 0.1
        );
    }
}

#[test]
fn cylinder_obstacles_stand_along_world_z_when_unrotated() {
    // Ball at (1, 0, 0.5), radius 0.1; cylinder at (1, 0, 1.0), length 0.4: its cap is at
    // z = 0.8, so the gap is 0.8 - 0.6 = 0.2. Lying along y it would reach z = 1.0 - r.
    let w = ball_arm_world(
        "cyl",
        json!([{"name": "post", "pose": {"position": [1, 0, 1.0], "orientation": [0, 0, 0, 1]},
                "cylinder": {"radius": 0.05, "length": 0.4}}]),
    );
    let d = w.clearance(&[0.0]).distance;
    assert!((d - 0.2).abs() < 1e-9, "{d}");
}

#[test]
fn penetration_is_negative_depth_and_invalid() {
    let w = ball_arm_world(
        "pen",
        json!([{"name": "ball", "pose": {"position": [1.15, 0, 0.5], "orientation": [0, 0, 0, 1]},
                "sphere": {"radius": 0.1}}]),
    );
    let d = w.clearance(&[0.0]).distance;
    assert!((d + 0.05).abs() < 1e-9, "{d}");
    assert!(!w.is_valid(&[0.0], 0.0));
    assert!(w.is_valid(&[1.0], 0.5));
}

#[test]
fn gradient_of_clearance_matches_finite_differences_on_the_ur10() {
    let world = random_world("grad", 21, 30, 0.25);
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let h = 1e-6;
    let mut checked = 0;
    for _ in 0..400 {
        let q = random_q(&mut rng, &world);
        let (w, g) = world.clearance_gradient(&q);
        if !(w.distance > 1e-3 && w.distance < 1.0) {
            continue;
        }
        let mut ok = true;
        let mut fd = vec![0.0; q.len()];
        for k in 0..q.len() {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[k] += h;
            qm[k] -= h;
            let (wp, wm) = (world.clearance(&qp), world.clearance(&qm));
            if (wp.a, wp.b) != (w.a, w.b) || (wm.a, wm.b) != (w.a, w.b) {
                ok = false; // the closest pair switches: not differentiable here
                break;
            }
            fd[k] = (wp.distance - wm.distance) / (2.0 * h);
        }
        if !ok {
            continue;
        }
        for k in 0..q.len() {
            assert!(
                (fd[k] - g[k]).abs() < 1e-4 * (1.0 + g[k].abs()),
                "joint {k}: fd {} vs {} at {q:?}",
                fd[k],
                g[k]
            );
        }
        checked += 1;
    }
    assert!(checked >= 100, "only {checked} configurations checked");
}

#[test]
fn active_pairs_include_the_closest_pair_with_the_same_gradient() {
    let world = random_world("active", 31, 30, 0.25);
    let mut rng = ChaCha8Rng::seed_from_u64(32);
    let mut out = Vec::new();
    for _ in 0..200 {
        let q = random_q(&mut rng, &world);
        let (w, g) = world.clearance_gradient(&q);
        world.active_pairs(&q, 0.3, &mut out);
        assert!(out.iter().all(|p| p.witness.distance < 0.3));
        if w.distance < 0.3 {
            let p = out
                .iter()
                .find(|p| (p.witness.distance - w.distance).abs() < 1e-12)
                .expect("closest pair is active");
            for (pk, gk) in p.gradient.iter().zip(g.iter()) {
                assert!((pk - gk).abs() < 1e-9);
            }
            assert_eq!(p.gradient.len(), g.len());
        }
    }
}

#[test]
fn is_valid_agrees_with_clearance() {
    let world = random_world("valid", 41, 30, 0.25);
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    for _ in 0..1000 {
        let q = random_q(&mut rng, &world);
        let d = world.clearance(&q).distance;
        for margin in [0.0, 0.02, 0.1] {
            if (d - margin).abs() > 1e-9 {
                assert_eq!(
                    world.is_valid(&q, margin),
                    d >= margin,
                    "d {d} margin {margin}"
                );
            }
        }
    }
}

#[test]
fn link_features_give_each_links_closest_obstacle() {
    let world = random_world("features", 51, 30, 0.25);
    let mut rng = ChaCha8Rng::seed_from_u64(52);
    let mut out = Vec::new();
    for _ in 0..100 {
        let q = random_q(&mut rng, &world);
        world.link_features(&q, &mut out);
        assert_eq!(out.len(), 7, "one feature per UR10 link with geometry");
        let min = out.iter().map(|f| f.distance).fold(f64::INFINITY, f64::min);
        let w = world.clearance(&q);
        if matches!(w.b, Body::Obstacle(_)) {
            assert!((min - w.distance).abs() < 1e-12);
        }
        for f in &out {
            assert!(f.obstacle.is_none() || (f.direction.norm() - 1.0).abs() < 1e-9);
        }
    }
}

#[test]
fn the_ur10_at_home_is_clear_of_itself_and_adjacent_links_are_not_checked() {
    let world = random_world("home", 61, 0, 0.1);
    let w = world.clearance(&[0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]);
    assert!(w.distance > 0.0, "{w:?}");
    let links = world.chain().links();
    for &(i, j) in world.self_pairs() {
        let (a, b) = (&world.bodies()[i as usize], &world.bodies()[j as usize]);
        assert!(
            links[match a.owner {
                Body::Link(x) => x,
                _ => unreachable!(),
            }]
            .frame
            .abs_diff(
                links[match b.owner {
                    Body::Link(x) => x,
                    _ => unreachable!(),
                }]
                .frame
            ) >= 2
        );
    }
    assert!(
        !world.self_pairs().is_empty(),
        "some UR10 self pairs are checked"
    );
    // Folding the elbow fully brings the forearm into the upper arm: self-collision.
    let folded = world.clearance(&[0.0, -1.5708, 3.1, 0.0, 0.0, 0.0]);
    assert!(folded.distance < 0.0, "{folded:?}");
    let _ = Vector3::<f64>::zeros();
}
