//! The scene loader accepts the pinned example and rejects every kind of bad input with the
//! file, the field and the problem.

use std::path::{Path, PathBuf};

use prophet_safety::scene::{GoalTarget, Scene, SceneError};
use prophet_safety::shape::ShapeSpec;
use serde_json::{json, Value};

fn ur10_urdf() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes/robots/ur10/ur10.urdf")
        .canonicalize()
        .unwrap()
        .display()
        .to_string()
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("scene_loading")
        .join(name);
    std::fs::create_dir_all(d.join("meshes")).unwrap();
    d
}

/// A tetrahedron as ASCII STL.
fn write_tetra_stl(path: &Path) {
    let v = [
        [0.0, 0.0, 0.0],
        [0.2, 0.0, 0.0],
        [0.0, 0.2, 0.0],
        [0.0, 0.0, 0.2],
    ];
    let faces = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
    let mut s = String::from("solid t\n");
    for f in faces {
        s += "facet normal 0 0 0\nouter loop\n";
        for i in f {
            s += &format!("vertex {} {} {}\n", v[i][0], v[i][1], v[i][2]);
        }
        s += "endloop\nendfacet\n";
    }
    s += "endsolid t\n";
    std::fs::write(path, s).unwrap();
}

/// The example of the pinned spec (with the URDF path made absolute).
fn example() -> Value {
    json!({
      "format": "prophet.scene/1",
      "name": "ur10_table_medium_0007",
      "robot": {
        "urdf": ur10_urdf(),
        "base": "base_link",
        "tip": "tool0",
        "tcp": {"position": [0, 0, 0.15], "orientation": [0, 0, 0, 1]},
        "base_pose": {"position": [0, 0, 0], "orientation": [0, 0, 0, 1]},
        "allowed_collisions": [["wrist_3_link", "gripper"]],
        "attachments": [
          {"name": "gripper", "link": "tool0",
           "pose": {"position": [0, 0, 0.07], "orientation": [0, 0, 0, 1]},
           "cylinder": {"radius": 0.045, "length": 0.14}}
        ]
      },
      "start": [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0],
      "obstacles": [
        {"name": "table", "pose": {"position": [0.8, 0, -0.05], "orientation": [0, 0, 0, 1]},
         "box": {"size": [1.2, 0.8, 0.1]}},
        {"name": "post", "pose": {"position": [0.6, 0.3, 0.3], "orientation": [0, 0, 0, 1]},
         "cylinder": {"radius": 0.04, "length": 0.6}},
        {"name": "ball", "pose": {"position": [0.5, -0.2, 0.4], "orientation": [0, 0, 0, 1]},
         "sphere": {"radius": 0.08}},
        {"name": "rail", "pose": {"position": [0.4, 0, 0.7], "orientation": [0.7071068, 0, 0, 0.7071068]},
         "capsule": {"radius": 0.03, "length": 0.5}},
        {"name": "bin", "pose": {"position": [0.7, -0.4, 0.0], "orientation": [0, 0, 0, 1]},
         "mesh": {"path": "meshes/bin.stl", "scale": [1, 1, 1]}}
      ],
      "goals": [
        {"pose": {"position": [0.7, 0.2, 0.3], "orientation": [1, 0, 0, 0]}},
        {"joints": [0.1, -1.2, 1.4, -1.7, -1.57, 0.0]}
      ],
      "settings": {"clearance": 0.01}
    })
}

fn load(name: &str, scene: &Value) -> Result<Scene, SceneError> {
    load_text(name, &serde_json::to_string_pretty(scene).unwrap())
}

fn load_text(name: &str, text: &str) -> Result<Scene, SceneError> {
    let dir = tmp_dir(name);
    write_tetra_stl(&dir.join("meshes/bin.stl"));
    let path = dir.join("scene.json");
    std::fs::write(&path, text).unwrap();
    Scene::from_file(&path)
}

fn expect_err(name: &str, scene: &Value, kind: &str, field: &str) -> SceneError {
    let e = load(name, scene).expect_err("scene must be rejected");
    assert_eq!(e.kind(), kind, "{e}");
    assert_eq!(e.field(), Some(field), "{e}");
    assert!(
        e.to_string().contains("scene.json"),
        "error names the file: {e}"
    );
    assert!(e.to_string().contains(field), "error names the field: {e}");
    e
}

#[test]
fn the_example_of_the_spec_loads_with_every_field() {
    let s = load("example", &example()).unwrap();
    assert_eq!(s.name, "ur10_table_medium_0007");
    assert_eq!(s.chain.dof(), 6);
    assert_eq!(s.obstacles.len(), 5);
    assert_eq!(s.attachments.len(), 1);
    assert_eq!(s.attachments[0].link, "tool0");
    assert_eq!(
        s.allowed_collisions,
        vec![("wrist_3_link".to_string(), "gripper".to_string())]
    );
    assert_eq!(s.clearance, 0.01);
    assert!(
        matches!(s.obstacles[1].shape, ShapeSpec::Cylinder { radius, length } if radius == 0.04 && length == 0.6)
    );
    assert!(
        matches!(&s.obstacles[4].shape, ShapeSpec::Mesh { mesh, .. } if mesh.indices.len() == 4)
    );
    assert!(matches!(s.goals[0].target, GoalTarget::Pose(_)));
    assert_eq!(s.goals[0].position_tolerance, 1e-3);
    assert_eq!(s.goals[0].orientation_tolerance, 1e-2);
    assert_eq!(
        s.goals[1].target,
        GoalTarget::Joints(vec![0.1, -1.2, 1.4, -1.7, -1.57, 0.0])
    );
    assert!((s.chain.tcp().translation.vector.z - 0.15).abs() < 1e-15);
}

