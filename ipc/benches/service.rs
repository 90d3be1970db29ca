//! Service benchmarks across two processes (this one as the clients, a child of it as the
//! server): round trip of a request that plans nothing (stats) and of a trivial plan (joint goal
//! equal to the start), what IPC adds to in-process planning, how the wait strategies of the
//! two sides compare, and throughput. Percentiles need every sample, so this is a plain harness
//! rather than criterion.
//!
//! ```text
//! cargo bench -p prophet-ipc --bench service [-- --quick] [-- --variants]
//! ```
//!
//! What IPC adds is measured in rounds: each round plans the same near-start joint goals in
//! process and over IPC, request by request, alternating which of the two goes first, so that
//! the host's noise hits both alike; the samples of all rounds are pooled. Reported: the p50 of
//! the per-request difference (the round trip minus the planner's own time inside the server
//! for that same request) and the difference of the two p50s, with the spread of both over the
//! rounds.
//!
//! `PROPHET_IPC_BENCH_ALL_POLL=1` runs the server with every idle worker polling the port
//! (`ServerSettings::all_workers_poll`, the design before the poll turn) for comparison.
//!
//! `PROPHET_IPC_BENCH_PLACEMENT=1` adds, round by round, how many server workers last ran on the
//! client's CPU (sampled from `/proc` every 50 requests, outside the timing).

use std::sync::Arc;
use std::time::{Duration, Instant};

use prophet_ipc::backoff::BackoffSettings;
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

/// p50, p99 and max (ranks `round((n - 1) p)` of the sorted samples).
fn percentiles(v: &[f64]) -> (f64, f64, f64) {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    (at(0.5), at(0.99), v[v.len() - 1])
}

fn p50(v: &[f64]) -> f64 {
    percentiles(v).0
}

/// Smallest, median and largest of per-round values.
fn spread(v: &[f64]) -> String {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    format!(
        "{:.1} / {:.1} / {:.1}",
        v[0],
        v[(v.len() - 1) / 2],
        v[v.len() - 1]
    )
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

fn near_start_request(start: &[f64], k: u64) -> Request {
    let mut r = Request::plan(k, SCENE);
    r.push_goal(Goal::joints(&near_start(start, k)).unwrap());
    r
}

/// A server child process (the code of `prophet serve`) on its own service.
struct ServerProcess {
    child: std::process::Child,
    client: ClientSettings,
}

impl ServerProcess {
    /// `env`: extra environment of the child (`PROPHET_IPC_BENCH_SERVER_HOT_US`: the workers'
    /// busy-spin phase).
    fn spawn(tag: &str, workers: usize, env: &[(&str, String)]) -> ServerProcess {
        let service = format!("prophet-bench/{}/{tag}", std::process::id());
        let mut cmd = std::process::Command::new(std::env::current_exe().unwrap());
        cmd.env("PROPHET_IPC_BENCH_SERVER", &service)
            .env("PROPHET_IPC_BENCH_WORKERS", workers.to_string());
        for (k, v) in env {
            cmd.env(k, v);
        }
        let child = cmd.spawn().unwrap();
        let client = ClientSettings {
            service,
            ..Default::default()
        };
        Client::connect(client.clone())
            .unwrap()
            .stats(0)
            .expect("server up");
        ServerProcess { child, client }
    }

    fn connect(&self, backoff: Option<BackoffSettings>) -> Client {
        let mut settings = self.client.clone();
        if let Some(b) = backoff {
            settings.backoff = b;
        }
        Client::connect(settings).unwrap()
    }
}

impl Drop for ServerProcess {
    fn drop(&mut self) {
        let _ = std::process::Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let _ = self.child.wait();
    }
}

fn run_server(service: String) {
    let var = |k: &str| std::env::var(k).ok().map(|v| v.parse::<u64>().unwrap());
    let workers = var("PROPHET_IPC_BENCH_WORKERS").unwrap() as usize;
    let mut settings = ServerSettings {
        service,
        workers,
        ..Default::default()
    };
    settings.all_workers_poll = std::env::var_os("PROPHET_IPC_BENCH_ALL_POLL").is_some();
    if let Some(hot) = var("PROPHET_IPC_BENCH_SERVER_HOT_US") {
        settings.backoff.hot = Duration::from_micros(hot);
        settings.backoff.spin = settings.backoff.spin.max(settings.backoff.hot);
    }
    let registry = Arc::new(SceneRegistry::load(&scene_path()).unwrap());
    serve(&settings, registry, Arc::new(DefaultPlanners)).unwrap();
}

/// One near-start request measured both ways.
#[derive(Debug, Clone, Copy)]
struct Pair {
    /// `Planner::plan` in this process.
    inproc: f64,
    /// The IPC round trip.
    rt: f64,
    /// The planner's own time inside the server (`timings.total_us`).
    planner: f64,
    /// The server's receipt of the request to its send (`timings.server_us`).
    server: f64,
}

struct InProcess {
    scene: Scene,
    world: CollisionWorld,
    planner: Planner,
}

impl InProcess {
    fn new() -> InProcess {
        let scene = Scene::from_file(scene_path()).unwrap();
        let world = CollisionWorld::from_scene(&scene).unwrap();
        let planner = Planner::new(world.chain(), PlannerSettings::default()).unwrap();
        InProcess {
            scene,
            world,
            planner,
        }
    }

    fn plan_us(&self, k: u64) -> f64 {
        let goal = [SceneGoal {
            target: GoalTarget::Joints(near_start(&self.scene.start, k)),
            position_tolerance: 1e-3,
            orientation_tolerance: 1e-2,
        }];
        let t = Instant::now();
        let res = self
            .planner
            .plan(&self.world, &self.scene.start, &goal, self.scene.clearance)
            .unwrap();
        let took = us(t.elapsed());
        assert!(res.trajectory.is_some());
        took
    }
}

fn ipc_plan(c: &mut Client, r: &Request) -> (f64, f64, f64) {
    let t = Instant::now();
    let answer = c.plan(r).unwrap();
    let rt = us(t.elapsed());
    (rt, answer.timings.total_us, answer.timings.server_us)
}

/// The CPU a thread last ran on (`/proc/.../stat`, field 39).
fn last_cpu(stat_path: &str) -> Option<usize> {
    let stat = std::fs::read_to_string(stat_path).ok()?;
    let after = &stat[stat.rfind(')')? + 2..];
    after.split_whitespace().nth(36)?.parse().ok()
}

/// How many of the server's worker threads last ran on the CPU this thread last ran on.
fn workers_on_my_cpu(server_pid: u32) -> usize {
    let Some(mine) = last_cpu("/proc/thread-self/stat") else {
        return 0;
    };
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{server_pid}/task")) else {
        return 0;
    };
    tasks
        .flatten()
        .filter(|t| {
            std::fs::read_to_string(t.path().join("comm"))
                .is_ok_and(|c| c.starts_with("prophet-worker"))
        })
        .filter(|t| last_cpu(&t.path().join("stat").to_string_lossy()) == Some(mine))
        .count()
}

