//! [`CollisionWorld`]: the robot chain, its collision bodies, the obstacles with their BVH, and
//! the pairs that are checked. Queries live in `clearance.rs` and `segment.rs`.

use std::collections::HashSet;
use std::sync::Arc;

use nalgebra::Isometry3;
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::{Pose, Vector};
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy};
use parry3d_f64::shape::SharedShape;
use prophet_ik::Chain;

use crate::clearance::aabb_gap;
use crate::collision_model::{
    allowed_link_pairs, link_bodies, make_body, self_pair_seeds, Body, PairSeeds, RobotBody,
    SelfCollisionSettings,
};
use crate::narrow::Convex;
use crate::scene::Scene;
use crate::shape::{to_parry, to_pose, MeshError, MeshPolicy, ShapeSpec};

/// Why a collision world could not be built or updated.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SafetyError {
    #[error("collision geometry of link {link:?}: {source}")]
    LinkGeometry {
        link: String,
        #[source]
        source: MeshError,
    },
    #[error("shape of {name:?}: {source}")]
    Shape {
        name: String,
        #[source]
        source: MeshError,
    },
    #[error("cannot read the URDF {path}: {message}")]
    Urdf { path: String, message: String },
    #[error("an obstacle named {name:?} already exists")]
    DuplicateObstacle { name: String },
    #[error("no obstacle named {name:?}")]
    UnknownObstacle { name: String },
    #[error("invalid settings: {0}")]
    Settings(String),
}

impl SafetyError {
    /// A short machine-readable name of the error kind.
    pub fn kind(&self) -> &'static str {
        match self {
            SafetyError::LinkGeometry { .. } => "link_geometry",
            SafetyError::Shape { .. } => "invalid_shape",
            SafetyError::Urdf { .. } => "unreadable_urdf",
            SafetyError::DuplicateObstacle { .. } => "duplicate_obstacle",
            SafetyError::UnknownObstacle { .. } => "unknown_obstacle",
            SafetyError::Settings(_) => "invalid_settings",
        }
    }
}

/// One obstacle in the world.
#[derive(Debug, Clone)]
pub struct ObstacleEntry {
    pub name: String,
    /// Pose of the scene shape in the world (URDF conventions).
    pub pose: Isometry3<f64>,
    pub spec: ShapeSpec,
    pub shape: SharedShape,
    /// Pose of the parry shape in the shape frame (z-to-y fix of cylinders).
    pub local: Isometry3<f64>,
    /// World pose of the parry shape.
    pub world: Pose,
    pub aabb: Aabb,
    /// False for a non-convex mesh (a `TriMesh`; see `shape.rs`).
    pub convex: bool,
    /// False for an open non-convex mesh: a surface without an inside (see `shape.rs`).
    pub solid: bool,
    /// The convex form for the narrow phase (`narrow.rs`); `None` for a non-convex mesh.
    pub(crate) core: Option<Convex>,
    /// World bounding sphere (centre, radius) for the lower bounds of `bounds.rs`.
    pub(crate) sphere: (Vector, f64),
}

/// The robot, its collision bodies, the obstacles and the checked pairs. `Send + Sync`; every
/// query takes `&self` and uses per-thread scratch buffers.
#[derive(Debug, Clone)]
pub struct CollisionWorld {
    pub(crate) chain: Chain,
    pub(crate) bodies: Vec<RobotBody>,
    /// Names of attachments, by `Body::Attachment` index.
    pub(crate) attachment_names: Vec<String>,
    /// Pairs of robot bodies (indices into `bodies`, smaller first) that are checked.
    pub(crate) self_pairs: Vec<(u32, u32)>,
    /// GJK's starting simplices of self pair `(i, j)` at `i * bodies.len() + j`, for the link
    /// pairs that have a table (`collision_model.rs`).
    pub(crate) seeds: Vec<Option<Arc<PairSeeds>>>,
    pub(crate) obstacles: Vec<ObstacleEntry>,
    pub(crate) bvh: Bvh,
    /// (body owner, obstacle name) pairs the scene allows.
    pub(crate) allowed_with_obstacles: HashSet<(Body, String)>,
    /// For each body: obstacle indices it is never checked against (from the above).
    pub(crate) excluded: Vec<Vec<u32>>,
    /// For each body of the base frame (which does not move): every checked obstacle with a
    /// lower bound of their AABB gap, in increasing gap (`None` for the other bodies).
    pub(crate) base_near: Vec<Option<Vec<(f64, u32)>>>,
    pub(crate) lower: Vec<f64>,
    pub(crate) upper: Vec<f64>,
    /// The sample's `never_close_distance`: link pairs it found never that close are not
    /// checked, so clearances up to this are certified between the links.
    pub(crate) self_clearance_limit: f64,
}

