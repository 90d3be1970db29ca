//! The trajectory file format `prophet.trajectory/1` (docs/trajectory-format.md): reader,
//! validation against a chain, writer.

use std::path::{Path, PathBuf};

use prophet_ik::Chain;
use serde::{Deserialize, Serialize};

use crate::scene::{syntax_detail, SyntaxProblem};

/// The format tag a trajectory file must carry.
pub const TRAJECTORY_FORMAT: &str = "prophet.trajectory/1";

/// One point of a trajectory (radians, rad/s, rad/s^2, seconds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryPoint {
    pub positions: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocities: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accelerations: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_from_start: Option<f64>,
}

/// A joint trajectory: straight joint-space segments between consecutive points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trajectory {
    pub format: String,
    pub joint_names: Vec<String>,
    pub points: Vec<TrajectoryPoint>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_index: Option<usize>,
    #[serde(default)]
    pub report: serde_json::Map<String, serde_json::Value>,
}

/// Why a trajectory file was rejected.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum TrajectoryError {
    #[error("{file}: cannot read trajectory file: {message}")]
    Unreadable { file: PathBuf, message: String },
    /// The text is not JSON. A non-finite number (`NaN`, `Infinity`, `-inf`, `1e999`, ...) is
    /// one of these, with `problem` [`SyntaxProblem::NotFinite`], `field` its JSON path and
    /// `line`, `column` the token's first character.
    #[error("{file}: line {line}, column {column}: invalid JSON: {message}")]
    Syntax {
        file: PathBuf,
        line: usize,
        column: usize,
        field: Option<String>,
        message: String,
        problem: SyntaxProblem,
    },
    #[error("{file}: field `{field}` (line {line}, column {column}): {message}")]
    Schema {
        file: PathBuf,
        field: String,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{file}: field `{field}`: {problem}")]
    InvalidValue {
        file: PathBuf,
        field: String,
        problem: String,
    },
}

impl TrajectoryError {
    /// A short machine-readable name of the error kind.
    pub fn kind(&self) -> &'static str {
        match self {
            TrajectoryError::Unreadable { .. } => "unreadable_file",
            TrajectoryError::Syntax { .. } => "invalid_json",
            TrajectoryError::Schema { .. } => "invalid_field",
            TrajectoryError::InvalidValue { .. } => "invalid_value",
        }
    }

    /// The field the error is about, when it is about one.
    pub fn field(&self) -> Option<&str> {
        match self {
            TrajectoryError::Schema { field, .. } | TrajectoryError::InvalidValue { field, .. } => {
                Some(field)
            }
            TrajectoryError::Syntax { field, .. } => field.as_deref(),
            TrajectoryError::Unreadable { .. } => None,
        }
    }

    /// The file the error is about.
    pub fn file(&self) -> &Path {
        match self {
            TrajectoryError::Unreadable { file, .. }
            | TrajectoryError::Syntax { file, .. }
            | TrajectoryError::Schema { file, .. }
            | TrajectoryError::InvalidValue { file, .. } => file,
        }
    }
}

impl Trajectory {
    /// A geometric path (no timing) as a trajectory for `chain`.
    pub fn from_path(chain: &Chain, path: &[Vec<f64>]) -> Self {
        Trajectory {
            format: TRAJECTORY_FORMAT.to_string(),
            joint_names: chain.joint_names().iter().map(|s| s.to_string()).collect(),
            points: path
                .iter()
                .map(|q| TrajectoryPoint {
                    positions: q.clone(),
                    velocities: None,
                    accelerations: None,
                    time_from_start: None,
                })
                .collect(),
            goal_index: None,
            report: Default::default(),
        }
    }

    /// Reads a trajectory file (syntax and fields only; see [`Trajectory::validate`]).
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, TrajectoryError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| TrajectoryError::Unreadable {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_str(&text, path)
    }

