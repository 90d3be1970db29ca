//! Error types of the kinematics crate.

use std::path::PathBuf;

use crate::number::Number;

/// Why a robot model or a chain could not be built from a URDF.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The URDF file does not exist or cannot be read.
    #[error("cannot read URDF file {path}: {message}")]
    FileMissing { path: PathBuf, message: String },
    /// The file is not valid URDF XML.
    #[error("invalid URDF XML in {path}: {message}")]
    InvalidXml { path: PathBuf, message: String },
    /// The named base link is not in the URDF.
    #[error("unknown base link {link:?} (the URDF has {available} links)")]
    UnknownBase { link: String, available: usize },
    /// The named tip link is not in the URDF.
    #[error("unknown tip link {link:?} (the URDF has {available} links)")]
    UnknownTip { link: String, available: usize },
    /// The tip is not a descendant of the base.
    #[error(
        "no serial chain from {base:?} down to {tip:?}: the tip is not a descendant of the base"
    )]
    NoChain { base: String, tip: String },
    /// A joint of the chain has a kind prophet does not support.
    #[error("joint {joint:?} of the chain is of unsupported kind {kind} (supported: revolute, continuous, prismatic, fixed)")]
    UnsupportedJoint { joint: String, kind: &'static str },
    /// A joint of the chain mimics another joint.
    #[error(
        "joint {joint:?} of the chain mimics {mimics:?}; mimic joints are not supported in a chain"
    )]
    MimicJoint { joint: String, mimics: String },
    /// A revolute or prismatic joint has no (finite) position limits.
    #[error("joint {joint:?} is {kind} but has no finite position limits (URDF requires <limit lower upper> for it)")]
    MissingLimits { joint: String, kind: &'static str },
    /// The limits of a joint are inconsistent.
    #[error("joint {joint:?} has invalid limits: {problem}")]
    InvalidLimits { joint: String, problem: String },
    /// A joint axis is zero or not finite.
    #[error("joint {joint:?} has an invalid axis {axis:?}")]
    InvalidAxis { joint: String, axis: [f64; 3] },
    /// A number in the URDF (origin, geometry) is NaN or infinite.
    #[error("{element} has a non-finite value")]
    NotFinite { element: String },
    /// A collision shape with a negative dimension (a box size, a radius or a length), or a
    /// mesh scaled by 0 along an axis.
    #[error("{element} has {dimension} {} ({rule})", Number(*.value))]
    InvalidDimension {
        element: String,
        dimension: &'static str,
        value: f64,
        rule: &'static str,
    },
    /// The URDF's link/joint graph is not a tree.
    #[error("the URDF is not a tree: {problem}")]
    NotATree { problem: String },
}

impl ModelError {
    /// A short machine-readable name of the error kind, as used in JSON error output.
    pub fn kind(&self) -> &'static str {
        match self {
            ModelError::FileMissing { .. } => "file_missing",
            ModelError::InvalidXml { .. } => "invalid_xml",
            ModelError::UnknownBase { .. } => "unknown_base",
            ModelError::UnknownTip { .. } => "unknown_tip",
            ModelError::NoChain { .. } => "no_chain",
            ModelError::UnsupportedJoint { .. } => "unsupported_joint",
            ModelError::MimicJoint { .. } => "mimic_joint",
            ModelError::MissingLimits { .. } => "missing_limits",
            ModelError::InvalidLimits { .. } => "invalid_limits",
            ModelError::InvalidAxis { .. } => "invalid_axis",
            ModelError::NotFinite { .. } => "not_finite",
            ModelError::InvalidDimension { .. } => "invalid_dimension",
            ModelError::NotATree { .. } => "not_a_tree",
        }
    }
}

/// Why a joint configuration was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum JointsError {
    /// The configuration has the wrong number of values.
    #[error("expected {expected} joint values (one per actuated joint of the chain), got {got}")]
    WrongJointCount { expected: usize, got: usize },
    /// A joint value is NaN or infinite.
    #[error("joint {joint:?} (index {index}) is not finite: {value}")]
    NotFinite {
        index: usize,
        joint: String,
        value: f64,
    },
    /// A joint value lies outside the joint's position limits.
    #[error(
        "joint {joint:?} (index {index}) at {} is outside its limits [{}, {}]",
        Number(*.position), Number(*.min), Number(*.max)
    )]
    OutOfLimits {
        index: usize,
        joint: String,
        position: f64,
        min: f64,
        max: f64,
    },
}

impl JointsError {
    /// A short machine-readable name of the error kind.
    pub fn kind(&self) -> &'static str {
        match self {
            JointsError::WrongJointCount { .. } => "wrong_joint_count",
            JointsError::NotFinite { .. } => "not_finite",
            JointsError::OutOfLimits { .. } => "out_of_limits",
        }
    }
}

/// Why a pose could not be built from numbers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PoseError {
    #[error("a pose needs 7 numbers x,y,z,qx,qy,qz,qw, got {got}")]
    WrongLength { got: usize },
    #[error("pose value {index} is not finite: {value}")]
    NotFinite { index: usize, value: f64 },
    #[error(
        "quaternion [x, y, z, w] = {quaternion:?} is not unit length (norm {norm}, tolerance 1e-6)"
    )]
    NotUnitQuaternion { quaternion: [f64; 4], norm: f64 },
}

impl PoseError {
    /// A short machine-readable name of the error kind.
    pub fn kind(&self) -> &'static str {
        match self {
            PoseError::WrongLength { .. } => "wrong_length",
            PoseError::NotFinite { .. } => "not_finite",
            PoseError::NotUnitQuaternion { .. } => "not_unit_quaternion",
        }
    }
}
