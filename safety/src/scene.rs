//! The scene file format `prophet.scene/1` (docs/scene-format.md): loader and validated model.
//!
//! Every check happens before anything is built: unknown fields, JSON syntax (with line and
//! column), NaN/inf, non-unit quaternions (rejected, never normalised), wrong joint counts,
//! missing meshes, duplicate names, names colliding with robot links, unknown links. Every error
//! names the file, the field (a JSON path such as `obstacles[2].pose.orientation`) and the problem.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{Isometry3, Translation3};
use prophet_ik::{Chain, Number, RobotModel};
use serde::Deserialize;

use crate::shape::{load_mesh, MeshError, ShapeSpec};

#[path = "json_scan.rs"]
mod json_scan;
pub(crate) use json_scan::syntax_detail;
pub use json_scan::SyntaxProblem;

/// The format tag a scene file must carry.
pub const SCENE_FORMAT: &str = "prophet.scene/1";

/// Default goal tolerances (metres, radians).
pub const DEFAULT_POSITION_TOLERANCE: f64 = 1e-3;
pub const DEFAULT_ORIENTATION_TOLERANCE: f64 = 1e-2;

/// The largest magnitude of a coordinate or a size, in metres, that a scene or an obstacle
/// update may give (1e6 m). Beyond it a robot cell's geometry is not what was meant, and f64
/// spacing near such values (about 1e-10 m at 1e6, 2e4 m at 1e20) would make a distance, and so
/// a certificate, mean nothing.
pub const MAX_COORDINATE: f64 = 1e6;

/// The message for a coordinate or size beyond [`MAX_COORDINATE`].
pub fn beyond_max_coordinate(v: f64) -> String {
    format!(
        "{} m is beyond the largest coordinate or size prophet accepts, {} m",
        Number(v),
        Number(MAX_COORDINATE)
    )
}

/// The name of value `i` of a field of `len` values: `field[i]`, or `field` for a single value.
fn element(field: &str, len: usize, i: usize) -> String {
    if len > 1 {
        format!("{field}[{i}]")
    } else {
        field.to_string()
    }
}

/// A validated scene.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The file it was read from (or the path given to [`Scene::from_str`]).
    pub path: PathBuf,
    pub name: String,
    /// The resolved URDF path.
    pub urdf_path: PathBuf,
    /// The whole robot model, and the base -> tip chain with TCP and base pose applied.
    pub robot: RobotModel,
    pub chain: Chain,
    /// Extra pairs of link / attachment / obstacle names never checked.
    pub allowed_collisions: Vec<(String, String)>,
    pub attachments: Vec<Attachment>,
    /// One value per actuated joint, chain order.
    pub start: Vec<f64>,
    pub obstacles: Vec<Obstacle>,
    pub goals: Vec<Goal>,
    /// `settings.clearance`: minimum distance (m) kept along the whole trajectory.
    pub clearance: f64,
}

/// A named obstacle posed in the world.
#[derive(Debug, Clone)]
pub struct Obstacle {
    pub name: String,
    pub pose: Isometry3<f64>,
    pub shape: ShapeSpec,
}

/// A shape rigidly fixed to a robot link, posed in that link's frame.
#[derive(Debug, Clone)]
pub struct Attachment {
    pub name: String,
    pub link: String,
    /// Index of `link` in [`Chain::links`].
    pub link_index: usize,
    pub pose: Isometry3<f64>,
    pub shape: ShapeSpec,
}

/// What a goal asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum GoalTarget {
    /// A world pose of the TCP.
    Pose(Isometry3<f64>),
    /// A joint configuration (one value per actuated joint).
    Joints(Vec<f64>),
}

/// One goal with its tolerance.
#[derive(Debug, Clone, PartialEq)]
pub struct Goal {
    pub target: GoalTarget,
    /// Metres.
    pub position_tolerance: f64,
    /// Radians.
    pub orientation_tolerance: f64,
}

