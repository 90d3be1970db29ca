//! Validation of a wire [`Request`] into typed values, before any planning: version, kinds,
//! counts, finiteness, unit quaternions, names, option ranges (the server answers each failure
//! with its own [`Status`] and keeps serving).

use std::time::Duration;

use nalgebra::Isometry3;
use prophet_ik::pose::pose_from_slice;
use prophet_ik::Number;
use prophet_ik::PoseError;
use prophet_safety::scene::{
    beyond_max_coordinate, Goal as SceneGoal, GoalTarget, DEFAULT_ORIENTATION_TOLERANCE,
    DEFAULT_POSITION_TOLERANCE, MAX_COORDINATE,
};
use prophet_safety::shape::ShapeSpec;

use crate::messages::{
    read_str, Request, RequestKind, Status, FLAG_CLEARANCE, GOAL_JOINTS, GOAL_POSE, MAX_DOF,
    MAX_GOALS, MAX_UPDATES, OP_ADD, OP_MOVE, OP_REMOVE, PROTOCOL_VERSION, SHAPE_BOX, SHAPE_CAPSULE,
    SHAPE_CYLINDER, SHAPE_SPHERE,
};

/// The longest planning budget a request may ask for (seconds).
pub const MAX_TIME_LIMIT_S: f64 = 60.0;

/// Why a request was rejected before planning. `field` names the offending field as in
/// `docs/ipc.md` (`goals[3].values[4]`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RequestError {
    #[error("version {got} is not the server's protocol version {PROTOCOL_VERSION}")]
    BadVersion { got: u32 },
    #[error("{field}: unknown value {value}")]
    UnknownKind { field: String, value: u32 },
    #[error("{field}: {count} is more than the maximum {max}")]
    CountOutOfRange {
        field: String,
        count: u32,
        max: usize,
    },
    #[error("{field}: {value} is not finite")]
    NotFinite { field: String, value: f64 },
    #[error("{field}: quaternion of norm {norm} is not unit length within 1e-6")]
    NonUnitQuaternion { field: String, norm: f64 },
    #[error("no scene named {name:?} is loaded")]
    UnknownScene { name: String },
    #[error("{field}: {got} joint values, the arm has {expected}")]
    WrongJointCount {
        field: String,
        got: usize,
        expected: usize,
    },
    #[error("{field}: {message}")]
    BadName { field: String, message: String },
    #[error("{field}: {message}")]
    BadValue { field: String, message: String },
    #[error("a plan request needs at least one goal")]
    NoGoals,
    #[error("update {index}: {message} (no update of this request was applied)")]
    BadUpdate { index: usize, message: String },
}

impl RequestError {
    /// The status code the server answers with.
    pub fn status(&self) -> Status {
        match self {
            RequestError::BadVersion { .. } => Status::BadVersion,
            RequestError::UnknownKind { .. } => Status::UnknownKind,
            RequestError::CountOutOfRange { .. } => Status::CountOutOfRange,
            RequestError::NotFinite { .. } => Status::NotFinite,
            RequestError::NonUnitQuaternion { .. } => Status::NonUnitQuaternion,
            RequestError::UnknownScene { .. } => Status::UnknownScene,
            RequestError::WrongJointCount { .. } => Status::WrongJointCount,
            RequestError::BadName { .. } => Status::BadName,
            RequestError::BadValue { .. } => Status::BadValue,
            RequestError::NoGoals => Status::NoGoals,
            RequestError::BadUpdate { .. } => Status::BadUpdate,
        }
    }

    /// A short machine-readable name (the status's kind).
    pub fn kind(&self) -> &'static str {
        self.status().kind()
    }
}

/// One validated obstacle update.
#[derive(Debug, Clone, PartialEq)]
pub enum Update {
    Add {
        name: String,
        pose: Isometry3<f64>,
        shape: ShapeSpec,
    },
    Move {
        name: String,
        pose: Isometry3<f64>,
    },
    Remove {
        name: String,
    },
}

/// A request whose every field was checked (except what needs the scene: joint counts).
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded {
    pub kind: RequestKind,
    pub id: u64,
    pub scene: String,
    /// `None`: the scene's start.
    pub start: Option<Vec<f64>>,
    pub goals: Vec<SceneGoal>,
    pub updates: Vec<Update>,
    /// `None`: the server's default.
    pub time_limit: Option<Duration>,
    /// `None`: the scene's clearance.
    pub clearance: Option<f64>,
    pub seed: u64,
}

