//! The client library: [`Client::plan`] sends a [`Request`] and waits (up to a timeout) for the
//! streamed answer, reassembled into a [`Trajectory`]. The client opens the service itself, so
//! it may start before the server; when no server is connected, or the server goes away before
//! answering (a restart), it sends the request again until the timeout.

use std::mem::MaybeUninit;
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client as Port;
use iceoryx2::prelude::{ipc, NodeBuilder};
use iceoryx2::request_mut_uninit::RequestMutUninit;
use serde_json::{json, Value};

use crate::backoff::{Backoff, BackoffSettings};
use crate::messages::{
    read_str, GoalFailureKind, Request, RequestKind, Response, Stats, Status, Timings,
    TrajectoryPoint, MAX_CHUNKS, MAX_DOF, MAX_POINTS, NAME_LEN, POINTS_PER_CHUNK, PROTOCOL_VERSION,
};
use crate::service::{open_or_create, PlanService, ServiceError, DEFAULT_SERVICE};

type Svc = ipc::Service;

/// A request sample loaned from the client port, not yet written.
type Loan = RequestMutUninit<Svc, MaybeUninit<Request>, (), Response, ()>;
/// An answered request and the last sample of its answer, kept until the next request is sent.
type Answered = (
    PendingResponse<Svc, Request, (), Response, ()>,
    iceoryx2::response::Response<Svc, Response, ()>,
);

/// Settings of a [`Client`].
#[derive(Debug, Clone, PartialEq)]
pub struct ClientSettings {
    /// Service name (default "prophet/plan").
    pub service: String,
    /// How long one call may take, resends included (default 10 s).
    pub timeout: Duration,
    /// Pause before resending when no server is connected (default 10 ms).
    pub retry_interval: Duration,
    /// How the client polls for the answer.
    pub backoff: BackoffSettings,
    /// While waiting this long without an answer, look for a dead server (default 250 ms).
    pub dead_server_check: Duration,
}

impl Default for ClientSettings {
    fn default() -> Self {
        ClientSettings {
            service: DEFAULT_SERVICE.to_string(),
            timeout: Duration::from_secs(10),
            retry_interval: Duration::from_millis(10),
            // Plans take 50 us to a few ms: spin through the common case (the server's
            // defaults), then poll every 200 us at most, so that a long plan is not overslept
            // by much.
            backoff: BackoffSettings {
                max_sleep: Duration::from_micros(200),
                ..BackoffSettings::default()
            },
            dead_server_check: Duration::from_millis(250),
        }
    }
}

/// The longest [`ClientSettings::timeout`] accepted: a day (a call's deadline is an instant
/// that far off, and an instant cannot be arbitrarily far off).
pub const MAX_TIMEOUT: Duration = Duration::from_secs(86_400);

impl ClientSettings {
    pub fn validate(&self) -> Result<(), String> {
        if self.timeout.is_zero()
            || self.retry_interval.is_zero()
            || self.dead_server_check.is_zero()
        {
            return Err("timeout, retry_interval and dead_server_check must be positive".into());
        }
        if self.timeout > MAX_TIMEOUT {
            return Err(format!(
                "timeout must be at most {} s",
                MAX_TIMEOUT.as_secs()
            ));
        }
        self.backoff.validate()
    }
}

/// Why a call did not return an answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ClientError {
    #[error("invalid client settings: {0}")]
    Settings(String),
    #[error(transparent)]
    Service(#[from] ServiceError),
    #[error("cannot send request {id}: {message}")]
    Send { id: u64, message: String },
    #[error("no answer to request {id} within {after:?}{}", if *.server_seen { "" } else { " (no server connected)" })]
    Timeout {
        id: u64,
        after: Duration,
        server_seen: bool,
    },
    /// The server answered with an error status (the request was invalid, or no plan exists).
    #[error("{}: {detail}", status.kind())]
    Rejected {
        status: Status,
        detail: String,
        /// Status `invalid_goal`: each goal's reason, as [`Reply::goal_failures`].
        goal_failures: u32,
    },
    #[error("malformed answer to request {id}: {message}")]
    Protocol { id: u64, message: String },
}

