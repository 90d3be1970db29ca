#![doc = include_str!("../README.md")]

pub mod chain;
pub mod error;
pub mod ik_solver;
pub mod number;
pub mod numeric_ik;
pub mod pose;
pub mod robot;
mod subproblems;
mod trig;
pub mod ur_ik;

pub use chain::{Chain, ChainJoint, ChainLink, Frames, Motion, Sweep};
pub use error::{JointsError, ModelError, PoseError};
pub use ik_solver::{IkError, IkSolver, IkTolerances, Solutions};
pub use number::Number;
pub use numeric_ik::{NumericIk, NumericIkSettings};
pub use robot::{Geometry, JointKind, JointLimits, JointModel, LinkModel, RobotModel, Shape};
pub use ur_ik::{Branches, UrIk};

/// The common path: load a chain, run FK and IK.
pub mod prelude {
    pub use crate::{
        Chain, IkSolver, IkTolerances, NumericIk, NumericIkSettings, RobotModel, UrIk,
    };
    pub use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
}
