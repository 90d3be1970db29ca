//! Both ways idle workers wait (one polls at a time holding the turn, or every one polls) answer
//! every request of several concurrent clients exactly once, with its own id, and the server's
//! counters agree.

use std::sync::Arc;

use prophet_ipc::client::{Client, ClientSettings};
use prophet_ipc::messages::{Goal, Request};
use prophet_ipc::server::{DefaultPlanners, ServerHandle, ServerSettings};
use prophet_ipc::SceneRegistry;
use prophet_safety::scene::Scene;

const SCENE: &str = "ur10_table_medium_demo";
const CLIENTS: u64 = 3;
const PER_CLIENT: u64 = 300;

fn scene_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes/ur10/ur10_table_medium_demo.json")
}

fn serve_concurrent_clients(all_workers_poll: bool) {
    let service = format!(
        "prophet-test/polling/{}/{all_workers_poll}",
        std::process::id()
    );
    let registry = Arc::new(SceneRegistry::load(&scene_path()).unwrap());
    let server = ServerHandle::spawn(
        ServerSettings {
            service: service.clone(),
            workers: 2,
            all_workers_poll,
            ..Default::default()
        },
        registry,
        Arc::new(DefaultPlanners),
    )
    .unwrap();
    let start = Scene::from_file(scene_path()).unwrap().start;
    let threads: Vec<_> = (0..CLIENTS)
        .map(|c| {
            let (service, start) = (service.clone(), start.clone());
            std::thread::spawn(move || {
                let mut client = Client::connect(ClientSettings {
                    service,
                    ..Default::default()
                })
                .unwrap();
                for k in 0..PER_CLIENT {
                    let id = c * 1_000_000 + k;
                    let mut q = start.clone();
                    q[0] += 0.02 + 0.01 * (k % 7) as f64;
                    let mut r = Request::plan(id, SCENE);
                    r.push_goal(Goal::joints(&q).unwrap());
                    let t = client.plan(&r).unwrap();
                    assert_eq!(t.id, id);
                    assert!(!t.points.is_empty());
                    // The last point is the goal.
                    let last = t.point(t.points.len() - 1).unwrap();
                    for (a, b) in last.positions.iter().zip(&q) {
                        assert!((a - b).abs() < 1e-9, "goal {q:?}, last point {last:?}");
                    }
                }
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
    let stats = server.stop();
    assert_eq!(stats.requests, CLIENTS * PER_CLIENT);
    assert_eq!(stats.solved, CLIENTS * PER_CLIENT);
}

#[test]
fn one_polling_worker_at_a_time_answers_every_request_of_concurrent_clients_once() {
    serve_concurrent_clients(false);
}

#[test]
fn every_worker_polling_answers_every_request_of_concurrent_clients_once() {
    serve_concurrent_clients(true);
}