impl CollisionWorld {
    /// The world of a scene with the default self-collision settings, the never-close distance
    /// raised to the scene's clearance when that is larger (so that the scene's clearance holds
    /// between the robot's links too).
    pub fn from_scene(scene: &Scene) -> Result<Self, SafetyError> {
        let default = SelfCollisionSettings::default();
        let settings = SelfCollisionSettings {
            never_close_distance: if scene.clearance.is_finite() {
                default.never_close_distance.max(scene.clearance)
            } else {
                default.never_close_distance
            },
            ..default
        };
        Self::from_scene_with(scene, &settings)
    }

    /// The world of a scene: robot chain (with TCP and base pose), link bodies, attachments,
    /// obstacles and the allowed-collision set (adjacent, sampled, and the scene's own).
    pub fn from_scene_with(
        scene: &Scene,
        settings: &SelfCollisionSettings,
    ) -> Result<Self, SafetyError> {
        settings.validate().map_err(SafetyError::Settings)?;
        let chain = scene.chain.clone();
        let urdf_text =
            std::fs::read_to_string(&scene.urdf_path).map_err(|e| SafetyError::Urdf {
                path: scene.urdf_path.display().to_string(),
                message: e.to_string(),
            })?;
        let mut bodies = link_bodies(&chain)
            .map_err(|(link, source)| SafetyError::LinkGeometry { link, source })?;
        let allowed_links = allowed_link_pairs(&chain, &urdf_text, &bodies, settings);
        for (i, a) in scene.attachments.iter().enumerate() {
            let link = &chain.links()[a.link_index];
            // On a finger: swept with it, as the link itself (`link_bodies`).
            let shapes = vec![(a.shape.clone(), link.offset * a.pose)];
            for (spec, pose) in crate::sweep::link_shapes(link, shapes) {
                bodies.push(
                    make_body(&chain, Body::Attachment(i), link.frame, pose, &spec).map_err(
                        |source| SafetyError::Shape {
                            name: a.name.clone(),
                            source,
                        },
                    )?,
                );
            }
        }
        let attachment_names: Vec<String> =
            scene.attachments.iter().map(|a| a.name.clone()).collect();
        let owner_of = |name: &str| -> Option<Body> {
            chain.link_index(name).map(Body::Link).or_else(|| {
                attachment_names
                    .iter()
                    .position(|n| n == name)
                    .map(Body::Attachment)
            })
        };
        let mut allowed_owners: HashSet<(Body, Body)> = HashSet::new();
        let mut allowed_with_obstacles = HashSet::new();
        for (a, b) in &scene.allowed_collisions {
            match (owner_of(a), owner_of(b)) {
                (Some(x), Some(y)) => {
                    allowed_owners.insert((x.min(y), x.max(y)));
                }
                (Some(x), None) => {
                    allowed_with_obstacles.insert((x, b.clone()));
                }
                (None, Some(y)) => {
                    allowed_with_obstacles.insert((y, a.clone()));
                }
                (None, None) => {} // obstacle-obstacle pairs are never checked anyway
            }
        }
        let mut self_pairs = Vec::new();
        for i in 0..bodies.len() {
            for j in i + 1..bodies.len() {
                let (a, b) = (&bodies[i], &bodies[j]);
                let (oa, ob) = (a.owner.min(b.owner), a.owner.max(b.owner));
                if oa == ob || allowed_owners.contains(&(oa, ob)) {
                    continue;
                }
                let skip = match (oa, ob) {
                    (Body::Link(x), Body::Link(y)) => allowed_links.contains(&(x, y)),
                    // An attachment is fixed to its link.
                    (Body::Link(x), Body::Attachment(k)) => scene.attachments[k].link_index == x,
                    // Two attachments on the same frame never move relative to each other.
                    (Body::Attachment(_), Body::Attachment(_)) => a.frame == b.frame,
                    _ => false,
                };
                // Bodies in the same frame that are not an attachment against another link
                // cannot move relative to each other either.
                let fixed_together =
                    a.frame == b.frame && matches!((oa, ob), (Body::Link(_), Body::Link(_)));
                if !skip && !fixed_together {
                    self_pairs.push((i as u32, j as u32));
                }
            }
        }
        let seeds = self_pair_seeds(&chain, &urdf_text, &bodies, &self_pairs);
        let lower = chain.joints().iter().map(|j| j.limits.lower).collect();
        let upper = chain.joints().iter().map(|j| j.limits.upper).collect();
        let mut world = CollisionWorld {
            chain,
            bodies,
            attachment_names,
            self_pairs,
            seeds,
            obstacles: Vec::new(),
            bvh: Bvh::new(),
            allowed_with_obstacles,
            excluded: Vec::new(),
            base_near: Vec::new(),
            lower,
            upper,
            self_clearance_limit: settings.never_close_distance,
        };
        for o in &scene.obstacles {
            world.push_obstacle(&o.name, o.pose, &o.shape)?;
        }
        world.rebuild();
        Ok(world)
    }