fn finite(field: impl Fn() -> String, v: &[f64]) -> Result<(), RequestError> {
    match v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        Some((i, &value)) => Err(RequestError::NotFinite {
            field: format!("{}[{i}]", field()),
            value,
        }),
        None => Ok(()),
    }
}

/// Positions and sizes: within [`MAX_COORDINATE`] of zero, as in a scene file.
fn within_max_coordinate(field: impl Fn() -> String, v: &[f64]) -> Result<(), RequestError> {
    match v.iter().enumerate().find(|(_, x)| x.abs() > MAX_COORDINATE) {
        Some((i, &x)) => Err(RequestError::BadValue {
            field: if v.len() > 1 {
                format!("{}[{i}]", field())
            } else {
                field()
            },
            message: beyond_max_coordinate(x),
        }),
        None => Ok(()),
    }
}

fn count(field: &str, count: u32, max: usize) -> Result<usize, RequestError> {
    if count as usize > max {
        return Err(RequestError::CountOutOfRange {
            field: field.into(),
            count,
            max,
        });
    }
    Ok(count as usize)
}

fn pose(field: impl Fn() -> String, v: &[f64; 7]) -> Result<Isometry3<f64>, RequestError> {
    finite(&field, v)?;
    within_max_coordinate(&field, &v[..3])?;
    pose_from_slice(v).map_err(|e| match e {
        PoseError::NotUnitQuaternion { norm, .. } => RequestError::NonUnitQuaternion {
            field: field(),
            norm,
        },
        other => RequestError::BadValue {
            field: field(),
            message: other.to_string(),
        },
    })
}

fn name(field: impl Fn() -> String, bytes: &[u8]) -> Result<String, RequestError> {
    match read_str(bytes) {
        None => Err(RequestError::BadName {
            field: field(),
            message: "not UTF-8".into(),
        }),
        Some("") => Err(RequestError::BadName {
            field: field(),
            message: "empty".into(),
        }),
        Some(s) => Ok(s.to_string()),
    }
}

fn positive(field: impl Fn() -> String, v: f64, allow_zero: bool) -> Result<f64, RequestError> {
    if !v.is_finite() {
        return Err(RequestError::NotFinite {
            field: field(),
            value: v,
        });
    }
    if v < 0.0 || (v == 0.0 && !allow_zero) {
        return Err(RequestError::BadValue {
            field: field(),
            message: format!(
                "{} must be {}",
                Number(v),
                if allow_zero {
                    "non-negative"
                } else {
                    "positive"
                }
            ),
        });
    }
    Ok(v)
}

