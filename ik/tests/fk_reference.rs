//! Forward kinematics against Pinocchio 4.1 (test vectors made by tools/reference/fk_reference.py).

mod common;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde_json::Value;

fn check_robot(name: &str) {
    let path = common::repo_path(&format!("ik/tests/data/fk_reference_{name}.json"));
    let data: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let chain = common::chain(name);
    let names: Vec<String> = data["joint_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().into())
        .collect();
    assert_eq!(chain.joint_names(), names);
    let cases = data["cases"].as_array().unwrap();
    assert!(cases.len() >= 101);
    let (mut worst_p, mut worst_r, mut compared) = (0.0f64, 0.0f64, 0usize);
    for case in cases {
        let q: Vec<f64> = case["q"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let frames = chain.frames(&q);
        let reference = case["links"].as_object().unwrap();
        for (link, pose) in chain.links().iter().zip(&frames.links) {
            let r = &reference[&link.name];
            let p: Vec<f64> = r["position"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let o: Vec<f64> = r["orientation"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let rot = UnitQuaternion::from_quaternion(Quaternion::new(o[3], o[0], o[1], o[2]));
            worst_p =
                worst_p.max((pose.translation.vector - Vector3::new(p[0], p[1], p[2])).norm());
            worst_r = worst_r.max(pose.rotation.angle_to(&rot));
            compared += 1;
        }
    }
    assert!(
        worst_p < 1e-9 && worst_r < 1e-9,
        "{name}: worst position {worst_p:e} m, rotation {worst_r:e} rad"
    );
    assert!(compared >= 101 * chain.links().len());
}

#[test]
fn ur10_link_frames_match_pinocchio() {
    check_robot("ur10");
}

#[test]
fn ur5_link_frames_match_pinocchio() {
    check_robot("ur5");
}

#[test]
fn panda_link_frames_match_pinocchio() {
    check_robot("panda");
}

#[test]
fn the_chain_model_holds_the_links_attached_to_the_path_and_the_fingers_with_their_ranges() {
    let names =
        |c: &prophet_ik::Chain| c.links().iter().map(|l| l.name.clone()).collect::<Vec<_>>();
    let ur = names(&common::chain("ur10"));
    for l in [
        "base_link",
        "base_link_inertia",
        "base",
        "shoulder_link",
        "wrist_3_link",
        "flange",
        "tool0",
    ] {
        assert!(ur.contains(&l.to_string()), "{l} missing from {ur:?}");
    }
    assert_eq!(ur.len(), 11);
    let panda = names(&common::chain("panda"));
    for l in [
        "panda_link0_sc",
        "panda_link7",
        "panda_link8",
        "panda_hand",
        "panda_hand_sc",
        "panda_hand_tcp",
    ] {
        assert!(panda.contains(&l.to_string()), "{l} missing from {panda:?}");
    }
    // The fingers hang from the hand on prismatic joints off the base-to-tip path (the second a
    // mimic joint): in the model at zero (their poses are checked against Pinocchio's above),
    // with their joints' ranges; every other link is rigid in its frame.
    let chain = common::chain("panda");
    let hand = &chain.links()[chain.link_index("panda_hand").unwrap()];
    for (finger, joint, axis) in [
        ("panda_leftfinger", "panda_finger_joint1", 1.0),
        ("panda_rightfinger", "panda_finger_joint2", -1.0),
    ] {
        let l = &chain.links()[chain.link_index(finger).expect(finger)];
        assert_eq!(l.frame, chain.dof());
        assert_eq!(l.sweeps.len(), 1, "{finger}");
        let s = &l.sweeps[0];
        assert_eq!(
            (s.name.as_str(), s.motion, s.lower, s.upper),
            (joint, prophet_ik::Motion::Translation, 0.0, 0.04)
        );
        assert_eq!(s.axis.into_inner(), Vector3::new(0.0, axis, 0.0));
        // The joint's frame is the finger's frame at zero, 0.0584 m along the hand's z.
        assert_eq!(s.origin, l.offset);
        let in_hand = hand.offset.inverse() * l.offset;
        assert!((in_hand.translation.vector - Vector3::new(0.0, 0.0, 0.0584)).norm() < 1e-12);
    }
    let rigid = |c: &prophet_ik::Chain| c.links().iter().filter(|l| l.sweeps.is_empty()).count();
    assert_eq!(rigid(&chain), chain.links().len() - 2);
    assert_eq!(rigid(&common::chain("ur10")), 11);
}

#[test]
fn a_base_pose_and_a_tcp_offset_move_the_frames_rigidly() {
    use nalgebra::{Isometry3, Translation3};
    let base = Isometry3::from_parts(
        Translation3::new(0.3, -0.2, 0.7),
        UnitQuaternion::from_euler_angles(0.1, -0.4, 2.0),
    );
    let tcp = Isometry3::from_parts(
        Translation3::new(0.0, 0.01, 0.15),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5),
    );
    for name in ["ur10", "panda"] {
        let plain = common::chain(name);
        let moved = common::chain(name).with_base_pose(base).with_tcp(tcp);
        let mut rng = common::rng(21);
        for _ in 0..200 {
            let q = common::random_q(&plain, &mut rng);
            let (a, b) = (plain.frames(&q), moved.frames(&q));
            for (pa, pb) in a.links.iter().zip(&b.links) {
                let expected = base * pa;
                assert!((expected.translation.vector - pb.translation.vector).norm() < 1e-12);
                assert!(expected.rotation.angle_to(&pb.rotation) < 1e-12);
            }
            let expected_tcp = base * a.tcp * tcp;
            assert!((expected_tcp.translation.vector - b.tcp.translation.vector).norm() < 1e-12);
            assert!(
                (moved.tcp_pose(&q).translation.vector - b.tcp.translation.vector).norm() < 1e-12
            );
        }
    }
}
