//! Service benchmarks across two processes (this one as the clients, a child of it as the
//! server): round trip of a request that plans nothing (stats) and of a trivial plan (joint goal
//! equal to the start), the IPC overhead over in-process planning, and throughput.
//! Percentiles need every sample, so this is a plain harness rather than criterion.
//!
//! ```text
//! cargo bench -p prophet-ipc --bench service [-- --quick]
//! ```

use std::sync::Arc;
use std::time::{Duration, Instant};

use prophet_ipc::client::{Client, ClientSettings};
use prophet_ipc::messages::{Goal, Request};
use prophet_ipc::server::{serve, DefaultPlanners, ServerSettings};
use prophet_ipc::SceneRegistry;
use prophet_planner::{Planner, PlannerSettings};
use prophet_safety::scene::{Goal as SceneGoal, GoalTarget, Scene};
use prophet_safety::CollisionWorld;

const SCENE: &str = "ur10_table_medium_demo";

fn scene_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes/ur10/ur10_table_medium_demo.json")
}

fn percentiles(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    (at(0.5), at(0.99), v[v.len() - 1])
}

/// The 1-minute load average (`/proc/loadavg`), printed beside every row: wall-clock
/// percentiles mean little without it.
fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".into())
}

fn us(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

fn near_start(start: &[f64], k: u64) -> Vec<f64> {
    let mut q = start.to_vec();
    q[0] += 0.05 + 0.01 * (k % 10) as f64;
    q[1] += 0.03;
    q
}

fn main() {
    if let Ok(service) = std::env::var("PROPHET_IPC_BENCH_SERVER") {
        let workers: usize = std::env::var("PROPHET_IPC_BENCH_WORKERS")
            .unwrap()
            .parse()
            .unwrap();
        let registry = Arc::new(SceneRegistry::load(&scene_path()).unwrap());
        let settings = ServerSettings {
            service,
            workers,
            ..Default::default()
        };
        serve(&settings, registry, Arc::new(DefaultPlanners)).unwrap();
        return;
    }
    let quick = std::env::args().any(|a| a == "--quick");
    let test_mode =
        std::env::args().any(|a| a == "--test") || !std::env::args().any(|a| a == "--bench");
    let n: u64 = if test_mode {
        200
    } else if quick {
        5_000
    } else {
        20_000
    };
    let scene = Scene::from_file(scene_path()).unwrap();
    let start = scene.start.clone();

    for workers in [2usize, 1] {
        let service = format!("prophet-bench/{}/{workers}", std::process::id());
        let mut child = std::process::Command::new(std::env::current_exe().unwrap())
            .env("PROPHET_IPC_BENCH_SERVER", &service)
            .env("PROPHET_IPC_BENCH_WORKERS", workers.to_string())
            .spawn()
            .unwrap();
        let settings = ClientSettings {
            service: service.clone(),
            ..Default::default()
        };
        let mut c = Client::connect(settings.clone()).unwrap();
        c.stats(0).expect("server up");
        println!("## {workers} worker(s), load average {}", load());
        if workers == 2 {
            // 1. Round trip of a request that plans nothing.
            for i in 0..1000 {
                c.stats(i).unwrap();
            }
            let rt: Vec<f64> = (0..n)
                .map(|i| {
                    let t = Instant::now();
                    c.stats(i).unwrap();
                    us(t.elapsed())
                })
                .collect();
            let (p50, p99, max) = percentiles(rt);
            println!("stats request round trip: p50 {p50:.1} us, p99 {p99:.1} us, max {max:.0} us (n = {n})");

            // 2. Trivial plan: joint goal equal to the start.
            let mut r = Request::plan(0, SCENE);
            r.push_goal(Goal::joints(&start).unwrap());
            let mut rt = Vec::new();
            let mut server_plan = Vec::new();
            let mut transport = Vec::new();
            for i in 0..n + 1000 {
                r.id = i;
                let t0 = Instant::now();
                let t = c.plan(&r).unwrap();
                if i >= 1000 {
                    rt.push(us(t0.elapsed()));
                    server_plan.push(t.timings.total_us);
                    transport.push(us(t0.elapsed()) - t.timings.server_us);
                }
            }
            let overhead: Vec<f64> = rt.iter().zip(&server_plan).map(|(a, b)| a - b).collect();
            let (p50, p99, max) = percentiles(rt);
            let (sp50, _, _) = percentiles(server_plan);
            let (o50, o99, _) = percentiles(overhead);
            let (x50, x99, _) = percentiles(transport);
            println!("trivial plan round trip: p50 {p50:.1} us, p99 {p99:.1} us, max {max:.0} us (targets p50 <= 10 us, p99 <= 50 us); planner inside the server p50 {sp50:.1} us; round trip minus planner p50 {o50:.1} us, p99 {o99:.1} us; round trip minus in-server time (transport and polling) p50 {x50:.1} us, p99 {x99:.1} us; load average {}", load());

            // 3. IPC vs in-process planning of the same near-start joint goals.
            let world = CollisionWorld::from_scene(&scene).unwrap();
            let planner = Planner::new(world.chain(), PlannerSettings::default()).unwrap();
            // Interleaved, so that the machine's load hits both alike.
            let m = n.min(10_000);
            let mut inproc = Vec::new();
            let mut ipc = Vec::new();
            let mut in_server = Vec::new();
            let mut server_overhead = Vec::new();
            let mut transport = Vec::new();
            for k in 0..m {
                let goal = [SceneGoal {
                    target: GoalTarget::Joints(near_start(&start, k)),
                    position_tolerance: 1e-3,
                    orientation_tolerance: 1e-2,
                }];
                let t = Instant::now();
                let res = planner
                    .plan(&world, &start, &goal, scene.clearance)
                    .unwrap();
                inproc.push(us(t.elapsed()));
                assert!(res.trajectory.is_some());
                let mut r = Request::plan(k, SCENE);
                r.push_goal(Goal::joints(&near_start(&start, k)).unwrap());
                let t = Instant::now();
                let answer = c.plan(&r).unwrap();
                let rt = us(t.elapsed());
                ipc.push(rt);
                in_server.push(answer.timings.total_us);
                server_overhead.push(answer.timings.server_us - answer.timings.total_us);
                transport.push(rt - answer.timings.server_us);
            }
            // The same requests from a client that busy-spins for its first 200 us of
            // waiting instead of yielding (BackoffSettings::hot), interleaved with the default.
            let mut hot_client = Client::connect(ClientSettings {
                backoff: prophet_ipc::backoff::BackoffSettings {
                    hot: Duration::from_micros(200),
                    ..settings.backoff
                },
                ..settings.clone()
            })
            .unwrap();
            let (mut cold, mut hot) = (Vec::new(), Vec::new());
            for k in 0..m {
                let mut r = Request::plan(k, SCENE);
                r.push_goal(Goal::joints(&near_start(&start, k)).unwrap());
                for (client, out) in [(&mut c, &mut cold), (&mut hot_client, &mut hot)] {
                    let t = Instant::now();
                    let answer = client.plan(&r).unwrap();
                    out.push(us(t.elapsed()) - answer.timings.total_us);
                }
            }
            let (h50, h99, _) = percentiles(hot);
            let (y50, y99, _) = percentiles(cold);
            println!("near-start round trip minus the planner, yield-spinning client p50 {y50:.1} us, p99 {y99:.1} us; busy-spinning client (200 us) p50 {h50:.1} us, p99 {h99:.1} us; load average {}", load());
            drop(hot_client);
            let (i50, i99, _) = percentiles(inproc);
            let (c50, c99, _) = percentiles(ipc.clone());
            let added: Vec<f64> = ipc.iter().zip(&in_server).map(|(a, b)| a - b).collect();
            let (s50, _, _) = percentiles(in_server);
            let (a50, a99, _) = percentiles(added);
            let (v50, v99, _) = percentiles(server_overhead);
            let (t50, t99, _) = percentiles(transport);
            println!("near-start joint goal: in-process p50 {i50:.1} us, p99 {i99:.1} us; over IPC p50 {c50:.1} us, p99 {c99:.1} us; IPC adds {:.1} us at p50 (target <= 10 us); the planner's own time inside the server p50 {s50:.1} us; round trip minus that, p50 {a50:.1} us, p99 {a99:.1} us (in the server around the planner p50 {v50:.1} us, p99 {v99:.1} us; after the server's first send: transport, polling, the client's reassembly, p50 {t50:.1} us, p99 {t99:.1} us); load average {}", c50 - i50, load());
        }
        // 4. Throughput: 4 client threads, each its own client port, near-start goals.
        let per = if test_mode { 50 } else { n / 4 };
        let t0 = Instant::now();
        let threads: Vec<_> = (0..4u64)
            .map(|k| {
                let settings = settings.clone();
                let start = start.clone();
                std::thread::spawn(move || {
                    let mut c = Client::connect(settings).unwrap();
                    for i in 0..per {
                        let mut r = Request::plan(k * 1_000_000 + i, SCENE);
                        r.push_goal(Goal::joints(&near_start(&start, i)).unwrap());
                        c.plan(&r).unwrap();
                    }
                })
            })
            .collect();
        for t in threads {
            t.join().unwrap();
        }
        let secs = t0.elapsed().as_secs_f64();
        println!(
            "throughput, {workers} worker(s), 4 clients x {per} near-start plans: {:.0} plans/s",
            4.0 * per as f64 / secs
        );
        let s = c.stats(1).unwrap();
        println!(
            "server: in-server latency p50 {:.1} us, p99 {:.1} us over the last {} requests",
            s.latency_p50_us,
            s.latency_p99_us,
            s.requests.min(4096)
        );
        let _ = std::process::Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status();
        child.wait().unwrap();
    }
}