/// Why a scene file was rejected. Every variant names the file; most name the field.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    #[error("{file}: cannot read scene file: {message}")]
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
    #[error("{file}: field `{field}`: value {value} is not finite")]
    NotFinite {
        file: PathBuf,
        field: String,
        value: f64,
    },
    #[error("{file}: field `{field}`: quaternion [x, y, z, w] = {quaternion:?} has norm {norm}, not 1 within 1e-6 (prophet never normalises)")]
    NotUnitQuaternion {
        file: PathBuf,
        field: String,
        quaternion: [f64; 4],
        norm: f64,
    },
    #[error("{file}: field `{field}`: expected {expected} joint values (one per actuated joint of {base} -> {tip}), got {got}")]
    WrongJointCount {
        file: PathBuf,
        field: String,
        expected: usize,
        got: usize,
        base: String,
        tip: String,
    },
    #[error("{file}: field `{field}`: {source}")]
    Mesh {
        file: PathBuf,
        field: String,
        #[source]
        source: MeshError,
    },
    #[error("{file}: field `{field}`: name {name:?} is used twice")]
    DuplicateName {
        file: PathBuf,
        field: String,
        name: String,
    },
    #[error("{file}: field `{field}`: name {name:?} is the name of a robot link")]
    NameIsALink {
        file: PathBuf,
        field: String,
        name: String,
    },
    #[error("{file}: field `{field}`: {link:?} is not a link of the robot's collision model")]
    UnknownLink {
        file: PathBuf,
        field: String,
        link: String,
    },
    #[error("{file}: field `{field}`: {name:?} names no link, attachment or obstacle")]
    UnknownName {
        file: PathBuf,
        field: String,
        name: String,
    },
    #[error("{file}: field `{field}`: robot model: {source}")]
    Robot {
        file: PathBuf,
        field: String,
        #[source]
        source: prophet_ik::ModelError,
    },
}

impl SceneError {
    /// A short machine-readable name of the error kind, as used in JSON error output.
    pub fn kind(&self) -> &'static str {
        match self {
            SceneError::Unreadable { .. } => "unreadable_file",
            SceneError::Syntax { .. } => "invalid_json",
            SceneError::Schema { .. } => "invalid_field",
            SceneError::InvalidValue { .. } => "invalid_value",
            SceneError::NotFinite { .. } => "not_finite",
            SceneError::NotUnitQuaternion { .. } => "not_unit_quaternion",
            SceneError::WrongJointCount { .. } => "wrong_joint_count",
            SceneError::Mesh { source, .. } => source.kind(),
            SceneError::DuplicateName { .. } => "duplicate_name",
            SceneError::NameIsALink { .. } => "name_is_a_link",
            SceneError::UnknownLink { .. } => "unknown_link",
            SceneError::UnknownName { .. } => "unknown_name",
            SceneError::Robot { .. } => "robot_model",
        }
    }

    /// The field the error is about, when it is about one.
    pub fn field(&self) -> Option<&str> {
        match self {
            SceneError::Unreadable { .. } => None,
            SceneError::Syntax { field, .. } => field.as_deref(),
            SceneError::Schema { field, .. }
            | SceneError::InvalidValue { field, .. }
            | SceneError::NotFinite { field, .. }
            | SceneError::NotUnitQuaternion { field, .. }
            | SceneError::WrongJointCount { field, .. }
            | SceneError::Mesh { field, .. }
            | SceneError::DuplicateName { field, .. }
            | SceneError::NameIsALink { field, .. }
            | SceneError::UnknownLink { field, .. }
            | SceneError::UnknownName { field, .. }
            | SceneError::Robot { field, .. } => Some(field),
        }
    }

    /// The file the error is about.
    pub fn file(&self) -> &Path {
        match self {
            SceneError::Unreadable { file, .. }
            | SceneError::Syntax { file, .. }
            | SceneError::Schema { file, .. }
            | SceneError::InvalidValue { file, .. }
            | SceneError::NotFinite { file, .. }
            | SceneError::NotUnitQuaternion { file, .. }
            | SceneError::WrongJointCount { file, .. }
            | SceneError::Mesh { file, .. }
            | SceneError::DuplicateName { file, .. }
            | SceneError::NameIsALink { file, .. }
            | SceneError::UnknownLink { file, .. }
            | SceneError::UnknownName { file, .. }
            | SceneError::Robot { file, .. } => file,
        }
    }
}

