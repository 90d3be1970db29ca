//! prophet's learned policy: the RL environment, the COR reward, the PAC/EDS learners over
//! DDPG/TD3/SAC (on tch, behind the `train` feature) and the backend-free inference the planner
//! runs.

#[cfg(feature = "train")]
pub mod algo;
pub mod checkpoint;
pub mod demos;
pub mod eds;
pub mod env;
pub mod environment;
pub mod inference;
pub mod memory;
#[cfg(feature = "train")]
pub mod nn;
pub mod observation;
pub mod prior;
pub mod reward;
pub mod robot_signature;
#[cfg(feature = "train")]
pub mod train;

pub use environment::{Environment, Outcome, Step};
