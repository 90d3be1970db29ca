//! The planning server: one iceoryx2 server port shared by a pool of worker threads, each of
//! which receives a request, validates it, plans it against the current snapshot of its scene
//! and streams the answer back. The main thread watches for SIGINT / SIGTERM (through the
//! iceoryx2 node) and cleans up the resources of dead nodes (crashed clients or servers) once a
//! second.
//!
//! # Behaviour
//! - Every request gets exactly one answer (one or more chunks of the same id), unless its
//!   client is gone by then; malformed requests get a typed error status, a panic while planning
//!   gets [`Status::Internal`]; the worker carries on either way.
//! - Waiting: at most one idle worker polls the port (`turn.rs` says why and
//!   how); the others sleep until requests wait for them.
//! - Shutdown: on a termination signal or [`ServerHandle::stop`], workers stop after answering
//!   every request already received by the port.
//! - The learned policy plugs in through [`PlannerFactory`]: the factory builds each worker's
//!   planners (the default one builds `Planner::new`; a policy factory adds
//!   `with_first_source(policy)`).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::{ipc_threadsafe, NodeBuilder, NodeName};
use prophet_ik::Chain;
use prophet_planner::pipeline::{sources_text, GoalFailure};
use prophet_planner::{PlanError, PlanResult, PlanStatus, Planner, PlannerSettings};
use tracing::{debug, info, warn};

use crate::backoff::{Backoff, BackoffSettings};
use crate::decode::{check_joint_counts, decode, Decoded, RequestError};
use crate::messages::{
    fixed_str, GoalFailureKind, Request, RequestKind, Response, Stats, Status, Timings, KIND_LEN,
    MAX_DOF, MAX_POINTS, NAME_LEN, POINTS_PER_CHUNK, SOURCE_LEN,
};
use crate::scenes::SceneRegistry;
use crate::service::{open_or_create, ServiceError, DEFAULT_SERVICE};
use crate::stats::ServerStats;
use crate::turn::PollTurn;

type Svc = ipc_threadsafe::Service;
type PlanServer = Server<Svc, Request, (), Response, ()>;
type Active = ActiveRequest<Svc, Request, (), Response, ()>;

/// Builds the planners of the workers (one per scene, time limit and seed).
pub trait PlannerFactory: Send + Sync + std::fmt::Debug {
    fn planner(&self, chain: &Chain, settings: PlannerSettings) -> Result<Planner, PlanError>;
}

/// The pipeline's default sources (optimiser, then sampler).
#[derive(Debug, Clone, Copy, Default)]
pub struct DefaultPlanners;

impl PlannerFactory for DefaultPlanners {
    fn planner(&self, chain: &Chain, settings: PlannerSettings) -> Result<Planner, PlanError> {
        Planner::new(chain, settings)
    }
}

/// Settings of the server.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerSettings {
    /// iceoryx2 service name (default [`DEFAULT_SERVICE`], "prophet/plan").
    pub service: String,
    /// Worker threads (default 0: one per core, `std::thread::available_parallelism`).
    pub workers: usize,
    /// The planner settings; a request's time limit and seed replace `time_limit` and `seed`.
    pub planner: PlannerSettings,
    /// How idle workers poll the port.
    pub backoff: BackoffSettings,
    /// Every idle worker polls the port, instead of one at a time (default false: one holds
    /// the turn, the others sleep; `turn.rs` says why). For comparisons.
    pub all_workers_poll: bool,
    /// How often the main thread looks for dead nodes to clean up (default 1 s).
    pub cleanup_interval: Duration,
}

impl Default for ServerSettings {
    fn default() -> Self {
        ServerSettings {
            service: DEFAULT_SERVICE.to_string(),
            workers: 0,
            planner: PlannerSettings::default(),
            backoff: BackoffSettings::default(),
            all_workers_poll: false,
            cleanup_interval: Duration::from_secs(1),
        }
    }
}

impl ServerSettings {
    pub fn validate(&self) -> Result<(), String> {
        self.planner.validate()?;
        self.backoff.validate()?;
        if self.cleanup_interval.is_zero() {
            return Err("cleanup_interval must be positive".into());
        }
        Ok(())
    }

