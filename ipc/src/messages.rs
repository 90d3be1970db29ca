//! The wire types of the planning service: one fixed-size request and one fixed-size response
//! chunk, `#[repr(C)]` and [`ZeroCopySend`], so that a C, C++ or Python client can build them
//! from the byte layout in `docs/ipc.md` (every offset there is checked against these structs by
//! a test).
//!
//! # Layout rules
//! - Little-endian (the machine's own order: shared memory never leaves the host).
//! - Every field is naturally aligned and every gap is an explicit `_reserved` field, so the
//!   layout is the same in C, in Rust and in Python `ctypes` without packing pragmas.
//! - Strings are UTF-8, NUL-padded to the array length; a string that fills its array has no NUL.
//! - Quaternions are [x, y, z, w] (ROS order, w last) and must be unit length within 1e-6.
//! - Metres, radians, seconds.
//!
//! # Streaming of long trajectories
//! A response carries at most [`POINTS_PER_CHUNK`] trajectory points; a trajectory of `n`
//! points is sent as `ceil(n / POINTS_PER_CHUNK)` responses to the same request (iceoryx2
//! request-response streams), each repeating the header fields, with `chunk_index` counting from
//! 0 to `chunk_count - 1`. Trajectories of more than [`MAX_POINTS`] points are not sent: the
//! answer is status [`Status::TrajectoryTooLong`] with the point count in the detail text.

use iceoryx2::prelude::ZeroCopySend;

/// Version of this layout; requests of another version are answered with
/// [`Status::BadVersion`].
pub const PROTOCOL_VERSION: u32 = 1;
/// Joints per configuration (UR arms have 6, the Panda 7).
pub const MAX_DOF: usize = 8;
/// Goals per request ("any of them", as a grasp detector's ranked candidates).
pub const MAX_GOALS: usize = 16;
/// Obstacle updates per request.
pub const MAX_UPDATES: usize = 64;
/// Bytes of a scene, obstacle or joint name.
pub const NAME_LEN: usize = 64;
/// Bytes of the error kind and of the error detail text.
pub const KIND_LEN: usize = 32;
pub const DETAIL_LEN: usize = 256;
/// Bytes of the source text ("optimizer", "sampler+repair", ...).
pub const SOURCE_LEN: usize = 32;
/// Trajectory points per response chunk and chunks per answer.
pub const POINTS_PER_CHUNK: usize = 64;
pub const MAX_CHUNKS: usize = 16;
/// The longest trajectory the service sends (10.24 s at the planner's default 100 Hz).
pub const MAX_POINTS: usize = POINTS_PER_CHUNK * MAX_CHUNKS;

/// What a request asks for (`Request::kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum RequestKind {
    /// Plan from `start` to any of `goals` (after applying `updates` to the scene).
    Plan = 1,
    /// Apply `updates` to the scene and answer without planning.
    Update = 2,
    /// Answer with the server's statistics (`Response::stats`).
    Stats = 3,
}

impl RequestKind {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(RequestKind::Plan),
            2 => Some(RequestKind::Update),
            3 => Some(RequestKind::Stats),
            _ => None,
        }
    }
}

/// `Goal::kind`.
pub const GOAL_POSE: u32 = 1;
pub const GOAL_JOINTS: u32 = 2;

/// `ObstacleUpdate::op`.
pub const OP_ADD: u32 = 1;
pub const OP_MOVE: u32 = 2;
pub const OP_REMOVE: u32 = 3;

/// `ObstacleUpdate::shape` (URDF conventions: cylinders and capsules along local z).
pub const SHAPE_BOX: u32 = 1;
pub const SHAPE_SPHERE: u32 = 2;
pub const SHAPE_CYLINDER: u32 = 3;
pub const SHAPE_CAPSULE: u32 = 4;

/// `Request::flags`: use `Request::clearance` instead of the scene's clearance.
pub const FLAG_CLEARANCE: u32 = 1;

/// One goal: a TCP pose `[x, y, z, qx, qy, qz, qw]` (world frame) or a joint configuration.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("prophet::Goal")]
#[repr(C)]
pub struct Goal {
    /// [`GOAL_POSE`] or [`GOAL_JOINTS`].
    pub kind: u32,
    /// Values used: 7 for a pose, the arm's joint count for joints.
    pub count: u32,
    /// Metres and radians; 0 means the scene format's defaults (1e-3 m, 1e-2 rad).
    pub position_tolerance: f64,
    pub orientation_tolerance: f64,
    pub values: [f64; MAX_DOF],
}

