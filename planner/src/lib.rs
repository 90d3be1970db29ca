//! prophet's planning pipeline: goals to certified, time-parameterised trajectories.

pub mod demonstrations;
pub mod pipeline;
pub mod policy_source;
pub mod rrt;
pub mod settings;
pub mod timing;

pub use pipeline::{PlanError, PlanResult, PlanStatus, Planner};
pub use settings::{PlannerSettings, MAX_TIME_LIMIT};
