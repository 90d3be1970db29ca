//! The policy's observation: one function builds it for the training environment
//! ([`crate::env::Env`]) and for the planner's policy path source, so that a trained actor sees
//! at planning time exactly what it saw in training.
//!
//! # Layout (`n` = joints, `L` = robot bodies with geometry: links, then attachments)
//!
//! | slice                         | content                                                   | scale                         |
//! |-------------------------------|-----------------------------------------------------------|-------------------------------|
//! | `[0, n)`                      | joint positions, `(q - mid) / half_range` per joint       | limits to [-1, 1] (unbounded: `q / pi`) |
//! | `[n, n+3)`                    | TCP position error `p_goal - p_tcp`, world frame          | / `position_scale` (1 m)      |
//! | `[n+3, n+6)`                  | TCP orientation error, rotation vector of `R_goal R_tcp^T`, world frame | / `rotation_scale` (pi rad) |
//! | `[n+6, 2n+6)`                 | joint offset `q_goal - q` to the nearest IK goal (Euclidean in joint space; of the configurations `EnvConfig::goal_choice` keeps) | / `joint_offset_scale` (pi rad) |
//! | `[2n+6, 2n+6+4L)`             | per body: closest-obstacle distance, then the unit direction towards it (world frame, zero beyond range) | distance / `distance_scale` (2 m, the safety crate's feature range), clamped to [-1, 1] |
//! | `[2n+6+4L, 3n+6+4L)`          | the previous action (zero on the first step)              | already in [-1, 1]            |
//!
//! For the UR10 with the generated scenes' three-box gripper, n = 6 and L = 10: 64 values.
//! Nothing is clipped except the obstacle distance, so large errors stay visible to the policy.

use nalgebra::Isometry3;
use prophet_safety::features::FEATURE_RANGE;
use prophet_safety::{CollisionWorld, FeatureWarmStart, LinkFeature};
use serde::{Deserialize, Serialize};

/// Scales of the observation (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObservationSettings {
    /// Metres of TCP position error that map to 1 (default 1).
    pub position_scale: f64,
    /// Radians of TCP rotation error that map to 1 (default pi).
    pub rotation_scale: f64,
    /// Radians of joint offset to the nearest IK goal that map to 1 (default pi).
    pub joint_offset_scale: f64,
    /// Metres of obstacle distance that map to 1 (default 2, the safety crate's feature range).
    pub distance_scale: f64,
}

impl Default for ObservationSettings {
    fn default() -> Self {
        ObservationSettings {
            position_scale: 1.0,
            rotation_scale: std::f64::consts::PI,
            joint_offset_scale: std::f64::consts::PI,
            distance_scale: FEATURE_RANGE,
        }
    }
}

impl ObservationSettings {
    /// Every scale must be finite and positive.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("position_scale", self.position_scale),
            ("rotation_scale", self.rotation_scale),
            ("joint_offset_scale", self.joint_offset_scale),
            ("distance_scale", self.distance_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("observation.{name} = {v} must be finite and > 0"));
            }
        }
        Ok(())
    }
}

/// The observation length for `dof` joints and `bodies` feature bodies.
pub fn observation_dim(dof: usize, bodies: usize) -> usize {
    3 * dof + 6 + 4 * bodies
}

/// What the observation is built from (all world frame, metres and radians).
#[derive(Debug, Clone, Copy)]
pub struct ObservationInputs<'a> {
    pub q: &'a [f64],
    /// Joint limits, chain order.
    pub lower: &'a [f64],
    pub upper: &'a [f64],
    pub tcp: &'a Isometry3<f64>,
    pub goal: &'a Isometry3<f64>,
    /// The IK goal configuration nearest to `q`.
    pub nearest_goal: &'a [f64],
    /// The safety crate's per-body features at `q`.
    pub features: &'a [LinkFeature],
    pub previous_action: &'a [f32],
}

/// Writes the observation of `inputs` into `out` (cleared first), in the layout of the module
/// doc.
pub fn build_observation(
    settings: &ObservationSettings,
    inputs: &ObservationInputs<'_>,
    out: &mut Vec<f32>,
) {
    out.clear();
    for ((&q, &lo), &hi) in inputs.q.iter().zip(inputs.lower).zip(inputs.upper) {
        let v = if lo.is_finite() && hi.is_finite() && hi > lo {
            (q - 0.5 * (lo + hi)) / (0.5 * (hi - lo))
        } else {
            q / std::f64::consts::PI
        };
        out.push(v as f32);
    }
    let dp = inputs.goal.translation.vector - inputs.tcp.translation.vector;
    for v in dp.iter() {
        out.push((v / settings.position_scale) as f32);
    }
    let dr = (inputs.goal.rotation * inputs.tcp.rotation.inverse()).scaled_axis();
    for v in dr.iter() {
        out.push((v / settings.rotation_scale) as f32);
    }
    for (g, q) in inputs.nearest_goal.iter().zip(inputs.q) {
        out.push(((g - q) / settings.joint_offset_scale) as f32);
    }
    for f in inputs.features {
        out.push((f.distance / settings.distance_scale).clamp(-1.0, 1.0) as f32);
        out.extend(f.direction.iter().map(|&d| d as f32));
    }
    out.extend_from_slice(inputs.previous_action);
}