impl Goal {
    pub const EMPTY: Goal = Goal {
        kind: 0,
        count: 0,
        position_tolerance: 0.0,
        orientation_tolerance: 0.0,
        values: [0.0; MAX_DOF],
    };

    /// A pose goal `[x, y, z, qx, qy, qz, qw]` with the default tolerances.
    pub fn pose(pose: [f64; 7]) -> Goal {
        let mut values = [0.0; MAX_DOF];
        values[..7].copy_from_slice(&pose);
        Goal {
            kind: GOAL_POSE,
            count: 7,
            values,
            ..Goal::EMPTY
        }
    }

    /// A joint goal; `None` when `q` has more than [`MAX_DOF`] values.
    pub fn joints(q: &[f64]) -> Option<Goal> {
        let mut values = [0.0; MAX_DOF];
        values.get_mut(..q.len())?.copy_from_slice(q);
        Some(Goal {
            kind: GOAL_JOINTS,
            count: q.len() as u32,
            values,
            ..Goal::EMPTY
        })
    }
}

/// Add, move or remove one primitive obstacle of the request's scene.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("prophet::ObstacleUpdate")]
#[repr(C)]
pub struct ObstacleUpdate {
    /// [`OP_ADD`], [`OP_MOVE`] or [`OP_REMOVE`].
    pub op: u32,
    /// For `OP_ADD`: [`SHAPE_BOX`], [`SHAPE_SPHERE`], [`SHAPE_CYLINDER`] or [`SHAPE_CAPSULE`].
    pub shape: u32,
    /// The obstacle's name (UTF-8, NUL-padded).
    pub name: [u8; NAME_LEN],
    /// World pose `[x, y, z, qx, qy, qz, qw]` (add, move).
    pub pose: [f64; 7],
    /// Box: full size x, y, z; sphere: radius; cylinder and capsule: radius, length (add).
    pub dims: [f64; 3],
}

impl ObstacleUpdate {
    pub const EMPTY: ObstacleUpdate = ObstacleUpdate {
        op: 0,
        shape: 0,
        name: [0; NAME_LEN],
        pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        dims: [0.0; 3],
    };
}

/// A request to the planning service.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("prophet::Request")]
#[repr(C)]
pub struct Request {
    /// [`PROTOCOL_VERSION`].
    pub version: u32,
    /// A [`RequestKind`] as `u32`.
    pub kind: u32,
    /// Chosen by the client; every response repeats it.
    pub id: u64,
    /// Name of a scene the server loaded (its `name` field), UTF-8, NUL-padded.
    pub scene: [u8; NAME_LEN],
    /// Joint values in `start` (0: the scene's start configuration).
    pub start_count: u32,
    pub goal_count: u32,
    pub update_count: u32,
    /// [`FLAG_CLEARANCE`].
    pub flags: u32,
    /// Planning budget in seconds (0: the server's default, 1 s).
    pub time_limit: f64,
    /// Metres, used when `flags & FLAG_CLEARANCE`; otherwise the scene's clearance.
    pub clearance: f64,
    /// Seed of the planner's random choices.
    pub seed: u64,
    pub start: [f64; MAX_DOF],
    pub goals: [Goal; MAX_GOALS],
    /// Applied to the scene, all or none, before planning; later requests see them too.
    pub updates: [ObstacleUpdate; MAX_UPDATES],
}

impl Default for Request {
    fn default() -> Self {
        Request {
            version: PROTOCOL_VERSION,
            kind: RequestKind::Plan as u32,
            id: 0,
            scene: [0; NAME_LEN],
            start_count: 0,
            goal_count: 0,
            update_count: 0,
            flags: 0,
            time_limit: 0.0,
            clearance: 0.0,
            seed: 0,
            start: [0.0; MAX_DOF],
            goals: [Goal::EMPTY; MAX_GOALS],
            updates: [ObstacleUpdate::EMPTY; MAX_UPDATES],
        }
    }
}

impl Request {
    /// A plan request for `scene` (the name is cut at [`NAME_LEN`] bytes).
    pub fn plan(id: u64, scene: &str) -> Request {
        Request {
            id,
            scene: fixed_str(scene),
            ..Default::default()
        }
    }

    /// Sets the start configuration; `false` when it has more than [`MAX_DOF`] values.
    pub fn set_start(&mut self, q: &[f64]) -> bool {
        match self.start.get_mut(..q.len()) {
            Some(dst) => {
                dst.copy_from_slice(q);
                self.start_count = q.len() as u32;
                true
            }
            None => false,
        }
    }

    /// Appends a goal; `false` when the request already has [`MAX_GOALS`].
    pub fn push_goal(&mut self, goal: Goal) -> bool {
        match self.goals.get_mut(self.goal_count as usize) {
            Some(slot) => {
                *slot = goal;
                self.goal_count += 1;
                true
            }
            None => false,
        }
    }

