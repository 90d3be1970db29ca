//! Certification of a geometric path or a timed trajectory: joint limits, velocity and
//! acceleration limits (when timed), and a certified collision check of every straight segment.
//! Returns the first violation in path order. Also [`check_files`], what `prophet check` runs.
//!
//! # Limits checked
//! - Position limits at every point (a straight segment between two points within the joint box
//!   stays within it).
//! - With timing: each segment's joint velocity `dq / dt`, the given `velocities` and
//!   `accelerations` of every point, against the URDF's limits (infinite limits never fail).

use std::path::Path;

use prophet_ik::Number;
use serde_json::{json, Value};

use crate::clearance::Witness;
use crate::collision_model::Body;
use crate::scene::{Scene, SceneError};
use crate::segment::SegmentCheck;
use crate::trajectory::{Trajectory, TrajectoryError};
use crate::world::{CollisionWorld, SafetyError};

/// Proof that a path is safe.
#[derive(Debug, Clone, PartialEq)]
pub struct Certificate {
    /// Smallest exact distance met while certifying (m; an upper bound of the true minimum, which
    /// is certified to be at least the margin); infinite when nothing came into range.
    pub min_clearance: f64,
    /// Its pair, and the segment and segment parameter where it was met.
    pub witness: Option<Witness>,
    pub segment: usize,
    pub t: f64,
}

/// What was violated.
#[derive(Debug, Clone, PartialEq)]
pub enum ViolationKind {
    /// A configuration of the segment (from `t_start` to `t_end`, segment parameter) comes
    /// closer than the margin.
    Collision {
        witness: Witness,
        t_start: f64,
        t_end: f64,
    },
    PositionLimit {
        joint: String,
        position: f64,
        min: f64,
        max: f64,
    },
    VelocityLimit {
        joint: String,
        velocity: f64,
        limit: f64,
    },
    AccelerationLimit {
        joint: String,
        acceleration: f64,
        limit: f64,
    },
}

/// The first violation of a path: segment index (point index for limits at a point), time from
/// start when timed.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    pub segment: usize,
    pub time: Option<f64>,
    pub kind: ViolationKind,
}

impl Violation {
    /// A short machine-readable name.
    pub fn kind_name(&self) -> &'static str {
        match self.kind {
            ViolationKind::Collision { .. } => "collision",
            ViolationKind::PositionLimit { .. } => "position_limit",
            ViolationKind::VelocityLimit { .. } => "velocity_limit",
            ViolationKind::AccelerationLimit { .. } => "acceleration_limit",
        }
    }
}

/// Certifies a geometric path (straight joint segments between consecutive points) at `margin`.
pub fn certify_path(
    world: &CollisionWorld,
    path: &[Vec<f64>],
    margin: f64,
) -> Result<Certificate, Violation> {
    certify_points(world, path.iter().map(Vec::as_slice), None, margin)
}

/// Certifies a trajectory at `margin`: limits (velocity and acceleration only when timed) and
/// every segment. The trajectory must have been validated against the world's chain.
pub fn certify_trajectory(
    world: &CollisionWorld,
    traj: &Trajectory,
    margin: f64,
) -> Result<Certificate, Violation> {
    let chain = world.chain();
    if traj.is_timed() {
        for (i, p) in traj.points.iter().enumerate() {
            let time = p.time_from_start;
            for (k, j) in chain.joints().iter().enumerate() {
                if let Some(v) = &p.velocities {
                    if v[k].abs() > j.limits.velocity {
                        return Err(Violation {
                            segment: i,
                            time,
                            kind: ViolationKind::VelocityLimit {
                                joint: j.name.clone(),
                                velocity: v[k],
                                limit: j.limits.velocity,
                            },
                        });
                    }
                }
                if let Some(a) = &p.accelerations {
                    if a[k].abs() > j.limits.acceleration {
                        return Err(Violation {
                            segment: i,
                            time,
                            kind: ViolationKind::AccelerationLimit {
                                joint: j.name.clone(),
                                acceleration: a[k],
                                limit: j.limits.acceleration,
                            },
                        });
                    }
                }
            }
            if i + 1 < traj.points.len() {
                let n = &traj.points[i + 1];
                let dt = n.time_from_start.unwrap_or(0.0) - p.time_from_start.unwrap_or(0.0);
                for (k, j) in chain.joints().iter().enumerate() {
                    let v = (n.positions[k] - p.positions[k]) / dt;
                    if v.abs() > j.limits.velocity * (1.0 + 1e-9) {
                        return Err(Violation {
                            segment: i,
                            time,
                            kind: ViolationKind::VelocityLimit {
                                joint: j.name.clone(),
                                velocity: v,
                                limit: j.limits.velocity,
                            },
                        });
                    }
                }
            }
        }
    }
    let times: Vec<Option<f64>> = traj.points.iter().map(|p| p.time_from_start).collect();
    certify_points(
        world,
        traj.points.iter().map(|p| p.positions.as_slice()),
        Some(&times),
        margin,
    )
}

