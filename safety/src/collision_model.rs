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
//! sample draws only those joints and keeps the others at zero: the sample is dense in the
//! pair's own low-dimensional space (2-3 joints for most pairs) rather than spread over all
//! joints. A joint is drawn uniformly within its limits wherever they lie (the Kinova Jaco2 turns
//! joints in [0.82, 5.46] rad), a joint turning a full turn or more in [-pi, pi] (every relative
//! pose repeats within it). Each pair draws from its own stream of the seed, so pairs are
//! sampled on all cores and the set does not depend on how many. Requiring a 2 cm gap rather
//! than "no contact" guards against near-misses between samples. A pair the sample finds never
//! close is then searched by descent on its distance from the centre and the corners of its
//! joints' box ([`closer_than_never_close`]): links come closest with the arm folded against its
//! limits, where uniform samples rarely land (the Panda's base touches its link 4 with joints 2-4
//! at their limits; a sample of 20,000 with another seed never came within 2 cm of it). The pair
//! is checked when the descent gets within the distance. This is still a search, not a proof:
//! [`SelfCollisionSettings`] can be tightened (more samples, larger distance) for a new robot.
//!
//! Attachments collide with every link except the one they are fixed to (and with attachments on
//! other frames); the scene's `allowed_collisions` remove further pairs (see `world.rs`).
//!
//! The sampled set is computed once per process and robot and cached in memory, keyed by a hash
//! of the URDF text, the chain's base and tip and the settings (see [`allowed_link_pairs`]).
//!
//! # GJK starting simplices of self pairs
//! The relative pose of two links depends only on the joints between their frames. For every
//! checked link pair with at most [`SEED_MAX_JOINTS`] such joints, [`PairSeeds`] holds a grid
//! over those joints (each joint's range, or one turn for a revolute joint whose range is a turn
//! or more: the relative pose repeats every turn) and, per cell, GJK's converged simplex at the
//! cell's centre, as points of the two cores in their own frames. A query starts GJK from its
//! cell's simplex instead of a guessed direction: at a configuration near the centre the closest
//! features are usually the same and GJK needs one or two iterations instead of about seven.
//! Every vertex of such a simplex is a point of the configuration-space obstacle at any pose, so
//! the start is sound whatever the cell: the certified result (`narrow.rs`) is the same, only the
//! iteration count changes. The tables are computed once per process and robot (cached like the
//! allowed set, keyed by the URDF text, the chain's ends and the two bodies' geometry).

use std::collections::hash_map::DefaultHasher;
use std::collections::{HashMap, HashSet};
use std::hash::{Hash, Hasher};
use std::sync::{Arc, Mutex, OnceLock};