/// What IPC adds to in-process planning, in rounds (module doc). With `placement` (the
/// server's pid), also how many workers shared the client's CPU, round by round.
fn overhead_rounds(
    c: &mut Client,
    inproc: &InProcess,
    rounds: u64,
    per_round: u64,
    placement: Option<u32>,
) {
    let start = inproc.scene.start.clone();
    let mut all: Vec<Pair> = Vec::new();
    let (mut round_added, mut round_diff) = (Vec::new(), Vec::new());
    let mut round_sharing = Vec::new();
    for round in 0..rounds {
        let mut this = Vec::new();
        let mut sharing = Vec::new();
        for k in 0..per_round + 20 {
            if let Some(pid) = placement.filter(|_| k % 50 == 0) {
                sharing.push(workers_on_my_cpu(pid));
            }
            let id = round * 1_000_000 + k;
            let r = near_start_request(&start, id);
            let (inp, (rt, planner, server)) = if k % 2 == 0 {
                let inp = inproc.plan_us(id);
                (inp, ipc_plan(c, &r))
            } else {
                let ipc = ipc_plan(c, &r);
                (inproc.plan_us(id), ipc)
            };
            // The first 20 of a round warm both sides up again.
            if k >= 20 {
                this.push(Pair {
                    inproc: inp,
                    rt,
                    planner,
                    server,
                });
            }
        }
        let added: Vec<f64> = this.iter().map(|p| p.rt - p.planner).collect();
        round_added.push(p50(&added));
        let rts: Vec<f64> = this.iter().map(|p| p.rt).collect();
        let inps: Vec<f64> = this.iter().map(|p| p.inproc).collect();
        round_diff.push(p50(&rts) - p50(&inps));
        if !sharing.is_empty() {
            round_sharing.push((
                p50(&added),
                sharing.iter().sum::<usize>() as f64 / sharing.len() as f64,
            ));
        }
        all.extend(this);
    }
    if !round_sharing.is_empty() {
        let text: Vec<String> = round_sharing
            .iter()
            .map(|(p, w)| format!("{p:.1} us / {w:.2}"))
            .collect();
        println!("  placement by round (p50 of IPC adds / server workers on the client's CPU at 1 in 50 requests): {}", text.join(", "));
    }
    let col = |f: fn(&Pair) -> f64| all.iter().map(f).collect::<Vec<f64>>();
    let (i50, i99, _) = percentiles(&col(|p| p.inproc));
    let (c50, c99, _) = percentiles(&col(|p| p.rt));
    let (s50, _, _) = percentiles(&col(|p| p.planner));
    let (a50, a99, _) = percentiles(&col(|p| p.rt - p.planner));
    let (d50, _, _) = percentiles(&col(|p| p.rt - p.inproc));
    let (v50, v99, _) = percentiles(&col(|p| p.server - p.planner));
    let (t50, t99, _) = percentiles(&col(|p| p.rt - p.server));
    let n = all.len();
    // Even k: the IPC call came right after an in-process plan; odd k: right after an IPC call.
    let by_order = |first: usize| {
        p50(&all
            .iter()
            .skip(first)
            .step_by(2)
            .map(|p| p.rt - p.planner)
            .collect::<Vec<f64>>())
    };
    println!(
        "near-start joint goal, {rounds} rounds x {per_round} requests, in process and over IPC interleaved (n = {n} each):"
    );
    println!("  in-process Planner::plan p50 {i50:.1} us, p99 {i99:.1} us; over IPC round trip p50 {c50:.1} us, p99 {c99:.1} us; the planner's own time inside the server p50 {s50:.1} us");
    println!("  IPC ADDS (per request: round trip minus the planner's time in the server) p50 {a50:.1} us, p99 {a99:.1} us; over the rounds p50 min / median / max {} us (target p50 <= 10 us)", spread(&round_added));
    println!(
        "  IPC adds (difference of the p50s) {:.1} us; over the rounds min / median / max {} us; per request round trip minus the same goal in process p50 {d50:.1} us",
        c50 - i50,
        spread(&round_diff)
    );
    println!(
        "  by what the client did just before: after an in-process plan p50 {:.1} us, after an IPC call p50 {:.1} us",
        by_order(0),
        by_order(1)
    );
    println!("  of it in the server around the planner (decode, cache, answer) p50 {v50:.1} us, p99 {v99:.1} us; after the server's send (transport, polling, the client's reassembly) p50 {t50:.1} us, p99 {t99:.1} us; load average {}", load());
}