    /// Appends an obstacle update; `false` when the request already has [`MAX_UPDATES`].
    pub fn push_update(&mut self, update: ObstacleUpdate) -> bool {
        match self.updates.get_mut(self.update_count as usize) {
            Some(slot) => {
                *slot = update;
                self.update_count += 1;
                true
            }
            None => false,
        }
    }
}

/// How a request ended (`Response::status`). Codes below 100 mean the request was valid and
/// planned (0 solved, 1..99 no plan: exit code 1 of `prophet plan`); codes from 100 mean the
/// request was rejected before planning (exit code 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
#[non_exhaustive]
pub enum Status {
    /// Solved (plan), applied (update) or answered (stats).
    Ok = 0,
    /// The start is out of limits or closer than the clearance to something.
    InvalidStart = 1,
    /// No goal is usable (unreachable, in collision or invalid); the detail says why per goal.
    InvalidGoal = 2,
    /// No certified path within the budget.
    NoPath = 3,
    /// The trajectory has more than [`MAX_POINTS`] points.
    TrajectoryTooLong = 4,
    /// `version` is not [`PROTOCOL_VERSION`].
    BadVersion = 100,
    /// Unknown request kind, goal kind, update operation or shape.
    UnknownKind = 101,
    /// A count beyond its array (goals, updates, start or goal values).
    CountOutOfRange = 102,
    /// A NaN or infinite number.
    NotFinite = 103,
    /// A quaternion that is not unit length within 1e-6.
    NonUnitQuaternion = 104,
    /// No scene of that name is loaded.
    UnknownScene = 105,
    /// A start or joint goal whose length is not the scene's joint count.
    WrongJointCount = 106,
    /// A name that is empty or not UTF-8.
    BadName = 107,
    /// A time limit, clearance, tolerance or shape dimension out of range.
    BadValue = 108,
    /// A plan request without goals.
    NoGoals = 109,
    /// An update the scene refuses (unknown or duplicate obstacle name); none was applied.
    BadUpdate = 110,
    /// The server failed while handling the request (a bug; the server keeps serving).
    Internal = 200,
}

impl Status {
    pub const ALL: [Status; 17] = [
        Status::Ok,
        Status::InvalidStart,
        Status::InvalidGoal,
        Status::NoPath,
        Status::TrajectoryTooLong,
        Status::BadVersion,
        Status::UnknownKind,
        Status::CountOutOfRange,
        Status::NotFinite,
        Status::NonUnitQuaternion,
        Status::UnknownScene,
        Status::WrongJointCount,
        Status::BadName,
        Status::BadValue,
        Status::NoGoals,
        Status::BadUpdate,
        Status::Internal,
    ];

    pub fn from_u32(v: u32) -> Option<Status> {
        Status::ALL.into_iter().find(|s| *s as u32 == v)
    }

    /// The machine-readable name, as `prophet plan` prints it in `{"error": {"kind"}}`.
    pub fn kind(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::InvalidStart => "invalid_start",
            Status::InvalidGoal => "invalid_goal",
            Status::NoPath => "no_path",
            Status::TrajectoryTooLong => "trajectory_too_long",
            Status::BadVersion => "bad_version",
            Status::UnknownKind => "unknown_kind",
            Status::CountOutOfRange => "count_out_of_range",
            Status::NotFinite => "not_finite",
            Status::NonUnitQuaternion => "non_unit_quaternion",
            Status::UnknownScene => "unknown_scene",
            Status::WrongJointCount => "wrong_joint_count",
            Status::BadName => "bad_name",
            Status::BadValue => "bad_value",
            Status::NoGoals => "no_goals",
            Status::BadUpdate => "bad_update",
            Status::Internal => "internal",
        }
    }

    /// The exit code `prophet client` uses, as `prophet plan`: 0, 1 no plan (and internal
    /// errors), 2 bad input.
    pub fn exit_code(self) -> u8 {
        match self as u32 {
            0 => 0,
            100..=199 => 2,
            _ => 1,
        }
    }
}

/// One sample of the timed trajectory (radians, rad/s, rad/s^2, seconds); values beyond
/// `Response::dof` are 0.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("prophet::TrajectoryPoint")]
#[repr(C)]
pub struct TrajectoryPoint {
    pub positions: [f64; MAX_DOF],
    pub velocities: [f64; MAX_DOF],
    pub accelerations: [f64; MAX_DOF],
    pub time_from_start: f64,
}

