//! Collision model, clearance, certified segment checks and QP repair for prophet.

mod bounds;
pub mod certify;
pub mod clearance;
mod collada;
pub mod collision_model;
pub mod features;
pub mod generate;
mod gjk;
mod narrow;
mod parallel;
pub mod repair;
pub mod scene;
pub mod segment;
pub mod shape;
mod sweep;
#[cfg(test)]
mod test_util;
pub mod trajectory;
pub mod world;

pub use certify::{
    certify_path, certify_trajectory, check_files, Certificate, CheckError, CheckReport, Violation,
    ViolationKind,
};
pub use clearance::{PairDistance, Witness};
pub use collision_model::Body;
pub use features::{FeatureWarmStart, LinkFeature};
pub use scene::{Scene, SceneError};
pub use segment::{SegmentCheck, SegmentSettings};
pub use trajectory::{Trajectory, TrajectoryError, TrajectoryPoint};
pub use world::{CollisionWorld, SafetyError};