#[test]
fn optional_fields_can_be_left_out() {
    let mut v = example();
    let robot = v["robot"].as_object_mut().unwrap();
    for k in ["tcp", "base_pose", "allowed_collisions", "attachments"] {
        robot.remove(k);
    }
    v.as_object_mut().unwrap().remove("settings");
    let s = load("optional", &v).unwrap();
    assert_eq!(s.clearance, 0.0);
    assert!(s.attachments.is_empty());
}

#[test]
fn json_syntax_errors_give_line_and_column() {
    let text = "{\n  \"format\": \"prophet.scene/1\",\n  \"name\": oops\n}";
    match load_text("syntax", text).unwrap_err() {
        SceneError::Syntax { line, column, .. } => {
            assert_eq!(line, 3);
            assert!(column >= 11, "column {column}");
        }
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn nan_and_infinity_in_a_file_are_rejected_with_their_position() {
    let good = serde_json::to_string_pretty(&example()).unwrap();
    for (name, bad) in [("nan", "NaN"), ("inf", "1e999"), ("neg_inf", "-Infinity")] {
        let text = good.replacen("0.08", bad, 1);
        let e = load_text(name, &text).unwrap_err();
        assert!(
            matches!(e.kind(), "invalid_json" | "invalid_field"),
            "{name}: {e}"
        );
        assert!(e.to_string().contains("line"), "{name}: {e}");
    }
}

#[test]
fn unknown_fields_are_an_error_naming_the_field() {
    let mut v = example();
    v["obstacles"][2]["colour"] = json!("red");
    let e = load("unknown", &v).unwrap_err();
    assert_eq!(e.kind(), "invalid_field");
    assert!(e.to_string().contains("colour"), "{e}");
    assert!(e.to_string().contains("obstacles[2]"), "{e}");
    let mut v = example();
    v["extra"] = json!(1);
    assert_eq!(load("unknown_top", &v).unwrap_err().kind(), "invalid_field");
}

#[test]
fn a_non_unit_quaternion_is_rejected_not_normalised() {
    let mut v = example();
    v["obstacles"][3]["pose"]["orientation"] = json!([0.7071068, 0, 0, 0.8]);
    expect_err(
        "quat",
        &v,
        "not_unit_quaternion",
        "obstacles[3].pose.orientation",
    );
    let mut v = example();
    v["goals"][0]["pose"]["orientation"] = json!([0, 0, 0, 0]);
    expect_err(
        "quat_zero",
        &v,
        "not_unit_quaternion",
        "goals[0].pose.orientation",
    );
}

#[test]
fn wrong_joint_counts_are_rejected() {
    let mut v = example();
    v["start"] = json!([0.0, 1.0]);
    let e = expect_err("start_count", &v, "wrong_joint_count", "start");
    assert!(e.to_string().contains("expected 6"), "{e}");
    let mut v = example();
    v["goals"][1]["joints"] = json!([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    expect_err("goal_count", &v, "wrong_joint_count", "goals[1].joints");
}

#[test]
fn a_missing_mesh_names_the_field_and_the_path() {
    let mut v = example();
    v["obstacles"][4]["mesh"]["path"] = json!("meshes/nowhere.stl");
    let e = expect_err("mesh", &v, "missing_mesh", "obstacles[4].mesh.path");
    assert!(e.to_string().contains("nowhere.stl"), "{e}");
}

#[test]
fn duplicate_and_link_names_are_rejected() {
    let mut v = example();
    v["obstacles"][1]["name"] = json!("table");
    expect_err("dup", &v, "duplicate_name", "obstacles[1].name");
    let mut v = example();
    v["obstacles"][0]["name"] = json!("gripper");
    expect_err("dup_attach", &v, "duplicate_name", "obstacles[0].name");
    let mut v = example();
    v["obstacles"][0]["name"] = json!("forearm_link");
    expect_err("link_name", &v, "name_is_a_link", "obstacles[0].name");
}

#[test]
fn attachments_to_unknown_links_and_unknown_allowed_names_are_rejected() {
    let mut v = example();
    v["robot"]["attachments"][0]["link"] = json!("hand");
    expect_err(
        "attach_link",
        &v,
        "unknown_link",
        "robot.attachments[0].link",
    );
    let mut v = example();
    v["robot"]["allowed_collisions"] = json!([["wrist_3_link", "nothing"]]);
    expect_err(
        "allowed",
        &v,
        "unknown_name",
        "robot.allowed_collisions[0][1]",
    );
}

#[test]
fn shapes_need_exactly_one_key_and_positive_sizes() {
    let mut v = example();
    v["obstacles"][0]["sphere"] = json!({"radius": 0.1});
    expect_err("two_shapes", &v, "invalid_value", "obstacles[0]");
    let mut v = example();
    v["obstacles"][2]["sphere"]["radius"] = json!(-0.1);
    expect_err(
        "neg_radius",
        &v,
        "invalid_value",
        "obstacles[2].sphere.radius",
    );
    let mut v = example();
    v["format"] = json!("prophet.scene/2");
    expect_err("format", &v, "invalid_value", "format");
    let mut v = example();
    v["goals"] = json!([]);
    expect_err("no_goals", &v, "invalid_value", "goals");
    let mut v = example();
    v["settings"]["clearance"] = json!(-0.01);
    expect_err("neg_clearance", &v, "invalid_value", "settings.clearance");
}

#[test]
fn an_unknown_base_link_is_a_robot_error_on_the_base_field() {
    let mut v = example();
    v["robot"]["base"] = json!("nowhere");
    expect_err("base", &v, "robot_model", "robot.base");
}
