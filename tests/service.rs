//! `prophet serve` across real processes: the server binary, `prophet client` processes and the
//! client library in this process. Every trajectory that comes back is certified again here
//! (prophet_safety) and a sample by the `prophet check` binary.

// The demo scene's start is written 1.5708 (a number of the file, not pi / 2).
#![allow(clippy::approx_constant)]

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use prophet_ipc::client::{Client, ClientSettings};
use prophet_ipc::messages::*;
use prophet_safety::certify::certify_trajectory;
use prophet_safety::scene::Scene;
use prophet_safety::{CollisionWorld, Trajectory};
use serde_json::Value;

/// The tests share two cores: one server at a time.
static SERIAL: Mutex<()> = Mutex::new(());

const SCENE: &str = "ur10_table_medium_demo";
const START: [f64; 6] = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0];

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

fn scene_file() -> PathBuf {
    repo("scenes/ur10/ur10_table_medium_demo.json")
}

fn prophet() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_prophet"));
    c.env("RUST_LOG", "warn");
    c
}

fn service(test: &str) -> String {
    format!("prophet-test/{test}/{}", std::process::id())
}

/// A `prophet serve` process, killed when dropped.
struct Server {
    child: Child,
}

impl Server {
    fn start(service: &str) -> Server {
        let child = prophet()
            .args(["serve", "--scene"])
            .arg(scene_file())
            .args(["--service", service, "--workers", "2"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn prophet serve");
        let server = Server { child };
        // Ready when it answers a stats request.
        let mut c = client(service, Duration::from_secs(30));
        c.stats(0).expect("the server comes up");
        server
    }

    fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    fn is_running(&mut self) -> bool {
        self.child.try_wait().expect("try_wait").is_none()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.kill();
    }
}

fn client(service: &str, timeout: Duration) -> Client {
    Client::connect(ClientSettings {
        service: service.to_string(),
        timeout,
        ..Default::default()
    })
    .expect("connect")
}

fn csv(q: &[f64]) -> String {
    q.iter().map(f64::to_string).collect::<Vec<_>>().join(",")
}

/// `prophet client --repeat N` with joint goals near the start (cheap plans).
fn load_client(service: &str, first_id: u64, n: u64, goal: &[f64]) -> Child {
    prophet()
        .args(["client", "--service", service, "--scene", SCENE, "--joints"])
        .arg(csv(goal))
        .args([
            "--repeat",
            &n.to_string(),
            "--vary",
            "0.05",
            "--timeout",
            "30",
        ])
        .args([
            "--id",
            &first_id.to_string(),
            "--seed",
            &first_id.to_string(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn prophet client")
}

/// The certifier of the scene as loaded from its file.
struct Certifier {
    scene: Scene,
    world: CollisionWorld,
}

impl Certifier {
    fn new() -> Self {
        let scene = Scene::from_file(scene_file()).unwrap();
        let world = CollisionWorld::from_scene(&scene).unwrap();
        Certifier { scene, world }
    }

    /// Validates and certifies one trajectory file text; panics with the reason otherwise.
    fn certify(&self, text: &str) {
        let t = Trajectory::from_str(text, Path::new("answer")).expect("trajectory format");
        t.validate(
            self.world.chain(),
            Some(&self.scene.start),
            Path::new("answer"),
        )
        .expect("valid against the chain, starting at the scene's start");
        certify_trajectory(&self.world, &t, self.scene.clearance).expect("certified");
    }
}

/// Reads the JSON lines of a load client: ids answered, and every trajectory certified.
fn check_lines(lines: &[String], certifier: &Certifier) -> Vec<u64> {
    lines
        .iter()
        .map(|l| {
            let v: Value = serde_json::from_str(l).expect("a JSON line");
            assert!(v.get("error").is_none(), "an error answer: {l}");
            certifier.certify(l);
            v["report"]["request_id"].as_u64().expect("request id")
        })
        .collect()
}

fn lines_of(child: &mut Child) -> Vec<String> {
    let out = child.stdout.take().unwrap();
    BufReader::new(out).lines().map(|l| l.unwrap()).collect()
}

fn prophet_check(traj_text: &str, name: &str) -> i32 {
    let dir = std::env::temp_dir().join(format!("prophet-service-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.traj.json"));
    std::fs::write(&path, traj_text).unwrap();
    prophet()
        .arg("check")
        .arg(scene_file())
        .arg(&path)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .code()
        .unwrap()
}

fn near_start(k: usize) -> Vec<f64> {
    let mut q = START.to_vec();
    q[0] += 0.1 * (k as f64 + 1.0);
    q[1] += 0.05;
    q
}

#[test]
fn four_clients_get_each_of_2500_requests_answered_once_with_its_own_id_and_certified() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let svc = service("load");
    let mut server = Server::start(&svc);
    let n = 2500u64;
    let mut clients: Vec<(u64, Child)> = (0..4)
        .map(|k| {
            let first = 1_000_000 * (k as u64 + 1);
            (first, load_client(&svc, first, n, &near_start(k)))
        })
        .collect();
    let outputs: Vec<(u64, Vec<String>)> = clients
        .iter_mut()
        .map(|(first, c)| (*first, lines_of(c)))
        .collect();
    for (_, c) in clients.iter_mut() {
        assert_eq!(c.wait().unwrap().code(), Some(0));
    }
    let certifier = Certifier::new();
    for (first, lines) in &outputs {
        assert_eq!(lines.len() as u64, n, "answers to client {first}");
        let ids = check_lines(lines, &certifier);
        let expected: Vec<u64> = (*first..first + n).collect();
        assert_eq!(ids, expected, "each id once, in order, for client {first}");
        // The `prophet check` binary agrees on a sample.
        for i in [0, n as usize / 2, n as usize - 1] {
            assert_eq!(prophet_check(&lines[i], &format!("load-{first}-{i}")), 0);
        }
    }
    let stats = client(&svc, Duration::from_secs(10)).stats(1).unwrap();
    assert_eq!(stats.solved, 4 * n);
    assert_eq!(stats.rejected + stats.no_plan + stats.internal_errors, 0);
    assert!(server.is_running());
}

#[test]
fn a_client_killed_mid_request_disturbs_no_other_client() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let svc = service("kill");
    let mut server = Server::start(&svc);
    // The victim keeps requests in flight: pose goals over the table take the IK and optimiser.
    let mut victim = prophet()
        .args(["client", "--service", &svc, "--scene", SCENE])
        .args([
            "--pose",
            "0.7,0.2,0.3,1,0,0,0",
            "--joints",
            &csv(&near_start(3)),
        ])
        .args(["--repeat", "1000000", "--id", "9000000"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut victim_out = BufReader::new(victim.stdout.take().unwrap());
    let mut first = String::new();
    victim_out.read_line(&mut first).unwrap(); // it is being served
    let n = 400u64;
    let mut others: Vec<(u64, Child)> = (0..2)
        .map(|k| {
            let first = 100_000 * (k as u64 + 1);
            (first, load_client(&svc, first, n, &near_start(k)))
        })
        .collect();
    std::thread::sleep(Duration::from_millis(200));
    victim.kill().unwrap();
    victim.wait().unwrap();
    let certifier = Certifier::new();
    for (first, c) in others.iter_mut() {
        let lines = lines_of(c);
        assert_eq!(c.wait().unwrap().code(), Some(0));
        let ids = check_lines(&lines, &certifier);
        assert_eq!(ids, (*first..*first + n).collect::<Vec<_>>());
    }
    assert!(server.is_running());
    // And the server serves the next client as before.
    let mut c = client(&svc, Duration::from_secs(10));
    let mut r = Request::plan(77, SCENE);
    r.push_goal(Goal::joints(&near_start(0)).unwrap());
    let t = c.plan(&r).expect("served after the kill");
    assert_eq!(t.id, 77);
}

#[test]
fn a_restarted_server_is_found_again_by_its_clients_which_carry_on() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let svc = service("restart");
    let mut server = Server::start(&svc);
    let n = 600u64;
    let mut c = load_client(&svc, 5000, n, &near_start(1));
    let out = c.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        BufReader::new(out)
            .lines()
            .map(|l| l.unwrap())
            .collect::<Vec<_>>()
    });
    // Let it get going, then kill the server without warning and start another.
    std::thread::sleep(Duration::from_millis(300));
    server.kill();
    std::thread::sleep(Duration::from_millis(300));
    let _second = Server::start(&svc);
    let lines = reader.join().unwrap();
    assert_eq!(c.wait().unwrap().code(), Some(0));
    let ids = check_lines(&lines, &Certifier::new());
    assert_eq!(ids, (5000..5000 + n).collect::<Vec<_>>());
}

fn valid_request(id: u64) -> Request {
    let mut r = Request::plan(id, SCENE);
    r.push_goal(Goal::joints(&near_start(2)).unwrap());
    r
}

#[test]
fn every_malformed_request_gets_its_typed_error_and_the_server_keeps_serving() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let svc = service("bad");
    let mut server = Server::start(&svc);
    let mut c = client(&svc, Duration::from_secs(10));
    type Edit = Box<dyn Fn(&mut Request)>;
    let far_goal = |r: &mut Request| {
        // Every goal unusable: beyond the joint limits, and a pose out of reach.
        r.goal_count = 0;
        r.push_goal(Goal::joints(&[9.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap());
        r.push_goal(Goal::pose([5.0, 5.0, 5.0, 0.0, 0.0, 0.0, 1.0]));
    };
    let cases: Vec<(&str, Status, Edit)> = vec![
        (
            "NaN start",
            Status::NotFinite,
            Box::new(|r| r.set_start(&[f64::NAN; 6]).then_some(()).unwrap()),
        ),
        (
            "NaN goal",
            Status::NotFinite,
            Box::new(|r| r.goals[0].values[3] = f64::NAN),
        ),
        (
            "non-unit quaternion",
            Status::NonUnitQuaternion,
            Box::new(|r| {
                r.push_goal(Goal::pose([0.5, 0.0, 0.5, 0.0, 0.0, 0.0, 2.0]));
            }),
        ),
        (
            "too many goals",
            Status::CountOutOfRange,
            Box::new(|r| r.goal_count = 1000),
        ),
        (
            "too many updates",
            Status::CountOutOfRange,
            Box::new(|r| r.update_count = 65),
        ),
        (
            "too many start values",
            Status::CountOutOfRange,
            Box::new(|r| r.start_count = 9),
        ),
        (
            "unknown scene",
            Status::UnknownScene,
            Box::new(|r| r.scene = fixed_str("no_such_scene")),
        ),
        (
            "wrong joint count",
            Status::WrongJointCount,
            Box::new(|r| {
                r.set_start(&[0.0; 5]);
            }),
        ),
        ("all goals invalid", Status::InvalidGoal, Box::new(far_goal)),
        (
            "start out of limits",
            Status::InvalidStart,
            Box::new(|r| {
                r.set_start(&[7.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]); // beyond 2 pi
            }),
        ),
        (
            "bad version",
            Status::BadVersion,
            Box::new(|r| r.version = 0),
        ),
        (
            "unknown kind",
            Status::UnknownKind,
            Box::new(|r| r.kind = 42),
        ),
        ("no goals", Status::NoGoals, Box::new(|r| r.goal_count = 0)),
        (
            "bad time limit",
            Status::BadValue,
            Box::new(|r| r.time_limit = -3.0),
        ),
        (
            "clearance above the scene's self-clearance limit",
            Status::BadValue,
            Box::new(|r| {
                r.flags |= FLAG_CLEARANCE;
                r.clearance = 0.5;
            }),
        ),
        (
            "bad scene name",
            Status::BadName,
            Box::new(|r| r.scene = [0xfe; NAME_LEN]),
        ),
        (
            "unknown obstacle",
            Status::BadUpdate,
            Box::new(|r| {
                let mut u = ObstacleUpdate::EMPTY;
                u.op = OP_REMOVE;
                u.name = fixed_str("no_such_obstacle");
                r.push_update(u);
            }),
        ),
    ];
    let certifier = Certifier::new();
    for (i, (name, status, edit)) in cases.iter().enumerate() {
        let id = 100 + 2 * i as u64;
        let mut r = valid_request(id);
        edit(&mut r);
        let reply = c.call(&r).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(reply.id, id, "{name}");
        assert_eq!(reply.status, *status, "{name}: {}", reply.detail);
        assert!(!reply.detail.is_empty(), "{name}: a detail text");
        if name.starts_with("clearance") {
            assert!(
                reply
                    .detail
                    .starts_with("clearance: 0.5 m is more than 0.02 m"),
                "{}",
                reply.detail
            );
        }
        assert!(reply.points.is_empty(), "{name}: no trajectory");
        if *status == Status::InvalidGoal {
            // Goal 0 is beyond the joint limits, goal 1 out of reach: the per-goal reasons
            // agree with the detail text.
            assert!(reply.detail.contains("goal 0: invalid"), "{}", reply.detail);
            assert!(
                reply.detail.contains("goal 1: unreachable"),
                "{}",
                reply.detail
            );
            assert_eq!(reply.goal_failure(0), Some(GoalFailureKind::Invalid));
            assert_eq!(reply.goal_failure(1), Some(GoalFailureKind::Unreachable));
            assert_eq!(reply.goal_failure(2), None);
        } else {
            assert_eq!(reply.goal_failures, 0, "{name}: no per-goal reasons");
        }
        // The next request is served normally.
        let t = c
            .plan(&valid_request(id + 1))
            .unwrap_or_else(|e| panic!("after {name}: {e}"));
        assert_eq!(t.id, id + 1);
        certifier.certify(&t.to_json().to_string());
    }
    let stats = c.stats(1).unwrap();
    assert_eq!(stats.rejected, 15, "malformed requests (status >= 100)");
    assert_eq!(stats.no_plan, 2, "valid requests without a plan");
    assert_eq!(stats.solved, cases.len() as u64);
    assert!(server.is_running());
}

#[test]
fn updates_apply_all_or_none_and_later_plans_see_them() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let svc = service("update");
    let _server = Server::start(&svc);
    let mut c = client(&svc, Duration::from_secs(10));
    let goal = near_start(2);
    let tcp = {
        let s = Scene::from_file(scene_file()).unwrap();
        s.chain.tcp_pose(&goal).translation.vector
    };
    let block = |name: &str| {
        let mut u = ObstacleUpdate::EMPTY;
        u.op = OP_ADD;
        u.shape = SHAPE_SPHERE;
        u.name = fixed_str(name);
        u.pose = [tcp.x, tcp.y, tcp.z, 0.0, 0.0, 0.0, 1.0];
        u.dims = [0.1, 0.0, 0.0];
        u
    };
    let mut plan = Request::plan(1, SCENE);
    plan.push_goal(Goal::joints(&goal).unwrap());
    assert!(c.plan(&plan).is_ok());
    // A sphere at the goal's TCP and a removal that fails: neither is applied.
    let mut bad = Request::plan(2, SCENE);
    bad.push_update(block("blocker"));
    let mut rm = ObstacleUpdate::EMPTY;
    rm.op = OP_REMOVE;
    rm.name = fixed_str("no_such_obstacle");
    bad.push_update(rm);
    match c.update(&bad) {
        Err(prophet_ipc::ClientError::Rejected { status, .. }) => {
            assert_eq!(status, Status::BadUpdate)
        }
        other => panic!("{other:?}"),
    }
    plan.id = 3;
    assert!(
        c.plan(&plan).is_ok(),
        "the failed update left the scene as it was"
    );
    // The same sphere alone is applied, and the goal is now in collision.
    let mut good = Request::plan(4, SCENE);
    good.push_update(block("blocker"));
    c.update(&good).unwrap();
    // A re-send of the same request (same id, same updates; a client retrying after a lost
    // answer) is answered ok without adding a second sphere; the same updates under another
    // id are a new request, refused whole (the name is taken).
    c.update(&good).unwrap();
    let mut again = good;
    again.id = 40;
    match c.update(&again) {
        Err(prophet_ipc::ClientError::Rejected { status, .. }) => {
            assert_eq!(status, Status::BadUpdate)
        }
        other => panic!("{other:?}"),
    }
    plan.id = 5;
    match c.plan(&plan) {
        Err(prophet_ipc::ClientError::Rejected { status, detail, .. }) => {
            assert_eq!(status, Status::InvalidGoal);
            assert!(detail.contains("blocker"), "{detail}");
        }
        other => panic!("{other:?}"),
    }
    plan.id = 6;
    let reply = c.call(&plan).unwrap();
    assert_eq!(reply.status, Status::InvalidGoal);
    assert_eq!(reply.goal_failure(0), Some(GoalFailureKind::InCollision));
    // Removing it through `prophet client --update FILE` makes the goal reachable again.
    let dir = std::env::temp_dir().join(format!("prophet-service-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("remove.update.json");
    std::fs::write(
        &file,
        r#"{"format": "prophet.update/1", "updates": [{"remove": "blocker"}]}"#,
    )
    .unwrap();
    let st = prophet()
        .args(["client", "--service", &svc, "--scene", SCENE, "--update"])
        .arg(&file)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert_eq!(st.code(), Some(0));
    plan.id = 6;
    assert!(c.plan(&plan).is_ok());
}

#[test]
fn prophet_client_writes_what_prophet_plan_writes_with_the_same_exit_codes() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let svc = service("cli");
    let _server = Server::start(&svc);
    let run = |args: &[&str]| {
        let out = prophet()
            .args(["client", "--service", &svc])
            .args(args)
            .output()
            .unwrap();
        (
            out.status.code().unwrap(),
            String::from_utf8(out.stdout).unwrap(),
        )
    };
    let goal = csv(&near_start(1));
    let (code, text) = run(&["--scene", SCENE, "--joints", &goal]);
    assert_eq!(code, 0);
    let t: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(t["format"], "prophet.trajectory/1");
    for key in [
        "source",
        "min_clearance",
        "planning_time_us",
        "stages",
        "duration_s",
    ] {
        assert!(t["report"].get(key).is_some(), "report.{key}");
    }
    assert_eq!(prophet_check(&text, "cli"), 0);
    // The same keys as `prophet plan` on a scene with the same goal.
    let plan_out = {
        let mut scene: Value =
            serde_json::from_str(&std::fs::read_to_string(scene_file()).unwrap()).unwrap();
        scene["goals"] = serde_json::json!([{"joints": near_start(1)}]);
        scene["robot"]["urdf"] =
            Value::String(repo("scenes/robots/ur10/ur10.urdf").display().to_string());
        let dir = std::env::temp_dir().join(format!("prophet-service-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("cli_scene.json");
        std::fs::write(&p, scene.to_string()).unwrap();
        let out = prophet().arg("plan").arg(&p).output().unwrap();
        assert_eq!(out.status.code(), Some(0));
        serde_json::from_slice::<Value>(&out.stdout).unwrap()
    };
    let keys = |v: &Value| {
        v.as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect::<BTreeSet<_>>()
    };
    assert_eq!(keys(&t), keys(&plan_out));
    // Every report field of `prophet plan` except the path sources' log ("policy": whether the
    // policy produced the path, "tried": the sources tried, "skipped": the sources that do not
    // fit the robot), which the wire does not carry (docs/ipc.md).
    let mut plan_report = keys(&plan_out["report"]);
    plan_report.retain(|k| k != "policy" && k != "tried" && k != "skipped");
    assert!(plan_report.is_subset(&keys(&t["report"])));
    assert_eq!(
        t["points"][0]["positions"],
        plan_out["points"][0]["positions"]
    );
    // No plan: exit 1 with the error JSON; bad input: exit 2.
    let (code, text) = run(&["--scene", SCENE, "--joints", "9,0,0,0,0,0"]);
    assert_eq!(code, 1);
    let e: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(e["error"]["kind"], "invalid_goal");
    let (code, text) = run(&["--scene", "nowhere", "--joints", &goal]);
    assert_eq!(code, 2);
    let e: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(e["error"]["kind"], "unknown_scene");
    let (code, _) = run(&["--scene", SCENE, "--joints", "0,0,0"]);
    assert_eq!(code, 2, "wrong joint count");
}

#[test]
fn sigterm_stops_the_server_gracefully_with_its_final_counts() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let svc = service("term");
    let mut server = Server::start(&svc);
    let mut c = client(&svc, Duration::from_secs(10));
    for id in 0..20 {
        c.plan(&valid_request(id)).unwrap();
    }
    let st = Command::new("kill")
        .args(["-TERM", &server.child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let deadline = Instant::now() + Duration::from_secs(10);
    let code = loop {
        if let Some(s) = server.child.try_wait().unwrap() {
            break s.code();
        }
        assert!(Instant::now() < deadline, "the server did not stop");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(code, Some(0));
    let mut out = String::new();
    std::io::Read::read_to_string(server.child.stdout.as_mut().unwrap(), &mut out).unwrap();
    let v: Value = serde_json::from_str(&out).unwrap();
    // 20 plans and the readiness probe's stats request.
    assert_eq!(v["stats"]["solved"], 20);
    assert_eq!(v["stats"]["requests"], 21);
}

#[test]
fn a_trivial_request_comes_back_as_the_certified_one_point_trajectory_at_the_start() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let svc = service("trivial");
    let _server = Server::start(&svc);
    let mut c = client(&svc, Duration::from_secs(20));
    let certifier = Certifier::new();
    // The goal is the start (the planner's fast path), then a goal elsewhere (the full
    // pipeline), then the trivial one again: each answered for its own id, certified.
    for (id, goal) in [
        (1u64, START.to_vec()),
        (2, near_start(0)),
        (3, START.to_vec()),
    ] {
        let mut r = Request::plan(id, SCENE);
        r.push_goal(Goal::joints(&goal).unwrap());
        let t = c.plan(&r).unwrap();
        assert_eq!(t.id, id);
        let text = t.to_json().to_string();
        certifier.certify(&text);
        assert_eq!(prophet_check(&text, &format!("trivial{id}")), 0);
        let last = t.point(t.points.len() - 1).unwrap().positions;
        assert!(last.iter().zip(&goal).all(|(a, b)| (a - b).abs() < 1e-9));
        if goal == START {
            assert_eq!(t.points.len(), 1);
            let p = t.point(0).unwrap();
            assert_eq!(p.positions, START.as_slice());
            assert!(p
                .velocities
                .iter()
                .chain(p.accelerations)
                .all(|v| *v == 0.0));
            assert_eq!(p.time_from_start, 0.0);
            assert_eq!(t.duration, 0.0);
            assert_eq!(t.goal_index, 0);
            assert_eq!(t.source, "optimizer");
            // The exact clearance of the start, independently.
            let d = certifier.world.clearance(&START).distance;
            assert!(
                (t.min_clearance - d).abs() < 1e-12,
                "{} vs {d}",
                t.min_clearance
            );
        } else {
            assert!(t.points.len() > 1);
        }
    }
}