/// What the client does before each request of a variant (outside the timing).
#[derive(Debug, Clone, Copy)]
enum Gap {
    None,
    /// Plans the same goal in process.
    Plan,
    /// Busy-waits as long as a plan takes (the time without the memory traffic).
    Wait,
    /// Writes 4 MB (the caches without the allocator).
    Sweep,
    /// Allocates and frees 2,000 small blocks (the allocator without the caches).
    Frees,
}

/// The same as [`overhead_rounds`], interleaved by blocks of `block` requests (each side runs
/// with its own data in the caches, as a loop of only one of them would).
fn overhead_blocks(c: &mut Client, inproc: &InProcess, rounds: u64, per_round: u64, block: u64) {
    let start = inproc.scene.start.clone();
    let (mut inps, mut rts, mut added) = (Vec::new(), Vec::new(), Vec::new());
    let (mut round_added, mut round_diff) = (Vec::new(), Vec::new());
    for round in 0..rounds {
        let (mut ri, mut rr, mut ra) = (Vec::new(), Vec::new(), Vec::new());
        for b in 0..per_round / block {
            let ids = (0..block + 5).map(|k| round * 1_000_000 + b * 1000 + k);
            let mut ipc_block = |rr: &mut Vec<f64>, ra: &mut Vec<f64>| {
                for (j, id) in ids.clone().enumerate() {
                    let (rt, planner, _) = ipc_plan(c, &near_start_request(&start, id));
                    // The first 5 of a block warm its side up.
                    if j >= 5 {
                        rr.push(rt);
                        ra.push(rt - planner);
                    }
                }
            };
            let inproc_block = |ri: &mut Vec<f64>| {
                for (j, id) in ids.clone().enumerate() {
                    let t = inproc.plan_us(id);
                    if j >= 5 {
                        ri.push(t);
                    }
                }
            };
            if b % 2 == 0 {
                inproc_block(&mut ri);
                ipc_block(&mut rr, &mut ra);
            } else {
                ipc_block(&mut rr, &mut ra);
                inproc_block(&mut ri);
            }
        }
        round_added.push(p50(&ra));
        round_diff.push(p50(&rr) - p50(&ri));
        inps.extend(ri);
        rts.extend(rr);
        added.extend(ra);
    }
    let (i50, _, _) = percentiles(&inps);
    let (c50, _, _) = percentiles(&rts);
    let (a50, a99, _) = percentiles(&added);
    println!(
        "near-start joint goal, {rounds} rounds x {per_round} requests, interleaved by blocks of {block} (n = {} each): in-process p50 {i50:.1} us, over IPC p50 {c50:.1} us",
        inps.len()
    );
    println!("  IPC ADDS (per request) p50 {a50:.1} us, p99 {a99:.1} us; over the rounds min / median / max {} us; difference of the p50s {:.1} us, over the rounds {} us; load average {}", spread(&round_added), c50 - i50, spread(&round_diff), load());
}

