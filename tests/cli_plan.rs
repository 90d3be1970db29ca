//! `prophet plan`, `prophet check`, `prophet bench` and `prophet scenes generate` as a user runs
//! them: files in the pinned formats, the documented exit codes, typed errors.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

fn prophet(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_prophet"))
        .args(args)
        .output()
        .expect("run prophet");
    (
        out.status.code().unwrap(),
        String::from_utf8(out.stdout).unwrap(),
    )
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("prophet-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `prophet scenes generate --family F --count N --seed S -o DIR`.
fn generate(dir: &Path, family: &str, count: usize, seed: u64) -> (i32, String) {
    prophet(&[
        "scenes",
        "generate",
        "--family",
        family,
        "--count",
        &count.to_string(),
        "--seed",
        &seed.to_string(),
        "-o",
        dir.to_str().unwrap(),
    ])
}

/// `prophet plan SCENE -o TRAJ EXTRA...` run from `cwd` (the test's own directory when `None`),
/// which must succeed: the written trajectory's report and the summary line (stderr).
fn plan_report(scene: &Path, traj: &Path, extra: &[&str], cwd: Option<&Path>) -> (Value, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_prophet"));
    if let Some(dir) = cwd {
        cmd.current_dir(dir);
    }
    let out = cmd
        .args([
            "plan",
            scene.to_str().unwrap(),
            "-o",
            traj.to_str().unwrap(),
        ])
        .args(extra)
        .output()
        .unwrap();
    let summary = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{}: {summary}", scene.display());
    let t: Value = serde_json::from_str(&std::fs::read_to_string(traj).unwrap()).unwrap();
    (t["report"].clone(), summary)
}

/// `prophet check SCENE TRAJ` certifies the trajectory: exit 0, status "safe".
fn assert_certified(scene: &Path, traj: &Path) {
    let (code, out) = prophet(&["check", scene.to_str().unwrap(), traj.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["status"], "safe", "{v}");
}

/// A scene like the shipped demo with `goals` replaced, written next to the shipped scenes'
/// robot (the URDF path is relative to the scene file).
fn scene_with_goals(dir: &Path, goals: &str) -> PathBuf {
    let demo: Value = serde_json::from_str(
        &std::fs::read_to_string(repo("scenes/ur10/ur10_table_medium_demo.json")).unwrap(),
    )
    .unwrap();
    let mut s = demo.clone();
    s["goals"] = serde_json::from_str(goals).unwrap();
    s["robot"]["urdf"] = Value::String(repo("scenes/robots/ur10/ur10.urdf").display().to_string());
    let p = dir.join("scene.json");
    std::fs::write(&p, serde_json::to_string(&s).unwrap()).unwrap();
    p
}

#[test]
fn plan_writes_a_trajectory_that_check_certifies() {
    let dir = temp_dir("plan");
    let traj = dir.join("demo.traj.json");
    let scene = repo("scenes/ur10/ur10_table_medium_demo.json");
    let (code, _) = prophet(&[
        "plan",
        scene.to_str().unwrap(),
        "-o",
        traj.to_str().unwrap(),
    ]);
    assert_eq!(code, 0);
    let t: Value = serde_json::from_str(&std::fs::read_to_string(&traj).unwrap()).unwrap();
    assert_eq!(t["format"], "prophet.trajectory/1");
    assert_eq!(t["joint_names"].as_array().unwrap().len(), 6);
    let report = &t["report"];
    assert!(
        report["source"].as_str().unwrap().starts_with("optimizer")
            || report["source"].as_str().unwrap().starts_with("sampler")
    );
    assert!(report["min_clearance"].as_f64().unwrap() >= 0.01);
    assert!(report["planning_time_us"].as_f64().unwrap() > 0.0);
    let points = t["points"].as_array().unwrap();
    let times: Vec<f64> = points
        .iter()
        .map(|p| p["time_from_start"].as_f64().unwrap())
        .collect();
    assert!(
        times
            .windows(2)
            .all(|w| w[1] > w[0] && w[1] - w[0] <= 0.01 + 1e-12),
        "100 Hz samples"
    );
    assert_certified(&scene, &traj);
}

#[test]
fn check_rejects_a_trajectory_through_an_obstacle() {
    let dir = temp_dir("check");
    let scene = scene_with_goals(
        &dir,
        r#"[{"joints": [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]}]"#,
    );
    let s: Value = serde_json::from_str(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    // Straight down through the table: the elbow and wrist end below the table top.
    let start = s["start"].clone();
    let traj = serde_json::json!({
        "format": "prophet.trajectory/1",
        "joint_names": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"],
        "points": [{"positions": start}, {"positions": [0.0, 0.6, 0.0, -1.5708, -1.5708, 0.0]}],
        "goal_index": 0, "report": {}
    });
    let tp = dir.join("bad.traj.json");
    std::fs::write(&tp, traj.to_string()).unwrap();
    let (code, out) = prophet(&["check", scene.to_str().unwrap(), tp.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["error"]["kind"], "collision", "{v}");
    assert_eq!(v["error"]["segment"], 0);
}

#[test]
fn plan_reports_unreachable_and_colliding_goals_with_exit_1() {
    let dir = temp_dir("goals");
    let scene = scene_with_goals(
        &dir,
        r#"[{"pose": {"position": [3.0, 0.0, 0.3], "orientation": [1, 0, 0, 0]}},
            {"joints": [0.0, 0.6, 0.0, -1.5708, -1.5708, 0.0]}]"#,
    );
    let (code, out) = prophet(&["plan", scene.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["error"]["kind"], "invalid_goal");
    let goals = v["error"]["goals"].as_array().unwrap();
    assert_eq!(goals[0]["reason"], "unreachable");
    assert_eq!(goals[1]["reason"], "in_collision");
}

#[test]
fn plan_and_check_reject_bad_files_with_exit_2() {
    let dir = temp_dir("bad");
    let broken = dir.join("broken.json");
    std::fs::write(&broken, "{\"format\": \"prophet.scene/1\",\n \"name\": }").unwrap();
    let (code, out) = prophet(&["plan", broken.to_str().unwrap()]);
    assert_eq!(code, 2);
    let v: Value = serde_json::from_str(&out).unwrap();
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("broken.json"),
        "{v}"
    );
    let scene = repo("scenes/ur10/ur10_table_medium_demo.json");
    let (code, _) = prophet(&["plan", scene.to_str().unwrap(), "--goal", "7"]);
    assert_eq!(code, 2);
    let (code, out) = prophet(&["check", scene.to_str().unwrap(), broken.to_str().unwrap()]);
    assert_eq!(code, 2, "{out}");
    // A budget outside [1 ns, 1 day] is a value refused by name, not a parse error (nor a
    // panic: a huge one once overflowed the conversion to a duration); so are client timeouts.
    for t in [
        "-1", "-1e-3", "0", "nan", "inf", "1e-12", "86400.5", "1e300",
    ] {
        let runs = [
            (
                "--time-limit",
                prophet(&["plan", scene.to_str().unwrap(), "--time-limit", t]),
            ),
            (
                "--time-limit",
                prophet(&["bench", scene.to_str().unwrap(), "--time-limit", t]),
            ),
            (
                "--timeout",
                prophet(&[
                    "client",
                    "--scene",
                    "s",
                    "--joints",
                    "0,0,0,0,0,0",
                    "--timeout",
                    t,
                ]),
            ),
        ];
        for (flag, (code, out)) in runs {
            assert_eq!(code, 2, "{flag} {t}: {out}");
            let v: Value = serde_json::from_str(&out).unwrap();
            assert_eq!(v["error"]["kind"], "bad_arguments", "{flag} {t}: {v}");
            let message = v["error"]["message"].as_str().unwrap();
            assert!(
                message.starts_with(&format!(
                    "{flag} must be a number of seconds from 1e-9 to 86400: got "
                )),
                "{flag} {t}: {v}"
            );
            assert!(message.len() < 100, "{message}");
        }
    }
}

#[test]
fn scenes_generate_writes_loadable_scenes_that_bench_plans() {
    let dir = temp_dir("generate");
    let (code, out) = generate(&dir, "table_low", 2, 3);
    assert_eq!(code, 0, "{out}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["scenes"].as_array().unwrap().len(), 2);
    let json = dir.join("bench.json");
    let out = Command::new(env!("CARGO_BIN_EXE_prophet"))
        .args([
            "bench",
            dir.to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let b: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(b["families"]["table_low"]["plans"], 2);
    let (code, out) = prophet(&[
        "scenes",
        "generate",
        "--family",
        "volcano",
        "-o",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(out.contains("unknown_family"));
    // A count beyond the maximum is refused before anything is allocated or written (it once
    // aborted on an allocation of the whole index list).
    let (code, out) = generate(&dir.join("too_many"), "table_low", 99_999_999_999_999, 1);
    assert_eq!(code, 2, "{out}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["error"]["kind"], "invalid_settings", "{v}");
    assert!(v["error"]["message"]
        .as_str()
        .unwrap()
        .contains("count 99999999999999 is more than the maximum 100000"));
}

/// The candidate TD3 checkpoint kept in docs/results (any checkpoint of the UR10 environment
/// would do: what is checked is how the plan reports who produced the path).
const CANDIDATE_POLICY: &str = "docs/results/candidates/td3_prior_60k_seed1";

#[test]
fn with_a_policy_plan_says_whether_the_policy_a_fallback_or_a_straight_line_produced_the_path() {
    let dir = temp_dir("policy");
    let policy = repo(CANDIDATE_POLICY);
    // Scenes 0-5 of table_medium seed 777: scene 4 has no certified straight line.
    let (code, out) = generate(&dir, "table_medium", 6, 777);
    assert_eq!(code, 0, "{out}");
    let mut roles = Vec::new();
    for i in 0..6 {
        let scene = dir.join(format!("table_medium_{i:04}.json"));
        let traj = dir.join(format!("{i}.traj.json"));
        let (report, summary) =
            plan_report(&scene, &traj, &["--policy", policy.to_str().unwrap()], None);
        let source = report["source"].as_str().unwrap();
        let tried: Vec<&str> = report["tried"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert_eq!(tried.last(), Some(&source.trim_end_matches("+repair")));
        let role = report["policy"].as_str().unwrap();
        match role {
            "reached" => {
                assert!(source.starts_with("policy"));
                assert!(summary.contains("(the learned policy)"), "{summary}");
            }
            "fallback" => {
                assert_eq!(tried[0], "policy");
                assert!(!source.starts_with("policy"));
                assert!(summary.contains("a fallback"), "{summary}");
            }
            "not_needed" => {
                // The straight line, tried before the policy, which never ran.
                assert_eq!(tried, ["optimizer"]);
                assert_eq!(report["waypoints"], 2);
                assert!(summary.contains("straight line"), "{summary}");
            }
            other => panic!("scene {i}: {other}"),
        }
        let (code, out) = prophet(&["check", scene.to_str().unwrap(), traj.to_str().unwrap()]);
        assert_eq!(code, 0, "scene {i}: {out}");
        roles.push(role.to_string());
    }
    assert!(roles.iter().any(|r| r == "not_needed"), "{roles:?}");
    assert!(roles[4] != "not_needed", "{roles:?}");
}

#[test]
fn bench_reports_each_sources_share_and_latency() {
    let dir = temp_dir("bench-sources");
    let (code, out) = generate(&dir, "table_medium", 6, 777);
    assert_eq!(code, 0, "{out}");
    let json = dir.join("bench.json");
    let policy = repo(CANDIDATE_POLICY);
    let (code, out) = prophet(&[
        "bench",
        dir.to_str().unwrap(),
        "--policy",
        policy.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert_eq!(code, 0);
    assert!(out.contains("source") && out.contains("all"), "{out}");
    let b: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let sources = b["sources"].as_object().unwrap();
    let plans = b["plans"].as_array().unwrap();
    let solved = plans.iter().filter(|p| p["status"] == "solved").count();
    assert_eq!(sources["all"]["solved"], solved);
    // Each source's count is the number of plans that name it.
    let mut total = 0;
    for (name, s) in sources.iter().filter(|(n, _)| n.as_str() != "all") {
        let n = plans
            .iter()
            .filter(|p| p["source"] == name.as_str())
            .count();
        assert_eq!(s["solved"], n, "{name}");
        assert!(s["p50_ms"].as_f64().unwrap() <= s["max_ms"].as_f64().unwrap());
        total += n;
    }
    assert_eq!(total, solved);
}

/// Run from the repository root (as the README's main job is), `prophet plan` loads the shipped
/// UR10 policy without being told: the report names the policy's part ("not_needed" when a
/// straight line certified first, never "absent"); with `--policy none` it is "absent".
#[test]
fn from_the_repository_root_plan_loads_the_shipped_policy_by_default() {
    let dir = temp_dir("default-policy");
    let scene = repo("scenes/ur10/ur10_table_medium_demo.json");
    let role = |extra: &[&str]| -> String {
        let traj = dir.join(format!("{}.traj.json", extra.len()));
        let (report, _) = plan_report(&scene, &traj, extra, Some(&repo("")));
        report["policy"].as_str().unwrap().to_string()
    };
    assert!(repo("scenes/policies/ur10/policy.safetensors").exists());
    assert_ne!(role(&[]), "absent");
    assert_eq!(role(&["--policy", "none"]), "absent");
}

/// A policy that does not fit the scene's robot is skipped and the report says so, with the
/// reason: the shipped UR10 policy on a UR5 scene where no straight line certifies.
#[test]
fn the_report_says_the_policy_was_skipped_on_a_robot_it_does_not_fit() {
    let dir = temp_dir("skipped-policy");
    let traj = dir.join("ur5.traj.json");
    let scene = repo("scenes/ur5/ur5_wall_roof.json");
    let (report, summary) = plan_report(&scene, &traj, &[], Some(&repo("")));
    assert_eq!(report["policy"], "skipped");
    // Not run, so not tried: listed as skipped, with the reason.
    assert!(!report["tried"]
        .as_array()
        .unwrap()
        .iter()
        .any(|s| s.as_str().unwrap().starts_with("policy")));
    let skipped = report["skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1, "{skipped:?}");
    assert!(skipped[0]
        .as_str()
        .unwrap()
        .starts_with("policy: the actor takes 64 observations"));
    assert!(summary.contains("does not fit this robot"), "{summary}");
}

/// The UR5 with its base and wrist-3 collision meshes replaced by `base` and `wrist3` (paths),
/// the other links' STLs as shipped; written into `dir`, returns a scene of
/// `scenes/ur5/ur5_table_wall.json` on it.
fn ur5_with_collision_meshes(dir: &Path, base: &Path, wrist3: &Path) -> PathBuf {
    let collision = repo("scenes/robots/ur5/meshes/collision/");
    let urdf = std::fs::read_to_string(repo("scenes/robots/ur5/ur5.urdf"))
        .unwrap()
        .replace("meshes/collision/base.stl", base.to_str().unwrap())
        .replace("meshes/collision/wrist3.stl", wrist3.to_str().unwrap())
        .replace("meshes/collision/", collision.to_str().unwrap());
    let urdf_path = dir.join("ur5_collada.urdf");
    std::fs::write(&urdf_path, &urdf).unwrap();
    let mut s: Value = serde_json::from_str(
        &std::fs::read_to_string(repo("scenes/ur5/ur5_table_wall.json")).unwrap(),
    )
    .unwrap();
    s["robot"]["urdf"] = Value::String(urdf_path.display().to_string());
    let p = dir.join("scene.json");
    std::fs::write(&p, serde_json::to_string(&s).unwrap()).unwrap();
    p
}

#[test]
fn a_robot_with_collada_collision_meshes_plans_and_the_stl_model_certifies_the_trajectory() {
    let dir = temp_dir("collada");
    let visual = repo("scenes/robots/ur5/meshes/visual");
    let scene =
        ur5_with_collision_meshes(&dir, &visual.join("base.dae"), &visual.join("wrist3.dae"));
    let urdf = std::fs::read_to_string(dir.join("ur5_collada.urdf")).unwrap();
    assert_eq!(
        urdf.matches("wrist3.dae\"").count(),
        2,
        "visual and collision"
    );
    let traj = dir.join("collada.traj.json");
    let (report, _) = plan_report(&scene, &traj, &[], None);
    assert!(report["min_clearance"].as_f64().unwrap() > 0.0, "{report}");
    // The maker's STL model of the same links (hulls within half a millimetre of the COLLADA
    // ones: safety/tests/collada_meshes.rs) finds the trajectory safe too.
    assert_certified(&repo("scenes/ur5/ur5_table_wall.json"), &traj);
}

#[test]
fn a_collada_mesh_prophet_cannot_read_is_a_bad_input_naming_the_file_and_the_element() {
    let dir = temp_dir("collada-bad");
    let dae = dir.join("aimed.dae");
    let text = std::fs::read_to_string(repo("scenes/robots/ur5/meshes/visual/wrist3.dae"))
        .unwrap()
        .replacen(
            "<node id=\"Actor0_001\" name=\"Actor0_001\" type=\"NODE\">",
            "<node id=\"Actor0_001\" type=\"NODE\"><lookat>0 0 1 0 0 0 0 1 0</lookat>",
            1,
        );
    assert!(text.contains("<lookat>"));
    std::fs::write(&dae, text).unwrap();
    let visual = repo("scenes/robots/ur5/meshes/visual");
    let scene = ur5_with_collision_meshes(&dir, &visual.join("base.dae"), &dae);
    for cmd in ["plan", "check"] {
        let mut args = vec![cmd, scene.to_str().unwrap()];
        let traj = dir.join("none.traj.json");
        if cmd == "check" {
            let t = serde_json::json!({
                "format": "prophet.trajectory/1",
                "joint_names": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"],
                "points": [{"positions": [0.9, -1.57, 1.57, -1.57, -1.57, 0.0]}],
                "goal_index": 0, "report": {}
            });
            std::fs::write(&traj, t.to_string()).unwrap();
            args.push(traj.to_str().unwrap());
        }
        let (code, out) = prophet(&args);
        assert_eq!(code, 2, "{cmd}: {out}");
        let v: Value = serde_json::from_str(&out).unwrap();
        let message = v["error"]["message"].as_str().unwrap();
        assert!(
            message.contains("aimed.dae") && message.contains("<lookat>"),
            "{cmd}: {v}"
        );
    }
}
