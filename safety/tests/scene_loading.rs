//! The scene loader accepts the pinned example and rejects every kind of bad input with the
//! file, the field and the problem.

use std::path::{Path, PathBuf};

use prophet_safety::scene::{GoalTarget, Scene, SceneError, SyntaxProblem};
use prophet_safety::shape::ShapeSpec;
use prophet_safety::trajectory::{Trajectory, TrajectoryError};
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

/// A value no file contains, replaced in the text by the token under test.
const MARKER: f64 = 9876.54321;

/// The text of `v` with the marker replaced by `token`, and the token's 1-based line and column
/// found in that text.
fn with_token(v: &Value, token: &str) -> (String, usize, usize) {
    let text = serde_json::to_string_pretty(v)
        .unwrap()
        .replacen(&MARKER.to_string(), token, 1);
    let at = text.find(token).unwrap();
    let line = text[..at].matches('\n').count() + 1;
    let column = at - text[..at].rfind('\n').map_or(0, |n| n + 1) + 1;
    (text, line, column)
}

/// Every spelling of a non-finite number people write, and numbers too large for an f64.
const NON_FINITE: [&str; 10] = [
    "NaN",
    "nan",
    "-NaN",
    "Infinity",
    "-Infinity",
    "+Infinity",
    "inf",
    "-inf",
    "1e999",
    "-2.5E400",
];

/// A field's path and how to put the marker there.
type Corruption = (&'static str, fn(&mut Value));

#[test]
fn a_non_finite_number_in_a_scene_names_the_file_the_field_its_line_and_column() {
    let fields: [Corruption; 6] = [
        ("obstacles[2].sphere.radius", |v| {
            v["obstacles"][2]["sphere"]["radius"] = json!(MARKER)
        }),
        ("obstacles[2].pose.position[1]", |v| {
            v["obstacles"][2]["pose"]["position"][1] = json!(MARKER)
        }),
        ("start[3]", |v| v["start"][3] = json!(MARKER)),
        ("goals[1].joints[0]", |v| {
            v["goals"][1]["joints"][0] = json!(MARKER)
        }),
        ("robot.attachments[0].cylinder.length", |v| {
            v["robot"]["attachments"][0]["cylinder"]["length"] = json!(MARKER)
        }),
        ("settings.clearance", |v| {
            v["settings"]["clearance"] = json!(MARKER)
        }),
    ];
    for (field, set) in fields {
        let mut v = example();
        set(&mut v);
        for token in NON_FINITE {
            let (text, line, column) = with_token(&v, token);
            let name = format!("nonfinite_{}", field.replace(['[', ']', '.'], "_"));
            let e = load_text(&name, &text).expect_err(token);
            assert_eq!(e.kind(), "invalid_json", "{token}: {e}");
            assert_eq!(e.field(), Some(field), "{token}: {e}");
            match &e {
                SceneError::Syntax {
                    file,
                    line: l,
                    column: c,
                    problem: SyntaxProblem::NotFinite { token: t },
                    ..
                } => {
                    assert!(file.ends_with("scene.json"), "{e}");
                    assert_eq!((*l, *c), (line, column), "{token} at {field}: {e}");
                    assert_eq!(t, token, "{e}");
                }
                other => panic!("{token} at {field}: expected a non-finite error, got {other}"),
            }
            let m = e.to_string();
            assert!(m.contains("scene.json"), "{m}");
            assert!(m.contains(&format!("`{field}`")), "{m}");
            assert!(m.contains(&format!("line {line}, column {column}")), "{m}");
            assert!(m.contains(&format!("`{token}` is not finite")), "{m}");
        }
    }
}

#[test]
fn finite_values_and_non_finite_words_in_strings_keep_their_ordinary_outcome() {
    // The words inside strings are names, not numbers: the scene loads.
    let mut v = example();
    v["name"] = json!("NaN \" Infinity -inf 1e999");
    let s = load("strings_finite", &v).unwrap();
    assert_eq!(s.name, "NaN \" Infinity -inf 1e999");
    // A huge finite number is read as the number it is (not as an infinity) and refused by
    // the bound on sizes, by value.
    let mut v = example();
    v["obstacles"][2]["sphere"]["radius"] = json!(1.5e300);
    let e = expect_err(
        "finite_huge",
        &v,
        "invalid_value",
        "obstacles[2].sphere.radius",
    );
    assert!(e.to_string().contains("1.5e300 m is beyond"), "{e}");
    // A finite but wrong value keeps its error.
    let mut v = example();
    v["obstacles"][2]["sphere"]["radius"] = json!(-1e300);
    expect_err(
        "finite_negative",
        &v,
        "invalid_value",
        "obstacles[2].sphere.radius",
    );
    let mut v = example();
    v["obstacles"][2]["sphere"]["radius"] = json!("NaN");
    let e = expect_err(
        "nan_string",
        &v,
        "invalid_field",
        "obstacles[2].sphere.radius",
    );
    assert!(matches!(e, SceneError::Schema { .. }), "{e}");
}

#[test]
fn a_syntax_error_before_a_non_finite_number_is_reported_as_itself() {
    let mut v = example();
    v["obstacles"][2]["sphere"]["radius"] = json!(MARKER);
    let (text, _, _) = with_token(&v, "NaN");
    // A missing comma on the line of `"name"`, long before the NaN.
    let text = text.replacen(
        "\"ur10_table_medium_0007\",",
        "\"ur10_table_medium_0007\"",
        1,
    );
    let e = load_text("syntax_first", &text).unwrap_err();
    match &e {
        SceneError::Syntax {
            line,
            problem: SyntaxProblem::Malformed,
            field: None,
            ..
        } => assert_eq!(*line, 4, "{e}"),
        other => panic!("expected the missing comma, got {other}"),
    }
}

fn trajectory_with(set: impl Fn(&mut Value)) -> Value {
    let q = json!([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]);
    let mut v = json!({
        "format": "prophet.trajectory/1",
        "joint_names": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                        "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"],
        "points": [
            {"positions": q, "velocities": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "time_from_start": 0.0},
            {"positions": q, "velocities": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "time_from_start": 1.0}
        ]
    });
    set(&mut v);
    v
}

