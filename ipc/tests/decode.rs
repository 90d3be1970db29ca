//! Request validation: every malformed field gets its own status, valid requests decode to the
//! values that were sent.

use prophet_ipc::decode::{check_joint_counts, decode};
use prophet_ipc::messages::*;
use prophet_safety::scene::GoalTarget;

fn valid() -> Request {
    let mut r = Request::plan(7, "scene_a");
    assert!(r.set_start(&[0.0, -1.0, 1.0, -1.0, -1.5, 0.0]));
    assert!(r.push_goal(Goal::pose([0.5, 0.1, 0.3, 1.0, 0.0, 0.0, 0.0])));
    assert!(r.push_goal(Goal::joints(&[0.1, -1.2, 1.4, -1.7, -1.57, 0.0]).unwrap()));
    r
}

fn status_of(r: &Request) -> Status {
    decode(r).expect_err("malformed").status()
}

#[test]
fn a_valid_request_decodes_to_what_was_sent() {
    let d = decode(&valid()).unwrap();
    assert_eq!(d.id, 7);
    assert_eq!(d.scene, "scene_a");
    assert_eq!(
        d.start.as_deref(),
        Some(&[0.0, -1.0, 1.0, -1.0, -1.5, 0.0][..])
    );
    assert_eq!(d.goals.len(), 2);
    match &d.goals[0].target {
        GoalTarget::Pose(p) => {
            assert_eq!(p.translation.vector.as_slice(), &[0.5, 0.1, 0.3]);
            assert!((p.rotation.i - 1.0).abs() < 1e-15);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(d.goals[0].position_tolerance, 1e-3);
    assert_eq!(d.goals[0].orientation_tolerance, 1e-2);
    assert_eq!(
        d.goals[1].target,
        GoalTarget::Joints(vec![0.1, -1.2, 1.4, -1.7, -1.57, 0.0])
    );
    assert_eq!(d.time_limit, None);
    assert_eq!(d.clearance, None);
    assert!(check_joint_counts(&d, 6).is_ok());
    assert_eq!(
        check_joint_counts(&d, 7).unwrap_err().status(),
        Status::WrongJointCount
    );
}

#[test]
fn each_malformed_field_gets_its_own_status() {
    type Edit = Box<dyn Fn(&mut Request)>;
    let cases: Vec<(&str, Status, Edit)> = vec![
        ("version", Status::BadVersion, Box::new(|r| r.version = 99)),
        ("kind", Status::UnknownKind, Box::new(|r| r.kind = 9)),
        (
            "goal kind",
            Status::UnknownKind,
            Box::new(|r| r.goals[1].kind = 5),
        ),
        ("flags", Status::UnknownKind, Box::new(|r| r.flags = 4)),
        (
            "goal count",
            Status::CountOutOfRange,
            Box::new(|r| r.goal_count = 17),
        ),
        (
            "update count",
            Status::CountOutOfRange,
            Box::new(|r| r.update_count = 65),
        ),
        (
            "start count",
            Status::CountOutOfRange,
            Box::new(|r| r.start_count = 9),
        ),
        (
            "joint count",
            Status::CountOutOfRange,
            Box::new(|r| r.goals[1].count = 9),
        ),
        (
            "NaN start",
            Status::NotFinite,
            Box::new(|r| r.start[2] = f64::NAN),
        ),
        (
            "inf goal",
            Status::NotFinite,
            Box::new(|r| r.goals[0].values[1] = f64::INFINITY),
        ),
        (
            "NaN joint goal",
            Status::NotFinite,
            Box::new(|r| r.goals[1].values[0] = f64::NAN),
        ),
        (
            "NaN time",
            Status::NotFinite,
            Box::new(|r| r.time_limit = f64::NAN),
        ),
        (
            "quaternion",
            Status::NonUnitQuaternion,
            Box::new(|r| r.goals[0].values[6] = 0.5),
        ),
        (
            "empty scene",
            Status::BadName,
            Box::new(|r| r.scene = [0; NAME_LEN]),
        ),
        (
            "non-utf8 scene",
            Status::BadName,
            Box::new(|r| r.scene[0] = 0xff),
        ),
        (
            "time limit",
            Status::BadValue,
            Box::new(|r| r.time_limit = -1.0),
        ),
        (
            "sub-nanosecond time limit (a zero budget)",
            Status::BadValue,
            Box::new(|r| r.time_limit = 5e-324),
        ),
        (
            "long time limit",
            Status::BadValue,
            Box::new(|r| r.time_limit = 1e6),
        ),
        (
            "clearance",
            Status::BadValue,
            Box::new(|r| {
                r.flags = FLAG_CLEARANCE;
                r.clearance = -0.01;
            }),
        ),
        (
            "tolerance",
            Status::BadValue,
            Box::new(|r| r.goals[0].position_tolerance = -1.0),
        ),
        (
            "pose count",
            Status::BadValue,
            Box::new(|r| r.goals[0].count = 6),
        ),
        ("no goals", Status::NoGoals, Box::new(|r| r.goal_count = 0)),
    ];
    for (name, status, edit) in cases {
        let mut r = valid();
        edit(&mut r);
        assert_eq!(status_of(&r), status, "{name}");
    }
}

#[test]
fn malformed_updates_are_rejected_by_field() {
    let base = |op: u32, shape: u32| {
        let mut r = valid();
        r.push_update(ObstacleUpdate {
            op,
            shape,
            name: fixed_str("crate"),
            pose: [0.5, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0],
            dims: [0.1, 0.2, 0.3],
        });
        r
    };
    let d = decode(&base(OP_ADD, SHAPE_BOX)).unwrap();
    assert_eq!(d.updates.len(), 1);
    assert!(decode(&base(OP_REMOVE, 0)).is_ok());
    assert_eq!(status_of(&base(7, SHAPE_BOX)), Status::UnknownKind);
    assert_eq!(status_of(&base(OP_ADD, 9)), Status::UnknownKind);
    let mut r = base(OP_ADD, SHAPE_SPHERE);
    r.updates[0].dims[0] = 0.0;
    assert_eq!(status_of(&r), Status::BadValue);
    let mut r = base(OP_MOVE, 0);
    r.updates[0].pose[3] = 1.0; // x and w both 1: norm sqrt(2)
    assert_eq!(status_of(&r), Status::NonUnitQuaternion);
    let mut r = base(OP_ADD, SHAPE_BOX);
    r.updates[0].dims[2] = f64::NAN;
    assert_eq!(status_of(&r), Status::NotFinite);
    let mut r = base(OP_REMOVE, 0);
    r.updates[0].name = [0; NAME_LEN];
    assert_eq!(status_of(&r), Status::BadName);
    // Positions and sizes as in a scene file: at most 1e6 m.
    for (set, field) in [
        (
            (|r: &mut Request| r.updates[0].pose[1] = -2e6) as fn(&mut Request),
            "updates[0].pose[1]",
        ),
        (
            |r: &mut Request| r.updates[0].dims[0] = 1e300,
            "updates[0].dims[0]",
        ),
    ] {
        let mut r = base(OP_ADD, SHAPE_BOX);
        set(&mut r);
        let e = decode(&r).unwrap_err();
        assert_eq!(e.status(), Status::BadValue, "{e}");
        assert!(e.to_string().starts_with(field), "{e}");
        assert!(
            e.to_string().contains("beyond the largest coordinate"),
            "{e}"
        );
    }
    let mut r = base(OP_ADD, SHAPE_BOX);
    r.updates[0].dims[0] = 1e6;
    assert!(decode(&r).is_ok());
}

#[test]
fn status_codes_round_trip_and_map_to_the_plan_exit_codes() {
    for s in Status::ALL {
        assert_eq!(Status::from_u32(s as u32), Some(s));
    }
    assert_eq!(Status::Ok.exit_code(), 0);
    assert_eq!(Status::NoPath.exit_code(), 1);
    assert_eq!(Status::InvalidGoal.exit_code(), 1);
    assert_eq!(Status::NotFinite.exit_code(), 2);
    assert_eq!(Status::UnknownScene.exit_code(), 2);
}

#[test]
fn names_are_cut_on_character_boundaries_and_read_back() {
    let a: [u8; 4] = fixed_str("abcdef");
    assert_eq!(read_str(&a), Some("abcd"));
    let b: [u8; 4] = fixed_str("aé€"); // 1 + 2 + 3 bytes: the euro sign does not fit
    assert_eq!(read_str(&b), Some("aé"));
}
