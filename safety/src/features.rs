//! Per-link closest-obstacle features for the policy's observation: for each robot link and
//! attachment, the distance to its closest obstacle within a feature range and the unit
//! direction towards it.
//!
//! Uses the broad phase, bounds and narrow phase of `clearance.rs` (see its module doc).
//!
//! # Warm starts (for environment steps and policy rollouts)
//! [`CollisionWorld::link_features_warm`] answers the same question as
//! [`CollisionWorld::link_features_within`] at a sequence of nearby configurations. A
//! [`FeatureWarmStart`] remembers, per body, the obstacle that was closest at the last query.
//! The next query runs the narrow phase on that pair first, so that the best distance is
//! (usually) already the final one when the other obstacles are visited: those are then pruned
//! by their lower bounds or end early in the narrow phase ("farther than the cutoff"). With few
//! obstacles the candidates are collected by a linear scan of the obstacles' bounds instead of
//! the BVH (the same candidates or more: the BVH only prunes pairs whose bound already prunes
//! them). Only the order of the visit changes: every pair starts GJK where the cold search
//! starts it, and a pair's result does not depend on the cutoff unless it lies beyond it, so
//! the features are the cold search's values bit for bit (up to which obstacle is named when
//! two are exactly equally close). Starting GJK along the pair's last normal would save about
//! 13 % more instructions per environment step but moves directions by up to 2.3e-6 (GJK's
//! tolerance), so it is not done.
//!
//! [`CollisionWorld::link_features_and_validity`] also answers [`CollisionWorld::is_valid`]
//! from the same placed bodies: the arm-obstacle part from the features (their minimum against
//! the margin), the self pairs as `is_valid` checks them.
//!
//! A body that is its owner's only body and did not move since the last warm query (the
//! robot's base link; any link whose joints all stayed put) gets its remembered feature back
//! when the obstacles are the same shapes at the same poses, bit for bit ([`Unmoved`]): one
//! narrow phase fewer per step.
//!
//! Both warm entry points test a pair's AABB gap alone before its full lower bound (which is
//! at least that gap): a pair the gap prunes is one the full bound prunes, so the candidates and
//! their order are the same, and most of the 100 body-obstacle pairs of a step end there.

use std::sync::Arc;

use nalgebra::Vector3;
use parry3d_f64::math::Pose;
use parry3d_f64::shape::SharedShape;

use crate::clearance::{aabb_gap, prunable, Scratch};
use crate::collision_model::Body;
use crate::shape::to_vector3;
use crate::world::CollisionWorld;

/// Up to this many obstacles, candidates come from a linear scan of their bounds, not the BVH.
const LINEAR_SCAN: usize = 64;

/// Per body: the obstacle that was closest at the last warm query (only a hint: a stale or
/// foreign one, from another world or before obstacles moved, costs time, never correctness),
/// and the feature of a body that did not move (see [`Unmoved`]).
#[derive(Debug, Clone, Default)]
pub struct FeatureWarmStart {
    last: Vec<Option<u32>>,
    /// The world that `unmoved` was computed in: every obstacle (shape, world pose) and every
    /// body (shape, obstacles it is not checked against). Holding the shapes keeps their
    /// identity: an address compared below cannot be reused while it is held.
    scene: Vec<(SharedShape, Pose)>,
    bodies: Vec<(SharedShape, Vec<u32>)>,
    unmoved: Vec<Option<Unmoved>>,
}

impl FeatureWarmStart {
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets every remembered pair and feature.
    pub fn clear(&mut self) {
        self.last.clear();
        self.scene.clear();
        self.bodies.clear();
        self.unmoved.clear();
    }

    /// Whether `scene` and `bodies` hold exactly the obstacles and bodies of `world` (the same
    /// shapes, obstacle poses bit for bit, the same exclusions); when not, they are made to and
    /// every remembered feature is forgotten.
    fn same_world(&mut self, world: &CollisionWorld) -> bool {
        let same = self.scene.len() == world.obstacles.len()
            && self.bodies.len() == world.bodies.len()
            && self
                .scene
                .iter()
                .zip(&world.obstacles)
                .all(|((shape, pose), o)| {
                    Arc::ptr_eq(&shape.0, &o.shape.0) && same_pose(pose, &o.world)
                })
            && self
                .bodies
                .iter()
                .zip(world.bodies.iter().zip(&world.excluded))
                .all(|((shape, excluded), (b, e))| {
                    Arc::ptr_eq(&shape.0, &b.shape.0) && excluded == e
                });
        if !same {
            self.scene.clear();
            self.scene
                .extend(world.obstacles.iter().map(|o| (o.shape.clone(), o.world)));
            self.bodies.clear();
            self.bodies.extend(
                world
                    .bodies
                    .iter()
                    .zip(&world.excluded)
                    .map(|(b, e)| (b.shape.clone(), e.clone())),
            );
            self.unmoved.clear();
            self.unmoved.resize(world.bodies.len(), None);
        }
        same
    }
}