    /// The worker count: `workers`, or the cores when 0.
    pub fn worker_count(&self) -> usize {
        if self.workers > 0 {
            self.workers
        } else {
            std::thread::available_parallelism().map_or(2, |n| n.get())
        }
    }
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServeError {
    #[error("invalid server settings: {0}")]
    Settings(String),
    #[error("no scenes loaded")]
    NoScenes,
    #[error(transparent)]
    Service(#[from] ServiceError),
}

impl ServeError {
    pub fn kind(&self) -> &'static str {
        match self {
            ServeError::Settings(_) => "invalid_settings",
            ServeError::NoScenes => "no_scenes",
            ServeError::Service(e) => e.kind(),
        }
    }
}

/// A running server (see [`ServerHandle::spawn`]).
#[derive(Debug)]
pub struct ServerHandle {
    stop: Arc<AtomicBool>,
    main: Option<JoinHandle<Stats>>,
}

impl ServerHandle {
    /// Starts a server on its own threads (for tests, benchmarks and embedding).
    pub fn spawn(
        settings: ServerSettings,
        registry: Arc<SceneRegistry>,
        factory: Arc<dyn PlannerFactory>,
    ) -> Result<ServerHandle, ServeError> {
        let stop = Arc::new(AtomicBool::new(false));
        let ready = std::sync::mpsc::channel();
        let s = stop.clone();
        let main = std::thread::Builder::new()
            .name("prophet-serve".into())
            .spawn(move || {
                let mut tx = Some(ready.0);
                match serve_with(&settings, registry, factory, s, &mut tx) {
                    Ok(stats) => stats,
                    Err(e) => {
                        if let Some(tx) = tx {
                            let _ = tx.send(Err(e));
                        }
                        Stats::default()
                    }
                }
            })
            .expect("spawn the server thread");
        match ready.1.recv() {
            Ok(Ok(())) => Ok(ServerHandle {
                stop,
                main: Some(main),
            }),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(ServeError::Settings("the server thread ended early".into())),
        }
    }

    /// Stops the server after the requests already received; returns its final statistics.
    pub fn stop(mut self) -> Stats {
        self.stop.store(true, Ordering::SeqCst);
        self.main
            .take()
            .map(|h| h.join().unwrap_or_default())
            .unwrap_or_default()
    }
}

impl Drop for ServerHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.main.take() {
            let _ = h.join();
        }
    }
}

/// Serves until SIGINT or SIGTERM; returns the final statistics.
pub fn serve(
    settings: &ServerSettings,
    registry: Arc<SceneRegistry>,
    factory: Arc<dyn PlannerFactory>,
) -> Result<Stats, ServeError> {
    serve_with(
        settings,
        registry,
        factory,
        Arc::new(AtomicBool::new(false)),
        &mut None,
    )
}

type Ready = Option<std::sync::mpsc::Sender<Result<(), ServeError>>>;