impl TrajectoryPoint {
    pub const ZERO: TrajectoryPoint = TrajectoryPoint {
        positions: [0.0; MAX_DOF],
        velocities: [0.0; MAX_DOF],
        accelerations: [0.0; MAX_DOF],
        time_from_start: 0.0,
    };
}

/// Wall-clock time of each planning stage, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("prophet::Timings")]
#[repr(C)]
pub struct Timings {
    pub validate_us: f64,
    pub ik_us: f64,
    pub path_us: f64,
    pub certify_us: f64,
    pub timing_us: f64,
    /// The planner's total (`planning_time_us` of the trajectory report).
    pub total_us: f64,
    /// From the server's receipt of the request to the first response chunk's send.
    pub server_us: f64,
}

/// The server's counters since it started (answer to a [`RequestKind::Stats`] request).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("prophet::Stats")]
#[repr(C)]
pub struct Stats {
    /// Requests answered, by outcome.
    pub requests: u64,
    pub solved: u64,
    /// Valid plan requests without a plan (status 1..99).
    pub no_plan: u64,
    /// Rejected requests (status >= 100).
    pub rejected: u64,
    pub updates: u64,
    pub internal_errors: u64,
    /// Worker threads and loaded scenes.
    pub workers: u32,
    pub scenes: u32,
    /// Time in the server per answered request (receipt to send), microseconds, over the last
    /// 4096 requests.
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub latency_max_us: f64,
    pub uptime_s: f64,
}

/// One response chunk (see the module doc for streaming).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("prophet::Response")]
#[repr(C)]
pub struct Response {
    pub version: u32,
    /// A [`Status`] as `u32`.
    pub status: u32,
    /// The request's id.
    pub id: u64,
    /// The request's kind.
    pub kind: u32,
    pub chunk_index: u16,
    pub chunk_count: u16,
    /// Points of the whole trajectory, and of this chunk (starting at `first_point`).
    pub point_count: u32,
    pub chunk_points: u32,
    pub first_point: u32,
    /// Joint count of the arm.
    pub dof: u32,
    /// Which of the request's goals was reached (-1 when none).
    pub goal_index: i32,
    /// Joint-goal candidates the planner tried, and waypoints of the certified geometric path.
    pub candidates: u32,
    pub waypoints: u32,
    /// Status [`Status::InvalidGoal`] only: why each goal could not be used, two bits per
    /// goal ([`GoalFailureKind::of`]); 0 in every other answer.
    pub goal_failures: u32,
    /// Smallest exact clearance along the certified trajectory (m; NaN when none).
    pub min_clearance: f64,
    /// Trajectory duration (s).
    pub duration: f64,
    pub timings: Timings,
    pub stats: Stats,
    /// "optimizer", "sampler", "policy", with "+repair" when the QP repaired the path.
    pub source: [u8; SOURCE_LEN],
    /// Machine-readable status name ([`Status::kind`]).
    pub error_kind: [u8; KIND_LEN],
    /// For people: why a request failed (which field, which goal), UTF-8, NUL-padded.
    pub detail: [u8; DETAIL_LEN],
    /// The arm's joint names, chain order.
    pub joint_names: [[u8; NAME_LEN]; MAX_DOF],
    pub points: [TrajectoryPoint; POINTS_PER_CHUNK],
}

impl Default for Response {
    fn default() -> Self {
        Response {
            version: PROTOCOL_VERSION,
            status: 0,
            id: 0,
            kind: 0,
            chunk_index: 0,
            chunk_count: 1,
            point_count: 0,
            chunk_points: 0,
            first_point: 0,
            dof: 0,
            goal_index: -1,
            candidates: 0,
            waypoints: 0,
            goal_failures: 0,
            min_clearance: f64::NAN,
            duration: 0.0,
            timings: Timings::default(),
            stats: Stats::default(),
            source: [0; SOURCE_LEN],
            error_kind: [0; KIND_LEN],
            detail: [0; DETAIL_LEN],
            joint_names: [[0; NAME_LEN]; MAX_DOF],
            points: [TrajectoryPoint::ZERO; POINTS_PER_CHUNK],
        }
    }
}

/// `s` as a NUL-padded array, cut at `N` bytes on a character boundary.
pub fn fixed_str<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = s.len().min(N);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&s.as_bytes()[..end]);
    out
}

/// Why one goal of an `invalid_goal` answer could not be used, as `Response::goal_failures`
/// carries it: two bits per goal, goal `i` in bits `2i` and `2i + 1` (16 goals fill the 32
/// bits), 0 when no reason is given (a server older than the field sent 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum GoalFailureKind {
    /// No IK solution within the joint limits.
    Unreachable = 1,
    /// Every IK solution (or the joint goal) is closer than the clearance to something.
    InCollision = 2,
    /// A joint goal outside the joint limits or of the wrong length.
    Invalid = 3,
}