    /// The robot chain (with TCP and base pose).
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Number of actuated joints.
    pub fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// Joint position limits (lower, upper), chain order.
    pub fn limits(&self) -> (&[f64], &[f64]) {
        (&self.lower, &self.upper)
    }

    /// The robot's collision bodies.
    pub fn bodies(&self) -> &[RobotBody] {
        &self.bodies
    }

    /// The largest clearance certified between the robot's own links: the allowed-collision
    /// sample's `never_close_distance` (link pairs never that close are not checked, module doc
    /// of `collision_model`). The planner refuses larger clearances.
    pub fn self_clearance_limit(&self) -> f64 {
        self.self_clearance_limit
    }

    /// The checked self pairs (indices into [`CollisionWorld::bodies`]).
    pub fn self_pairs(&self) -> &[(u32, u32)] {
        &self.self_pairs
    }

    /// The obstacles, in the order of `Body::Obstacle` indices.
    pub fn obstacles(&self) -> &[ObstacleEntry] {
        &self.obstacles
    }

    /// The name of a body: link, attachment or obstacle name.
    pub fn name(&self, body: Body) -> &str {
        match body {
            Body::Link(i) => &self.chain.links()[i].name,
            Body::Attachment(i) => &self.attachment_names[i],
            Body::Obstacle(i) => &self.obstacles[i].name,
        }
    }

    /// Adds an obstacle (shape in URDF conventions, posed in the world).
    pub fn add_obstacle(
        &mut self,
        name: &str,
        pose: Isometry3<f64>,
        shape: &ShapeSpec,
    ) -> Result<(), SafetyError> {
        self.push_obstacle(name, pose, shape)?;
        self.rebuild();
        Ok(())
    }

    /// Moves an obstacle to a new world pose.
    pub fn move_obstacle(&mut self, name: &str, pose: Isometry3<f64>) -> Result<(), SafetyError> {
        let o = self
            .obstacles
            .iter_mut()
            .find(|o| o.name == name)
            .ok_or_else(|| SafetyError::UnknownObstacle {
                name: name.to_string(),
            })?;
        o.pose = pose;
        o.world = to_pose(&(pose * o.local));
        o.aabb = o.shape.compute_aabb(&o.world);
        o.sphere = bounding_sphere(&o.shape, &o.world);
        self.rebuild();
        Ok(())
    }

    /// Removes an obstacle (later obstacles' indices shift down by one).
    pub fn remove_obstacle(&mut self, name: &str) -> Result<(), SafetyError> {
        let i = self
            .obstacles
            .iter()
            .position(|o| o.name == name)
            .ok_or_else(|| SafetyError::UnknownObstacle {
                name: name.to_string(),
            })?;
        self.obstacles.remove(i);
        self.rebuild();
        Ok(())
    }

    fn push_obstacle(
        &mut self,
        name: &str,
        pose: Isometry3<f64>,
        spec: &ShapeSpec,
    ) -> Result<(), SafetyError> {
        if self.obstacles.iter().any(|o| o.name == name) {
            return Err(SafetyError::DuplicateObstacle {
                name: name.to_string(),
            });
        }
        let ps = to_parry(spec, MeshPolicy::Exact).map_err(|source| SafetyError::Shape {
            name: name.to_string(),
            source,
        })?;
        let world = to_pose(&(pose * ps.local));
        let aabb = ps.shape.compute_aabb(&world);
        let sphere = bounding_sphere(&ps.shape, &world);
        let core = if ps.convex {
            Convex::of(&ps.shape)
        } else {
            None
        };
        self.obstacles.push(ObstacleEntry {
            name: name.to_string(),
            pose,
            spec: spec.clone(),
            shape: ps.shape,
            local: ps.local,
            world,
            aabb,
            convex: ps.convex,
            solid: ps.solid,
            core,
            sphere,
        });
        Ok(())
    }