fn serve_with(
    settings: &ServerSettings,
    registry: Arc<SceneRegistry>,
    factory: Arc<dyn PlannerFactory>,
    stop: Arc<AtomicBool>,
    ready: &mut Ready,
) -> Result<Stats, ServeError> {
    settings.validate().map_err(ServeError::Settings)?;
    if registry.is_empty() {
        return Err(ServeError::NoScenes);
    }
    crate::service::init_iceoryx_logging();
    let node_name = NodeName::new("prophet-serve").expect("valid node name");
    let node = NodeBuilder::new()
        .name(&node_name)
        .create::<Svc>()
        .map_err(|e| ServiceError::Node(format!("{e:?}")))?;
    let service = open_or_create(&node, &settings.service)?;
    let server: Arc<PlanServer> =
        Arc::new(
            service
                .server_builder()
                .create()
                .map_err(|e| ServiceError::Port {
                    port: "server",
                    name: settings.service.clone(),
                    message: format!("{e:?}"),
                })?,
        );
    let workers = settings.worker_count();
    let stats = Arc::new(ServerStats::new(workers, registry.len()));
    let turn = Arc::new(PollTurn::default());
    info!(service = %settings.service, workers, scenes = ?registry.names(), "prophet serve: ready");
    let handles: Vec<JoinHandle<()>> = (0..workers)
        .map(|i| {
            let w = Worker {
                server: server.clone(),
                registry: registry.clone(),
                factory: factory.clone(),
                stats: stats.clone(),
                stop: stop.clone(),
                settings: settings.clone(),
                turn: turn.clone(),
                planners: Vec::new(),
                blank: Box::default(),
                answered: None,
            };
            std::thread::Builder::new()
                .name(format!("prophet-worker-{i}"))
                .spawn(move || w.run())
                .expect("spawn a worker")
        })
        .collect();
    if let Some(tx) = ready.take() {
        let _ = tx.send(Ok(()));
    }
    let mut last_cleanup = Instant::now();
    while !stop.load(Ordering::SeqCst) {
        if node.wait(Duration::from_millis(10)).is_err() {
            info!("prophet serve: termination signal, finishing the requests in hand");
            break;
        }
        if last_cleanup.elapsed() >= settings.cleanup_interval {
            last_cleanup = Instant::now();
            let c = node.try_cleanup_dead_nodes();
            if c.cleanups > 0 || c.failed_cleanups > 0 {
                info!(
                    cleaned = c.cleanups,
                    failed = c.failed_cleanups,
                    "prophet serve: removed the resources of dead nodes"
                );
            }
        }
    }
    stop.store(true, Ordering::SeqCst);
    for h in handles {
        if h.join().is_err() {
            warn!("prophet serve: a worker thread panicked outside a request");
        }
    }
    let s = stats.snapshot();
    info!(
        requests = s.requests,
        solved = s.solved,
        no_plan = s.no_plan,
        rejected = s.rejected,
        updates = s.updates,
        internal_errors = s.internal_errors,
        p50_us = s.latency_p50_us,
        p99_us = s.latency_p99_us,
        "prophet serve: stopped"
    );
    Ok(s)
}

/// What a request is answered with.
#[derive(Debug)]
enum Answer {
    Rejected(RequestError),
    Updated,
    Stats(Stats),
    Planned {
        /// Index into the worker's planner cache (for the response template).
        planner: usize,
        result: Box<PlanResult>,
    },
    Internal(String),
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct PlannerKey {
    scene: String,
    time_limit: Duration,
    seed: u64,
}

/// Bound of each worker's planner cache (cleared when full).
const MAX_CACHED_PLANNERS: usize = 64;

/// A cached planner, and the response every chunk of its answers starts from (version, `dof`
/// and the joint names filled in once, everything else as [`Response::default`]).
struct Cached {
    key: PlannerKey,
    planner: Planner,
    template: Box<Response>,
}

struct Worker {
    server: Arc<PlanServer>,
    registry: Arc<SceneRegistry>,
    factory: Arc<dyn PlannerFactory>,
    stats: Arc<ServerStats>,
    stop: Arc<AtomicBool>,
    settings: ServerSettings,
    /// Which worker polls the port.
    turn: Arc<PollTurn>,
    /// Searched in order (a server usually has one entry per scene): no key is built, hashed
    /// or allocated per request.
    planners: Vec<Cached>,
    /// The response answers without a trajectory start from.
    blank: Box<Response>,
    /// The last answer, dropped once the port has no request waiting: freeing a plan's result
    /// (the vectors of its trajectory points, about 14,000 instructions for 27 points under
    /// callgrind) would otherwise delay the next request.
    answered: Option<Answer>,
}

impl Worker {
    /// Polls the port while this worker holds the [`PollTurn`], sleeps as a follower while
    /// another one does (see the module doc of [`crate::turn`]).
    fn run(mut self) {
        let mut backoff = Backoff::new(self.settings.backoff);
        let (first_nap, max_nap) = (
            self.settings.backoff.first_sleep,
            self.settings.backoff.max_sleep,
        );
        // How long a follower sleeps before it looks at the port itself: short after requests
        // were seen waiting (several clients), doubling up to `max_sleep` while none are.
        let mut nap = first_nap;
        // Without the turn every worker leads all the time.
        let shared = !self.settings.all_workers_poll;
        let mut leading = !shared || self.turn.try_take();
        loop {
            if !leading {
                // Idle: free the last answer now.
                self.answered = None;
                if !self.turn.is_held()
                    && self.server.has_requests().unwrap_or(false)
                    && self.turn.try_take()
                {
                    leading = true;
                    nap = first_nap;
                    backoff.reset();
                    continue;
                }
                if self.stop.load(Ordering::SeqCst) {
                    break;
                }
                self.turn.sleep(nap);
                nap = (nap * 2).min(max_nap);
                continue;
            }
            match self.server.receive() {
                Ok(Some(active)) => {
                    // Hand the port over before the work; with more requests waiting, wake a
                    // follower to take the next one meanwhile.
                    if shared {
                        self.turn.give_up();
                        if self.server.has_requests().unwrap_or(false) {
                            self.turn.wake_one();
                        }
                    }
                    self.handle(active);
                    backoff.reset();
                    leading = !shared || self.turn.try_take();
                    if !leading {
                        // Another worker took the port meanwhile: several clients are active.
                        nap = first_nap;
                    }
                    // A client polling on this core gets the answer now rather than when this
                    // worker next polls. The counters are recorded by then (a stats request
                    // right after sees this answer), and the turn is taken back first: a
                    // follower that runs now does not find it free with the client's next
                    // request waiting and take over the port.
                    std::thread::yield_now();
                }
                Ok(None) => {
                    if self.answered.take().is_some() {
                        continue;
                    }
                    if self.stop.load(Ordering::SeqCst) {
                        self.turn.give_up();
                        break;
                    }
                    backoff.wait();
                }
                Err(e) => {
                    warn!(error = ?e, "prophet serve: receive failed");
                    if self.stop.load(Ordering::SeqCst) {
                        self.turn.give_up();
                        break;
                    }
                    backoff.wait();
                }
            }
        }
    }

