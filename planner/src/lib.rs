//! prophet's planning pipeline (in progress): time parameterisation today; the goal handling,
//! path sources and certification arrive with the planner issue.

pub mod timing;