    /// Parses trajectory text; `path` names the file in errors.
    #[allow(clippy::should_implement_trait)]
    pub fn from_str(text: &str, path: &Path) -> Result<Self, TrajectoryError> {
        let file = path.to_path_buf();
        serde_json::from_str::<serde_json::Value>(text).map_err(|e| {
            let d = syntax_detail(text, &e);
            TrajectoryError::Syntax {
                file: file.clone(),
                line: d.line,
                column: d.column,
                field: d.field,
                message: d.message,
                problem: d.problem,
            }
        })?;
        let mut de = serde_json::Deserializer::from_str(text);
        let t: Trajectory = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let field = e.path().to_string();
            let inner = e.into_inner();
            TrajectoryError::Schema {
                file: file.clone(),
                field,
                line: inner.line(),
                column: inner.column(),
                message: inner.to_string(),
            }
        })?;
        if t.format != TRAJECTORY_FORMAT {
            return Err(TrajectoryError::InvalidValue {
                file,
                field: "format".into(),
                problem: format!("expected {TRAJECTORY_FORMAT:?}, got {:?}", t.format),
            });
        }
        Ok(t)
    }

    /// Checks the trajectory against a chain: joint names in chain order, one finite value per
    /// joint everywhere, timing on all points or none, strictly increasing from 0, and the first
    /// point at `start` (within 1e-6 rad) when given. `file` names the file in errors.
    pub fn validate(
        &self,
        chain: &Chain,
        start: Option<&[f64]>,
        file: &Path,
    ) -> Result<(), TrajectoryError> {
        let bad = |field: String, problem: String| TrajectoryError::InvalidValue {
            file: file.to_path_buf(),
            field,
            problem,
        };
        let names = chain.joint_names();
        if self
            .joint_names
            .iter()
            .map(String::as_str)
            .ne(names.iter().copied())
        {
            return Err(bad(
                "joint_names".into(),
                format!(
                    "expected the chain's joints in order {names:?}, got {:?}",
                    self.joint_names
                ),
            ));
        }
        if self.points.is_empty() {
            return Err(bad("points".into(), "needs at least one point".into()));
        }
        let dof = chain.dof();
        let timed = self.points[0].time_from_start.is_some();
        for (i, p) in self.points.iter().enumerate() {
            let vectors = [
                ("positions", Some(&p.positions)),
                ("velocities", p.velocities.as_ref()),
                ("accelerations", p.accelerations.as_ref()),
            ];
            for (name, v) in vectors {
                let Some(v) = v else { continue };
                if v.len() != dof {
                    return Err(bad(
                        format!("points[{i}].{name}"),
                        format!("expected {dof} values (one per joint), got {}", v.len()),
                    ));
                }
                if let Some((k, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                    return Err(bad(
                        format!("points[{i}].{name}[{k}]"),
                        format!("value {x} is not finite"),
                    ));
                }
            }
            if p.time_from_start.is_some() != timed {
                return Err(bad(
                    format!("points[{i}].time_from_start"),
                    "time_from_start must be on every point or on none".into(),
                ));
            }
            if let Some(t) = p.time_from_start {
                if !t.is_finite() {
                    return Err(bad(
                        format!("points[{i}].time_from_start"),
                        format!("value {t} is not finite"),
                    ));
                }
                if i == 0 && t != 0.0 {
                    return Err(bad(
                        "points[0].time_from_start".into(),
                        format!("the first point is at time 0, got {t}"),
                    ));
                }
                if i > 0 {
                    let prev = self.points[i - 1].time_from_start.unwrap_or(0.0);
                    if t <= prev {
                        return Err(bad(
                            format!("points[{i}].time_from_start"),
                            format!("times must increase strictly: {t} after {prev}"),
                        ));
                    }
                }
            }
        }
        if let Some(start) = start {
            let p0 = &self.points[0].positions;
            if let Some(k) = (0..dof).find(|&k| (p0[k] - start[k]).abs() > 1e-6) {
                return Err(bad(
                    format!("points[0].positions[{k}]"),
                    format!(
                        "the first point must be the scene's start: {} vs start {}",
                        p0[k], start[k]
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Whether the trajectory carries timing.
    pub fn is_timed(&self) -> bool {
        self.points
            .first()
            .is_some_and(|p| p.time_from_start.is_some())
    }

    /// The JSON text of the trajectory.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a trajectory serialises")
    }
}
