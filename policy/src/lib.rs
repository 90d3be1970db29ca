//! prophet's learned policy: the RL environment, the COR reward, the PAC/EDS learners over
//! DDPG/TD3/SAC (on tch, behind the `train` feature) and the backend-free inference the planner
//! runs.

pub mod demos;
pub mod eds;
pub mod env;
pub mod environment;
pub mod inference;
pub mod observation;
pub mod reward;
pub mod memory;

pub use environment::{Environment, Outcome, Step};