impl ClientError {
    /// A short machine-readable name (the status's kind for rejections).
    pub fn kind(&self) -> &'static str {
        match self {
            ClientError::Settings(_) => "invalid_settings",
            ClientError::Service(e) => e.kind(),
            ClientError::Send { .. } => "send_failed",
            ClientError::Timeout { .. } => "timeout",
            ClientError::Rejected { status, .. } => status.kind(),
            ClientError::Protocol { .. } => "protocol_error",
        }
    }

    /// The exit code of `prophet client`: 1 no plan (and no answer), 2 bad input.
    pub fn exit_code(&self) -> u8 {
        match self {
            ClientError::Rejected { status, .. } => status.exit_code(),
            ClientError::Settings(_) => 2,
            ClientError::Service(ServiceError::BadName { .. }) => 2,
            _ => 1,
        }
    }
}

/// A whole answer: the first chunk's header fields and every chunk's points.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    pub id: u64,
    pub status: Status,
    pub detail: String,
    /// Status `invalid_goal`: each goal's reason, two bits per goal (see
    /// [`Reply::goal_failure`]).
    pub goal_failures: u32,
    pub goal_index: Option<usize>,
    pub candidates: u32,
    pub waypoints: u32,
    pub min_clearance: f64,
    pub duration: f64,
    pub timings: Timings,
    pub stats: Stats,
    pub source: String,
    pub joint_names: Arc<[String]>,
    pub dof: usize,
    pub points: Vec<TrajectoryPoint>,
}

impl Reply {
    /// Why goal `goal` could not be used (status `invalid_goal`; `None` otherwise or when
    /// the server gave no reason).
    pub fn goal_failure(&self, goal: usize) -> Option<GoalFailureKind> {
        GoalFailureKind::of(self.goal_failures, goal)
    }
}

/// One point of a [`Trajectory`] (radians, rad/s, rad/s^2, seconds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point<'a> {
    pub positions: &'a [f64],
    pub velocities: &'a [f64],
    pub accelerations: &'a [f64],
    pub time_from_start: f64,
}

/// A certified, timed trajectory from the service. The points are kept as they came over the
/// wire (one allocation for all of them, no per-point vectors); [`Trajectory::point`] views
/// one with `dof` values per field.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub id: u64,
    pub joint_names: Arc<[String]>,
    /// Joints of the arm: the values of each wire point used (those beyond are 0).
    pub dof: usize,
    pub points: Vec<TrajectoryPoint>,
    /// Index into the request's goals.
    pub goal_index: usize,
    pub source: String,
    pub min_clearance: f64,
    pub duration: f64,
    pub timings: Timings,
    pub candidates: u32,
    pub waypoints: u32,
}

impl Trajectory {
    fn from_reply(r: Reply) -> Trajectory {
        Trajectory {
            id: r.id,
            joint_names: r.joint_names,
            dof: r.dof.min(MAX_DOF),
            points: r.points,
            goal_index: r.goal_index.unwrap_or(0),
            source: r.source,
            min_clearance: r.min_clearance,
            duration: r.duration,
            timings: r.timings,
            candidates: r.candidates,
            waypoints: r.waypoints,
        }
    }

    /// Point `i` with `dof` values per field; `None` beyond the last.
    pub fn point(&self, i: usize) -> Option<Point<'_>> {
        let p = self.points.get(i)?;
        let dof = self.dof;
        Some(Point {
            positions: &p.positions[..dof],
            velocities: &p.velocities[..dof],
            accelerations: &p.accelerations[..dof],
            time_from_start: p.time_from_start,
        })
    }

    /// Every point, in order (see [`Trajectory::point`]).
    pub fn iter(&self) -> impl Iterator<Item = Point<'_>> + '_ {
        (0..self.points.len()).filter_map(|i| self.point(i))
    }

    /// The trajectory file (`prophet.trajectory/1`) with the report `prophet plan` writes.
    pub fn to_json(&self) -> Value {
        let t = &self.timings;
        json!({
            "format": "prophet.trajectory/1",
            "joint_names": &*self.joint_names,
            "points": self.iter().map(|p| json!({
                "positions": p.positions, "velocities": p.velocities,
                "accelerations": p.accelerations, "time_from_start": p.time_from_start}))
                .collect::<Vec<_>>(),
            "goal_index": self.goal_index,
            "report": {
                "source": self.source,
                "min_clearance": self.min_clearance,
                "planning_time_us": t.total_us,
                "stages": {"validate_us": t.validate_us, "ik_us": t.ik_us, "path_us": t.path_us,
                           "certify_us": t.certify_us, "timing_us": t.timing_us},
                "duration_s": self.duration,
                "waypoints": self.waypoints,
                "goal_candidates": self.candidates,
                "server_us": t.server_us,
                "request_id": self.id,
            }
        })
    }
}