impl GoalFailureKind {
    /// Goal `goal`'s reason in a `goal_failures` word (`None` beyond goal 15 or when 0).
    pub fn of(goal_failures: u32, goal: usize) -> Option<GoalFailureKind> {
        if goal >= MAX_GOALS {
            return None;
        }
        match (goal_failures >> (2 * goal)) & 0b11 {
            1 => Some(GoalFailureKind::Unreachable),
            2 => Some(GoalFailureKind::InCollision),
            3 => Some(GoalFailureKind::Invalid),
            _ => None,
        }
    }

    /// The word for goals `0, 1, ...` with these reasons (those beyond goal 15 are dropped).
    pub fn word(kinds: impl IntoIterator<Item = Option<GoalFailureKind>>) -> u32 {
        kinds
            .into_iter()
            .take(MAX_GOALS)
            .enumerate()
            .fold(0, |w, (i, k)| w | (k.map_or(0, |k| k as u32) << (2 * i)))
    }

    /// A short machine-readable name.
    pub fn kind(self) -> &'static str {
        match self {
            GoalFailureKind::Unreachable => "unreachable",
            GoalFailureKind::InCollision => "in_collision",
            GoalFailureKind::Invalid => "invalid",
        }
    }
}

/// The text of a NUL-padded array; `None` when it is not UTF-8.
pub fn read_str(bytes: &[u8]) -> Option<&str> {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    std::str::from_utf8(&bytes[..end]).ok()
}

/// One row of the byte layout: struct, field, offset, size (bytes).
pub type LayoutRow = (&'static str, &'static str, usize, usize);

macro_rules! rows {
    ($t:ty, $name:literal, [$($f:ident),* $(,)?]) => {{
        fn size_of_field<T, F>(_: impl Fn(&T) -> &F) -> usize { std::mem::size_of::<F>() }
        vec![$(($name, stringify!($f), std::mem::offset_of!($t, $f), size_of_field(|x: &$t| &x.$f))),*]
    }};
}

/// The layout of every wire struct, as documented in `docs/ipc.md` (a test compares the two).
pub fn layout() -> Vec<LayoutRow> {
    let mut v = Vec::new();
    v.extend(rows!(
        Goal,
        "Goal",
        [
            kind,
            count,
            position_tolerance,
            orientation_tolerance,
            values
        ]
    ));
    v.extend(rows!(
        ObstacleUpdate,
        "ObstacleUpdate",
        [op, shape, name, pose, dims]
    ));
    v.extend(rows!(
        Request,
        "Request",
        [
            version,
            kind,
            id,
            scene,
            start_count,
            goal_count,
            update_count,
            flags,
            time_limit,
            clearance,
            seed,
            start,
            goals,
            updates
        ]
    ));
    v.extend(rows!(
        TrajectoryPoint,
        "TrajectoryPoint",
        [positions, velocities, accelerations, time_from_start]
    ));
    v.extend(rows!(
        Timings,
        "Timings",
        [
            validate_us,
            ik_us,
            path_us,
            certify_us,
            timing_us,
            total_us,
            server_us
        ]
    ));
    v.extend(rows!(
        Stats,
        "Stats",
        [
            requests,
            solved,
            no_plan,
            rejected,
            updates,
            internal_errors,
            workers,
            scenes,
            latency_p50_us,
            latency_p99_us,
            latency_max_us,
            uptime_s
        ]
    ));
    v.extend(rows!(
        Response,
        "Response",
        [
            version,
            status,
            id,
            kind,
            chunk_index,
            chunk_count,
            point_count,
            chunk_points,
            first_point,
            dof,
            goal_index,
            candidates,
            waypoints,
            goal_failures,
            min_clearance,
            duration,
            timings,
            stats,
            source,
            error_kind,
            detail,
            joint_names,
            points
        ]
    ));
    v
}

/// Size of every wire struct (bytes): the last row of the documented tables.
pub fn sizes() -> Vec<(&'static str, usize)> {
    use std::mem::size_of;
    vec![
        ("Goal", size_of::<Goal>()),
        ("ObstacleUpdate", size_of::<ObstacleUpdate>()),
        ("Request", size_of::<Request>()),
        ("TrajectoryPoint", size_of::<TrajectoryPoint>()),
        ("Timings", size_of::<Timings>()),
        ("Stats", size_of::<Stats>()),
        ("Response", size_of::<Response>()),
    ]
}
