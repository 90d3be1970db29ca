//! Path and trajectory certification and `check_files` exit codes on small UR10 scenes.

mod common;

use common::*;
use prophet_safety::{certify_path, check_files, CollisionWorld, ViolationKind};
use serde_json::json;

fn write_pair(
    name: &str,
    obstacles: Vec<serde_json::Value>,
    traj: serde_json::Value,
) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = tmp(name);
    let mut scene = ur10_scene(obstacles);
    scene["start"] = json!([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    scene["settings"] = json!({"clearance": 0.01});
    let s = dir.join("scene.json");
    std::fs::write(&s, scene.to_string()).unwrap();
    let t = dir.join("traj.json");
    std::fs::write(&t, traj.to_string()).unwrap();
    (s, t)
}

fn names() -> serde_json::Value {
    json!([
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint"
    ])
}

fn ball() -> Vec<serde_json::Value> {
    vec![
        json!({"name": "ball", "pose": {"position": [0.0, 1.0, 0.05], "orientation": [0, 0, 0, 1]}, "sphere": {"radius": 0.05}}),
    ]
}

#[test]
fn a_path_sweeping_through_a_ball_is_unsafe_with_exit_code_1() {
    let traj = json!({"format": "prophet.trajectory/1", "joint_names": names(),
        "points": [{"positions": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}, {"positions": [3.0, 0.0, 0.0, 0.0, 0.0, 0.0]}]});
    let (s, t) = write_pair("cert_unsafe", ball(), traj);
    let r = check_files(&s, &t).unwrap();
    assert_eq!(r.exit_code(), 1);
    let j = r.to_json();
    assert_eq!(j["error"]["kind"], "collision");
    assert_eq!(j["error"]["segment"], 0);
    assert_eq!(j["error"]["pair"][1], "ball");
}

#[test]
fn a_path_clear_of_the_ball_is_safe_with_exit_code_0() {
    let traj = json!({"format": "prophet.trajectory/1", "joint_names": names(),
        "points": [{"positions": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "time_from_start": 0.0},
                   {"positions": [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0], "time_from_start": 2.0}]});
    let (s, t) = write_pair("cert_safe", ball(), traj);
    let r = check_files(&s, &t).unwrap();
    assert_eq!(r.exit_code(), 0, "{:?}", r.to_json());
    assert!(r.to_json()["min_clearance"].as_f64().unwrap() > 0.01);
}

#[test]
fn too_fast_a_segment_violates_the_velocity_limit() {
    // UR10 shoulder_pan velocity limit is 2.09 rad/s: 1 rad in 0.1 s is too fast.
    let traj = json!({"format": "prophet.trajectory/1", "joint_names": names(),
        "points": [{"positions": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "time_from_start": 0.0},
                   {"positions": [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0], "time_from_start": 0.1}]});
    let (s, t) = write_pair("cert_fast", ball(), traj);
    let r = check_files(&s, &t).unwrap();
    assert_eq!(r.exit_code(), 1);
    assert_eq!(r.to_json()["error"]["kind"], "velocity_limit");
}

#[test]
fn bad_trajectories_are_bad_input_with_exit_code_2() {
    for (name, traj, field) in [
        (
            "cert_names",
            json!({"format": "prophet.trajectory/1", "joint_names": ["a"], "points": [{"positions": [0.0]}]}),
            "joint_names",
        ),
        (
            "cert_start",
            json!({"format": "prophet.trajectory/1", "joint_names": names(), "points": [{"positions": [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]}]}),
            "points[0].positions[0]",
        ),
        (
            "cert_time",
            json!({"format": "prophet.trajectory/1", "joint_names": names(), "points": [
            {"positions": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "time_from_start": 0.0},
            {"positions": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "time_from_start": 0.0}]}),
            "points[1].time_from_start",
        ),
    ] {
        let (s, t) = write_pair(name, ball(), traj);
        let e = check_files(&s, &t).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert_eq!(e.to_json()["error"]["field"], field, "{e}");
    }
    let (s, t) = write_pair("cert_syntax", ball(), json!({}));
    std::fs::write(&t, "{\"format\": NaN}").unwrap();
    assert_eq!(check_files(&s, &t).unwrap_err().kind(), "invalid_json");
}

#[test]
fn certify_path_reports_position_limits_before_collisions() {
    let scene = load("cert_limits", &ur10_scene(ball()));
    let world = CollisionWorld::from_scene(&scene).unwrap();
    let path = vec![vec![0.0; 6], vec![7.0, 0.0, 0.0, 0.0, 0.0, 0.0]];
    let v = certify_path(&world, &path, 0.0).unwrap_err();
    assert_eq!(v.segment, 1);
    assert!(
        matches!(v.kind, ViolationKind::PositionLimit { ref joint, .. } if joint == "shoulder_pan_joint")
    );
}

#[test]
fn the_reported_minimum_clearance_is_never_above_the_clearance_at_any_point() {
    let scene = load("cert_min", &ur10_scene(ball()));
    let world = CollisionWorld::from_scene(&scene).unwrap();
    // A single configuration, and a short path, both clear.
    let q0 = vec![0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0];
    let q1 = vec![0.05, -1.5708, 1.5708, -1.5708, -1.5708, 0.0];
    for path in [vec![q0.clone()], vec![q0.clone(), q1.clone()]] {
        let cert = certify_path(&world, &path, 0.0).unwrap();
        assert!(cert.min_clearance.is_finite());
        for q in &path {
            assert!(cert.min_clearance <= world.clearance(q).distance + 1e-12);
        }
        assert!(cert.witness.is_some());
    }
}