fn certify_points<'a>(
    world: &CollisionWorld,
    points: impl Iterator<Item = &'a [f64]> + Clone,
    times: Option<&[Option<f64>]>,
    margin: f64,
) -> Result<Certificate, Violation> {
    let chain = world.chain();
    let time_at = |i: usize, t: f64| -> Option<f64> {
        let ts = times?;
        let a = ts.get(i).copied().flatten()?;
        let b = ts.get(i + 1).copied().flatten().unwrap_or(a);
        Some(a + t * (b - a))
    };
    let pts: Vec<&[f64]> = points.collect();
    for (i, q) in pts.iter().enumerate() {
        for (k, j) in chain.joints().iter().enumerate() {
            if !j.limits.contains(q[k]) {
                return Err(Violation {
                    segment: i,
                    time: time_at(i, 0.0),
                    kind: ViolationKind::PositionLimit {
                        joint: j.name.clone(),
                        position: q[k],
                        min: j.limits.lower,
                        max: j.limits.upper,
                    },
                });
            }
        }
    }
    let mut cert = Certificate {
        min_clearance: f64::INFINITY,
        witness: None,
        segment: 0,
        t: 0.0,
    };
    let segments: Vec<(&[f64], &[f64])> = if pts.len() == 1 {
        vec![(pts[0], pts[0])]
    } else {
        pts.windows(2).map(|w| (w[0], w[1])).collect()
    };
    for (i, (qa, qb)) in segments.into_iter().enumerate() {
        match world.segment_is_safe(qa, qb, margin) {
            SegmentCheck::Safe {
                min_clearance_seen,
                at_t,
                witness,
                ..
            } => {
                if min_clearance_seen < cert.min_clearance {
                    cert = Certificate {
                        min_clearance: min_clearance_seen,
                        witness,
                        segment: i,
                        t: at_t,
                    };
                }
            }
            SegmentCheck::Unsafe {
                t_start,
                t_end,
                witness,
            } => {
                return Err(Violation {
                    segment: i,
                    time: time_at(i, t_start),
                    kind: ViolationKind::Collision {
                        witness,
                        t_start,
                        t_end,
                    },
                })
            }
        }
    }
    // The advancement reports the distances it met, which can miss the closest configuration
    // (or report none when nothing came within range): the exact clearance at every point
    // completes the minimum, so "the minimum clearance and where" is at least as low as any
    // point of the path.
    let last_segment = pts.len().saturating_sub(2);
    for (i, q) in pts.iter().enumerate() {
        let w = world.clearance(q);
        if w.distance < cert.min_clearance {
            let (segment, t) = if i == 0 {
                (0, 0.0)
            } else {
                ((i - 1).min(last_segment), 1.0)
            };
            let t = if pts.len() == 1 { 0.0 } else { t };
            cert = Certificate {
                min_clearance: w.distance,
                witness: Some(w),
                segment,
                t,
            };
        }
    }
    Ok(cert)
}

/// Why `check_files` could not check (bad input: exit code 2).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CheckError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
    #[error("{file}: {source}")]
    World {
        file: std::path::PathBuf,
        #[source]
        source: SafetyError,
    },
}

impl CheckError {
    pub fn kind(&self) -> &'static str {
        match self {
            CheckError::Scene(e) => e.kind(),
            CheckError::Trajectory(e) => e.kind(),
            CheckError::World { source, .. } => source.kind(),
        }
    }

    /// `{"error": {"kind", "message", "file", "field"}}`.
    pub fn to_json(&self) -> Value {
        let (file, field) = match self {
            CheckError::Scene(e) => (
                e.file().display().to_string(),
                e.field().map(str::to_string),
            ),
            CheckError::Trajectory(e) => (
                e.file().display().to_string(),
                e.field().map(str::to_string),
            ),
            CheckError::World { file, .. } => (file.display().to_string(), None),
        };
        json!({"error": {"kind": self.kind(), "message": self.to_string(), "file": file, "field": field}})
    }

    /// Process exit code of `prophet check` for bad input.
    pub fn exit_code(&self) -> i32 {
        2
    }
}

/// The outcome of `prophet check`.
#[derive(Debug, Clone, PartialEq)]
pub enum CheckReport {
    /// Certified safe at the scene's clearance.
    Safe {
        margin: f64,
        certificate: Certificate,
        pair: Option<(String, String)>,
    },
    /// The first violation.
    Unsafe {
        margin: f64,
        violation: Violation,
        pair: Option<(String, String)>,
    },
}