/// A connection to the planning service.
pub struct Client {
    /// The last answer's final sample and its request, released just after the next request is
    /// sent (or with the client): the release is bookkeeping in shared memory that the server's
    /// side also touches, which would otherwise come between the answer and the caller (keeping
    /// them took 0.1-0.7 us off a round trip here). Declared first, so that it is dropped
    /// before the port.
    answered: Option<Answered>,
    settings: ClientSettings,
    port: Port<Svc, Request, (), Response, ()>,
    _service: PlanService<Svc>,
    node: Node<Svc>,
    /// The buffer the next answer's points are assembled in. It is allocated after the
    /// request is sent, while the server works on it, not once the answer is there: a large
    /// allocation after the caller freed many small blocks makes glibc merge them all first
    /// (`malloc_consolidate`), which took a few microseconds off the round trip after an
    /// in-process plan (docs/PERFORMANCE.md, service section).
    spare: Vec<TrajectoryPoint>,
    /// The sample the next request is written into, loaned while this one waited for its
    /// answer: a loan is bookkeeping in shared memory that the server's side also touches
    /// (about 0.3 us here, twice that when the host places the two cores far apart), and it
    /// would otherwise come between the caller and the send.
    next: Option<Loan>,
    /// The last answer's joint names, shared with the next answers that repeat them.
    names: JointNames,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client")
            .field("service", &self.settings.service)
            .finish_non_exhaustive()
    }
}

impl Client {
    /// Opens (or creates) the service and a client port.
    pub fn connect(settings: ClientSettings) -> Result<Client, ClientError> {
        settings.validate().map_err(ClientError::Settings)?;
        crate::service::init_iceoryx_logging();
        let node = NodeBuilder::new()
            .create::<Svc>()
            .map_err(|e| ServiceError::Node(format!("{e:?}")))?;
        let service = open_or_create(&node, &settings.service)?;
        let port = service
            .client_builder()
            .create()
            .map_err(|e| ServiceError::Port {
                port: "client",
                name: settings.service.clone(),
                message: format!("{e:?}"),
            })?;
        Ok(Client {
            answered: None,
            settings,
            port,
            _service: service,
            node,
            spare: Vec::new(),
            next: None,
            names: JointNames::default(),
        })
    }

    pub fn settings(&self) -> &ClientSettings {
        &self.settings
    }

    /// Plans: the certified trajectory, or why not ([`ClientError::Rejected`] carries the
    /// status: invalid start or goals, no path, or a malformed request).
    pub fn plan(&mut self, request: &Request) -> Result<Trajectory, ClientError> {
        let reply = self.call(request)?;
        if reply.status != Status::Ok {
            return Err(ClientError::Rejected {
                status: reply.status,
                detail: reply.detail,
                goal_failures: reply.goal_failures,
            });
        }
        Ok(Trajectory::from_reply(reply))
    }

    /// Applies the request's obstacle updates to its scene (the request's kind is set to
    /// [`RequestKind::Update`]).
    pub fn update(&mut self, request: &Request) -> Result<(), ClientError> {
        let mut r = *request;
        r.kind = RequestKind::Update as u32;
        let reply = self.call(&r)?;
        match reply.status {
            Status::Ok => Ok(()),
            status => Err(ClientError::Rejected {
                status,
                detail: reply.detail,
                goal_failures: reply.goal_failures,
            }),
        }
    }

