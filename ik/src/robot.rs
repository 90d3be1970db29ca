//! The robot model read from a URDF: links, joints, limits and geometry records.
//!
//! [`RobotModel`] holds the whole URDF tree, validated; [`RobotModel::chain`] extracts the serial
//! chain from a named base to a named tip that kinematics work on.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::error::ModelError;

/// The kind of a URDF joint, with the data of its motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum JointKind {
    /// Rotation about the axis, with position limits.
    Revolute,
    /// Rotation about the axis without position limits.
    Continuous,
    /// Translation along the axis, with position limits.
    Prismatic,
    /// No motion.
    Fixed,
    /// A joint kind prophet does not support in a chain (floating, planar, spherical).
    Unsupported(&'static str),
}

impl JointKind {
    /// The URDF name of the kind.
    pub fn name(&self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
            JointKind::Fixed => "fixed",
            JointKind::Unsupported(k) => k,
        }
    }

    /// Whether the joint moves (is one of the chain's actuated joints).
    pub fn is_actuated(&self) -> bool {
        matches!(
            self,
            JointKind::Revolute | JointKind::Continuous | JointKind::Prismatic
        )
    }
}

/// Limits of one joint. Units: radians (or metres for prismatic joints), per second, per second
/// squared; effort in N m (or N). Continuous joints have infinite position limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    pub lower: f64,
    pub upper: f64,
    /// Maximum speed; `f64::INFINITY` when the URDF gives none (or 0, which URDF uses for "unset").
    pub velocity: f64,
    /// Maximum acceleration; `f64::INFINITY` when the URDF gives none (URDF 1.2 `acceleration`).
    pub acceleration: f64,
    pub effort: f64,
}

impl JointLimits {
    /// Whether `position` lies within `[lower, upper]`.
    pub fn contains(&self, position: f64) -> bool {
        position >= self.lower && position <= self.upper
    }
}

/// One joint of the URDF tree.
#[derive(Debug, Clone)]
pub struct JointModel {
    pub name: String,
    pub kind: JointKind,
    pub parent: String,
    pub child: String,
    /// Pose of the child link's frame in the parent link's frame at zero joint position.
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint frame (the child frame at zero position).
    pub axis: Unit<Vector3<f64>>,
    pub limits: JointLimits,
    /// `Some(joint)` when this joint mimics another.
    pub mimic: Option<String>,
}

/// A geometric primitive or mesh, following URDF conventions (cylinder and capsule along local z,
/// box `size` is the full extent).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Shape {
    Box {
        size: [f64; 3],
    },
    Cylinder {
        radius: f64,
        length: f64,
    },
    Capsule {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
    /// A mesh file, resolved to a path on this machine (see [`resolve_mesh_path`]).
    Mesh {
        path: PathBuf,
        scale: [f64; 3],
    },
}

/// A collision or visual geometry record of a link, posed in the link frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Geometry {
    pub name: Option<String>,
    pub origin: Isometry3<f64>,
    pub shape: Shape,
}

/// One link of the URDF tree with its geometry records.
#[derive(Debug, Clone)]
pub struct LinkModel {
    pub name: String,
    pub collision: Vec<Geometry>,
    pub visual: Vec<Geometry>,
}

/// A validated URDF: every link and joint, indexed by name.
#[derive(Debug, Clone)]
pub struct RobotModel {
    pub name: String,
    /// Where the URDF was read from (mesh paths are relative to its folder).
    pub source: Option<PathBuf>,
    pub links: Vec<LinkModel>,
    pub joints: Vec<JointModel>,
    link_index: HashMap<String, usize>,
    /// For each link, the index of the joint whose child it is (None for the root).
    parent_joint: Vec<Option<usize>>,
}

