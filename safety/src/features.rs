//! Per-link closest-obstacle features for the policy's observation: for each robot link and
//! attachment, the distance to its closest obstacle within a feature range and the unit
//! direction towards it.
//!
//! Uses the broad phase, bounds and narrow phase of `clearance.rs` (see its module doc).

use nalgebra::Vector3;

use crate::clearance::prunable;
use crate::collision_model::Body;
use crate::shape::to_vector3;
use crate::world::CollisionWorld;

/// Closest obstacle of one robot link or attachment (for the policy's observation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkFeature {
    /// The link or attachment.
    pub body: Body,
    /// Distance to the closest obstacle (m), capped at the feature range ([`FEATURE_RANGE`]
    /// unless [`CollisionWorld::link_features_within`] was given another).
    pub distance: f64,
    /// Unit direction from the body towards that obstacle (zero beyond the range).
    pub direction: Vector3<f64>,
    /// The obstacle, when one is within range.
    pub obstacle: Option<Body>,
}

/// Obstacles farther than this (m) are reported as "at range" in [`LinkFeature`]s.
pub const FEATURE_RANGE: f64 = 2.0;

impl CollisionWorld {
    /// For each robot link and attachment with geometry (in body order): the distance to its
    /// closest obstacle (capped at [`FEATURE_RANGE`]) and the unit direction towards it.
    /// [`Self::link_features_within`] with `range = FEATURE_RANGE`.
    pub fn link_features(&self, q: &[f64], out: &mut Vec<LinkFeature>) {
        self.link_features_within(q, FEATURE_RANGE, out);
    }

    /// [`Self::link_features`] with another feature range (m): a body whose obstacles are all
    /// at least `range` away gets `distance = range`, a zero direction and no obstacle.
    /// Distances below the range are the pair distances of [`Self::active_pairs`] (minimum over
    /// the owner's bodies).
    ///
    /// # Search
    /// Each body collects the obstacles that the BVH keeps within the owner's best distance so
    /// far (initially `range`), each with the lower bound of [`Self::obstacle_bound`] (bounding
    /// capsule and sphere, AABB gap), and runs the narrow phase in increasing order of that
    /// bound with the best distance as cutoff, stopping at the first obstacle whose positive
    /// bound reaches the best distance: no later one can be closer. Usually the first
    /// obstacle is the closest and the rest are skipped.
    pub fn link_features_within(&self, q: &[f64], range: f64, out: &mut Vec<LinkFeature>) {
        out.clear();
        self.with_scratch(|s| {
            self.place_bodies(q, s);
            let mut cands = std::mem::take(&mut s.cands);
            for b in 0..self.bodies.len() {
                let owner = self.bodies[b].owner;
                if out.last().map(|f| f.body) != Some(owner) {
                    out.push(LinkFeature {
                        body: owner,
                        distance: range,
                        direction: Vector3::zeros(),
                        obstacle: None,
                    });
                }
                let feature = out.last_mut().expect("pushed");
                let start = feature.distance;
                cands.clear();
                self.for_obstacles_near(
                    b,
                    &s.aabbs[b],
                    || start,
                    |o| {
                        let lb = self.obstacle_bound(s, b, o);
                        if !prunable(lb, start) {
                            cands.push((lb, b as u32, o as u32, false));
                        }
                        true
                    },
                );
                cands.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
                for &(lb, _, o, _) in &cands {
                    if prunable(lb, feature.distance) {
                        break;
                    }
                    let o = o as usize;
                    if let Some(h) = self.body_obstacle(b, &s.poses[b], o, feature.distance) {
                        if h.dist < feature.distance {
                            feature.distance = h.dist;
                            feature.direction = to_vector3(h.n);
                            feature.obstacle = Some(Body::Obstacle(o));
                        }
                    }
                }
            }
            s.cands = cands;
        });
    }
}
