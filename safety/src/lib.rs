//! Collision model, clearance, certified segment checks and QP repair for prophet.

pub mod repair;
pub mod scene;
pub mod shape;