/// Checks every field of `r` that does not need the scene.
pub fn decode(r: &Request) -> Result<Decoded, RequestError> {
    if r.version != PROTOCOL_VERSION {
        return Err(RequestError::BadVersion { got: r.version });
    }
    let kind = RequestKind::from_u32(r.kind).ok_or(RequestError::UnknownKind {
        field: "kind".into(),
        value: r.kind,
    })?;
    let mut d = Decoded {
        kind,
        id: r.id,
        scene: String::new(),
        start: None,
        goals: Vec::new(),
        updates: Vec::new(),
        time_limit: None,
        clearance: None,
        seed: r.seed,
    };
    if kind == RequestKind::Stats {
        return Ok(d);
    }
    d.scene = name(|| "scene".into(), &r.scene)?;
    let n_updates = count("update_count", r.update_count, MAX_UPDATES)?;
    for (i, u) in r.updates[..n_updates].iter().enumerate() {
        let f = |s: &str| format!("updates[{i}].{s}");
        let obstacle = name(|| f("name"), &u.name)?;
        d.updates.push(match u.op {
            OP_ADD => {
                let p = pose(|| f("pose"), &u.pose)?;
                let dim = |k: usize, zero_ok: bool| {
                    let field = || f(&format!("dims[{k}]"));
                    let v = positive(field, u.dims[k], zero_ok)?;
                    within_max_coordinate(field, &[v]).map(|()| v)
                };
                let shape = match u.shape {
                    SHAPE_BOX => ShapeSpec::Box {
                        size: [dim(0, false)?, dim(1, false)?, dim(2, false)?],
                    },
                    SHAPE_SPHERE => ShapeSpec::Sphere {
                        radius: dim(0, false)?,
                    },
                    SHAPE_CYLINDER => ShapeSpec::Cylinder {
                        radius: dim(0, false)?,
                        length: dim(1, false)?,
                    },
                    SHAPE_CAPSULE => ShapeSpec::Capsule {
                        radius: dim(0, false)?,
                        length: dim(1, true)?,
                    },
                    value => {
                        return Err(RequestError::UnknownKind {
                            field: f("shape"),
                            value,
                        })
                    }
                };
                Update::Add {
                    name: obstacle,
                    pose: p,
                    shape,
                }
            }
            OP_MOVE => Update::Move {
                name: obstacle,
                pose: pose(|| f("pose"), &u.pose)?,
            },
            OP_REMOVE => Update::Remove { name: obstacle },
            value => {
                return Err(RequestError::UnknownKind {
                    field: f("op"),
                    value,
                })
            }
        });
    }
    if kind == RequestKind::Update {
        return Ok(d);
    }
    let n_start = count("start_count", r.start_count, MAX_DOF)?;
    if n_start > 0 {
        let q = &r.start[..n_start];
        finite(|| "start".into(), q)?;
        d.start = Some(q.to_vec());
    }
    let n_goals = count("goal_count", r.goal_count, MAX_GOALS)?;
    if n_goals == 0 {
        return Err(RequestError::NoGoals);
    }
    for (i, g) in r.goals[..n_goals].iter().enumerate() {
        let f = |s: &str| format!("goals[{i}].{s}");
        let tol = |v: f64, default: f64, s: &str| -> Result<f64, RequestError> {
            let v = positive(|| f(s), v, true)?;
            Ok(if v == 0.0 { default } else { v })
        };
        let position_tolerance = tol(
            g.position_tolerance,
            DEFAULT_POSITION_TOLERANCE,
            "position_tolerance",
        )?;
        let orientation_tolerance = tol(
            g.orientation_tolerance,
            DEFAULT_ORIENTATION_TOLERANCE,
            "orientation_tolerance",
        )?;
        let target = match g.kind {
            GOAL_POSE => {
                if g.count != 7 {
                    return Err(RequestError::BadValue {
                        field: f("count"),
                        message: format!("a pose goal has 7 values, not {}", g.count),
                    });
                }
                let mut v = [0.0; 7];
                v.copy_from_slice(&g.values[..7]);
                GoalTarget::Pose(pose(|| f("values"), &v)?)
            }
            GOAL_JOINTS => {
                let n = count(&f("count"), g.count, MAX_DOF)?;
                let q = &g.values[..n];
                finite(|| f("values"), q)?;
                GoalTarget::Joints(q.to_vec())
            }
            value => {
                return Err(RequestError::UnknownKind {
                    field: f("kind"),
                    value,
                })
            }
        };
        d.goals.push(SceneGoal {
            target,
            position_tolerance,
            orientation_tolerance,
        });
    }
    if r.time_limit != 0.0 {
        let t = positive(|| "time_limit".into(), r.time_limit, false)?;
        if t > MAX_TIME_LIMIT_S {
            return Err(RequestError::BadValue {
                field: "time_limit".into(),
                message: format!(
                    "{} s is more than the maximum {MAX_TIME_LIMIT_S} s",
                    Number(t)
                ),
            });
        }
        // A positive number below a nanosecond would become a zero budget.
        if t < 1e-9 {
            return Err(RequestError::BadValue {
                field: "time_limit".into(),
                message: format!("{} s is shorter than the minimum 1e-9 s", Number(t)),
            });
        }
        d.time_limit = Some(Duration::from_secs_f64(t));
    }
    if r.flags & FLAG_CLEARANCE != 0 {
        d.clearance = Some(positive(|| "clearance".into(), r.clearance, true)?);
    }
    if r.flags & !FLAG_CLEARANCE != 0 {
        return Err(RequestError::UnknownKind {
            field: "flags".into(),
            value: r.flags,
        });
    }
    Ok(d)
}

/// Checks the joint counts of a decoded plan request against an arm of `dof` joints.
pub fn check_joint_counts(d: &Decoded, dof: usize) -> Result<(), RequestError> {
    if let Some(q) = &d.start {
        if q.len() != dof {
            return Err(RequestError::WrongJointCount {
                field: "start".into(),
                got: q.len(),
                expected: dof,
            });
        }
    }
    for (i, g) in d.goals.iter().enumerate() {
        if let GoalTarget::Joints(q) = &g.target {
            if q.len() != dof {
                return Err(RequestError::WrongJointCount {
                    field: format!("goals[{i}].values"),
                    got: q.len(),
                    expected: dof,
                });
            }
        }
    }
    Ok(())
}