/// The feature of a body that is its owner's only body, as computed at the last warm query
/// with this world pose of the body (bit for bit) and this feature range, in the world of
/// [`FeatureWarmStart::scene`] and [`FeatureWarmStart::bodies`]. The search is a function of
/// exactly these (the shapes determine every derived volume, core and bound), so when they are
/// all the same the feature is too, bit for bit: the robot's base link never moves, and a link
/// whose joints all stay put (at a limit) does not either.
#[derive(Debug, Clone, Copy)]
struct Unmoved {
    pose: Pose,
    range: f64,
    distance: f64,
    direction: Vector3<f64>,
    obstacle: Option<Body>,
}

/// Bitwise equality of two poses (`==` would take -0 for 0).
fn same_pose(a: &Pose, b: &Pose) -> bool {
    let bits = |p: &Pose| {
        let (r, t) = (p.rotation, p.translation);
        [r.x, r.y, r.z, r.w, t.x, t.y, t.z].map(f64::to_bits)
    };
    bits(a) == bits(b)
}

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
                let feature = owner_feature(out, owner, range);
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
                self.closest_candidate(b, &s.poses[b], &mut cands, feature);
            }
            s.cands = cands;
        });
    }

    /// Brings `feature` (body `b` at `pose`) down to the closest of the candidate obstacles
    /// `cands` (lower bound, _, obstacle, _), tried in the order of their lower bounds until one
    /// bound passes the best distance; returns the last obstacle that improved it.
    fn closest_candidate(
        &self,
        b: usize,
        pose: &Pose,
        cands: &mut [(f64, u32, u32, bool)],
        feature: &mut LinkFeature,
    ) -> Option<usize> {
        cands.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
        let mut improved = None;
        for &(lb, _, o, _) in cands.iter() {
            if prunable(lb, feature.distance) {
                break;
            }
            let o = o as usize;
            if let Some(h) = self.body_obstacle(b, pose, o, feature.distance) {
                if h.dist < feature.distance {
                    feature.distance = h.dist;
                    feature.direction = to_vector3(h.n);
                    feature.obstacle = Some(Body::Obstacle(o));
                    improved = Some(o);
                }
            }
        }
        improved
    }

    /// [`Self::link_features_within`] starting from `warm` and updating it (see the module
    /// doc): the same features, fewer instructions at nearby configurations.
    pub fn link_features_warm(
        &self,
        q: &[f64],
        range: f64,
        warm: &mut FeatureWarmStart,
        out: &mut Vec<LinkFeature>,
    ) {
        self.with_scratch(|s| {
            self.place_bodies(q, s);
            self.features_placed(s, range, warm, out);
        });
    }

    /// [`Self::link_features_warm`] and, from the same placed bodies, whether every checked
    /// pair is at least `margin` apart (what [`Self::is_valid`] answers): arm-obstacle pairs by
    /// the features' minimum (when `margin < range`; otherwise by `is_valid`'s own search), self
    /// pairs exactly as `is_valid` checks them.
    pub fn link_features_and_validity(
        &self,
        q: &[f64],
        range: f64,
        margin: f64,
        warm: &mut FeatureWarmStart,
        out: &mut Vec<LinkFeature>,
    ) -> bool {
        self.with_scratch(|s| {
            self.place_bodies(q, s);
            self.features_placed(s, range, warm, out);
            if margin >= range {
                return self.valid_placed(s, margin);
            }
            if out.iter().any(|f| f.distance < margin) {
                return false;
            }
            !self.self_pairs.iter().any(|&(i, j)| {
                let (i, j) = (i as usize, j as usize);
                !prunable(aabb_gap(&s.aabbs[i], &s.aabbs[j]), margin)
                    && !prunable(self.self_bound(s, i, j), margin)
                    && matches!(self.body_body(i, j, s, margin), Some(h) if h.dist < margin)
            })
        })
    }

    /// The warm feature search at the configuration placed in `s`.
    fn features_placed(
        &self,
        s: &mut Scratch,
        range: f64,
        warm: &mut FeatureWarmStart,
        out: &mut Vec<LinkFeature>,
    ) {
        out.clear();
        warm.last.resize(self.bodies.len(), None);
        let same_world = warm.same_world(self);
        let mut cands = std::mem::take(&mut s.cands);
        let n = self.bodies.len();
        for b in 0..n {
            let owner = self.bodies[b].owner;
            let feature = owner_feature(out, owner, range);
            let excluded = &self.excluded[b];
            let pose = s.poses[b];
            // A body alone in its feature: the remembered one when nothing it depends on moved.
            let alone = (b == 0 || self.bodies[b - 1].owner != owner)
                && (b + 1 == n || self.bodies[b + 1].owner != owner);
            if let Some(u) = warm.unmoved[b].filter(|u| {
                alone
                    && same_world
                    && same_pose(&u.pose, &pose)
                    && u.range.to_bits() == range.to_bits()
            }) {
                feature.distance = u.distance;
                feature.direction = u.direction;
                feature.obstacle = u.obstacle;
                continue;
            }
            // The remembered pair first, GJK starting along its last normal.
            let tried = match warm.last[b] {
                Some(o) if (o as usize) < self.obstacles.len() && !excluded.contains(&o) => {
                    let o = o as usize;
                    if !prunable(self.obstacle_bound(s, b, o), feature.distance) {
                        if let Some(h) = self.body_obstacle(b, &pose, o, feature.distance) {
                            if h.dist < feature.distance {
                                feature.distance = h.dist;
                                feature.direction = to_vector3(h.n);
                                feature.obstacle = Some(Body::Obstacle(o));
                                warm.last[b] = Some(o as u32);
                            }
                        }
                    }
                    Some(o)
                }
                _ => None,
            };
            cands.clear();
            let bound = feature.distance;
            let aabb = s.aabbs[b];
            let mut consider = |o: usize| {
                // The AABB gap alone first: the bound is at least the gap, so a pair the gap
                // prunes is one the bound prunes (same candidates, same keys, fewer
                // instructions: most pairs end here).
                if Some(o) != tried && !prunable(aabb_gap(&aabb, &self.obstacles[o].aabb), bound) {
                    let lb = self.obstacle_bound(s, b, o);
                    if !prunable(lb, bound) {
                        cands.push((lb, b as u32, o as u32, false));
                    }
                }
            };
            if self.obstacles.len() <= LINEAR_SCAN {
                for o in 0..self.obstacles.len() {
                    if !excluded.contains(&(o as u32)) {
                        consider(o);
                    }
                }
            } else {
                self.for_obstacles_near(
                    b,
                    &s.aabbs[b],
                    || bound,
                    |o| {
                        consider(o);
                        true
                    },
                );
            }
            if let Some(o) = self.closest_candidate(b, &pose, &mut cands, feature) {
                warm.last[b] = Some(o as u32);
            }
            if alone {
                warm.unmoved[b] = Some(Unmoved {
                    pose,
                    range,
                    distance: feature.distance,
                    direction: feature.direction,
                    obstacle: feature.obstacle,
                });
            }
        }
        s.cands = cands;
    }
}