    fn handle(&mut self, active: Active) {
        let t0 = Instant::now();
        let request: &Request = active.payload();
        let (id, kind) = (request.id, request.kind);
        let answer = match catch_unwind(AssertUnwindSafe(|| self.answer(request))) {
            Ok(a) => a,
            Err(panic) => {
                let msg = panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "panic".into());
                warn!(id, message = %msg, "prophet serve: request handler panicked");
                Answer::Internal(msg)
            }
        };
        let template = match &answer {
            Answer::Planned { planner, .. } => &self.planners[*planner].template,
            _ => &self.blank,
        };
        let status = send(&active, id, kind, &answer, template, t0);
        let latency = t0.elapsed();
        self.stats.record(
            status,
            kind == RequestKind::Update as u32,
            kind == RequestKind::Plan as u32,
            latency,
        );
        debug!(
            id,
            kind,
            status = status.kind(),
            us = latency.as_secs_f64() * 1e6,
            "answered"
        );
        self.answered = Some(answer);
    }

    fn answer(&mut self, request: &Request) -> Answer {
        let d = match decode(request) {
            Ok(d) => d,
            Err(e) => return Answer::Rejected(e),
        };
        match d.kind {
            RequestKind::Stats => Answer::Stats(self.stats.snapshot()),
            RequestKind::Update => match self.registry.apply(&d.scene, d.id, &d.updates) {
                Ok(s) => {
                    info!(scene = %d.scene, revision = s.revision, updates = d.updates.len(), "scene updated");
                    Answer::Updated
                }
                Err(e) => Answer::Rejected(e),
            },
            RequestKind::Plan => match self.plan(&d) {
                Ok(a) => a,
                Err(e) => Answer::Rejected(e),
            },
        }
    }