// ---- raw serde model (exactly the pinned fields) ----

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    format: String,
    name: String,
    robot: RawRobot,
    start: Vec<f64>,
    obstacles: Vec<RawObject>,
    goals: Vec<RawGoal>,
    #[serde(default)]
    settings: RawSettings,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    urdf: String,
    base: String,
    tip: String,
    #[serde(default)]
    tcp: Option<RawPose>,
    #[serde(default)]
    base_pose: Option<RawPose>,
    #[serde(default)]
    allowed_collisions: Vec<[String; 2]>,
    #[serde(default)]
    attachments: Vec<RawAttachment>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct RawPose {
    position: [f64; 3],
    orientation: [f64; 4],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObject {
    name: String,
    pose: RawPose,
    #[serde(rename = "box", default)]
    box_: Option<RawBox>,
    #[serde(default)]
    sphere: Option<RawSphere>,
    #[serde(default)]
    cylinder: Option<RawRound>,
    #[serde(default)]
    capsule: Option<RawRound>,
    #[serde(default)]
    mesh: Option<RawMesh>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAttachment {
    name: String,
    link: String,
    pose: RawPose,
    #[serde(rename = "box", default)]
    box_: Option<RawBox>,
    #[serde(default)]
    sphere: Option<RawSphere>,
    #[serde(default)]
    cylinder: Option<RawRound>,
    #[serde(default)]
    capsule: Option<RawRound>,
    #[serde(default)]
    mesh: Option<RawMesh>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBox {
    size: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSphere {
    radius: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRound {
    radius: f64,
    length: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMesh {
    path: String,
    #[serde(default)]
    scale: Option<[f64; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGoal {
    #[serde(default)]
    pose: Option<RawPose>,
    #[serde(default)]
    joints: Option<Vec<f64>>,
    #[serde(default)]
    tolerance: Option<RawTolerance>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTolerance {
    #[serde(default)]
    position: Option<f64>,
    #[serde(default)]
    orientation: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawSettings {
    #[serde(default)]
    clearance: Option<f64>,
}

struct RawShapes<'a> {
    box_: &'a Option<RawBox>,
    sphere: &'a Option<RawSphere>,
    cylinder: &'a Option<RawRound>,
    capsule: &'a Option<RawRound>,
    mesh: &'a Option<RawMesh>,
}

/// Validation context: the file and its folder.
struct Ctx<'a> {
    file: &'a Path,
    dir: PathBuf,
}

impl Ctx<'_> {
    fn invalid(&self, field: &str, problem: impl Into<String>) -> SceneError {
        SceneError::InvalidValue {
            file: self.file.to_path_buf(),
            field: field.to_string(),
            problem: problem.into(),
        }
    }

    fn finite(&self, field: &str, values: &[f64]) -> Result<(), SceneError> {
        match values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            Some((i, &v)) => Err(SceneError::NotFinite {
                file: self.file.to_path_buf(),
                field: element(field, values.len(), i),
                value: v,
            }),
            None => Ok(()),
        }
    }

    fn positive(&self, field: &str, v: f64) -> Result<(), SceneError> {
        self.finite(field, &[v])?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(field, format!("must be > 0, got {}", Number(v))))
        }
    }

    /// Finite and within [`MAX_COORDINATE`] of zero (a position or a shape's size).
    fn extent(&self, field: &str, values: &[f64]) -> Result<(), SceneError> {
        self.finite(field, values)?;
        match values
            .iter()
            .enumerate()
            .find(|(_, v)| v.abs() > MAX_COORDINATE)
        {
            Some((i, &v)) => {
                Err(self.invalid(&element(field, values.len(), i), beyond_max_coordinate(v)))
            }
            None => Ok(()),
        }
    }

    fn pose(&self, field: &str, p: &RawPose) -> Result<Isometry3<f64>, SceneError> {
        self.extent(&format!("{field}.position"), &p.position)?;
        self.finite(&format!("{field}.orientation"), &p.orientation)?;
        let rotation =
            prophet_ik::pose::quaternion_from_xyzw(p.orientation).map_err(|e| match e {
                prophet_ik::PoseError::NotUnitQuaternion { quaternion, norm } => {
                    SceneError::NotUnitQuaternion {
                        file: self.file.to_path_buf(),
                        field: format!("{field}.orientation"),
                        quaternion,
                        norm,
                    }
                }
                other => self.invalid(&format!("{field}.orientation"), other.to_string()),
            })?;
        let [x, y, z] = p.position;
        Ok(Isometry3::from_parts(Translation3::new(x, y, z), rotation))
    }

    fn shape(&self, field: &str, s: RawShapes<'_>) -> Result<ShapeSpec, SceneError> {
        let count = [
            s.box_.is_some(),
            s.sphere.is_some(),
            s.cylinder.is_some(),
            s.capsule.is_some(),
            s.mesh.is_some(),
        ]
        .iter()
        .filter(|&&b| b)
        .count();
        if count != 1 {
            return Err(self.invalid(
                field,
                format!(
                    "needs exactly one shape key of box, sphere, cylinder, capsule, mesh; has {count}"
                ),
            ));
        }
        if let Some(b) = s.box_ {
            for (i, &v) in b.size.iter().enumerate() {
                self.positive(&format!("{field}.box.size[{i}]"), v)?;
            }
            self.extent(&format!("{field}.box.size"), &b.size)?;
            return Ok(ShapeSpec::Box { size: b.size });
        }
        if let Some(b) = s.sphere {
            self.positive(&format!("{field}.sphere.radius"), b.radius)?;
            self.extent(&format!("{field}.sphere.radius"), &[b.radius])?;
            return Ok(ShapeSpec::Sphere { radius: b.radius });
        }
        if let Some(c) = s.cylinder {
            self.positive(&format!("{field}.cylinder.radius"), c.radius)?;
            self.positive(&format!("{field}.cylinder.length"), c.length)?;
            self.extent(&format!("{field}.cylinder.radius"), &[c.radius])?;
            self.extent(&format!("{field}.cylinder.length"), &[c.length])?;
            return Ok(ShapeSpec::Cylinder {
                radius: c.radius,
                length: c.length,
            });
        }
        if let Some(c) = s.capsule {
            self.positive(&format!("{field}.capsule.radius"), c.radius)?;
            self.extent(&format!("{field}.capsule.radius"), &[c.radius])?;
            self.extent(&format!("{field}.capsule.length"), &[c.length])?;
            if c.length < 0.0 {
                return Err(self.invalid(
                    &format!("{field}.capsule.length"),
                    format!("must be >= 0, got {}", Number(c.length)),
                ));
            }
            return Ok(ShapeSpec::Capsule {
                radius: c.radius,
                length: c.length,
            });
        }
        let m = s.mesh.as_ref().expect("counted one shape");
        let scale = m.scale.unwrap_or([1.0; 3]);
        for (i, &v) in scale.iter().enumerate() {
            self.positive(&format!("{field}.mesh.scale[{i}]"), v)?;
        }
        self.extent(&format!("{field}.mesh.scale"), &scale)?;
        let path = self.dir.join(&m.path);
        let mesh = load_mesh(&path, scale).map_err(|source| SceneError::Mesh {
            file: self.file.to_path_buf(),
            field: format!("{field}.mesh.path"),
            source,
        })?;
        // The scaled vertices are sizes too.
        if let Some(v) = mesh
            .vertices
            .iter()
            .flatten()
            .copied()
            .find(|v| v.abs() > MAX_COORDINATE)
        {
            return Err(self.invalid(
                &format!("{field}.mesh.scale"),
                format!("a scaled vertex coordinate: {}", beyond_max_coordinate(v)),
            ));
        }
        Ok(ShapeSpec::Mesh {
            path,
            scale,
            mesh: Arc::new(mesh),
        })
    }

    fn joints(&self, field: &str, q: &[f64], chain: &Chain) -> Result<(), SceneError> {
        if q.len() != chain.dof() {
            return Err(SceneError::WrongJointCount {
                file: self.file.to_path_buf(),
                field: field.to_string(),
                expected: chain.dof(),
                got: q.len(),
                base: chain.base().to_string(),
                tip: chain.tip().to_string(),
            });
        }
        self.finite(field, q)
    }
}

impl Scene {
    /// Reads and validates a scene file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Scene, SceneError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Unreadable {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Scene::from_str(&text, path)
    }

    /// Parses and validates scene text; relative paths resolve against `path`'s folder.
    #[allow(clippy::should_implement_trait)]
    pub fn from_str(text: &str, path: &Path) -> Result<Scene, SceneError> {
        let file = path.to_path_buf();
        // Syntax first, so that syntax errors are reported as such with line and column.
        let value: serde_json::Value = serde_json::from_str(text).map_err(|e| {
            let d = syntax_detail(text, &e);
            SceneError::Syntax {
                file: file.clone(),
                line: d.line,
                column: d.column,
                field: d.field,
                message: d.message,
                problem: d.problem,
            }
        })?;
        drop(value);
        let mut de = serde_json::Deserializer::from_str(text);
        let raw: RawScene = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let field = e.path().to_string();
            let inner = e.into_inner();
            SceneError::Schema {
                file: file.clone(),
                field,
                line: inner.line(),
                column: inner.column(),
                message: inner.to_string(),
            }
        })?;
        let ctx = Ctx {
            file: path,
            dir: path.parent().map(Path::to_path_buf).unwrap_or_default(),
        };
        if raw.format != SCENE_FORMAT {
            return Err(ctx.invalid(
                "format",
                format!("expected {SCENE_FORMAT:?}, got {:?}", raw.format),
            ));
        }

        // Robot.
        let r = &raw.robot;
        let urdf_path = ctx.dir.join(&r.urdf);
        let robot_err = |field: &str, source| SceneError::Robot {
            file: file.clone(),
            field: field.to_string(),
            source,
        };
        let robot =
            RobotModel::from_urdf_file(&urdf_path).map_err(|e| robot_err("robot.urdf", e))?;
        let mut chain = robot.chain(&r.base, &r.tip).map_err(|e| {
            let field = match e {
                prophet_ik::ModelError::UnknownBase { .. } => "robot.base",
                prophet_ik::ModelError::UnknownTip { .. } => "robot.tip",
                _ => "robot",
            };
            robot_err(field, e)
        })?;
        if let Some(p) = &r.tcp {
            chain = chain.with_tcp(ctx.pose("robot.tcp", p)?);
        }
        if let Some(p) = &r.base_pose {
            chain = chain.with_base_pose(ctx.pose("robot.base_pose", p)?);
        }
        let link_names: HashSet<&str> = chain.links().iter().map(|l| l.name.as_str()).collect();
        let mut names: HashSet<String> = HashSet::new();
        let mut check_name = |field: String, name: &str| -> Result<(), SceneError> {
            if name.is_empty() {
                return Err(ctx.invalid(&field, "name must not be empty"));
            }
            if link_names.contains(name) || robot.link_index(name).is_some() {
                return Err(SceneError::NameIsALink {
                    file: file.clone(),
                    field,
                    name: name.to_string(),
                });
            }
            if !names.insert(name.to_string()) {
                return Err(SceneError::DuplicateName {
                    file: file.clone(),
                    field,
                    name: name.to_string(),
                });
            }
            Ok(())
        };

        let mut attachments = Vec::new();
        for (i, a) in r.attachments.iter().enumerate() {
            let field = format!("robot.attachments[{i}]");
            check_name(format!("{field}.name"), &a.name)?;
            let link_index = chain
                .link_index(&a.link)
                .ok_or_else(|| SceneError::UnknownLink {
                    file: file.clone(),
                    field: format!("{field}.link"),
                    link: a.link.clone(),
                })?;
            let pose = ctx.pose(&format!("{field}.pose"), &a.pose)?;
            let shape = ctx.shape(
                &field,
                RawShapes {
                    box_: &a.box_,
                    sphere: &a.sphere,
                    cylinder: &a.cylinder,
                    capsule: &a.capsule,
                    mesh: &a.mesh,
                },
            )?;
            attachments.push(Attachment {
                name: a.name.clone(),
                link: a.link.clone(),
                link_index,
                pose,
                shape,
            });
        }

        let mut obstacles = Vec::new();
        for (i, o) in raw.obstacles.iter().enumerate() {
            let field = format!("obstacles[{i}]");
            check_name(format!("{field}.name"), &o.name)?;
            let pose = ctx.pose(&format!("{field}.pose"), &o.pose)?;
            let shape = ctx.shape(
                &field,
                RawShapes {
                    box_: &o.box_,
                    sphere: &o.sphere,
                    cylinder: &o.cylinder,
                    capsule: &o.capsule,
                    mesh: &o.mesh,
                },
            )?;
            obstacles.push(Obstacle {
                name: o.name.clone(),
                pose,
                shape,
            });
        }

        let mut allowed_collisions = Vec::new();
        for (i, [a, b]) in r.allowed_collisions.iter().enumerate() {
            for (k, n) in [a, b].into_iter().enumerate() {
                if !link_names.contains(n.as_str()) && !names.contains(n) {
                    return Err(SceneError::UnknownName {
                        file: file.clone(),
                        field: format!("robot.allowed_collisions[{i}][{k}]"),
                        name: n.clone(),
                    });
                }
            }
            allowed_collisions.push((a.clone(), b.clone()));
        }

        ctx.joints("start", &raw.start, &chain)?;

        if raw.goals.is_empty() {
            return Err(ctx.invalid("goals", "needs at least one goal"));
        }
        let mut goals = Vec::new();
        for (i, g) in raw.goals.iter().enumerate() {
            let field = format!("goals[{i}]");
            let target = match (&g.pose, &g.joints) {
                (Some(p), None) => GoalTarget::Pose(ctx.pose(&format!("{field}.pose"), p)?),
                (None, Some(q)) => {
                    ctx.joints(&format!("{field}.joints"), q, &chain)?;
                    GoalTarget::Joints(q.clone())
                }
                _ => {
                    return Err(ctx.invalid(&field, "needs exactly one of `pose` and `joints`"));
                }
            };
            let (mut pt, mut ot) = (DEFAULT_POSITION_TOLERANCE, DEFAULT_ORIENTATION_TOLERANCE);
            if let Some(t) = &g.tolerance {
                if let Some(v) = t.position {
                    ctx.positive(&format!("{field}.tolerance.position"), v)?;
                    pt = v;
                }
                if let Some(v) = t.orientation {
                    ctx.positive(&format!("{field}.tolerance.orientation"), v)?;
                    ot = v;
                }
            }
            goals.push(Goal {
                target,
                position_tolerance: pt,
                orientation_tolerance: ot,
            });
        }

        let clearance = raw.settings.clearance.unwrap_or(0.0);
        ctx.finite("settings.clearance", &[clearance])?;
        if clearance < 0.0 {
            return Err(ctx.invalid(
                "settings.clearance",
                format!("must be >= 0, got {}", Number(clearance)),
            ));
        }

        Ok(Scene {
            path: file,
            name: raw.name,
            urdf_path,
            robot,
            chain,
            allowed_collisions,
            attachments,
            start: raw.start,
            obstacles,
            goals,
            clearance,
        })
    }
}