    /// The server's statistics.
    pub fn stats(&mut self, id: u64) -> Result<Stats, ClientError> {
        let r = Request {
            id,
            kind: RequestKind::Stats as u32,
            ..Default::default()
        };
        Ok(self.call(&r)?.stats)
    }

    /// Sends `request` as it is and returns the whole answer, whatever its status.
    pub fn call(&mut self, request: &Request) -> Result<Reply, ClientError> {
        let id = request.id;
        let start = Instant::now();
        let deadline = start + self.settings.timeout;
        let mut server_seen = false;
        loop {
            let loaned = match self.next.take() {
                Some(l) => l,
                None => self.port.loan_uninit().map_err(|e| ClientError::Send {
                    id,
                    message: format!("{e:?}"),
                })?,
            };
            let pending = loaned
                .write_payload(*request)
                .send()
                .map_err(|e| ClientError::Send {
                    id,
                    message: format!("{e:?}"),
                })?;
            // The previous answer's samples, now that this request is on its way.
            self.answered = None;
            if pending.number_of_server_connections() > 0 {
                server_seen = true;
                if self.spare.capacity() < POINTS_PER_CHUNK {
                    self.spare = Vec::with_capacity(POINTS_PER_CHUNK);
                }
                // A failed loan is only a missed head start: the next call loans again and
                // reports the error then.
                if self.next.is_none() {
                    self.next = self.port.loan_uninit().ok();
                }
                let mut backoff = Backoff::new(self.settings.backoff);
                let mut answer: Option<Assembly> = None;
                let mut last_cleanup = Instant::now();
                loop {
                    let mut progressed = false;
                    while let Some(resp) = pending.receive().map_err(|e| ClientError::Protocol {
                        id,
                        message: format!("receive: {e:?}"),
                    })? {
                        progressed = true;
                        let r: &Response = resp.payload();
                        let chunk =
                            Assembly::feed(&mut answer, id, r, &mut self.spare, &mut self.names);
                        if let Some(reply) = chunk? {
                            self.answered = Some((pending, resp));
                            return Ok(reply);
                        }
                    }
                    if progressed {
                        backoff.reset();
                    } else if !pending.is_connected() && !pending.has_response() {
                        // The server dropped the request without (a whole) answer: it went
                        // away. Send again to whichever server is there.
                        break;
                    }
                    if Instant::now() >= deadline {
                        return Err(ClientError::Timeout {
                            id,
                            after: start.elapsed(),
                            server_seen,
                        });
                    }
                    // A server that died (killed, crashed) never closes its side: removing
                    // dead nodes' resources disconnects the request, which is then resent.
                    if last_cleanup.elapsed() >= self.settings.dead_server_check {
                        last_cleanup = Instant::now();
                        self.node.try_cleanup_dead_nodes();
                    }
                    backoff.wait();
                }
            }
            drop(pending);
            if Instant::now() + self.settings.retry_interval >= deadline {
                return Err(ClientError::Timeout {
                    id,
                    after: start.elapsed(),
                    server_seen,
                });
            }
            std::thread::sleep(self.settings.retry_interval);
        }
    }
}

fn protocol(id: u64, message: impl Into<String>) -> ClientError {
    ClientError::Protocol {
        id,
        message: message.into(),
    }
}

/// The joint names of the last answer, as they came over the wire and as strings: every answer
/// of a server repeats the same names, which are then shared rather than allocated again.
#[derive(Debug, Default)]
struct JointNames {
    wire: Vec<[u8; NAME_LEN]>,
    names: Arc<[String]>,
}

impl JointNames {
    fn of(&mut self, wire: &[[u8; NAME_LEN]]) -> Arc<[String]> {
        if self.wire.as_slice() != wire {
            self.wire = wire.to_vec();
            self.names = wire
                .iter()
                .map(|n| read_str(n).unwrap_or("").to_string())
                .collect();
        }
        Arc::clone(&self.names)
    }
}

/// An answer being reassembled from its chunks (header fields from the first chunk that
/// arrived; every chunk repeats them).
struct Assembly {
    reply: Reply,
    chunk_count: usize,
    /// Bit `i`: chunk `i` arrived (at most [`MAX_CHUNKS`] = 16 chunks).
    seen: u32,
    received: usize,
    points_received: usize,
    /// Points of the whole answer (`reply.points` grows to it as chunks arrive).
    total: usize,
}