    /// Rebuilds the BVH over obstacle AABBs and the per-body exclusion lists.
    fn rebuild(&mut self) {
        let leaves: Vec<Aabb> = self.obstacles.iter().map(|o| o.aabb).collect();
        self.bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves);
        self.excluded = self
            .bodies
            .iter()
            .map(|b| {
                self.obstacles
                    .iter()
                    .enumerate()
                    .filter(|(_, o)| {
                        self.allowed_with_obstacles
                            .contains(&(b.owner, o.name.clone()))
                    })
                    .map(|(i, _)| i as u32)
                    .collect()
            })
            .collect();
        let mut frames = vec![Isometry3::identity(); self.chain.dof() + 1];
        self.chain
            .joint_frames_into(&vec![0.0; self.chain.dof()], &mut frames);
        self.base_near = self
            .bodies
            .iter()
            .zip(&self.excluded)
            .map(|(b, excluded)| {
                (b.frame == 0).then(|| {
                    let aabb = b.local_aabb.transform_by(&to_pose(&(frames[0] * b.local)));
                    let mut near: Vec<(f64, u32)> = (0..self.obstacles.len() as u32)
                        .filter(|o| !excluded.contains(o))
                        .map(|o| {
                            // Less a margin for the rounding of the queries' own AABBs.
                            let gap = aabb_gap(&aabb, &self.obstacles[o as usize].aabb);
                            ((gap - 1e-9).max(0.0), o)
                        })
                        .collect();
                    near.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
                    near
                })
            })
            .collect();
    }
}

/// World bounding sphere of a shape at a pose.
fn bounding_sphere(shape: &SharedShape, pose: &Pose) -> (Vector, f64) {
    let b = shape.compute_bounding_sphere(pose);
    (b.center(), b.radius() * (1.0 + 1e-12) + 1e-12)
}

/// Shares one world between threads.
pub type SharedWorld = Arc<CollisionWorld>;

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The minimum over every checked pair, each by the narrow phase alone (no broad phase).
    fn all_pairs_minimum(w: &CollisionWorld, q: &[f64]) -> f64 {
        w.with_scratch(|s| {
            w.place_bodies(q, s);
            let mut best = f64::INFINITY;
            for b in 0..w.bodies.len() {
                for o in 0..w.obstacles.len() {
                    if w.excluded[b].contains(&(o as u32)) {
                        continue;
                    }
                    if let Some(h) = w.body_obstacle(b, &s.poses[b], o, 1e6) {
                        best = best.min(h.dist);
                    }
                }
            }
            for &(i, j) in &w.self_pairs {
                if let Some(h) = w.body_body(i as usize, j as usize, s, 1e6) {
                    best = best.min(h.dist);
                }
            }
            best
        })
    }

    #[test]
    fn clearance_follows_obstacles_added_moved_and_removed_beside_the_base() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/safety");
        let mut w =
            CollisionWorld::from_scene(&Scene::from_file(dir.join("clear.json")).unwrap()).unwrap();
        let at = |x: f64, y: f64, z: f64| {
            Isometry3::from_parts(Translation3::new(x, y, z), Default::default())
        };
        let ball = ShapeSpec::Sphere { radius: 0.05 };
        let mut rng = ChaCha8Rng::seed_from_u64(14);
        let (lo, hi) = w.limits();
        let qs: Vec<Vec<f64>> = (0..50)
            .map(|_| {
                (0..6)
                    .map(|k| rng.random_range(lo[k].max(-3.2)..hi[k].min(3.2)))
                    .collect()
            })
            .collect();
        let check = |w: &CollisionWorld| {
            for q in &qs {
                let (got, want) = (w.clearance(q).distance, all_pairs_minimum(w, q));
                assert!((got - want).abs() <= 1e-9, "{got} vs {want}");
            }
        };
        w.add_obstacle("far", at(1.5, 0.0, 0.3), &ball).unwrap();
        check(&w);
        // Beside the base link (the base frame's obstacle list, kept with the world).
        w.add_obstacle("base", at(0.14, 0.0, 0.05), &ball).unwrap();
        check(&w);
        w.move_obstacle("base", at(0.0, 0.3, 0.05)).unwrap();
        check(&w);
        w.move_obstacle("far", at(0.0, -0.12, 0.02)).unwrap();
        check(&w);
        w.remove_obstacle("base").unwrap();
        check(&w);
    }
}