impl RobotModel {
    /// Reads and validates a URDF file. Mesh file names are resolved relative to the file.
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ModelError::FileMissing {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let urdf = urdf_rs::read_from_string(&text).map_err(|e| ModelError::InvalidXml {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_urdf(&urdf, Some(path))
    }

    /// Reads and validates URDF text; `source` (the file it came from, if any) anchors relative
    /// mesh paths.
    pub fn from_urdf_str(text: &str, source: Option<&Path>) -> Result<Self, ModelError> {
        let urdf = urdf_rs::read_from_string(text).map_err(|e| ModelError::InvalidXml {
            path: source
                .map(Path::to_path_buf)
                .unwrap_or_else(|| PathBuf::from("<string>")),
            message: e.to_string(),
        })?;
        Self::from_urdf(&urdf, source)
    }

    fn from_urdf(urdf: &urdf_rs::Robot, source: Option<&Path>) -> Result<Self, ModelError> {
        let dir = source.and_then(Path::parent).unwrap_or(Path::new("."));
        let mut links = Vec::with_capacity(urdf.links.len());
        let mut link_index = HashMap::new();
        for l in &urdf.links {
            if link_index.insert(l.name.clone(), links.len()).is_some() {
                return Err(ModelError::NotATree {
                    problem: format!("link {:?} is defined twice", l.name),
                });
            }
            let geometry = |records: &mut dyn Iterator<
                Item = (&Option<String>, &urdf_rs::Pose, &urdf_rs::Geometry),
            >,
                            what: &str|
             -> Result<Vec<Geometry>, ModelError> {
                records
                    .map(|(name, origin, geometry)| {
                        let element = format!("{what} geometry of link {:?}", l.name);
                        Ok(Geometry {
                            name: name.clone(),
                            origin: pose_from_urdf(origin, &element)?,
                            shape: shape_from_urdf(geometry, dir, &element)?,
                        })
                    })
                    .collect()
            };
            let collision = geometry(
                &mut l
                    .collision
                    .iter()
                    .map(|c| (&c.name, &c.origin, &c.geometry)),
                "collision",
            )?;
            for g in &collision {
                check_dimensions(
                    &g.shape,
                    &format!("collision geometry of link {:?}", l.name),
                )?;
            }
            let visual = geometry(
                &mut l.visual.iter().map(|v| (&v.name, &v.origin, &v.geometry)),
                "visual",
            )?;
            links.push(LinkModel {
                name: l.name.clone(),
                collision,
                visual,
            });
        }

        let mut joints = Vec::with_capacity(urdf.joints.len());
        let mut parent_joint = vec![None; links.len()];
        for j in &urdf.joints {
            let joint = joint_from_urdf(j)?;
            let parent = *link_index
                .get(&joint.parent)
                .ok_or_else(|| ModelError::NotATree {
                    problem: format!(
                        "joint {:?} names unknown parent link {:?}",
                        joint.name, joint.parent
                    ),
                })?;
            let child = *link_index
                .get(&joint.child)
                .ok_or_else(|| ModelError::NotATree {
                    problem: format!(
                        "joint {:?} names unknown child link {:?}",
                        joint.name, joint.child
                    ),
                })?;
            if parent == child {
                return Err(ModelError::NotATree {
                    problem: format!("joint {:?} connects a link to itself", joint.name),
                });
            }
            if parent_joint[child].replace(joints.len()).is_some() {
                return Err(ModelError::NotATree {
                    problem: format!("link {:?} is the child of more than one joint", joint.child),
                });
            }
            joints.push(joint);
        }
        let model = RobotModel {
            name: urdf.name.clone(),
            source: source.map(Path::to_path_buf),
            links,
            joints,
            link_index,
            parent_joint,
        };
        model.check_acyclic()?;
        Ok(model)
    }

    fn check_acyclic(&self) -> Result<(), ModelError> {
        for start in 0..self.links.len() {
            let mut link = start;
            let mut steps = 0;
            while let Some(j) = self.parent_joint[link] {
                link = self.link_index[&self.joints[j].parent];
                steps += 1;
                if steps > self.links.len() {
                    return Err(ModelError::NotATree {
                        problem: format!(
                            "the joints above link {:?} form a cycle",
                            self.links[start].name
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// The index of the link named `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.link_index.get(name).copied()
    }

    /// The joint whose child is link `link` (None for the root link).
    pub fn parent_joint(&self, link: usize) -> Option<&JointModel> {
        self.parent_joint[link].map(|j| &self.joints[j])
    }

    /// The joints from `base` down to `tip`, in order, or `None` when `tip` is not below `base`.
    pub(crate) fn path(&self, base: usize, tip: usize) -> Option<Vec<usize>> {
        let mut path = Vec::new();
        let mut link = tip;
        while link != base {
            let j = self.parent_joint[link]?;
            path.push(j);
            link = self.link_index[&self.joints[j].parent];
        }
        path.reverse();
        Some(path)
    }
}

/// Converts a URDF `<origin xyz rpy>` into an isometry (URDF: fixed-axis roll, pitch, yaw).
fn pose_from_urdf(pose: &urdf_rs::Pose, element: &str) -> Result<Isometry3<f64>, ModelError> {
    let [x, y, z] = pose.xyz.0;
    let [r, p, yaw] = pose.rpy.0;
    if ![x, y, z, r, p, yaw].iter().all(|v| v.is_finite()) {
        return Err(ModelError::NotFinite {
            element: format!("origin of {element}"),
        });
    }
    Ok(Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, yaw),
    ))
}

fn shape_from_urdf(
    geometry: &urdf_rs::Geometry,
    dir: &Path,
    element: &str,
) -> Result<Shape, ModelError> {
    let shape = match geometry {
        urdf_rs::Geometry::Box { size } => Shape::Box { size: size.0 },
        urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder {
            radius: *radius,
            length: *length,
        },
        urdf_rs::Geometry::Capsule { radius, length } => Shape::Capsule {
            radius: *radius,
            length: *length,
        },
        urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius: *radius },
        urdf_rs::Geometry::Mesh { filename, scale } => Shape::Mesh {
            path: resolve_mesh_path(filename, dir),
            scale: scale.as_ref().map(|s| s.0).unwrap_or([1.0; 3]),
        },
    };
    let finite = match &shape {
        Shape::Box { size } => size.iter().all(|v| v.is_finite()),
        Shape::Cylinder { radius, length } | Shape::Capsule { radius, length } => {
            radius.is_finite() && length.is_finite()
        }
        Shape::Sphere { radius } => radius.is_finite(),
        Shape::Mesh { scale, .. } => scale.iter().all(|v| v.is_finite()),
    };
    if !finite {
        return Err(ModelError::NotFinite {
            element: element.to_string(),
        });
    }
    Ok(shape)
}

/// Refuses a primitive with a negative dimension: parry would take the box's inverted extent
/// as empty and the link would be missed by every collision check. A zero dimension is kept (a
/// point, segment or flat shape has exact distances). A mesh scaled by 0 along an axis is
/// refused (its hull is flat, or none); a negative scale is a mirror image, which the link's
/// convex hull does not mind.
fn check_dimensions(shape: &Shape, element: &str) -> Result<(), ModelError> {
    const SIZE: &str = "a size is 0 or more";
    let negative = |dims: &[(&'static str, f64)]| dims.iter().find(|d| d.1 < 0.0).copied();
    let found = match shape {
        Shape::Box { size } => negative(&[
            ("box size x", size[0]),
            ("box size y", size[1]),
            ("box size z", size[2]),
        ])
        .map(|d| (d, SIZE)),
        Shape::Cylinder { radius, length } | Shape::Capsule { radius, length } => {
            negative(&[("radius", *radius), ("length", *length)]).map(|d| (d, SIZE))
        }
        Shape::Sphere { radius } => negative(&[("radius", *radius)]).map(|d| (d, SIZE)),
        Shape::Mesh { scale, .. } => ["mesh scale x", "mesh scale y", "mesh scale z"]
            .into_iter()
            .zip(*scale)
            .find(|d| d.1 == 0.0)
            .map(|d| (d, "a scale of 0 flattens the mesh")),
    };
    match found {
        Some(((dimension, value), rule)) => Err(ModelError::InvalidDimension {
            element: element.to_string(),
            dimension,
            value,
            rule,
        }),
        None => Ok(()),
    }
}

fn joint_from_urdf(j: &urdf_rs::Joint) -> Result<JointModel, ModelError> {
    use urdf_rs::JointType as T;
    let kind = match j.joint_type {
        T::Revolute => JointKind::Revolute,
        T::Continuous => JointKind::Continuous,
        T::Prismatic => JointKind::Prismatic,
        T::Fixed => JointKind::Fixed,
        T::Floating => JointKind::Unsupported("floating"),
        T::Planar => JointKind::Unsupported("planar"),
        T::Spherical => JointKind::Unsupported("spherical"),
    };
    let origin = pose_from_urdf(&j.origin, &format!("joint {:?}", j.name))?;
    let raw_axis = Vector3::from(j.axis.xyz.0);
    let axis = if kind.is_actuated() {
        if !raw_axis.iter().all(|v| v.is_finite()) || raw_axis.norm() < 1e-12 {
            return Err(ModelError::InvalidAxis {
                joint: j.name.clone(),
                axis: j.axis.xyz.0,
            });
        }
        Unit::new_normalize(raw_axis)
    } else {
        Vector3::z_axis()
    };
    let l = &j.limit;
    // URDF writes 0 for "no velocity limit given"; keep that as unbounded.
    let positive_or_inf = |v: f64| {
        if v.is_finite() && v > 0.0 {
            v
        } else {
            f64::INFINITY
        }
    };
    let mut limits = JointLimits {
        lower: l.lower,
        upper: l.upper,
        velocity: positive_or_inf(l.velocity),
        acceleration: positive_or_inf(l.acceleration),
        effort: l.effort,
    };
    match kind {
        JointKind::Revolute | JointKind::Prismatic => {
            // urdf-rs gives lower = upper = velocity = 0 for a URDF 1.0 joint without <limit>,
            // and infinite bounds for a URDF 1.2 joint without them.
            let absent = l.lower == 0.0 && l.upper == 0.0 && l.velocity == 0.0;
            if absent || !l.lower.is_finite() || !l.upper.is_finite() {
                return Err(ModelError::MissingLimits {
                    joint: j.name.clone(),
                    kind: kind.name(),
                });
            }
            if l.lower > l.upper {
                return Err(ModelError::InvalidLimits {
                    joint: j.name.clone(),
                    problem: format!("lower {} is above upper {}", l.lower, l.upper),
                });
            }
        }
        JointKind::Continuous => {
            limits.lower = f64::NEG_INFINITY;
            limits.upper = f64::INFINITY;
        }
        _ => {}
    }
    if l.velocity.is_nan() || l.velocity < 0.0 {
        return Err(ModelError::InvalidLimits {
            joint: j.name.clone(),
            problem: format!("velocity limit {} is negative or NaN", l.velocity),
        });
    }
    Ok(JointModel {
        name: j.name.clone(),
        kind,
        parent: j.parent.link.clone(),
        child: j.child.link.clone(),
        origin,
        axis,
        limits,
        mimic: j.mimic.as_ref().map(|m| m.joint.clone()),
    })
}

/// Resolves a URDF mesh file name to a path on this machine.
///
/// The rule:
/// - `package://PKG/REST`: the first that exists of, for each ancestor folder `A` of the URDF's
///   folder nearest first (as given, then with symbolic links resolved), `A/REST` when `A` is
///   named `PKG` and `A/PKG/REST` (the package beside the URDF or in a workspace above it);
///   then `E/PKG/REST` for each entry `E` of `ROS_PACKAGE_PATH`; then `URDF_DIR/REST`. When
///   none exists, `URDF_DIR/REST` (the loader of the mesh reports it).
/// - `file:///ABS`: the absolute path `/ABS`.
/// - an absolute path: itself; a relative path: relative to the URDF's folder `URDF_DIR`.
pub fn resolve_mesh_path(filename: &str, urdf_dir: &Path) -> PathBuf {
    if let Some(rest) = filename.strip_prefix("package://") {
        let (package, rel) = rest.split_once('/').unwrap_or((rest, ""));
        let mut candidates = Vec::new();
        let dirs = [
            std::path::absolute(urdf_dir).ok(),
            std::fs::canonicalize(urdf_dir).ok(),
        ];
        for dir in dirs.iter().flatten() {
            for a in dir.ancestors() {
                if a.file_name().is_some_and(|n| n == package) {
                    candidates.push(a.join(rel));
                }
                candidates.push(a.join(package).join(rel));
            }
        }
        if let Some(paths) = std::env::var_os("ROS_PACKAGE_PATH") {
            candidates.extend(std::env::split_paths(&paths).map(|e| e.join(package).join(rel)));
        }
        let fallback = urdf_dir.join(rel);
        candidates.push(fallback.clone());
        return candidates
            .into_iter()
            .find(|c| c.exists())
            .unwrap_or(fallback);
    }
    if let Some(abs) = filename.strip_prefix("file://") {
        return PathBuf::from(abs);
    }
    let p = Path::new(filename);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        urdf_dir.join(p)
    }
}