impl Assembly {
    /// Adds chunk `r` to the answer being assembled (started by the first chunk that
    /// arrives); the whole answer once its last chunk is in.
    fn feed(
        answer: &mut Option<Assembly>,
        id: u64,
        r: &Response,
        spare: &mut Vec<TrajectoryPoint>,
        names: &mut JointNames,
    ) -> Result<Option<Reply>, ClientError> {
        let done = match answer {
            None => {
                let a = Assembly::first(id, r, spare, names)?;
                let done = a.is_complete();
                *answer = Some(a);
                done
            }
            Some(a) => a.add(id, r)?,
        };
        Ok(if done {
            answer.take().map(Assembly::finish)
        } else {
            None
        })
    }

    /// The answer started from its first chunk; its points go into `spare` (taken when the
    /// answer has points).
    fn first(
        id: u64,
        r: &Response,
        spare: &mut Vec<TrajectoryPoint>,
        names: &mut JointNames,
    ) -> Result<Assembly, ClientError> {
        check_chunk(id, r)?;
        let n = r.point_count as usize;
        let points = if n == 0 {
            Vec::new()
        } else {
            let mut points = std::mem::take(spare);
            points.clear();
            // One allocation for a long answer, not one per doubling as its chunks come in.
            points.reserve(n);
            points
        };
        let status = Status::from_u32(r.status)
            .ok_or_else(|| protocol(id, format!("unknown status {}", r.status)))?;
        let dof = r.dof as usize;
        let mut a = Assembly {
            reply: Reply {
                id,
                status,
                detail: read_str(&r.detail).unwrap_or("").to_string(),
                goal_failures: r.goal_failures,
                goal_index: usize::try_from(r.goal_index).ok(),
                candidates: r.candidates,
                waypoints: r.waypoints,
                min_clearance: r.min_clearance,
                duration: r.duration,
                timings: r.timings,
                stats: r.stats,
                source: read_str(&r.source).unwrap_or("").to_string(),
                joint_names: names.of(&r.joint_names[..dof]),
                dof,
                points,
            },
            chunk_count: r.chunk_count as usize,
            seen: 0,
            received: 0,
            points_received: 0,
            total: n,
        };
        a.add(id, r)?;
        Ok(a)
    }

    /// Adds a chunk; true when the answer is complete.
    fn add(&mut self, id: u64, r: &Response) -> Result<bool, ClientError> {
        check_chunk(id, r)?;
        let (index, first, n) = (
            r.chunk_index as usize,
            r.first_point as usize,
            r.chunk_points as usize,
        );
        if r.chunk_count as usize != self.chunk_count
            || r.point_count as usize != self.total
            || self.seen & (1 << index) != 0
            || first + n > self.total
        {
            return Err(protocol(
                id,
                format!("inconsistent chunk {index} of {}", self.chunk_count),
            ));
        }
        self.seen |= 1 << index;
        self.received += 1;
        self.points_received += n;
        // Chunks come in order, so each one is appended (no zeroed buffer to copy over);
        // one that comes early leaves a zeroed gap that its predecessors fill.
        let (points, chunk) = (&mut self.reply.points, &r.points[..n]);
        if points.len() < first {
            points.resize(first, TrajectoryPoint::ZERO);
        }
        let overlap = (points.len() - first).min(n);
        points[first..first + overlap].copy_from_slice(&chunk[..overlap]);
        points.extend_from_slice(&chunk[overlap..]);
        if self.is_complete()
            && (self.points_received != self.total || self.reply.points.len() != self.total)
        {
            return Err(protocol(
                id,
                format!("{} points of {}", self.points_received, self.total),
            ));
        }
        Ok(self.is_complete())
    }

    fn is_complete(&self) -> bool {
        self.received == self.chunk_count
    }

    fn finish(self) -> Reply {
        self.reply
    }
}