    fn plan(&mut self, d: &Decoded) -> Result<Answer, RequestError> {
        let snapshot = if d.updates.is_empty() {
            self.registry
                .get(&d.scene)
                .ok_or_else(|| RequestError::UnknownScene {
                    name: d.scene.clone(),
                })?
        } else {
            self.registry.apply(&d.scene, d.id, &d.updates)?
        };
        check_joint_counts(d, snapshot.world.dof())?;
        let time_limit = d.time_limit.unwrap_or(self.settings.planner.time_limit);
        let found = self.planners.iter().position(|c| {
            c.key.scene == d.scene && c.key.time_limit == time_limit && c.key.seed == d.seed
        });
        let index = match found {
            Some(i) => i,
            None => {
                if self.planners.len() >= MAX_CACHED_PLANNERS {
                    self.planners.clear();
                }
                let settings = PlannerSettings {
                    time_limit,
                    seed: d.seed,
                    ..self.settings.planner.clone()
                };
                let chain = snapshot.world.chain();
                let planner =
                    self.factory
                        .planner(chain, settings)
                        .map_err(|e| RequestError::BadValue {
                            field: "time_limit".into(),
                            message: e.to_string(),
                        })?;
                let mut template = Box::<Response>::default();
                template.dof = chain.dof().min(MAX_DOF) as u32;
                for (k, name) in chain.joint_names().iter().take(MAX_DOF).enumerate() {
                    template.joint_names[k] = fixed_str(name);
                }
                self.planners.push(Cached {
                    key: PlannerKey {
                        scene: d.scene.clone(),
                        time_limit,
                        seed: d.seed,
                    },
                    planner,
                    template,
                });
                self.planners.len() - 1
            }
        };
        let planner = &self.planners[index].planner;
        let start = d.start.as_deref().unwrap_or(&snapshot.scene.start);
        let margin = d.clearance.unwrap_or(snapshot.scene.clearance);
        let result = planner
            .plan(&snapshot.world, start, &d.goals, margin)
            .map_err(|e| match e {
                PlanError::ClearanceAboveSelfLimit { clearance, limit } => RequestError::BadValue {
                    field: "clearance".into(),
                    message: format!(
                        "{clearance:?} m is more than {limit:?} m, the clearance scene {:?} certifies between the robot's own links; load the scene with a clearance of at least {clearance:?} m",
                        d.scene
                    ),
                },
                e => RequestError::BadValue {
                    field: "request".into(),
                    message: e.to_string(),
                },
            })?;
        Ok(Answer::Planned {
            planner: index,
            result: Box::new(result),
        })
    }
}

fn failure_text(i: usize, f: &GoalFailure) -> String {
    match f {
        GoalFailure::Unreachable {
            position_error,
            rotation_error,
        } => format!(
            "goal {i}: unreachable (position error {position_error:.3} m, rotation error {rotation_error:.3} rad)"
        ),
        GoalFailure::InCollision { pair, distance, .. } => format!(
            "goal {i}: in collision ({} - {} at {distance:.4} m)",
            pair.0, pair.1
        ),
        GoalFailure::Invalid { message } => format!("goal {i}: invalid ({message})"),
        other => format!("goal {i}: {other:?}"),
    }
}

fn failure_kind(f: &GoalFailure) -> Option<GoalFailureKind> {
    match f {
        GoalFailure::Unreachable { .. } => Some(GoalFailureKind::Unreachable),
        GoalFailure::InCollision { .. } => Some(GoalFailureKind::InCollision),
        GoalFailure::Invalid { .. } => Some(GoalFailureKind::Invalid),
        _ => None,
    }
}

/// The status and detail of an answer, and the trajectory when solved.
fn outcome(answer: &Answer) -> (Status, String) {
    match answer {
        Answer::Rejected(e) => (e.status(), e.to_string()),
        Answer::Updated | Answer::Stats(_) => (Status::Ok, String::new()),
        Answer::Internal(m) => (Status::Internal, m.clone()),
        Answer::Planned { result, .. } => {
            match &result.status {
                PlanStatus::Solved => {
                    let n = result.trajectory.as_ref().map_or(0, |t| t.points.len());
                    if n > MAX_POINTS {
                        (
                        Status::TrajectoryTooLong,
                        format!("the trajectory has {n} points, the service sends at most {MAX_POINTS}"),
                    )
                    } else {
                        (Status::Ok, String::new())
                    }
                }
                PlanStatus::InvalidStart { message } => (Status::InvalidStart, message.clone()),
                PlanStatus::InvalidGoal { failures } => (
                    Status::InvalidGoal,
                    failures
                        .iter()
                        .enumerate()
                        .map(|(i, f)| failure_text(i, f))
                        .collect::<Vec<_>>()
                        .join("; "),
                ),
                PlanStatus::NoPath { tried } => (
                    Status::NoPath,
                    format!(
                        "no certified path within the budget; {}",
                        sources_text(tried, &result.skipped)
                    ),
                ),
                other => (Status::Internal, format!("unknown plan status {other:?}")),
            }
        }
    }
}

