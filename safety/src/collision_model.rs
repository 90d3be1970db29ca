//! The robot's collision model: one body per collision geometry of every chain link (path links
//! and links fixed to them) and per scene attachment, and the set of self pairs that are checked.
//!
//! # Allowed collisions (self pairs never checked)
//! A pair of robot links is never checked when
//! 1. the links are adjacent: their frames are the same or consecutive (`|frame_a - frame_b| <= 1`,
//!    i.e. one actuated joint or only fixed joints between them), or
//! 2. over [`SelfCollisionSettings::samples`] seeded random configurations (default 20,000) the
//!    pair is either in contact in every sample (it would make every configuration invalid:
//!    MoveIt's "always in collision") or never comes within
//!    [`SelfCollisionSettings::never_close_distance`] (default 0.02 m) of each other.
//!
//! The distance between two links depends only on the joints between their frames, so the
//! sample draws only those joints (uniform within limits; continuous joints in [-pi, pi]) and
//! keeps the others at zero: the sample is dense in the pair's own low-dimensional space (2-3
//! joints for most pairs) rather than spread over all joints. Requiring a 2 cm gap rather than
//! "no contact" guards against near-misses between samples. This is still a sample, not a proof:
//! [`SelfCollisionSettings`] can be tightened (more samples, larger distance) for a new robot.
//!
//! Attachments collide with every link except the one they are fixed to (and with attachments on
//! other frames); the scene's `allowed_collisions` remove further pairs (see `world.rs`).
//!
//! The sampled set is computed once per process and robot and cached in memory, keyed by a hash
//! of the URDF text, the chain's base and tip and the settings (see [`allowed_link_pairs`]).

use std::collections::hash_map::DefaultHasher;
use std::collections::{HashMap, HashSet};
use std::hash::{Hash, Hasher};
use std::sync::{Arc, Mutex, OnceLock};