fn check_chunk(id: u64, r: &Response) -> Result<(), ClientError> {
    if r.version != PROTOCOL_VERSION {
        return Err(protocol(id, format!("version {}", r.version)));
    }
    if r.id != id {
        return Err(protocol(id, format!("answer carries id {}", r.id)));
    }
    let count = r.chunk_count as usize;
    if count == 0 || count > MAX_CHUNKS || r.chunk_index as usize >= count {
        return Err(protocol(
            id,
            format!("chunk {} of {}", r.chunk_index, count),
        ));
    }
    if r.dof as usize > MAX_DOF
        || r.chunk_points as usize > POINTS_PER_CHUNK
        || r.point_count as usize > MAX_POINTS
    {
        return Err(protocol(id, "dof or points beyond capacity"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timeouts_beyond_a_day_are_refused() {
        let with = |timeout| ClientSettings {
            timeout,
            ..ClientSettings::default()
        };
        assert_eq!(with(MAX_TIMEOUT).validate(), Ok(()));
        for bad in [
            Duration::ZERO,
            MAX_TIMEOUT + Duration::from_nanos(1),
            Duration::MAX,
        ] {
            assert!(
                with(bad).validate().unwrap_err().contains("timeout"),
                "{bad:?}"
            );
        }
    }

    /// Chunk `index` of an answer of `total` points whose point `i` has time `i`, as a server
    /// sends it.
    fn chunk(total: usize, index: usize) -> Box<Response> {
        let mut r = Box::<Response>::default();
        r.id = 7;
        r.dof = 2;
        r.joint_names[0] = crate::messages::fixed_str("a");
        r.joint_names[1] = crate::messages::fixed_str("b");
        r.point_count = total as u32;
        r.chunk_count = total.div_ceil(POINTS_PER_CHUNK) as u16;
        r.chunk_index = index as u16;
        let first = index * POINTS_PER_CHUNK;
        let n = (total - first).min(POINTS_PER_CHUNK);
        r.first_point = first as u32;
        r.chunk_points = n as u32;
        for (k, p) in r.points[..n].iter_mut().enumerate() {
            p.time_from_start = (first + k) as f64;
            p.positions[0] = (first + k) as f64 * 0.5;
        }
        r
    }

    fn assemble(total: usize, order: &[usize]) -> Result<Reply, ClientError> {
        let (mut spare, mut names) = (Vec::new(), JointNames::default());
        let mut answer: Option<Assembly> = None;
        for &index in order {
            let r = chunk(total, index);
            if let Some(reply) = Assembly::feed(&mut answer, 7, &r, &mut spare, &mut names)? {
                return Ok(reply);
            }
        }
        Err(protocol(7, "incomplete"))
    }

    #[test]
    fn chunks_in_any_order_give_every_point_in_its_place() {
        let total = 3 * POINTS_PER_CHUNK + 5;
        for order in [[0, 1, 2, 3], [3, 2, 1, 0], [2, 0, 3, 1], [1, 3, 0, 2]] {
            let reply = assemble(total, &order).unwrap();
            assert_eq!(reply.points.len(), total, "{order:?}");
            for (i, p) in reply.points.iter().enumerate() {
                assert_eq!(p.time_from_start, i as f64, "{order:?}");
                assert_eq!(p.positions[0], i as f64 * 0.5, "{order:?}");
            }
            assert_eq!(&*reply.joint_names, ["a", "b"]);
        }
    }

    #[test]
    fn a_repeated_chunk_is_a_protocol_error() {
        let total = 2 * POINTS_PER_CHUNK;
        assert!(matches!(
            assemble(total, &[1, 1, 0]),
            Err(ClientError::Protocol { .. })
        ));
    }

    #[test]
    fn joint_names_are_shared_while_they_stay_the_same_and_read_again_when_they_change() {
        let mut names = JointNames::default();
        let wire = |a: &str| {
            [
                crate::messages::fixed_str(a),
                crate::messages::fixed_str("b"),
            ]
        };
        let first = names.of(&wire("a"));
        let again = names.of(&wire("a"));
        assert!(Arc::ptr_eq(&first, &again));
        let other = names.of(&wire("c"));
        assert_eq!(&*other, ["c", "b"]);
        assert_eq!(&*names.of(&wire("c")[..1]), ["c"]);
    }
}