use nalgebra::{Isometry3, Point3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::Vector;
use parry3d_f64::shape::SharedShape;
use prophet_ik::{Chain, Motion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::bounds::{segment_segment_points, BoundingCapsule};
use crate::gjk::WarmStart;
use crate::narrow::{self, Convex};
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
/// hulls; links behind off-chain joints swept over their ranges, `sweep.rs`).
pub fn link_bodies(chain: &Chain) -> Result<Vec<RobotBody>, (String, MeshError)> {
    let mut bodies = Vec::new();
    for (i, link) in chain.links().iter().enumerate() {
        let shapes = link
            .collision
            .iter()
            .map(|g| Ok((ShapeSpec::from_urdf(&g.shape)?, link.offset * g.origin)))
            .collect::<Result<Vec<_>, MeshError>>()
            .map_err(|e| (link.name.clone(), e))?;
        // A link behind joints the chain does not drive (a finger) is one body, everywhere
        // they can take any of its shapes.
        for (spec, pose) in crate::sweep::link_shapes(link, shapes) {
            bodies.push(
                make_body(chain, Body::Link(i), link.frame, pose, &spec)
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
    /// The allowed pairs by a hash of the robot and the sampling settings.
    type ByRobot = HashMap<u64, Arc<HashSet<(usize, usize)>>>;
    static CACHE: OnceLock<Mutex<ByRobot>> = OnceLock::new();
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
    let mut sampled = Vec::new();
    for (ai, &a) in with_geometry.iter().enumerate() {
        for &b in &with_geometry[ai + 1..] {
            if links[a].frame.abs_diff(links[b].frame) <= 1 {
                allowed.insert((a, b));
            } else {
                sampled.push((a, b));
            }
        }
    }
    // Each pair draws from its own stream of the seed (its place in this order), so that the
    // pairs can be sampled side by side and the set does not depend on the threads.
    let streams: Vec<(u64, (usize, usize))> = (0..).zip(sampled.iter().copied()).collect();
    let decided = crate::parallel::par_map(&streams, |&(stream, pair)| {
        let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
        rng.set_stream(stream);
        match sample_verdict(chain, bodies, pair, settings, &mut rng) {
            Verdict::Checked => false,
            Verdict::AlwaysInContact => true,
            Verdict::NeverClose => closer_than_never_close(chain, bodies, pair, settings).is_none(),
        }
    });
    allowed.extend(
        sampled
            .iter()
            .zip(decided)
            .filter_map(|(&p, allow)| allow.then_some(p)),
    );
    allowed
}

/// What the sample says of a link pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    /// Came within `never_close_distance` and was not in contact every time: checked.
    Checked,
    /// In contact in every sample.
    AlwaysInContact,
    /// Never within `never_close_distance`.
    NeverClose,
}

/// The sample's verdict on links `a` and `b` (not adjacent), module doc.
fn sample_verdict(
    chain: &Chain,
    bodies: &[RobotBody],
    (a, b): (usize, usize),
    settings: &SelfCollisionSettings,
    rng: &mut ChaCha8Rng,
) -> Verdict {
    let mut frames = vec![Isometry3::identity(); chain.dof() + 1];
    let (lo, hi) = joint_span(chain, a, b);
    let (ba, bb) = link_body_lists(bodies, a, b);
    let mut q = vec![0.0; chain.dof()];
    let ncd = settings.never_close_distance;
    // Over the samples so far: whether the pair came within `ncd`, and whether it was
    // in contact in every one.
    let (mut ever_close, mut always) = (false, true);
    for _ in 0..settings.samples {
        for (k, qk) in q.iter_mut().enumerate().take(hi).skip(lo) {
            let (l0, l1) = sample_range(chain, k);
            *qk = if l1 > l0 {
                rng.random_range(l0..l1)
            } else {
                l0
            };
        }
        chain.joint_frames_into(&q, &mut frames);
        let (mut close, mut contact) = (false, false);
        'bodies: for x in &ba {
            let cx = frames[x.frame] * x.sphere_center;
            for y in &bb {
                // The bounding spheres' gap, then the bounding capsules' gap, is a
                // lower bound on the distance: beyond `ncd` the pair is neither close
                // nor in contact in this sample.
                let cy = frames[y.frame] * y.sphere_center;
                if (cx - cy).norm() - x.sphere_radius - y.sphere_radius > ncd {
                    continue;
                }
                let px = to_pose(&(frames[x.frame] * x.local));
                let py = to_pose(&(frames[y.frame] * y.local));
                let (xa, xb) = x.capsule.placed(&px);
                let (ya, yb) = y.capsule.placed(&py);
                let (sx, sy) = segment_segment_points(xa, xb, ya, yb);
                if (sy - sx).length() - x.capsule.radius - y.capsule.radius > ncd {
                    continue;
                }
                // The narrow phase (`narrow.rs`): while the pair has been in contact
                // in every sample, whether it is in this one (GJK's yes or no, no
                // depth); and whether it is closer than `ncd` (the certified lower
                // bound, within 1e-10 m of the exact distance; GJK may prove it early).
                if always && narrow::overlaps(&px, &x.convex, &py, &y.convex, sy - sx) {
                    (close, contact) = (true, true);
                    break 'bodies;
                }
                if !close
                    && narrow::contact_within(&px, &x.convex, &py, &y.convex, ncd, sy - sx, None)
                        .is_some()
                {
                    close = true;
                    if !always {
                        break 'bodies;
                    }
                }
            }
        }
        ever_close |= close;
        always &= contact;
        if !always && ever_close {
            break;
        }
    }
    if always {
        Verdict::AlwaysInContact
    } else if ever_close {
        Verdict::Checked
    } else {
        Verdict::NeverClose
    }
}

/// The pair's distance at `q` (the certified lower bound of `narrow.rs` over the two links'
/// bodies); `frames` is scratch.
fn link_distance(
    chain: &Chain,
    ba: &[&RobotBody],
    bb: &[&RobotBody],
    q: &[f64],
    frames: &mut [Isometry3<f64>],
) -> f64 {
    chain.joint_frames_into(q, frames);
    let mut d = f64::INFINITY;
    for x in ba {
        for y in bb {
            let px = to_pose(&(frames[x.frame] * x.local));
            let py = to_pose(&(frames[y.frame] * y.local));
            let guess = py.translation - px.translation;
            if let Some(h) =
                narrow::contact(&px, &x.convex, &py, &y.convex, f64::INFINITY, guess, None)
            {
                d = d.min(h.dist);
            }
        }
    }
    d
}

/// The bodies of links `a` and `b`.
fn link_body_lists(bodies: &[RobotBody], a: usize, b: usize) -> (Vec<&RobotBody>, Vec<&RobotBody>) {
    let of = |l: usize| bodies.iter().filter(|x| x.owner == Body::Link(l)).collect();
    (of(a), of(b))
}

/// The joints `lo..hi` between the frames of links `a` and `b`.
fn joint_span(chain: &Chain, a: usize, b: usize) -> (usize, usize) {
    let (fa, fb) = (chain.links()[a].frame, chain.links()[b].frame);
    (fa.min(fb), fa.max(fb))
}

/// The range joint `k` is sampled over: one turn, [-pi, pi], for a rotating joint whose limits
/// span a turn or more (continuous joints too: every relative pose repeats within it); the
/// limits as they are otherwise, wherever they lie (a Kinova joint in [0.82, 5.46] rad, a linear
/// axis of several metres).
fn sample_range(chain: &Chain, k: usize) -> (f64, f64) {
    let j = &chain.joints()[k];
    let (lower, upper) = (j.limits.lower, j.limits.upper);
    if j.motion == Motion::Rotation && !(upper - lower < std::f64::consts::TAU) {
        (-std::f64::consts::PI, std::f64::consts::PI)
    } else {
        (lower, upper)
    }
}

/// A configuration at which links `a` and `b` come within `never_close_distance`, searched for
/// after the sample found none: a descent on their distance over the joints between them
/// (pattern search, each joint stepped by an eighth of its range, halved when no step
/// improves, clamped to the limits), started from the centre and the corners of the joints'
/// box (at most 16). Uniform samples rarely land at the joint limits, where a folded arm brings
/// its links closest; the descent reaches them. `None` when no start gets within the distance.
pub fn closer_than_never_close(
    chain: &Chain,
    bodies: &[RobotBody],
    (a, b): (usize, usize),
    settings: &SelfCollisionSettings,
) -> Option<Vec<f64>> {
    /// Distance evaluations per start.
    const BUDGET: usize = 400;
    let (ba, bb) = link_body_lists(bodies, a, b);
    let (lo, hi) = joint_span(chain, a, b);
    // A joint without range (limits equal, or a malformed upper below the lower) stays at its
    // lower limit, as in the sample.
    let ranges: Vec<(f64, f64)> = (lo..hi)
        .map(|k| {
            let (l0, l1) = sample_range(chain, k);
            (l0, l1.max(l0))
        })
        .collect();
    let n = ranges.len();
    let mut frames = vec![Isometry3::identity(); chain.dof() + 1];
    let corners = if n <= 4 { 1usize << n } else { 16 };
    for start in 0..=corners {
        let mut q = vec![0.0; chain.dof()];
        for (i, &(l0, l1)) in ranges.iter().enumerate() {
            // Start 0: the centre; start c >= 1: corner c - 1 (bit i: joint i at its upper
            // limit; beyond 4 joints the bits repeat, which still covers 16 corners).
            q[lo + i] = if start == 0 {
                0.5 * (l0 + l1)
            } else if (start - 1) >> (i % 4) & 1 == 1 {
                l1
            } else {
                l0
            };
        }
        let mut best = link_distance(chain, &ba, &bb, &q, &mut frames);
        let mut steps: Vec<f64> = ranges.iter().map(|&(l0, l1)| (l1 - l0) / 8.0).collect();
        let mut evals = 1;
        while best > settings.never_close_distance && evals < BUDGET {
            let mut improved = false;
            for i in 0..n {
                let (l0, l1) = ranges[i];
                for sign in [1.0, -1.0] {
                    let old = q[lo + i];
                    let x = (old + sign * steps[i]).clamp(l0, l1);
                    if x == old {
                        continue;
                    }
                    q[lo + i] = x;
                    let d = link_distance(chain, &ba, &bb, &q, &mut frames);
                    evals += 1;
                    if d < best {
                        best = d;
                        improved = true;
                        break;
                    }
                    q[lo + i] = old;
                }
            }
            if !improved {
                let mut any = false;
                for (s, &(l0, l1)) in steps.iter_mut().zip(&ranges) {
                    *s *= 0.5;
                    any |= *s > 1e-4 * (l1 - l0);
                }
                if !any {
                    break;
                }
            }
        }
        if best <= settings.never_close_distance {
            return Some(q);
        }
    }
    None
}

/// Self pairs whose relative pose depends on at most this many joints get a [`PairSeeds`].
pub const SEED_MAX_JOINTS: usize = 3;

/// Grid cells per joint of a [`PairSeeds`] over 1, 2, 3 joints (128, 64 x 64, 8^3 cells; powers
/// of two, see [`SeedAxis`]).
const SEED_CELLS: [usize; SEED_MAX_JOINTS] = [128, 64, 8];

/// One joint's axis of a [`PairSeeds`] grid: cell `floor((q - start) * inv_width)`, taken
/// modulo `cells` (a power of two) when `periodic` (one turn of a revolute joint), clamped
/// otherwise.
#[derive(Debug, Clone, Copy)]
struct SeedAxis {
    start: f64,
    inv_width: f64,
    cells: usize,
    periodic: bool,
}

impl SeedAxis {
    /// The cell of joint value `x` (`None` when not finite).
    #[inline]
    fn cell(&self, x: f64) -> Option<usize> {
        let t = (x - self.start) * self.inv_width;
        if !t.is_finite() {
            return None;
        }
        // floor without a libm call (saturating for huge values, which clamp or wrap anyway).
        let i = t as i64;
        let i = i - i64::from(t < i as f64);
        Some(if self.periodic {
            (i & (self.cells as i64 - 1)) as usize
        } else {
            i.clamp(0, self.cells as i64 - 1) as usize
        })
    }
}

/// One cell of a [`PairSeeds`]: GJK's simplex at the centre (`len` vertices, indices into the
/// two point lists) and the pair's normal there (from the first body towards the second, in the
/// first body's shape frame; zero when there was no result).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct SeedCell {
    a: [u16; 4],
    b: [u16; 4],
    normal: [f32; 3],
    len: u8,
}

impl SeedCell {
    /// The unit normal at the cell's centre in the first body's shape frame: the support gap
    /// along it (rotated to the query's pose) bounds the pair's distance from below at any
    /// configuration, and nearly meets it near the centre.
    #[inline]
    pub fn normal(&self) -> Option<Vector> {
        let [x, y, z] = self.normal.map(f64::from);
        Vector::new(x, y, z).try_normalize()
    }
}

/// GJK's starting simplices for one self pair, on a grid over the joints its relative pose
/// depends on (module doc, "GJK starting simplices of self pairs").
pub(crate) struct PairSeeds {
    /// The first of the joints `first..first + axes.len()`.
    first: usize,
    axes: Vec<SeedAxis>,
    /// The distinct simplex vertices on each core (its own frame), which cells index.
    points_a: Vec<Vector>,
    points_b: Vec<Vector>,
    /// Row-major over `axes` (the last joint's cell varies fastest); empty simplices where GJK
    /// did not converge at the centre (cores intersecting there).
    cells: Vec<SeedCell>,
}

/// Index of `p` in `points` (appended when new, `None` beyond `u16` indices).
fn point_index(
    points: &mut Vec<Vector>,
    index: &mut HashMap<[u64; 3], u16>,
    p: Vector,
) -> Option<u16> {
    let key = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
    if let Some(&k) = index.get(&key) {
        return Some(k);
    }
    let k = u16::try_from(points.len()).ok()?;
    points.push(p);
    index.insert(key, k);
    Some(k)
}

impl std::fmt::Debug for PairSeeds {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PairSeeds")
            .field("first", &self.first)
            .field("axes", &self.axes)
            .field("cells", &self.cells.len())
            .field("points", &(self.points_a.len(), self.points_b.len()))
            .finish()
    }
}

impl PairSeeds {
    /// The cell of configuration `q` (`None` when `q` is too short or not finite).
    #[inline]
    pub fn cell(&self, q: &[f64]) -> Option<&SeedCell> {
        let mut idx = 0usize;
        for (k, a) in self.axes.iter().enumerate() {
            idx = idx * a.cells + a.cell(*q.get(self.first + k)?)?;
        }
        self.cells.get(idx)
    }

    /// The starting simplex of a cell of this table (`None` when it has none).
    #[inline]
    pub fn simplex(&self, cell: &SeedCell) -> Option<WarmStart> {
        (cell.len > 0).then(|| {
            WarmStart::from_vertices((0..cell.len as usize).map(|k| {
                (
                    self.points_a[cell.a[k] as usize],
                    self.points_b[cell.b[k] as usize],
                )
            }))
        })
    }

    /// The starting simplex of the cell of configuration `q`.
    #[cfg(test)]
    pub fn seed(&self, q: &[f64]) -> Option<WarmStart> {
        self.simplex(self.cell(q)?)
    }

    /// The table of link bodies `a` and `b` (in that order: `a`'s core is GJK's first shape),
    /// `None` when their relative pose depends on no joint or on more than
    /// [`SEED_MAX_JOINTS`], on a prismatic joint without finite limits, or when the simplices
    /// have more distinct vertices than `u16` indices reach.
    fn build(chain: &Chain, a: &RobotBody, b: &RobotBody) -> Option<Self> {
        let (first, end) = (a.frame.min(b.frame), a.frame.max(b.frame));
        let n = end - first;
        if n == 0 || n > SEED_MAX_JOINTS {
            return None;
        }
        let per_axis = SEED_CELLS[n - 1];
        let turn = std::f64::consts::TAU;
        let mut axes = Vec::with_capacity(n);
        for j in &chain.joints()[first..end] {
            let (lo, hi) = (j.limits.lower, j.limits.upper);
            let periodic = j.motion == Motion::Rotation && !(hi - lo < turn);
            let (start, range) = if periodic {
                (0.0, turn)
            } else if lo.is_finite() && hi.is_finite() {
                (lo, hi - lo)
            } else {
                return None;
            };
            let cells = if range > 0.0 { per_axis } else { 1 };
            axes.push(SeedAxis {
                start,
                inv_width: if range > 0.0 {
                    cells as f64 / range
                } else {
                    0.0
                },
                cells,
                periodic,
            });
        }
        let total: usize = axes.iter().map(|x| x.cells).product();
        let mut q = vec![0.0; chain.dof()];
        let mut frames = vec![Isometry3::identity(); chain.dof() + 1];
        let mut cells = Vec::with_capacity(total);
        let (mut points_a, mut points_b) = (Vec::new(), Vec::new());
        let (mut index_a, mut index_b) = (HashMap::new(), HashMap::new());
        // Carried from cell to cell: neighbouring cells' simplices are close.
        let mut warm = WarmStart::default();
        for idx in 0..total {
            let mut rest = idx;
            for (k, x) in axes.iter().enumerate().rev() {
                let c = rest % x.cells;
                rest /= x.cells;
                q[first + k] = if x.inv_width > 0.0 {
                    x.start + (c as f64 + 0.5) / x.inv_width
                } else {
                    x.start
                };
            }
            chain.joint_frames_into(&q, &mut frames);
            let pa = to_pose(&(frames[a.frame] * a.local));
            let pb = to_pose(&(frames[b.frame] * b.local));
            let ((a1, b1), (a2, b2)) = (a.capsule.placed(&pa), b.capsule.placed(&pb));
            let (x, y) = segment_segment_points(a1, b1, a2, b2);
            let hit = narrow::contact(
                &pa,
                &a.convex,
                &pb,
                &b.convex,
                f64::INFINITY,
                y - x,
                Some(&mut warm),
            );
            let mut cell = SeedCell::default();
            if let Some(h) = hit {
                let n = pa.rotation.inverse() * h.n;
                cell.normal = [n.x as f32, n.y as f32, n.z as f32];
                for (k, (va, vb)) in warm.vertices().enumerate() {
                    cell.a[k] = point_index(&mut points_a, &mut index_a, va)?;
                    cell.b[k] = point_index(&mut points_b, &mut index_b, vb)?;
                    cell.len += 1;
                }
            } else {
                warm = WarmStart::default();
            }
            cells.push(cell);
        }
        Some(PairSeeds {
            first,
            axes,
            points_a,
            points_b,
            cells,
        })
    }
}

/// For every checked self pair `(i, j)` of two link bodies: its [`PairSeeds`] at `i * n + j`
/// (`n = bodies.len()`), `None` elsewhere. Cached per process (module doc).
pub(crate) fn self_pair_seeds(
    chain: &Chain,
    urdf_text: &str,
    bodies: &[RobotBody],
    pairs: &[(u32, u32)],
) -> Vec<Option<Arc<PairSeeds>>> {
    type Cache = Mutex<HashMap<u64, Option<Arc<PairSeeds>>>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    let n = bodies.len();
    let key_of = |a: &RobotBody, b: &RobotBody| {
        let mut h = DefaultHasher::new();
        urdf_text.hash(&mut h);
        chain.base().hash(&mut h);
        chain.tip().hash(&mut h);
        for x in [a, b] {
            x.frame.hash(&mut h);
            let t = x.local.translation.vector;
            let r = x.local.rotation.coords;
            let (lo, hi) = (x.local_aabb.mins, x.local_aabb.maxs);
            for v in [
                t.x, t.y, t.z, r.x, r.y, r.z, r.w, lo.x, lo.y, lo.z, hi.x, hi.y, hi.z,
            ] {
                v.to_bits().hash(&mut h);
            }
        }
        h.finish()
    };
    // The link pairs with their cache keys, and those not cached yet (built on all cores:
    // the tables are independent and a pair over two joints costs 30 times one over one).
    let keyed: Vec<(usize, u64)> = pairs
        .iter()
        .filter(|&&(i, j)| {
            matches!(
                (bodies[i as usize].owner, bodies[j as usize].owner),
                (Body::Link(_), Body::Link(_))
            )
        })
        .map(|&(i, j)| {
            let (i, j) = (i as usize, j as usize);
            (i * n + j, key_of(&bodies[i], &bodies[j]))
        })
        .collect();
    let missing: Vec<(usize, u64)> = {
        let cached = cache.lock().ok();
        let mut seen = HashSet::new();
        keyed
            .iter()
            .filter(|(_, key)| {
                cached.as_ref().is_none_or(|c| !c.contains_key(key)) && seen.insert(*key)
            })
            .copied()
            .collect()
    };
    let built = crate::parallel::par_map(&missing, |&(at, _)| {
        PairSeeds::build(chain, &bodies[at / n], &bodies[at % n]).map(Arc::new)
    });
    let mut fresh: HashMap<u64, Option<Arc<PairSeeds>>> =
        missing.iter().map(|&(_, key)| key).zip(built).collect();
    let mut out = vec![None; n * n];
    let mut cached = cache.lock().ok();
    for (at, key) in keyed {
        let seeds = match fresh.get(&key) {
            Some(s) => s.clone(),
            None => cached.as_ref().and_then(|c| c.get(&key).cloned()).flatten(),
        };
        out[at] = seeds;
    }
    if let Some(c) = cached.as_mut() {
        c.extend(fresh.drain());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use crate::world::CollisionWorld;

    /// An empty scene of a robot of `scenes/robots`.
    fn world(urdf: &str, base: &str, tip: &str, dof: usize) -> CollisionWorld {
        let robots = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/robots");
        let q = vec![0.0; dof];
        let json = serde_json::json!({
            "format": "prophet.scene/1",
            "name": "seeds",
            "robot": {"urdf": robots.join(urdf), "base": base, "tip": tip},
            "start": q,
            "obstacles": [],
            "goals": [{"joints": q}]
        });
        let path = robots.join("seeds.json");
        CollisionWorld::from_scene(&Scene::from_str(&json.to_string(), &path).unwrap()).unwrap()
    }

    #[test]
    fn self_pairs_started_from_their_table_get_the_distance_of_a_cold_start_and_their_cell_normal_bounds_it(
    ) {
        let worlds = [
            (world("ur10/ur10.urdf", "base_link", "tool0", 6), 5),
            (
                world("panda/panda.urdf", "panda_link0", "panda_hand_tcp", 7),
                1,
            ),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for (w, min_tables) in &worlds {
            let tables = w.seeds.iter().flatten().count();
            assert!(tables >= *min_tables, "{tables} tables");
            let (lo, hi) = w.limits();
            let (mut seeded, mut normals) = (0, 0);
            for _ in 0..2000 {
                // Beyond one turn too, where a periodic axis wraps.
                let q: Vec<f64> = (0..w.dof())
                    .map(|k| rng.random_range(lo[k].max(-7.0)..hi[k].min(7.0)))
                    .collect();
                w.with_scratch(|s| {
                    w.place_bodies(&q, s);
                    for &(i, j) in w.self_pairs() {
                        let (i, j) = (i as usize, j as usize);
                        if w.self_seed(i, j, s).is_none() {
                            continue;
                        }
                        seeded += 1;
                        let (a, b) = (&w.bodies[i], &w.bodies[j]);
                        let guess = w.self_guess(i, j, s);
                        let cold = narrow::contact(
                            &s.poses[i],
                            &a.convex,
                            &s.poses[j],
                            &b.convex,
                            f64::INFINITY,
                            guess,
                            None,
                        )
                        .unwrap();
                        let warm = w.body_body(i, j, s, f64::INFINITY).unwrap();
                        assert!(
                            (cold.dist - warm.dist).abs() <= 1e-9,
                            "{i} {j} at {q:?}: {} vs {}",
                            cold.dist,
                            warm.dist
                        );
                        let within = w.body_body_within(i, j, s, 0.05).map(|h| h.dist < 0.05);
                        assert_eq!(within.is_some(), cold.dist < 0.05, "{i} {j} at {q:?}");
                        // The support gap along the cell's normal bounds the distance from below
                        // (the cold distance is itself within GJK's tolerance below the truth).
                        let (_, cell) = w.self_cell(i, j, s).unwrap();
                        if let Some(n) = cell.normal() {
                            let gap = narrow::gap_along_local(
                                &s.poses[i],
                                &a.convex,
                                &s.poses[j],
                                &b.convex,
                                n,
                            );
                            assert!(gap <= cold.dist + 1e-9, "{i} {j}: {gap} > {}", cold.dist);
                            normals += 1;
                        }
                    }
                });
            }
            assert!(seeded > 2000, "{seeded} seeded pairs");
            assert!(
                normals * 10 > seeded * 9,
                "{normals} of {seeded} with a normal"
            );
        }
    }

    #[test]
    fn a_periodic_joint_axis_gives_the_same_cell_one_turn_later() {
        let w = world("ur10/ur10.urdf", "base_link", "tool0", 6);
        let seeds = w.seeds.iter().flatten().next().unwrap();
        assert!(seeds.axes.iter().all(|a| a.periodic));
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        for _ in 0..1000 {
            let q: Vec<f64> = (0..6).map(|_| rng.random_range(-3.0..3.0)).collect();
            let turned: Vec<f64> = q.iter().map(|x| x + std::f64::consts::TAU).collect();
            let (a, b) = (seeds.seed(&q), seeds.seed(&turned));
            assert_eq!(a.is_some(), b.is_some());
            if let (Some(a), Some(b)) = (a, b) {
                assert!(a.vertices().eq(b.vertices()));
            }
        }
    }
}