use nalgebra::{Isometry3, Point3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::query;
use parry3d_f64::shape::SharedShape;
use prophet_ik::{Chain, Motion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::bounds::BoundingCapsule;
use crate::narrow::Convex;
use crate::shape::{to_parry, to_pose, MeshError, MeshPolicy, ShapeSpec};

/// What a collision body belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(tag = "kind", content = "index", rename_all = "snake_case")]
pub enum Body {
    /// Index into `Chain::links()`.
    Link(usize),
    /// Index into the scene's attachments.
    Attachment(usize),
    /// Index into the world's obstacles.
    Obstacle(usize),
}

/// One rigid collision shape moving with a chain frame.
#[derive(Debug, Clone)]
pub struct RobotBody {
    /// The link or attachment it belongs to.
    pub owner: Body,
    /// The chain frame it moves with (0 = base, i + 1 = after joint i).
    pub frame: usize,
    /// Pose of the parry shape in that frame.
    pub local: Isometry3<f64>,
    pub shape: SharedShape,
    /// AABB of the parry shape in its own frame.
    pub local_aabb: Aabb,
    /// Bounding sphere centre in the frame's coordinates and radius (metres).
    pub sphere_center: Point3<f64>,
    pub sphere_radius: f64,
    /// A point inside the body, in the parry shape's frame.
    pub interior_point: Point3<f64>,
    /// The shape as a grown convex core for the narrow phase (`narrow.rs`).
    pub(crate) convex: Convex,
    /// A capsule containing the shape, in the parry shape's frame (`bounds.rs`).
    pub(crate) capsule: BoundingCapsule,
    /// For each actuated joint k < frame: a configuration-independent bound on the distance
    /// from joint k's origin to `sphere_center` (metres); empty entries for k >= frame.
    pub reach: Vec<f64>,
}

/// How the sampled part of the allowed-collision set is computed.
#[derive(Debug, Clone, PartialEq)]
pub struct SelfCollisionSettings {
    /// Random configurations per link pair (default 20,000).
    pub samples: usize,
    /// A pair that never comes closer than this over the sample is disabled (m, default 0.02).
    pub never_close_distance: f64,
    /// Seed of the sample (default 7).
    pub seed: u64,
}

impl Default for SelfCollisionSettings {
    fn default() -> Self {
        Self {
            samples: 20_000,
            never_close_distance: 0.02,
            seed: 7,
        }
    }
}

impl SelfCollisionSettings {
    pub fn validate(&self) -> Result<(), String> {
        if self.samples == 0 {
            return Err("samples must be > 0".into());
        }
        if !(self.never_close_distance.is_finite() && self.never_close_distance >= 0.0) {
            return Err(format!(
                "never_close_distance must be finite and >= 0, got {}",
                self.never_close_distance
            ));
        }
        Ok(())
    }
}

/// Builds a body for a shape posed at `pose_in_frame` in chain frame `frame`.
pub fn make_body(
    chain: &Chain,
    owner: Body,
    frame: usize,
    pose_in_frame: Isometry3<f64>,
    spec: &ShapeSpec,
) -> Result<RobotBody, MeshError> {
    let ps = to_parry(spec, MeshPolicy::ConvexHull)?;
    let local = pose_in_frame * ps.local;
    let local_aabb = ps.shape.compute_local_aabb();
    let sphere = ps.shape.compute_local_bounding_sphere();
    let c = sphere.center();
    let sphere_center = local * Point3::new(c.x, c.y, c.z);
    let sphere_radius = sphere.radius();
    let reach = joint_reach(chain, frame, &sphere_center);
    let capsule = BoundingCapsule::of(&ps.shape);
    let convex = Convex::of(&ps.shape).ok_or_else(|| MeshError::Degenerate {
        path: std::path::PathBuf::new(),
        problem: "robot body shape is not convex".into(),
    })?;
    Ok(RobotBody {
        owner,
        frame,
        local,
        shape: ps.shape,
        local_aabb,
        sphere_center,
        sphere_radius,
        interior_point: ps.interior_point,
        convex,
        capsule,
        reach,
    })
}

/// For each joint k < frame: an upper bound, valid at every configuration, on the distance from
/// joint k's origin (a point of its axis) to the point `p` fixed in frame `frame`: the sum of the
/// fixed distances between consecutive joint origins after k (plus the stroke of prismatic
/// joints) plus the distance of `p` from its frame's origin.
fn joint_reach(chain: &Chain, frame: usize, p: &Point3<f64>) -> Vec<f64> {
    let joints = chain.joints();
    let mut reach = vec![0.0; chain.dof()];
    let mut acc = p.coords.norm();
    for k in (0..frame).rev() {
        reach[k] = acc;
        let j = &joints[k];
        acc += j.origin.translation.vector.norm();
        if j.motion == Motion::Translation {
            acc += j.limits.lower.abs().max(j.limits.upper.abs());
        }
    }
    reach
}

/// The collision bodies of every chain link with collision geometry (robot meshes as convex
/// hulls).
pub fn link_bodies(chain: &Chain) -> Result<Vec<RobotBody>, (String, MeshError)> {
    let mut bodies = Vec::new();
    for (i, link) in chain.links().iter().enumerate() {
        for g in &link.collision {
            let spec = ShapeSpec::from_urdf(&g.shape).map_err(|e| (link.name.clone(), e))?;
            bodies.push(
                make_body(
                    chain,
                    Body::Link(i),
                    link.frame,
                    link.offset * g.origin,
                    &spec,
                )
                .map_err(|e| (link.name.clone(), e))?,
            );
        }
    }
    Ok(bodies)
}

/// Link pairs (indices into `Chain::links()`, smaller first) that are never checked, from
/// adjacency and sampling. Cached per process.
pub fn allowed_link_pairs(
    chain: &Chain,
    urdf_text: &str,
    bodies: &[RobotBody],
    settings: &SelfCollisionSettings,
) -> Arc<HashSet<(usize, usize)>> {
    static CACHE: OnceLock<Mutex<HashMap<u64, Arc<HashSet<(usize, usize)>>>>> = OnceLock::new();
    let mut h = DefaultHasher::new();
    urdf_text.hash(&mut h);
    chain.base().hash(&mut h);
    chain.tip().hash(&mut h);
    settings.samples.hash(&mut h);
    settings.never_close_distance.to_bits().hash(&mut h);
    settings.seed.hash(&mut h);
    let key = h.finish();
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(v) = cache.lock().expect("cache lock").get(&key) {
        return v.clone();
    }
    let set = Arc::new(compute_allowed_link_pairs(chain, bodies, settings));
    cache.lock().expect("cache lock").insert(key, set.clone());
    set
}

/// [`allowed_link_pairs`] without the cache.
pub fn compute_allowed_link_pairs(
    chain: &Chain,
    bodies: &[RobotBody],
    settings: &SelfCollisionSettings,
) -> HashSet<(usize, usize)> {
    let links = chain.links();
    let with_geometry: Vec<usize> = (0..links.len())
        .filter(|&i| bodies.iter().any(|b| b.owner == Body::Link(i)))
        .collect();
    let mut allowed = HashSet::new();
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let mut frames = vec![Isometry3::identity(); chain.dof() + 1];
    for (ai, &a) in with_geometry.iter().enumerate() {
        for &b in &with_geometry[ai + 1..] {
            let (fa, fb) = (links[a].frame, links[b].frame);
            if fa.abs_diff(fb) <= 1 {
                allowed.insert((a, b));
                continue;
            }
            let (lo, hi) = (fa.min(fb), fa.max(fb));
            let ba: Vec<&RobotBody> = bodies.iter().filter(|x| x.owner == Body::Link(a)).collect();
            let bb: Vec<&RobotBody> = bodies.iter().filter(|x| x.owner == Body::Link(b)).collect();
            let mut q = vec![0.0; chain.dof()];
            let mut min_d = f64::INFINITY;
            let mut always = true;
            for _ in 0..settings.samples {
                for (k, qk) in q.iter_mut().enumerate().take(hi).skip(lo) {
                    let l = &chain.joints()[k].limits;
                    let (l0, l1) = (
                        l.lower.max(-std::f64::consts::PI),
                        l.upper.min(std::f64::consts::PI),
                    );
                    *qk = if l1 > l0 {
                        rng.random_range(l0..l1)
                    } else {
                        l0
                    };
                }
                chain.joint_frames_into(&q, &mut frames);
                let mut d = f64::INFINITY;
                for x in &ba {
                    let px = to_pose(&(frames[x.frame] * x.local));
                    for y in &bb {
                        let py = to_pose(&(frames[y.frame] * y.local));
                        let dist = query::distance(&px, x.shape.as_ref(), &py, y.shape.as_ref())
                            .map(|r| r.distance)
                            .unwrap_or(0.0);
                        d = d.min(dist);
                    }
                }
                min_d = min_d.min(d);
                always &= d <= 0.0;
                if !always && min_d <= settings.never_close_distance {
                    break;
                }
            }
            if always || min_d > settings.never_close_distance {
                allowed.insert((a, b));
            }
        }
    }
    allowed
}