/// A goal as the policy sees it: the TCP pose and the IK configurations that reach it.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalConfigurations {
    pub pose: Isometry3<f64>,
    /// At least one; each reaches `pose`.
    pub configurations: Vec<Vec<f64>>,
}

impl GoalConfigurations {
    /// Index of the configuration nearest to `q` (Euclidean joint distance).
    pub fn nearest(&self, q: &[f64]) -> usize {
        let mut best = (0, f64::INFINITY);
        for (i, c) in self.configurations.iter().enumerate() {
            let d: f64 = c.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
            if d < best.1 {
                best = (i, d);
            }
        }
        best.0
    }
}

/// What an observation step measured besides the observation itself (the reward and the end
/// of an episode use these).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    pub tcp: Isometry3<f64>,
    /// |p_goal - p_tcp| (m).
    pub position_error: f64,
    /// Rotation angle between the TCP and goal orientations (rad, [0, pi]).
    pub rotation_error: f64,
    /// The smallest per-body obstacle distance (m; the feature range when nothing is near;
    /// negative when penetrating).
    pub min_obstacle_distance: f64,
    /// Index of the nearest goal configuration.
    pub nearest: usize,
}

/// Builds observations from a collision world, keeping its buffers between calls. The one
/// place where the safety crate's queries become an observation.
#[derive(Debug, Clone, Default)]
pub struct Observer {
    pub settings: ObservationSettings,
    features: Vec<LinkFeature>,
    warm: FeatureWarmStart,
}

impl Observer {
    pub fn new(settings: ObservationSettings) -> Self {
        Observer {
            settings,
            features: Vec::new(),
            warm: FeatureWarmStart::new(),
        }
    }

    /// The number of feature bodies of `world` (links with geometry, then attachments).
    pub fn feature_bodies(&mut self, world: &CollisionWorld) -> usize {
        let q = vec![0.0; world.dof()];
        world.link_features(&q, &mut self.features);
        self.features.len()
    }

    /// The features of the last [`observe`](Self::observe).
    pub fn features(&self) -> &[LinkFeature] {
        &self.features
    }

    /// Observes configuration `q` in `world` heading for `goal` after `previous_action`: writes
    /// the observation into `out` and returns what was measured.
    ///
    /// The features come from the safety crate's warm-started search
    /// ([`CollisionWorld::link_features_warm`], kept between calls): the same values as
    /// [`CollisionWorld::link_features`], cheaper when consecutive calls observe nearby
    /// configurations.
    pub fn observe(
        &mut self,
        world: &CollisionWorld,
        q: &[f64],
        goal: &GoalConfigurations,
        previous_action: &[f32],
        out: &mut Vec<f32>,
    ) -> Measured {
        world.link_features_warm(q, FEATURE_RANGE, &mut self.warm, &mut self.features);
        self.measure(world, q, goal, previous_action, out)
    }

    /// [`Self::observe`] and whether `q` collides: a checked pair closer than `margin`
    /// (arm-obstacle pairs from the features, self pairs from the safety crate's validity
    /// check), with the bodies placed once
    /// ([`CollisionWorld::link_features_and_validity`]). Equals
    /// `m.min_obstacle_distance < margin || !world.is_valid(q, margin)`.
    pub fn observe_checked(
        &mut self,
        world: &CollisionWorld,
        q: &[f64],
        goal: &GoalConfigurations,
        previous_action: &[f32],
        margin: f64,
        out: &mut Vec<f32>,
    ) -> (Measured, bool) {
        let valid = world.link_features_and_validity(
            q,
            FEATURE_RANGE,
            margin,
            &mut self.warm,
            &mut self.features,
        );
        let m = self.measure(world, q, goal, previous_action, out);
        (m, !valid || m.min_obstacle_distance < margin)
    }

    /// The observation and measurements at `q` from the features already computed.
    fn measure(
        &self,
        world: &CollisionWorld,
        q: &[f64],
        goal: &GoalConfigurations,
        previous_action: &[f32],
        out: &mut Vec<f32>,
    ) -> Measured {
        let tcp = world.chain().tcp_pose(q);
        let nearest = goal.nearest(q);
        let (lower, upper) = world.limits();
        build_observation(
            &self.settings,
            &ObservationInputs {
                q,
                lower,
                upper,
                tcp: &tcp,
                goal: &goal.pose,
                nearest_goal: &goal.configurations[nearest],
                features: &self.features,
                previous_action,
            },
            out,
        );
        let min_obstacle_distance = self
            .features
            .iter()
            .map(|f| f.distance)
            .fold(FEATURE_RANGE, f64::min);
        Measured {
            tcp,
            position_error: (goal.pose.translation.vector - tcp.translation.vector).norm(),
            rotation_error: tcp.rotation.angle_to(&goal.pose.rotation),
            min_obstacle_distance,
            nearest,
        }
    }
}