/// Streams the answer; returns its status. Every chunk is written into its loaned
/// shared-memory sample: first a copy of `template` (the whole struct has to be initialised and
/// the crate denies `unsafe`, so one copy of it is the floor), then the header fields and this
/// chunk's points in place.
fn send(
    active: &Active,
    id: u64,
    kind: u32,
    answer: &Answer,
    template: &Response,
    t0: Instant,
) -> Status {
    let (status, detail) = outcome(answer);
    let error_kind: [u8; KIND_LEN] = fixed_str(if status == Status::Ok {
        ""
    } else {
        status.kind()
    });
    let fill_header = |r: &mut Response| {
        r.status = status as u32;
        r.id = id;
        r.kind = kind;
        r.error_kind = error_kind;
        if !detail.is_empty() {
            r.detail = fixed_str(&detail);
        }
    };
    let solved = match answer {
        Answer::Planned { result, .. } if status == Status::Ok => Some(result),
        _ => None,
    };
    let Some(result) = solved else {
        let Ok(r) = active.loan_uninit() else {
            debug!(id, "client gone before the answer");
            return status;
        };
        let mut r = r.write_payload(*template);
        fill_header(&mut r);
        r.dof = 0;
        r.joint_names = [[0; NAME_LEN]; MAX_DOF];
        if let Answer::Stats(s) = answer {
            r.stats = *s;
        }
        if let Answer::Planned { result, .. } = answer {
            r.timings = timings(result, t0);
            r.candidates = result.candidates as u32;
            if let PlanStatus::InvalidGoal { failures } = &result.status {
                r.goal_failures = GoalFailureKind::word(failures.iter().map(failure_kind));
            }
        }
        if let Err(e) = r.send() {
            debug!(id, error = ?e, "answer not delivered");
        }
        return status;
    };
    let traj = result
        .trajectory
        .as_ref()
        .expect("solved plans carry a trajectory");
    let dof = (template.dof as usize).min(MAX_DOF);
    let n = traj.points.len();
    let chunks = n.div_ceil(POINTS_PER_CHUNK).max(1);
    let source: [u8; SOURCE_LEN] = fixed_str(result.source.as_deref().unwrap_or(""));
    let mut tm = timings(result, t0);
    for c in 0..chunks {
        let Ok(r) = active.loan_uninit() else {
            debug!(id, chunk = c, "client gone during the answer");
            return status;
        };
        let mut r = r.write_payload(*template);
        fill_header(&mut r);
        r.chunk_index = c as u16;
        r.chunk_count = chunks as u16;
        r.point_count = n as u32;
        r.first_point = (c * POINTS_PER_CHUNK) as u32;
        r.goal_index = result.goal_index.map_or(-1, |g| g as i32);
        r.candidates = result.candidates as u32;
        r.waypoints = result.path.as_ref().map_or(0, Vec::len) as u32;
        r.min_clearance = result.min_clearance.unwrap_or(f64::NAN);
        r.duration = traj.duration();
        r.source = source;
        let points =
            &traj.points[(c * POINTS_PER_CHUNK).min(n)..((c + 1) * POINTS_PER_CHUNK).min(n)];
        r.chunk_points = points.len() as u32;
        // The template's points are zero: only the used joints of the used points are written.
        for (dst, p) in r.points.iter_mut().zip(points) {
            dst.positions[..dof].copy_from_slice(&p.positions[..dof]);
            dst.velocities[..dof].copy_from_slice(&p.velocities[..dof]);
            dst.accelerations[..dof].copy_from_slice(&p.accelerations[..dof]);
            dst.time_from_start = p.time;
        }
        if c == 0 {
            tm.server_us = t0.elapsed().as_secs_f64() * 1e6;
        }
        r.timings = tm;
        if let Err(e) = r.send() {
            debug!(id, error = ?e, "answer not delivered");
            return status;
        }
    }
    status
}

fn timings(result: &PlanResult, t0: Instant) -> Timings {
    let us = |d: Duration| d.as_secs_f64() * 1e6;
    let t = &result.timings;
    Timings {
        validate_us: us(t.validate),
        ik_us: us(t.ik),
        path_us: us(t.path),
        certify_us: us(t.certify),
        timing_us: us(t.timing),
        total_us: us(t.total),
        server_us: us(t0.elapsed()),
    }
}
