//! `prophet fk` and `prophet ik` as a user runs them: JSON on stdout and the documented exit codes.

use std::process::Command;

use serde_json::Value;

fn repo(rel: &str) -> String {
    format!("{}/../../{rel}", env!("CARGO_MANIFEST_DIR"))
}

fn prophet(args: &[&str]) -> (i32, Value) {
    let out = Command::new(env!("CARGO_BIN_EXE_prophet"))
        .args(args)
        .output()
        .expect("run prophet");
    let stdout = String::from_utf8(out.stdout).unwrap();
    let json = serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("stdout is not JSON ({e}): {stdout}"));
    (out.status.code().unwrap(), json)
}

/// A pose printed by `prophet fk` as the `x,y,z,qx,qy,qz,qw` argument of `prophet ik`.
fn pose_arg(p: &Value) -> String {
    let num = |v: &Value| {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap().to_string())
            .collect::<Vec<_>>()
    };
    [num(&p["position"]), num(&p["orientation"])]
        .concat()
        .join(",")
}

fn ur10<'a>(rest: &[&'a str]) -> Vec<&'a str> {
    let urdf: &'static str = Box::leak(repo("scenes/robots/ur10/ur10.urdf").into_boxed_str());
    let mut v = vec![urdf];
    v.splice(0..0, ["--robot"]);
    v.extend(["--base", "base_link", "--tip", "tool0"]);
    v.extend_from_slice(rest);
    v
}

#[test]
fn fk_prints_the_tcp_and_every_link_at_the_zero_configuration() {
    let mut args = vec!["fk"];
    args.extend(ur10(&["--joints", "0,0,0,0,0,0"]));
    let (code, v) = prophet(&args);
    assert_eq!(code, 0);
    let p: Vec<f64> = v["tcp"]["position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    // The UR10 DH table: (-(a2 + a3), d4 + d6, d1 - d5) turned by pi about z, as pybullet and
    // yourdfpy give for this URDF.
    let expected = [1.1843, 0.256141, 0.0116];
    for (a, b) in p.iter().zip(expected) {
        assert!((a - b).abs() < 1e-5, "{p:?}");
    }
    assert_eq!(v["links"].as_object().unwrap().len(), 11);
    assert!(
        v["links"]["wrist_3_link"]["orientation"]
            .as_array()
            .unwrap()
            .len()
            == 4
    );
}

#[test]
fn fk_with_a_tcp_offset_moves_the_tcp_along_the_tool_axis() {
    let mut args = vec!["fk"];
    args.extend(ur10(&[
        "--joints",
        "0,-1.57,1.57,-1.57,-1.57,0",
        "--tcp",
        "0,0,0.15,0,0,0,1",
    ]));
    let (_, with) = prophet(&args);
    let mut args = vec!["fk"];
    args.extend(ur10(&["--joints", "0,-1.57,1.57,-1.57,-1.57,0"]));
    let (_, without) = prophet(&args);
    let pos = |v: &Value| -> Vec<f64> {
        v["tcp"]["position"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let d: f64 = pos(&with)
        .iter()
        .zip(pos(&without))
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    assert!((d - 0.15).abs() < 1e-12, "{d}");
}

#[test]
fn ik_solutions_reproduce_the_pose_and_the_seed_comes_first() {
    let q = "0.3,-1.2,1.4,-1.7,-1.57,0.2";
    let mut args = vec!["fk"];
    args.extend(ur10(&["--joints", q]));
    let (_, fk) = prophet(&args);
    let pose = pose_arg(&fk["tcp"]);
    let mut args = vec!["ik"];
    args.extend(ur10(&["--pose", &pose, "--seed", q]));
    let (code, v) = prophet(&args);
    assert_eq!(code, 0);
    let sols = v["solutions"].as_array().unwrap();
    assert!((1..=8).contains(&sols.len()), "{}", sols.len());
    let first: Vec<f64> = sols[0]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let seed: Vec<f64> = q.split(',').map(|s| s.parse().unwrap()).collect();
    assert!(
        first.iter().zip(&seed).all(|(a, b)| (a - b).abs() < 1e-6),
        "{first:?}"
    );
}

#[test]
fn ik_of_an_unreachable_pose_exits_1_with_a_typed_error() {
    let mut args = vec!["ik"];
    args.extend(ur10(&["--pose", "3,0,0.4,0,0,0,1"]));
    let (code, v) = prophet(&args);
    assert_eq!(code, 1);
    assert_eq!(v["error"]["kind"], "unreachable");
    assert!(v["error"]["position_error"].as_f64().unwrap() > 1.0);
}

#[test]
fn bad_input_exits_2_with_a_typed_error() {
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            ur10(&["--pose", "0.5,0,0.4,0,0,0,2"]),
            "not_unit_quaternion",
        ),
        (ur10(&["--pose", "0.5,0,0.4"]), "wrong_length"),
        (ur10(&["--pose", "0.5,zero,0.4,0,0,0,1"]), "bad_number"),
        (ur10(&["--pose", "0.5,nan,0.4,0,0,0,1"]), "not_finite"),
        (
            ur10(&["--pose", "0.5,0,0.4,0,0,0,1", "--seed", "0,0"]),
            "wrong_joint_count",
        ),
        (
            vec![
                "--robot",
                "/no/such.urdf",
                "--base",
                "a",
                "--tip",
                "b",
                "--pose",
                "0,0,0,0,0,0,1",
            ],
            "file_missing",
        ),
    ];
    for (args, kind) in cases {
        let mut full = vec!["ik"];
        full.extend(args);
        let (code, v) = prophet(&full);
        assert_eq!(code, 2, "{full:?}");
        assert_eq!(v["error"]["kind"], kind, "{full:?}");
    }
    let mut fk = vec!["fk"];
    fk.extend(ur10(&["--joints", "0,0,0"]));
    let (code, v) = prophet(&fk);
    assert_eq!(
        (code, v["error"]["kind"].as_str().unwrap()),
        (2, "wrong_joint_count")
    );
    let (code, v) = prophet(&["fk", "--robot"]);
    assert_eq!(
        (code, v["error"]["kind"].as_str().unwrap()),
        (2, "bad_arguments")
    );
}

#[test]
fn ik_falls_back_to_the_numerical_solver_for_the_panda() {
    let urdf = repo("scenes/robots/panda/panda.urdf");
    let q = "0.3,0.2,-0.4,-2.0,0.3,1.9,0.5";
    let (_, fk) = prophet(&[
        "fk",
        "--robot",
        &urdf,
        "--base",
        "panda_link0",
        "--tip",
        "panda_hand_tcp",
        "--joints",
        q,
    ]);
    let pose = pose_arg(&fk["tcp"]);
    let (code, v) = prophet(&[
        "ik",
        "--robot",
        &urdf,
        "--base",
        "panda_link0",
        "--tip",
        "panda_hand_tcp",
        "--pose",
        &pose,
    ]);
    assert_eq!(code, 0, "{v}");
    assert!(!v["solutions"].as_array().unwrap().is_empty());
}
