//! Every way a URDF or a chain request can be wrong gets its own typed error.

mod common;

use prophet_ik::{ModelError, RobotModel};

/// A two-link robot whose one joint is described by `joint` (type attribute and body).
fn urdf(joint: &str) -> String {
    format!(
        r#"<robot name="r">
             <link name="a"/><link name="b"/><link name="c"/>
             <joint name="j1" {joint}<parent link="a"/><child link="b"/></joint>
             <joint name="j2" type="revolute"><parent link="b"/><child link="c"/>
               <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
           </robot>"#
    )
}

fn chain_err(text: &str) -> ModelError {
    match RobotModel::from_urdf_str(text, None) {
        Err(e) => e,
        Ok(m) => m.chain("a", "c").expect_err("the chain should be rejected"),
    }
}

#[test]
fn a_missing_file_is_file_missing() {
    let e = RobotModel::from_urdf_file("/nonexistent/robot.urdf").unwrap_err();
    assert_eq!(e.kind(), "file_missing");
    assert!(e.to_string().contains("/nonexistent/robot.urdf"));
}

#[test]
fn broken_xml_is_invalid_xml() {
    assert_eq!(
        RobotModel::from_urdf_str("<robot name='r'><link name='a'>", None)
            .unwrap_err()
            .kind(),
        "invalid_xml"
    );
    assert_eq!(
        RobotModel::from_urdf_str("not xml at all", None)
            .unwrap_err()
            .kind(),
        "invalid_xml"
    );
}

#[test]
fn unknown_base_and_tip_are_named() {
    let m = RobotModel::from_urdf_file(common::repo_path("scenes/robots/ur10/ur10.urdf")).unwrap();
    let e = m.chain("nope", "tool0").unwrap_err();
    assert_eq!(e.kind(), "unknown_base");
    assert!(e.to_string().contains("nope"));
    assert_eq!(
        m.chain("base_link", "nope").unwrap_err().kind(),
        "unknown_tip"
    );
}

#[test]
fn a_tip_above_the_base_has_no_chain() {
    let m = RobotModel::from_urdf_file(common::repo_path("scenes/robots/ur10/ur10.urdf")).unwrap();
    assert_eq!(
        m.chain("tool0", "base_link").unwrap_err().kind(),
        "no_chain"
    );
    assert_eq!(m.chain("base", "tool0").unwrap_err().kind(), "no_chain"); // a sibling branch
}