impl CheckReport {
    /// 0 when safe, 1 when unsafe.
    pub fn exit_code(&self) -> i32 {
        match self {
            CheckReport::Safe { .. } => 0,
            CheckReport::Unsafe { .. } => 1,
        }
    }

    /// Safe: `{"status": "safe", "margin", "min_clearance", "segment", "t", "pair"}`; unsafe:
    /// `{"error": {"kind", "message", "segment", "time", ...}}` as pinned in the trajectory spec.
    pub fn to_json(&self) -> Value {
        match self {
            CheckReport::Safe {
                margin,
                certificate,
                pair,
            } => json!({
                "status": "safe",
                "margin": margin,
                "min_clearance": finite_or_null(certificate.min_clearance),
                "segment": certificate.segment,
                "t": certificate.t,
                "pair": pair.as_ref().map(|(a, b)| vec![a, b]),
            }),
            CheckReport::Unsafe {
                margin,
                violation,
                pair,
            } => {
                let mut e = json!({
                    "kind": violation.kind_name(),
                    "segment": violation.segment,
                    "time": violation.time,
                    "margin": margin,
                });
                let message = match &violation.kind {
                    ViolationKind::Collision {
                        witness,
                        t_start,
                        t_end,
                    } => {
                        let (a, b) = pair.clone().unwrap_or_default();
                        e["pair"] = json!([a, b]);
                        e["distance"] = json!(finite_or_null(witness.distance));
                        e["t_start"] = json!(t_start);
                        e["t_end"] = json!(t_end);
                        e["point_a"] = json!(witness.point_a.coords.as_slice());
                        e["point_b"] = json!(witness.point_b.coords.as_slice());
                        format!(
                            "segment {} comes closer than {margin} m: {a} and {b} at distance {:.6} m (segment parameter {t_start:.6})",
                            violation.segment, witness.distance
                        )
                    }
                    ViolationKind::PositionLimit {
                        joint,
                        position,
                        min,
                        max,
                    } => {
                        e["joint"] = json!(joint);
                        e["value"] = json!(position);
                        e["limit"] = json!([min, max]);
                        format!(
                            "point {}: joint {joint} at {position} is outside [{min}, {max}]",
                            violation.segment
                        )
                    }
                    ViolationKind::VelocityLimit {
                        joint,
                        velocity,
                        limit,
                    } => {
                        e["joint"] = json!(joint);
                        e["value"] = json!(velocity);
                        e["limit"] = json!(limit);
                        format!(
                            "segment {}: joint {joint} velocity {} exceeds {}",
                            violation.segment,
                            Number(*velocity),
                            Number(*limit)
                        )
                    }
                    ViolationKind::AccelerationLimit {
                        joint,
                        acceleration,
                        limit,
                    } => {
                        e["joint"] = json!(joint);
                        e["value"] = json!(acceleration);
                        e["limit"] = json!(limit);
                        format!(
                            "point {}: joint {joint} acceleration {} exceeds {}",
                            violation.segment,
                            Number(*acceleration),
                            Number(*limit)
                        )
                    }
                };
                e["message"] = json!(message);
                json!({ "error": e })
            }
        }
    }
}

fn finite_or_null(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn pair_names(world: &CollisionWorld, w: &Witness) -> (String, String) {
    let name = |b: Body| world.name(b).to_string();
    (name(w.a), name(w.b))
}

/// What `prophet check SCENE TRAJ` runs: loads and validates both files (errors are bad input,
/// exit 2), builds the world and certifies the trajectory at the scene's `settings.clearance`.
pub fn check_files(
    scene_path: impl AsRef<Path>,
    trajectory_path: impl AsRef<Path>,
) -> Result<CheckReport, CheckError> {
    let scene = Scene::from_file(scene_path.as_ref())?;
    let traj = Trajectory::from_file(trajectory_path.as_ref())?;
    traj.validate(&scene.chain, Some(&scene.start), trajectory_path.as_ref())?;
    let world = CollisionWorld::from_scene(&scene).map_err(|source| CheckError::World {
        file: scene.path.clone(),
        source,
    })?;
    let margin = scene.clearance;
    Ok(match certify_trajectory(&world, &traj, margin) {
        Ok(certificate) => CheckReport::Safe {
            margin,
            pair: certificate.witness.as_ref().map(|w| pair_names(&world, w)),
            certificate,
        },
        Err(violation) => CheckReport::Unsafe {
            margin,
            pair: match &violation.kind {
                ViolationKind::Collision { witness, .. } => Some(pair_names(&world, witness)),
                _ => None,
            },
            violation,
        },
    })
}