/// The feature of `owner` at the end of `out`, started at `range` (no obstacle) when the
/// previous body belonged to another owner: bodies come grouped by owner.
fn owner_feature(out: &mut Vec<LinkFeature>, owner: Body, range: f64) -> &mut LinkFeature {
    if out.last().map(|f| f.body) != Some(owner) {
        out.push(LinkFeature {
            body: owner,
            distance: range,
            direction: Vector3::zeros(),
            obstacle: None,
        });
    }
    out.last_mut().expect("pushed")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{default_urdf, generate, Family, GeneratorSettings};
    use crate::scene::Scene;

    fn world() -> CollisionWorld {
        let urdf = default_urdf();
        let dir = urdf.parent().expect("urdf folder").to_path_buf();
        let g = generate(
            Family::TableHigh,
            11,
            0,
            &dir,
            &GeneratorSettings::default(),
        )
        .unwrap();
        let path = dir.join(format!("{}.json", g.scene.name));
        CollisionWorld::from_scene(&Scene::from_str(&g.scene_json(), &path).unwrap()).unwrap()
    }

    /// White box: the remembered feature of the base body (frame 0, alone in its feature) is
    /// what a query returns while nothing it depends on changed, and is recomputed as soon as
    /// an obstacle moves or the range changes.
    #[test]
    fn an_unmoved_body_reuses_its_feature_until_an_obstacle_moves_or_the_range_changes() {
        let mut world = world();
        assert_eq!(world.bodies[0].frame, 0);
        assert_ne!(world.bodies[1].owner, world.bodies[0].owner);
        let (q0, q1) = (vec![0.1; 6], vec![-0.3, -1.2, 1.0, -0.5, 0.4, 0.2]);
        let mut warm = FeatureWarmStart::new();
        let mut out = Vec::new();
        world.link_features_warm(&q0, FEATURE_RANGE, &mut warm, &mut out);
        let base = out[0];
        // Mark the remembered value: a later query returning it has used the memory.
        warm.unmoved[0].as_mut().expect("remembered").distance = 123.0;
        world.link_features_warm(&q1, FEATURE_RANGE, &mut warm, &mut out);
        assert_eq!(out[0].distance, 123.0);
        // Another range: recomputed.
        world.link_features_warm(&q1, 1.9, &mut warm, &mut out);
        assert_eq!(out[0].distance, base.distance);
        warm.unmoved[0].as_mut().expect("remembered").distance = 123.0;
        // A moved obstacle (any of them): recomputed, and equal to the cold search.
        let last = world.obstacles.last().expect("obstacles");
        let (name, pose) = (last.name.clone(), last.pose);
        world
            .move_obstacle(
                &name,
                nalgebra::Isometry3::translation(0.0, 0.0, 0.05) * pose,
            )
            .unwrap();
        world.link_features_warm(&q1, 1.9, &mut warm, &mut out);
        let mut cold = Vec::new();
        world.link_features_within(&q1, 1.9, &mut cold);
        assert_eq!(out, cold);
        assert_ne!(out[0].distance, 123.0);
    }
}