/// Compares wait strategies: each variant is a server process and a client, all alive at
/// once; blocks of requests go to each in turn, so that the host's noise hits all alike.
fn compare_variants(inproc: &InProcess, rounds: u64, per_block: u64) {
    let start = &inproc.scene.start;
    let hot_client = BackoffSettings {
        hot: Duration::from_micros(100),
        ..ClientSettings::default().backoff
    };
    let hot_server = [("PROPHET_IPC_BENCH_SERVER_HOT_US", "100".to_string())];
    let servers = [
        ("2 workers", ServerProcess::spawn("v2", 2, &[])),
        ("1 worker", ServerProcess::spawn("v1", 1, &[])),
        (
            "2 busy-spinning workers (100 us)",
            ServerProcess::spawn("v2hot", 2, &hot_server),
        ),
    ];
    let mut variants: Vec<(String, Client, Gap)> = Vec::new();
    for (name, s) in &servers {
        variants.push((
            format!("{name}, yield-spinning client"),
            s.connect(None),
            Gap::None,
        ));
    }
    variants.push((
        format!("{}, busy-spinning client (100 us)", servers[0].0),
        servers[0].1.connect(Some(hot_client)),
        Gap::None,
    ));
    for (name, gap) in [
        ("plans in process", Gap::Plan),
        ("busy-waits 35 us", Gap::Wait),
        ("sweeps 4 MB", Gap::Sweep),
        ("frees 2,000 small blocks", Gap::Frees),
    ] {
        variants.push((
            format!("{}, client {name} before each request", servers[0].0),
            servers[0].1.connect(None),
            gap,
        ));
    }
    let mut sweep = vec![0u64; 1 << 19];
    let mut added = vec![Vec::new(); variants.len()];
    let mut after_send = vec![Vec::new(); variants.len()];
    let mut rounds_p50 = vec![Vec::new(); variants.len()];
    for round in 0..rounds {
        for (v, (_, c, gap)) in variants.iter_mut().enumerate() {
            let mut block = Vec::new();
            for k in 0..per_block + 10 {
                match gap {
                    Gap::None => {}
                    Gap::Plan => {
                        inproc.plan_us(k);
                    }
                    Gap::Wait => {
                        let t = Instant::now();
                        while t.elapsed() < Duration::from_micros(35) {
                            std::hint::spin_loop();
                        }
                    }
                    Gap::Sweep => {
                        for (i, x) in sweep.iter_mut().enumerate() {
                            *x = x.wrapping_add(i as u64);
                        }
                        std::hint::black_box(&sweep);
                    }
                    Gap::Frees => {
                        let blocks: Vec<Box<[u64; 6]>> =
                            (0..2000).map(|i| Box::new([i; 6])).collect();
                        drop(std::hint::black_box(blocks));
                    }
                }
                let (rt, planner, server) =
                    ipc_plan(c, &near_start_request(start, round * 1_000_000 + k));
                // The first 10 of a block wake the (by then sleeping) workers up.
                if k >= 10 {
                    block.push(rt - planner);
                    after_send[v].push(rt - server);
                }
            }
            rounds_p50[v].push(p50(&block));
            added[v].extend(block);
        }
    }
    println!("wait strategies, near-start joint goal, {rounds} rounds x {per_block} requests each, interleaved by block:");
    for (v, (name, _, _)) in variants.iter().enumerate() {
        let (a50, a99, _) = percentiles(&added[v]);
        let (t50, _, _) = percentiles(&after_send[v]);
        println!("  {name}: round trip minus the planner p50 {a50:.1} us (rounds min / median / max {}), p99 {a99:.1} us; after the server's send p50 {t50:.1} us", spread(&rounds_p50[v]));
    }
    println!("  load average {}", load());
}