#[test]
fn floating_and_planar_joints_in_the_chain_are_unsupported() {
    for kind in ["floating", "planar"] {
        let e = chain_err(&urdf(&format!(r#"type="{kind}">"#)));
        assert_eq!(e.kind(), "unsupported_joint", "{kind}");
        assert!(e.to_string().contains(kind));
    }
}

#[test]
fn a_mimic_joint_in_the_chain_is_rejected() {
    let e = chain_err(&urdf(
        r#"type="revolute"><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="j2"/>"#,
    ));
    assert_eq!(e.kind(), "mimic_joint");
}

#[test]
fn a_revolute_joint_without_limits_is_rejected() {
    let e = chain_err(&urdf(r#"type="revolute"><axis xyz="0 0 1"/>"#));
    assert_eq!(e.kind(), "missing_limits");
    // A continuous joint needs none.
    let text = urdf(r#"type="continuous"><axis xyz="0 0 1"/>"#);
    let chain = RobotModel::from_urdf_str(&text, None)
        .unwrap()
        .chain("a", "c")
        .unwrap();
    assert_eq!(chain.dof(), 2);
    assert!(chain.joints()[0].limits.upper.is_infinite());
}

#[test]
fn inverted_limits_and_zero_axes_are_rejected() {
    let e = chain_err(&urdf(
        r#"type="revolute"><axis xyz="0 0 1"/><limit lower="1" upper="-1" effort="1" velocity="1"/>"#,
    ));
    assert_eq!(e.kind(), "invalid_limits");
    let e = chain_err(&urdf(
        r#"type="revolute"><axis xyz="0 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/>"#,
    ));
    assert_eq!(e.kind(), "invalid_axis");
}

#[test]
fn a_link_with_two_parents_is_not_a_tree() {
    let text = r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
        <joint name="j1" type="fixed"><parent link="a"/><child link="c"/></joint>
        <joint name="j2" type="fixed"><parent link="b"/><child link="c"/></joint></robot>"#;
    assert_eq!(
        RobotModel::from_urdf_str(text, None).unwrap_err().kind(),
        "not_a_tree"
    );
    let text = r#"<robot name="r"><link name="a"/>
        <joint name="j1" type="fixed"><parent link="a"/><child link="zz"/></joint></robot>"#;
    assert_eq!(
        RobotModel::from_urdf_str(text, None).unwrap_err().kind(),
        "not_a_tree"
    );
}

#[test]
fn joint_configurations_are_validated() {
    let chain = common::chain("ur10");
    assert_eq!(
        chain.validate_joints(&[0.0; 5]).unwrap_err().kind(),
        "wrong_joint_count"
    );
    assert_eq!(
        chain
            .validate_joints(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0])
            .unwrap_err()
            .kind(),
        "not_finite"
    );
    let e = chain
        .validate_joints(&[0.0, 0.0, 4.0, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert_eq!(e.kind(), "out_of_limits");
    assert!(e.to_string().contains("elbow_joint"));
    chain.validate_joints(&[0.0; 6]).unwrap();
}

#[test]
fn package_uris_resolve_by_the_documented_rule() {
    use prophet_ik::robot::resolve_mesh_path;
    let dir = common::repo_path("scenes/robots/ur10");
    // No ancestor folder named after the package and no ROS_PACKAGE_PATH hit: relative to the URDF.
    let p = resolve_mesh_path("package://ur_description/meshes/collision/base.stl", &dir);
    assert_eq!(p, dir.join("meshes/collision/base.stl"));
    // An ancestor folder named after the package wins.
    let p = resolve_mesh_path("package://robots/ur5/ur5.urdf", &dir);
    assert!(
        p.ends_with("scenes/robots/ur5/ur5.urdf") && p.exists(),
        "{p:?}"
    );
    // A folder named after the package beside the URDF (or beside one of its ancestors), as
    // pybullet's robots lay themselves out; and the same through a symbolic link to the
    // URDF's folder, whose ancestors are not the real ones.
    let tmp = std::env::temp_dir().join(format!("prophet-package-{}", std::process::id()));
    let real = tmp.join("real/robot");
    std::fs::create_dir_all(real.join("meshes/collision")).unwrap();
    std::fs::write(real.join("meshes/collision/a.stl"), b"").unwrap();
    let p = resolve_mesh_path("package://meshes/collision/a.stl", &real.join("urdf"));
    assert_eq!(p, real.join("meshes/collision/a.stl"));
    std::fs::create_dir_all(tmp.join("elsewhere")).unwrap();
    let link = tmp.join("elsewhere/urdf");
    std::os::unix::fs::symlink(real.join("urdf_dir"), &link).unwrap();
    std::fs::create_dir_all(real.join("urdf_dir")).unwrap();
    let p = resolve_mesh_path("package://robot/meshes/collision/a.stl", &link);
    assert!(p.exists(), "{p:?}");
    std::fs::remove_dir_all(&tmp).unwrap();
    assert_eq!(
        resolve_mesh_path("file:///tmp/x.stl", &dir),
        std::path::PathBuf::from("/tmp/x.stl")
    );
    assert_eq!(
        resolve_mesh_path("meshes/a.stl", &dir),
        dir.join("meshes/a.stl")
    );
}

#[test]
fn ik_settings_and_seeds_are_validated() {
    use prophet_ik::{IkSolver, IkTolerances, NumericIk, NumericIkSettings, UrIk};
    let chain = common::chain("ur10");
    let bad = IkTolerances {
        position: 0.0,
        rotation: 1e-6,
    };
    assert_eq!(
        UrIk::new(chain.clone(), bad).unwrap_err().kind(),
        "invalid_settings"
    );
    let s = NumericIkSettings {
        max_attempts: 0,
        ..Default::default()
    };
    assert_eq!(
        NumericIk::new(chain.clone(), s).unwrap_err().kind(),
        "invalid_settings"
    );
    let ik = UrIk::new(chain.clone(), IkTolerances::default()).unwrap();
    let target = chain.tcp_pose(&[0.0; 6]);
    assert_eq!(
        ik.solve(&target, Some(&[0.0; 3])).unwrap_err().kind(),
        "invalid_seed"
    );
    let mut nan = target;
    nan.translation.vector.x = f64::NAN;
    assert_eq!(ik.solve(&nan, None).unwrap_err().kind(), "invalid_target");
}

/// A two-link robot whose link `b` has the collision geometry `collision` and the visual
/// geometry `visual`.
fn urdf_with_geometry(collision: &str, visual: &str) -> String {
    format!(
        r#"<robot name="r">
             <link name="a"/>
             <link name="b">
               <visual><geometry>{visual}</geometry></visual>
               <collision><origin xyz="0 0 0.1"/><geometry>{collision}</geometry></collision>
             </link>
             <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
               <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
           </robot>"#
    )
}

#[test]
fn negative_collision_dimensions_and_flattening_mesh_scales_are_rejected_naming_the_link() {
    let ok = r#"<box size="0.1 0.1 0.1"/>"#;
    for (geometry, dimension) in [
        (r#"<box size="0.1 -0.2 0.3"/>"#, "box size y -0.2"),
        (r#"<cylinder radius="-0.05" length="0.2"/>"#, "radius -0.05"),
        (r#"<cylinder radius="0.05" length="-0.2"/>"#, "length -0.2"),
        (r#"<sphere radius="-1e-9"/>"#, "radius -1e-9"),
        (
            r#"<mesh filename="m.stl" scale="1 0 1"/>"#,
            "mesh scale y 0",
        ),
    ] {
        let e = RobotModel::from_urdf_str(&urdf_with_geometry(geometry, ok), None).unwrap_err();
        assert_eq!(e.kind(), "invalid_dimension", "{geometry}: {e}");
        let msg = e.to_string();
        assert!(
            msg.contains("collision geometry of link \"b\"") && msg.contains(dimension),
            "{geometry}: {msg}"
        );
    }
    // Degenerate but exact (a point, a disc, a segment), a mirrored mesh, and a visual that
    // is never checked.
    for geometry in [
        r#"<mesh filename="m.stl" scale="-1 1 1"/>"#,
        r#"<box size="0 0 0"/>"#,
        r#"<sphere radius="0"/>"#,
        r#"<cylinder radius="0.05" length="0"/>"#,
        r#"<cylinder radius="0" length="0.2"/>"#,
    ] {
        assert!(RobotModel::from_urdf_str(&urdf_with_geometry(geometry, ok), None).is_ok());
    }
    let negative_visual = r#"<box size="-0.1 0.1 0.1"/>"#;
    assert!(RobotModel::from_urdf_str(&urdf_with_geometry(ok, negative_visual), None).is_ok());
}