#[test]
fn a_non_finite_number_in_a_trajectory_names_the_file_the_field_its_line_and_column() {
    let fields: [Corruption; 3] = [
        ("points[1].positions[0]", |v| {
            v["points"][1]["positions"][0] = json!(MARKER)
        }),
        ("points[0].velocities[5]", |v| {
            v["points"][0]["velocities"][5] = json!(MARKER)
        }),
        ("points[1].time_from_start", |v| {
            v["points"][1]["time_from_start"] = json!(MARKER)
        }),
    ];
    let path = Path::new("dir/run.traj.json");
    let good = serde_json::to_string_pretty(&trajectory_with(|_| {})).unwrap();
    Trajectory::from_str(&good, path).unwrap();
    for (field, set) in fields {
        let v = trajectory_with(set);
        for token in NON_FINITE {
            let (text, line, column) = with_token(&v, token);
            let e = Trajectory::from_str(&text, path).expect_err(token);
            assert_eq!(e.kind(), "invalid_json", "{token}: {e}");
            assert_eq!(e.field(), Some(field), "{token}: {e}");
            assert_eq!(e.file(), path);
            match &e {
                TrajectoryError::Syntax {
                    line: l,
                    column: c,
                    problem: SyntaxProblem::NotFinite { token: t },
                    ..
                } => {
                    assert_eq!((*l, *c), (line, column), "{token} at {field}: {e}");
                    assert_eq!(t, token, "{e}");
                }
                other => panic!("{token} at {field}: expected a non-finite error, got {other}"),
            }
            let m = e.to_string();
            assert!(m.contains("run.traj.json"), "{m}");
            assert!(m.contains(&format!("`{field}`")), "{m}");
            assert!(m.contains(&format!("line {line}, column {column}")), "{m}");
            assert!(m.contains(&format!("`{token}` is not finite")), "{m}");
        }
    }
    // A malformed trajectory is still a plain syntax error without a field.
    let e = Trajectory::from_str("{\"format\": }", path).unwrap_err();
    assert!(
        matches!(
            e,
            TrajectoryError::Syntax {
                problem: SyntaxProblem::Malformed,
                field: None,
                ..
            }
        ),
        "{e}"
    );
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

/// Positions and sizes beyond 1e6 m are refused by field (f64 spacing there would make a
/// certified distance meaningless); 1e6 m itself loads.
#[test]
fn coordinates_and_sizes_beyond_a_million_metres_are_refused_naming_the_field() {
    type Set = fn(&mut Value, f64);
    let cases: [(&str, Set, &str); 6] = [
        (
            "obstacle",
            |v, x| v["obstacles"][0]["pose"]["position"][1] = json!(x),
            "obstacles[0].pose.position[1]",
        ),
        (
            "box",
            |v, x| v["obstacles"][0]["box"]["size"][2] = json!(x),
            "obstacles[0].box.size[2]",
        ),
        (
            "sphere",
            |v, x| v["obstacles"][2]["sphere"]["radius"] = json!(x),
            "obstacles[2].sphere.radius",
        ),
        (
            "goal",
            |v, x| v["goals"][0]["pose"]["position"][0] = json!(-x),
            "goals[0].pose.position[0]",
        ),
        (
            "base",
            |v, x| v["robot"]["base_pose"]["position"][2] = json!(x),
            "robot.base_pose.position[2]",
        ),
        (
            "tcp",
            |v, x| v["robot"]["tcp"]["position"][0] = json!(x),
            "robot.tcp.position[0]",
        ),
    ];
    for (name, set, field) in cases {
        let mut v = example();
        set(&mut v, 1e6);
        load(name, &v).unwrap_or_else(|e| panic!("{name} at 1e6 m: {e}"));
        for x in [1.0000001e6, 1e300] {
            let mut v = example();
            set(&mut v, x);
            let e = expect_err(name, &v, "invalid_value", field);
            assert!(
                e.to_string().contains("beyond the largest coordinate"),
                "{e}"
            );
            // Written short: 1e300, not three hundred digits.
            assert!(e.to_string().len() < 400, "{e}");
        }
    }
}

/// A mesh whose scaled vertices reach beyond 1e6 m is refused on its scale, though the scale
/// itself is within the bound.
#[test]
fn a_mesh_scaled_beyond_a_million_metres_is_refused() {
    let dir = tmp_dir("big_mesh");
    let small = dir.join("meshes/bin.stl");
    write_tetra_stl(&small);
    // The tetrahedron's vertices at up to 20 m instead of 0.2 m.
    let big = dir.join("big.stl");
    std::fs::write(
        &big,
        std::fs::read_to_string(&small)
            .unwrap()
            .replace("0.2", "20"),
    )
    .unwrap();
    let with_scale = |scale: f64| {
        let mut v = example();
        v["obstacles"][4]["mesh"] = json!({"path": big.to_str().unwrap(), "scale": [1, scale, 1]});
        v
    };
    load("big_mesh_ok", &with_scale(5e4)).unwrap();
    let e = expect_err(
        "big_mesh",
        &with_scale(2e5),
        "invalid_value",
        "obstacles[4].mesh.scale",
    );
    assert!(e.to_string().contains("4000000 m is beyond"), "{e}");
}

#[test]
fn an_unknown_base_link_is_a_robot_error_on_the_base_field() {
    let mut v = example();
    v["robot"]["base"] = json!("nowhere");
    expect_err("base", &v, "robot_model", "robot.base");
}
