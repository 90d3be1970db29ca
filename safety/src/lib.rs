//! Collision model, clearance, certified segment checks and QP repair for prophet.

pub mod clearance;
pub mod collision_model;
pub mod generate;
pub mod repair;
pub mod scene;
pub mod shape;
pub mod world;

pub use clearance::{LinkFeature, PairDistance, Witness};
pub use collision_model::Body;
pub use scene::{Scene, SceneError};
pub use world::{CollisionWorld, SafetyError};
