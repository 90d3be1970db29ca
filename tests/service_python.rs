//! The Python client example (examples/ipc_client.py, PyPI iceoryx2 0.10) against the real
//! `prophet serve`: a certified plan, and the typed errors with `prophet plan`'s exit codes.
//!
//! The test makes its own virtual environment under Cargo's target folder on first use
//! (`python3 -m venv`, `pip install iceoryx2==0.10.*`); set PROPHET_PYTHON to use another
//! interpreter that already has the package.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use prophet_ipc::client::{Client, ClientSettings};
use prophet_safety::certify::certify_trajectory;
use prophet_safety::scene::Scene;
use prophet_safety::{CollisionWorld, Trajectory};
use serde_json::Value;

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// A Python with iceoryx2 0.10.
fn python() -> PathBuf {
    if let Ok(p) = std::env::var("PROPHET_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("venv-ipc");
    let py = venv.join("bin/python");
    let has_package = |py: &Path| {
        Command::new(py)
            .args(["-c", "import iceoryx2"])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    if !has_package(&py) {
        let st = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .expect("python3 -m venv (install python3 and python3-venv)");
        assert!(st.success(), "python3 -m venv failed");
        let st = Command::new(venv.join("bin/pip"))
            .args(["install", "--quiet", "iceoryx2==0.10.*"])
            .status()
            .expect("pip");
        assert!(
            st.success(),
            "pip install iceoryx2==0.10.* failed (PyPI reachable?)"
        );
    }
    assert!(
        has_package(&py),
        "iceoryx2 is not importable in {}",
        py.display()
    );
    py
}

#[test]
fn the_python_example_plans_over_ipc_and_gets_typed_errors() {
    let py = python();
    let svc = format!("prophet-test/python/{}", std::process::id());
    let scene_file = repo("scenes/ur10/ur10_table_medium_demo.json");
    let mut server = Command::new(env!("CARGO_BIN_EXE_prophet"))
        .args(["serve", "--scene"])
        .arg(&scene_file)
        .args(["--service", &svc, "--workers", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut probe = Client::connect(ClientSettings {
        service: svc.clone(),
        timeout: Duration::from_secs(30),
        ..Default::default()
    })
    .unwrap();
    probe.stats(0).expect("the server comes up");
    let example = repo("examples/ipc_client.py");
    let run = |extra: &[&str]| {
        let out = Command::new(&py)
            .arg(&example)
            .args(["--service", &svc, "--scene", "ur10_table_medium_demo"])
            .args(extra)
            .output()
            .unwrap();
        (
            out.status.code().unwrap(),
            String::from_utf8(out.stdout).unwrap(),
        )
    };

    let (code, text) = run(&["--joints", "0.2,-1.5,1.5,-1.5,-1.5,0", "--id", "41"]);
    assert_eq!(code, 0, "{text}");
    let t = Trajectory::from_str(&text, Path::new("python")).unwrap();
    let scene = Scene::from_file(&scene_file).unwrap();
    let world = CollisionWorld::from_scene(&scene).unwrap();
    t.validate(world.chain(), Some(&scene.start), Path::new("python"))
        .unwrap();
    certify_trajectory(&world, &t, scene.clearance).expect("certified");
    assert_eq!(t.report["request_id"], 41);
    let last = t.points.last().unwrap();
    for (a, b) in last.positions.iter().zip([0.2, -1.5, 1.5, -1.5, -1.5, 0.0]) {
        assert!((a - b).abs() < 1e-9, "ends at the goal");
    }

    let (code, text) = run(&["--joints", "0.2,-1.5,1.5,-1.5,-1.5,0", "--nan"]);
    assert_eq!(code, 2);
    let e: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(e["error"]["kind"], "not_finite");
    assert_eq!(e["error"]["status"], 103);

    let (code, text) = run(&["--joints", "9,0,0,0,0,0"]);
    assert_eq!(code, 1);
    let e: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(e["error"]["kind"], "invalid_goal");

    // The server served all three and is still up.
    let s = probe.stats(1).unwrap();
    assert_eq!((s.solved, s.rejected, s.no_plan), (1, 1, 1));
    assert!(server.try_wait().unwrap().is_none());
    server.kill().unwrap();
    server.wait().unwrap();
}