/// `--profile N`: N near-start requests, each after an in-process plan of the same goal, for
/// instruction and cache-miss counts of either side under callgrind (`--toggle-collect` on
/// `*Client*call*` for this process; the server, started by hand under callgrind, through
/// `PROPHET_IPC_BENCH_SERVICE=NAME`, toggled on `*Worker*handle*`).
fn profile(inproc: &InProcess, n: u64) {
    let external = std::env::var("PROPHET_IPC_BENCH_SERVICE").ok();
    let server = external
        .is_none()
        .then(|| ServerProcess::spawn("profile", 2, &[]));
    let mut c = match (&server, external) {
        (Some(s), _) => s.connect(None),
        (None, Some(service)) => Client::connect(ClientSettings {
            service,
            ..Default::default()
        })
        .unwrap(),
        (None, None) => unreachable!(),
    };
    let mut added = Vec::new();
    for k in 0..n {
        inproc.plan_us(k);
        let (rt, planner, _) = ipc_plan(&mut c, &near_start_request(&inproc.scene.start, k));
        added.push(rt - planner);
    }
    println!(
        "{n} near-start requests after in-process plans: round trip minus the planner p50 {:.1} us",
        p50(&added)
    );
}

fn main() {
    if let Ok(service) = std::env::var("PROPHET_IPC_BENCH_SERVER") {
        run_server(service);
        return;
    }
    let quick = std::env::args().any(|a| a == "--quick");
    let variants = std::env::args().any(|a| a == "--variants");
    let test_mode =
        std::env::args().any(|a| a == "--test") || !std::env::args().any(|a| a == "--bench");
    let n: u64 = if test_mode {
        200
    } else if quick {
        5_000
    } else {
        20_000
    };
    let inproc = InProcess::new();
    let start = inproc.scene.start.clone();

    if let Some(n) = std::env::args()
        .skip_while(|a| a != "--profile")
        .nth(1)
        .and_then(|a| a.parse::<u64>().ok())
    {
        profile(&inproc, n);
        return;
    }
    if variants {
        let (rounds, per_block) = if test_mode { (2, 20) } else { (n / 1000, 500) };
        compare_variants(&inproc, rounds.max(2), per_block);
        return;
    }

    for workers in [2usize, 1] {
        let server = ServerProcess::spawn(&workers.to_string(), workers, &[]);
        let mut c = server.connect(None);
        let polling = if std::env::var_os("PROPHET_IPC_BENCH_ALL_POLL").is_some() {
            "every idle worker polls (PROPHET_IPC_BENCH_ALL_POLL)"
        } else {
            "one idle worker polls at a time"
        };
        println!("## {workers} worker(s), {polling}, load average {}", load());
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
            let (p50, p99, max) = percentiles(&rt);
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
            let (p50, p99, max) = percentiles(&rt);
            let (sp50, _, _) = percentiles(&server_plan);
            let (o50, o99, _) = percentiles(&overhead);
            let (x50, x99, _) = percentiles(&transport);
            println!("trivial plan round trip: p50 {p50:.1} us, p99 {p99:.1} us, max {max:.0} us (targets p50 <= 10 us, p99 <= 50 us); planner inside the server p50 {sp50:.1} us; round trip minus planner p50 {o50:.1} us, p99 {o99:.1} us; round trip minus in-server time (transport and polling) p50 {x50:.1} us, p99 {x99:.1} us; load average {}", load());

            // 3. What IPC adds to in-process planning of the same near-start joint goals.
            let (rounds, per_round) = if test_mode { (2, 50) } else { (20, n / 20) };
            let placement =
                std::env::var_os("PROPHET_IPC_BENCH_PLACEMENT").map(|_| server.child.id());
            overhead_rounds(&mut c, &inproc, rounds, per_round, placement);
            overhead_blocks(&mut c, &inproc, rounds, per_round, 50);
        }
        // 4. Throughput: 4 client threads, each its own client port, near-start goals.
        let per = if test_mode { 50 } else { n / 4 };
        let t0 = Instant::now();
        let threads: Vec<_> = (0..4u64)
            .map(|k| {
                let settings = server.client.clone();
                let start = start.clone();
                std::thread::spawn(move || {
                    let mut c = Client::connect(settings).unwrap();
                    for i in 0..per {
                        c.plan(&near_start_request(&start, k * 1_000_000 + i))
                            .unwrap();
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
    }
}
