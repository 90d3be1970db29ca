//! Networks on tch (feature `train`): the multilayer perceptrons the actors and critics are made
//! of, seeded initialisation from the caller's generator, and the soft (Polyak) target update.

pub mod init;
pub mod mlp;
pub mod soft_update;

pub use mlp::{Mlp, OutputActivation};
pub use soft_update::SoftUpdate;
