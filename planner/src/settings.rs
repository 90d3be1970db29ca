//! [`PlannerSettings`]: every knob of the pipeline, with documented defaults and `validate()`.

use std::time::Duration;

use prophet_ik::{IkTolerances, NumericIkSettings};
use prophet_safety::repair::RepairSettings;

use crate::rrt::RrtSettings;
use crate::timing::TimingSettings;

/// Settings of the planning pipeline.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerSettings {
    /// Wall-clock budget from receiving the goals to the finished trajectory (default 1 s).
    pub time_limit: Duration,
    /// IK tolerances for pose goals (defaults 1e-6 m, 1e-6 rad; tighter than any goal tolerance).
    pub ik_tolerances: IkTolerances,
    /// The numerical IK used for chains that are not of UR structure (`max_solutions` distinct
    /// solutions per goal are tried, default 8).
    pub numeric_ik: NumericIkSettings,
    /// Joint-goal candidates tried per pose goal, nearest to the start first (default 8).
    pub max_candidates_per_goal: usize,
    /// Back-off of the approach chain of a pose goal along the TCP z axis: total distance and
    /// step (metres; defaults 0.15 and 0.03), computed for the `approach_candidates` nearest
    /// candidates (default 4).
    pub approach_distance: f64,
    pub approach_step: f64,
    pub approach_candidates: usize,
    /// The optimiser path source (Clarabel SQP of the safety crate); `repair.max_time` bounds
    /// one SQP run (default 0.15 s).
    pub repair: RepairSettings,
    /// Fraction of the remaining budget the optimiser's SQP runs may use before the sampler
    /// takes over (default 0.4).
    pub optimizer_share: f64,
    /// Fraction of `time_limit` kept back from the path sources for the final certification
    /// and timing, so that a path found late still leaves in time (default 0.05: 50 ms of 1 s).
    /// Whatever happens, a plan that would end after `time_limit` ends in `NoPath` instead.
    pub final_reserve: f64,
    /// The sampling fallback.
    pub rrt: RrtSettings,
    /// Time parameterisation.
    pub timing: TimingSettings,
    /// Acceleration limit (rad/s^2) for joints whose URDF gives none (URDF 1.0 has no
    /// acceleration limits; the UR and Franka descriptions publish none) (default 4.0).
    pub default_acceleration_limit: f64,
    /// Fractions of the velocity and acceleration limits the trajectory may use, as MoveIt's
    /// scaling factors (defaults 1.0).
    pub velocity_scaling: f64,
    pub acceleration_scaling: f64,
    /// Seed of every random choice (restarts, sampler); equal seeds give equal plans (default 0).
    pub seed: u64,
}

impl Default for PlannerSettings {
    fn default() -> Self {
        PlannerSettings {
            time_limit: Duration::from_secs(1),
            ik_tolerances: IkTolerances::default(),
            numeric_ik: NumericIkSettings {
                max_solutions: 8,
                max_attempts: 60,
                ..Default::default()
            },
            max_candidates_per_goal: 8,
            approach_distance: 0.15,
            approach_step: 0.03,
            approach_candidates: 4,
            repair: RepairSettings {
                max_time: Duration::from_millis(150),
                ..Default::default()
            },
            optimizer_share: 0.4,
            final_reserve: 0.05,
            rrt: RrtSettings::default(),
            timing: TimingSettings::default(),
            default_acceleration_limit: 4.0,
            velocity_scaling: 1.0,
            acceleration_scaling: 1.0,
            seed: 0,
        }
    }
}

/// The longest planning budget [`PlannerSettings::validate`] accepts: a day. Deadlines are
/// instants `time_limit` after the plan's start, and an instant cannot be arbitrarily far off.
pub const MAX_TIME_LIMIT: Duration = Duration::from_secs(86_400);

impl PlannerSettings {
    /// Checks every field; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.time_limit.is_zero() {
            return Err("time_limit must be positive".into());
        }
        if self.time_limit > MAX_TIME_LIMIT {
            return Err(format!(
                "time_limit must be at most {} s",
                MAX_TIME_LIMIT.as_secs()
            ));
        }
        self.ik_tolerances.validate().map_err(|e| e.to_string())?;
        self.numeric_ik.validate().map_err(|e| e.to_string())?;
        if !(self.approach_distance.is_finite() && self.approach_distance >= 0.0) {
            return Err("approach_distance must be non-negative".into());
        }
        if !(self.approach_step.is_finite() && self.approach_step > 0.0) {
            return Err("approach_step must be positive".into());
        }
        if self.max_candidates_per_goal == 0 {
            return Err("max_candidates_per_goal must be at least 1".into());
        }
        self.repair.validate().map_err(|e| e.to_string())?;
        if !(self.optimizer_share > 0.0 && self.optimizer_share <= 1.0) {
            return Err(format!(
                "optimizer_share must be in (0, 1], got {}",
                self.optimizer_share
            ));
        }
        if !(self.final_reserve >= 0.0 && self.final_reserve < 1.0) {
            return Err(format!(
                "final_reserve must be in [0, 1), got {}",
                self.final_reserve
            ));
        }
        self.rrt.validate()?;
        self.timing.validate().map_err(|e| e.to_string())?;
        if !(self.default_acceleration_limit.is_finite() && self.default_acceleration_limit > 0.0) {
            return Err("default_acceleration_limit must be positive".into());
        }
        for (name, v) in [
            ("velocity_scaling", self.velocity_scaling),
            ("acceleration_scaling", self.acceleration_scaling),
        ] {
            if !(v > 0.0 && v <= 1.0) {
                return Err(format!("{name} must be in (0, 1], got {v}"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_limits_from_a_nanosecond_to_a_day_are_accepted_and_others_refused() {
        let with = |time_limit| PlannerSettings {
            time_limit,
            ..PlannerSettings::default()
        };
        for ok in [
            Duration::from_nanos(1),
            Duration::from_secs(1),
            MAX_TIME_LIMIT,
        ] {
            assert_eq!(with(ok).validate(), Ok(()), "{ok:?}");
        }
        for bad in [
            Duration::ZERO,
            MAX_TIME_LIMIT + Duration::from_nanos(1),
            Duration::MAX,
        ] {
            let e = with(bad).validate().unwrap_err();
            assert!(e.starts_with("time_limit must be"), "{bad:?}: {e}");
        }
    }
}
