//! Distance queries in the world frame: clearance with witness, validity with early exit,
//! and distance gradients for the active pairs (per-link closest-obstacle features are in
//! `features.rs`).
//!
//! # Broad phase
//! Each robot body's world AABB (its local AABB transformed) is tested against the obstacles'
//! parry BVH; a subtree is pruned when the gap between AABBs is at least the best distance found
//! so far (or the query's cutoff), so the cost grows about logarithmically with the number of
//! obstacles. Self pairs are pruned the same way with their two AABBs.
//!
//! # Narrow phase
//! Convex pairs go through `narrow.rs` (parry's GJK and EPA on cores grown by radii, hill-climbing
//! hull supports, and the support-gap lower bound as the reported distance: never larger than
//! the truth). A non-convex obstacle mesh (a `TriMesh`) goes through the same narrow phase per
//! triangle (`narrow::contact_mesh`, pruned by the mesh's BVH): a certified lower bound of the
//! distance to its surface, negative when the body cuts through it. For a CLOSED non-convex
//! mesh, a body that touches no triangle but lies inside the mesh is found with a
//! point-containment test of an interior point of the body; it is reported with distance
//! `-(gap to the surface)` and the normal pointing from the surface towards the body's interior
//! point (moving out decreases the depth). An open mesh is a surface: it has no inside.
//!
//! # Self pairs
//! A self pair whose relative pose depends on few joints has a table over those joints
//! (`collision_model::PairSeeds`): per cell, GJK's converged simplex and the pair's normal at
//! the cell's centre. GJK starts from the cell's simplex (usually one or two iterations instead
//! of about seven), and a pair that has to beat a distance found already is first tested with
//! the support gap along the cell's normal (two support points, a certified lower bound at any
//! configuration): when that gap reaches the distance to beat, GJK is not run. Neither changes
//! a result, only the work.
//!
//! # Gradient
//! With the normal `n` pointing from body a's witness point to body b's, the distance
//! `d = n . (p_b - p_a)` has `dd/dq = n^T (J_b(p_b) - J_a(p_a))` (linear rows of the point
//! Jacobians; `J_b = 0` for obstacles).

use std::cell::RefCell;

use nalgebra::{Isometry3, Matrix6xX, Point3, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::{Mat3, Pose, Vector};
use parry3d_f64::partitioning::TraversalAction;

use crate::bounds::{closest_on_segment, point_segment, segment_segment, segment_segment_points};
use crate::collision_model::{Body, PairSeeds, SeedCell};
use crate::gjk::WarmStart;
use crate::narrow;
use crate::shape::{point_to_vector, to_point, to_pose, to_vector3};
use crate::world::CollisionWorld;

/// The closest pair of a query: which bodies, the two closest points (world frame), the unit
/// normal from `point_a` towards `point_b`, and the signed distance (m; negative = penetration
/// depth). `a` is always a robot body (link or attachment).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Witness {
    pub a: Body,
    pub b: Body,
    pub point_a: Point3<f64>,
    pub point_b: Point3<f64>,
    pub normal: Vector3<f64>,
    pub distance: f64,
}

impl Witness {
    /// The witness of "nothing within range": distance `f64::INFINITY`.
    pub fn none() -> Self {
        Witness {
            a: Body::Link(0),
            b: Body::Link(0),
            point_a: Point3::origin(),
            point_b: Point3::origin(),
            normal: Vector3::zeros(),
            distance: f64::INFINITY,
        }
    }
}

/// A pair within the activation distance with the gradient of its distance w.r.t. q.
#[derive(Debug, Clone, PartialEq)]
pub struct PairDistance {
    pub witness: Witness,
    /// d(distance)/dq, one entry per joint (m/rad).
    pub gradient: Vec<f64>,
}

/// Prediction distance used when a query has no finite cutoff (m).
const FAR: f64 = 1.0e6;

/// Per-thread buffers so that queries do not allocate.
#[derive(Debug)]
pub(crate) struct Scratch {
    pub joints: Vec<Isometry3<f64>>,
    pub poses: Vec<Pose>,
    pub aabbs: Vec<Aabb>,
    /// Each body's bounding-capsule segment in the world.
    pub caps: Vec<(Vector, Vector)>,
    /// Candidate pairs of `closest`: (lower bound, body, obstacle or second body, flag; for
    /// `closest`'s self pairs: whether the bound is the full `self_bound`).
    pub cands: Vec<(f64, u32, u32, bool)>,
    pub jac_a: Matrix6xX<f64>,
    pub jac_b: Matrix6xX<f64>,
    /// The configuration the bodies are placed at: [`CollisionWorld::place_bodies`] writes it,
    /// callers that place bodies themselves (`segment.rs`) keep it up to date. Only the self
    /// pairs' GJK starting simplices depend on it (their iteration counts, not their results).
    pub q: Vec<f64>,
}

impl Scratch {
    fn new() -> Self {
        Scratch {
            joints: Vec::new(),
            poses: Vec::new(),
            aabbs: Vec::new(),
            caps: Vec::new(),
            cands: Vec::new(),
            jac_a: Matrix6xX::zeros(0),
            jac_b: Matrix6xX::zeros(0),
            q: Vec::new(),
        }
    }

    fn fit(&mut self, dof: usize, bodies: usize) {
        if self.joints.len() != dof + 1 {
            self.joints = vec![Isometry3::identity(); dof + 1];
            self.jac_a = Matrix6xX::zeros(dof);
            self.jac_b = Matrix6xX::zeros(dof);
            self.q = vec![0.0; dof];
        }
        if self.poses.len() != bodies {
            self.poses = vec![Pose::IDENTITY; bodies];
            self.aabbs = vec![Aabb::new_invalid(); bodies];
            self.caps = vec![(Vector::ZERO, Vector::ZERO); bodies];
        }
    }
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::new());
}

/// One pair's narrow-phase result (glam vectors, world frame).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hit {
    pub dist: f64,
    pub pa: Vector,
    pub pb: Vector,
    pub n: Vector,
}

/// A checked pair closer than the margin: robot body `body` against `other` (an obstacle, or
/// the owner of robot body `other_body`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Violation {
    pub body: usize,
    pub other: Body,
    pub other_body: Option<usize>,
    pub hit: Hit,
}

/// Whether a pair whose AABB gap is `gap` cannot have a distance below `bound`: the gap bounds
/// the distance from below only when positive (overlapping AABBs may hide any penetration).
#[inline]
pub(crate) fn prunable(gap: f64, bound: f64) -> bool {
    gap > 0.0 && gap >= bound
}

/// Gap between two AABBs (0 when they overlap): a lower bound on the distance of their contents.
#[inline]
pub(crate) fn aabb_gap(a: &Aabb, b: &Aabb) -> f64 {
    aabb_gap_squared(a, b).sqrt()
}

/// The square of [`aabb_gap`].
#[inline]
pub(crate) fn aabb_gap_squared(a: &Aabb, b: &Aabb) -> f64 {
    let d = (a.mins - b.maxs).max(b.mins - a.maxs).max(Vector::ZERO);
    d.length_squared()
}

/// [`prunable`] of the gap whose square is `gap_squared`, without its square root: the squared
/// test is widened by a few rounding units, so it prunes only where [`prunable`] would.
#[inline]
pub(crate) fn prunable_squared(gap_squared: f64, bound: f64) -> bool {
    gap_squared > 0.0 && (bound <= 0.0 || gap_squared >= bound * bound * (1.0 + 8.0 * f64::EPSILON))
}

impl CollisionWorld {
    /// A lower bound of the distance of body `b` and obstacle `o` at the placed configuration:
    /// the larger of the AABB gap and the bounding capsule-sphere gap (`bounds.rs`). Only a
    /// positive value bounds anything.
    #[inline]
    pub(crate) fn obstacle_bound(&self, s: &Scratch, b: usize, o: usize) -> f64 {
        let (a, e) = s.caps[b];
        let (c, r) = self.obstacles[o].sphere;
        let caps = point_segment(c, a, e) - self.bodies[b].capsule.radius - r;
        caps.max(aabb_gap(&s.aabbs[b], &self.obstacles[o].aabb))
    }

    /// A lower bound of the distance of robot bodies `i` and `j` (see [`Self::obstacle_bound`]).
    #[inline]
    pub(crate) fn self_bound(&self, s: &Scratch, i: usize, j: usize) -> f64 {
        let ((a1, b1), (a2, b2)) = (s.caps[i], s.caps[j]);
        let caps = segment_segment(a1, b1, a2, b2)
            - self.bodies[i].capsule.radius
            - self.bodies[j].capsule.radius;
        caps.max(aabb_gap(&s.aabbs[i], &s.aabbs[j]))
    }

    pub(crate) fn with_scratch<R>(&self, f: impl FnOnce(&mut Scratch) -> R) -> R {
        SCRATCH.with(|s| {
            let mut s = s.borrow_mut();
            s.fit(self.dof(), self.bodies.len());
            f(&mut s)
        })
    }

    /// Forward kinematics of every body: world poses and AABBs into the scratch.
    pub(crate) fn place_bodies(&self, q: &[f64], s: &mut Scratch) {
        if s.q.len() == q.len() {
            s.q.copy_from_slice(q);
        }
        self.chain.joint_frames_into(q, &mut s.joints);
        for i in 0..self.bodies.len() {
            self.place_body(i, s);
        }
    }

    /// World pose and AABB of body `i` from the joint frames already in the scratch.
    #[inline]
    pub(crate) fn place_body(&self, i: usize, s: &mut Scratch) {
        let b = &self.bodies[i];
        let pose = to_pose(&(s.joints[b.frame] * b.local));
        // One rotation matrix for the AABB and the capsule (what `Aabb::transform_by` and
        // `BoundingCapsule::placed` compute from the quaternion).
        let m = Mat3::from_quat(pose.rotation);
        let t = pose.translation;
        let (c, h) = (b.local_aabb.center(), b.local_aabb.half_extents());
        let (c, h) = (m * c + t, m.abs() * h);
        s.aabbs[i] = Aabb::new(c - h, c + h);
        s.caps[i] = (m * b.capsule.a + t, m * b.capsule.b + t);
        s.poses[i] = pose;
    }

    /// Signed distance of body `b` (at `pose`) to obstacle `o`, if not beyond `cutoff`.
    #[inline]
    pub(crate) fn body_obstacle(
        &self,
        b: usize,
        pose: &Pose,
        o: usize,
        cutoff: f64,
    ) -> Option<Hit> {
        self.body_obstacle_from(b, pose, o, cutoff, None, None)
    }

    /// [`Self::body_obstacle`] with GJK's starting direction (world frame) when known, for
    /// instance the pair's normal at a nearby configuration, and the pair's last simplex
    /// (`narrow::contact`'s warm start; convex obstacles only) when kept.
    #[inline]
    pub(crate) fn body_obstacle_from(
        &self,
        b: usize,
        pose: &Pose,
        o: usize,
        cutoff: f64,
        guess: Option<Vector>,
        warm: Option<&mut WarmStart>,
    ) -> Option<Hit> {
        let body = &self.bodies[b];
        let obs = &self.obstacles[o];
        let hit = match &obs.core {
            // Convex obstacle: the certified narrow phase (`narrow.rs`).
            Some(core) => {
                let guess = guess.unwrap_or_else(|| self.obstacle_guess(b, pose, o));
                narrow::contact(pose, &body.convex, &obs.world, core, cutoff, guess, warm)
            }
            // Non-convex mesh: the same narrow phase per triangle (`narrow::contact_mesh`).
            None => match obs.shape.as_trimesh() {
                Some(mesh) => narrow::contact_mesh(
                    pose,
                    &body.convex,
                    &body.local_aabb,
                    &obs.world,
                    mesh,
                    cutoff,
                ),
                // No other obstacle shape exists (`shape.rs`); be conservative (in contact).
                None => Some(Hit {
                    dist: f64::NEG_INFINITY,
                    pa: pose.translation,
                    pb: obs.world.translation,
                    n: Vector::ZERO,
                }),
            },
        };
        if obs.convex || !obs.solid || matches!(hit, Some(h) if h.dist <= 0.0) {
            return hit;
        }
        // Closed non-convex mesh: is the body entirely inside it?
        let interior = pose.transform_point(point_to_vector(&body.interior_point));
        let proj = obs.shape.project_point(&obs.world, interior, false);
        if !proj.is_inside {
            return hit;
        }
        let gap = match hit {
            Some(h) => h.dist,
            None => obs
                .shape
                .as_trimesh()
                .and_then(|mesh| {
                    narrow::contact_mesh(
                        pose,
                        &body.convex,
                        &body.local_aabb,
                        &obs.world,
                        mesh,
                        FAR,
                    )
                })
                .map_or(0.0, |h| h.dist.max(0.0)),
        };
        let out = interior - proj.point;
        let n = if out.length() > 0.0 {
            out.normalize()
        } else {
            Vector::Z
        };
        Some(Hit {
            dist: -gap,
            pa: interior,
            pb: proj.point,
            n,
        })
    }

    /// GJK's first direction for body `b` (at `pose`) and obstacle `o`: from the body's
    /// bounding-capsule axis towards the obstacle's bounding-sphere centre.
    #[inline]
    fn obstacle_guess(&self, b: usize, pose: &Pose, o: usize) -> Vector {
        let capsule = &self.bodies[b].capsule;
        let (a, e) = (
            pose.transform_point(capsule.a),
            pose.transform_point(capsule.b),
        );
        let c = self.obstacles[o].sphere.0;
        c - closest_on_segment(c, a, e)
    }

    /// GJK's first direction for self pair `i`, `j`: between their bounding capsules' axes.
    #[inline]
    pub(crate) fn self_guess(&self, i: usize, j: usize, s: &Scratch) -> Vector {
        let ((a1, b1), (a2, b2)) = (s.caps[i], s.caps[j]);
        let (x, y) = segment_segment_points(a1, b1, a2, b2);
        y - x
    }

    /// Whether body `b` (at `pose`) is closer than `margin` to obstacle `o`: the hit that
    /// proves it (`narrow::contact_within`: its witness points bound the distance from above,
    /// its distance from below), or `None` when the pair is at least `margin` apart. The same
    /// decision as [`Self::body_obstacle`] with cutoff `margin` filtered to `dist < margin`.
    #[inline]
    pub(crate) fn body_obstacle_within(
        &self,
        b: usize,
        pose: &Pose,
        o: usize,
        margin: f64,
    ) -> Option<Hit> {
        let obs = &self.obstacles[o];
        match &obs.core {
            Some(core) => {
                let guess = self.obstacle_guess(b, pose, o);
                narrow::contact_within(
                    pose,
                    &self.bodies[b].convex,
                    &obs.world,
                    core,
                    margin,
                    guess,
                    None,
                )
            }
            None => self
                .body_obstacle(b, pose, o, margin)
                .filter(|h| h.dist < margin),
        }
    }

    /// [`Self::body_obstacle_within`] for self pair `i`, `j`.
    #[inline]
    pub(crate) fn body_body_within(
        &self,
        i: usize,
        j: usize,
        s: &Scratch,
        margin: f64,
    ) -> Option<Hit> {
        let (a, b) = (&self.bodies[i], &self.bodies[j]);
        let seed = match self.self_cell(i, j, s) {
            Some((table, cell)) => {
                if self.beyond_by_cell_normal(i, j, s, cell, margin) {
                    return None;
                }
                table.simplex(cell)
            }
            None => None,
        };
        let guess = match seed {
            Some(_) => Vector::ZERO,
            None => self.self_guess(i, j, s),
        };
        narrow::contact_within(
            &s.poses[i],
            &a.convex,
            &s.poses[j],
            &b.convex,
            margin,
            guess,
            seed,
        )
    }

    /// The table and cell of self pair `i`, `j` at the placed configuration (`s.q`), when the
    /// pair has a table (`collision_model::PairSeeds`).
    #[inline]
    pub(crate) fn self_cell(
        &self,
        i: usize,
        j: usize,
        s: &Scratch,
    ) -> Option<(&PairSeeds, &SeedCell)> {
        let table = self.seeds.get(i * self.bodies.len() + j)?.as_deref()?;
        Some((table, table.cell(&s.q)?))
    }

    /// GJK's starting simplex for self pair `i`, `j` at the placed configuration, from the
    /// pair's table when it has one.
    #[inline]
    pub(crate) fn self_seed(&self, i: usize, j: usize, s: &Scratch) -> Option<WarmStart> {
        let (table, cell) = self.self_cell(i, j, s)?;
        table.simplex(cell)
    }

    /// Whether the support gap of self pair `i`, `j` along its cell's normal proves the pair at
    /// least `bound` apart (a positive gap only: `prunable`). Two support points instead of a
    /// GJK run for the pairs whose bounding volumes overlap but whose shapes do not come close.
    #[inline]
    fn beyond_by_cell_normal(
        &self,
        i: usize,
        j: usize,
        s: &Scratch,
        cell: &SeedCell,
        bound: f64,
    ) -> bool {
        cell.normal().is_some_and(|n| {
            let gap = narrow::gap_along_local(
                &s.poses[i],
                &self.bodies[i].convex,
                &s.poses[j],
                &self.bodies[j].convex,
                n,
            );
            prunable(gap, bound)
        })
    }

    /// Signed distance of a self pair, if not beyond `cutoff`.
    #[inline]
    pub(crate) fn body_body(&self, i: usize, j: usize, s: &Scratch, cutoff: f64) -> Option<Hit> {
        self.body_body_from(i, j, s, cutoff, None, None)
    }

    /// [`Self::body_body`] with GJK's starting direction (world frame) when known and the
    /// pair's last simplex when kept (see [`Self::body_obstacle_from`]). Without a kept simplex
    /// GJK starts from the pair's table ([`Self::self_seed`]) when it has one (copied into
    /// `warm` when given, so that it is kept from then on).
    #[inline]
    pub(crate) fn body_body_from(
        &self,
        i: usize,
        j: usize,
        s: &Scratch,
        cutoff: f64,
        guess: Option<Vector>,
        warm: Option<&mut WarmStart>,
    ) -> Option<Hit> {
        let (a, b) = (&self.bodies[i], &self.bodies[j]);
        let mut local: WarmStart;
        let warm = match warm {
            Some(w) if !w.is_empty() => Some(w),
            Some(w) => {
                if let Some(seed) = self.self_seed(i, j, s) {
                    *w = seed;
                }
                Some(w)
            }
            None => match self.self_seed(i, j, s) {
                Some(seed) => {
                    local = seed;
                    Some(&mut local)
                }
                None => None,
            },
        };
        // GJK starts from a kept simplex when there is one: the guess is then not used.
        let guess = match (guess, &warm) {
            (Some(g), _) => g,
            (None, Some(w)) if !w.is_empty() => Vector::ZERO,
            (None, _) => self.self_guess(i, j, s),
        };
        narrow::contact(
            &s.poses[i],
            &a.convex,
            &s.poses[j],
            &b.convex,
            cutoff,
            guess,
            warm,
        )
    }

    pub(crate) fn witness(&self, a: usize, b: Body, h: &Hit) -> Witness {
        Witness {
            a: self.bodies[a].owner,
            b,
            point_a: to_point(h.pa),
            point_b: to_point(h.pb),
            normal: to_vector3(h.n),
            distance: h.dist,
        }
    }

    /// Calls `f(body, obstacle)` for every checked body-obstacle pair whose AABB gap is below
    /// `bound(body)`; `f` returns false to stop everything.
    pub(crate) fn for_obstacles_near(
        &self,
        b: usize,
        aabb: &Aabb,
        mut bound: impl FnMut() -> f64,
        mut f: impl FnMut(usize) -> bool,
    ) -> bool {
        let excluded = &self.excluded[b];
        let mut go_on = true;
        self.bvh.traverse(|node| {
            if prunable_squared(aabb_gap_squared(&node.aabb(), aabb), bound()) {
                return TraversalAction::Prune;
            }
            if let Some(o) = node.leaf_data() {
                if !excluded.contains(&o) && !f(o as usize) {
                    go_on = false;
                    return TraversalAction::EarlyExit;
                }
            }
            TraversalAction::Continue
        });
        go_on
    }

    /// The closest pair at the placed configuration with distance below `cutoff`.
    ///
    /// Pairs are visited in increasing order of their lower bound (self pairs first, then the
    /// obstacles the BVH keeps within the best distance so far) and the visit stops at the first
    /// pair whose positive lower bound reaches the best distance: no later pair can be closer.
    pub(crate) fn closest(
        &self,
        s: &mut Scratch,
        cutoff: f64,
    ) -> Option<(usize, Body, Option<usize>, Hit)> {
        let mut best = cutoff;
        let mut found: Option<(usize, Body, Option<usize>, Hit)> = None;
        let mut cands = std::mem::take(&mut s.cands);
        cands.clear();
        // Pairs whose AABBs overlap are ordered by their full bound; the others by their AABB
        // gap, and get the capsule part of the bound only when that gap does not prune them.
        for &(i, j) in &self.self_pairs {
            let gap = aabb_gap(&s.aabbs[i as usize], &s.aabbs[j as usize]);
            let (lb, full) = if gap > 0.0 {
                (gap, false)
            } else {
                (self.self_bound(s, i as usize, j as usize), true)
            };
            if !prunable(lb, best) {
                cands.push((lb, i, j, full));
            }
        }
        let by_bound = |x: &(f64, u32, u32, bool), y: &(f64, u32, u32, bool)| x.0.total_cmp(&y.0);
        // The pair of the smallest bound first; then only the pairs its distance does not
        // prune, in increasing order of their bound (usually few are left to sort).
        if let Some(k) = (0..cands.len()).min_by(|&x, &y| by_bound(&cands[x], &cands[y])) {
            cands.swap(0, k);
        }
        let mut k = 0;
        while k < cands.len() {
            if k == 1 {
                let mut kept = 1;
                for m in 1..cands.len() {
                    if !prunable(cands[m].0, best) {
                        cands.swap(kept, m);
                        kept += 1;
                    }
                }
                cands.truncate(kept);
                cands[1..].sort_unstable_by(by_bound);
                if cands.len() == 1 {
                    break;
                }
            }
            let (lb, i, j, full) = cands[k];
            k += 1;
            if prunable(lb, best) {
                break;
            }
            let (i, j) = (i as usize, j as usize);
            if !full && prunable(self.self_bound(s, i, j), best) {
                continue;
            }
            // The first pair is evaluated anyway (nothing to beat yet).
            if found.is_some()
                && matches!(self.self_cell(i, j, s), Some((_, cell)) if self.beyond_by_cell_normal(i, j, s, cell, best))
            {
                continue;
            }
            if let Some(h) = self.body_body(i, j, s, best) {
                if h.dist < best {
                    best = h.dist;
                    found = Some((i, self.bodies[j].owner, Some(j), h));
                }
            }
        }
        cands.clear();
        for b in 0..self.bodies.len() {
            let mut near = |o: usize| {
                let lb = self.obstacle_bound(s, b, o);
                if !prunable(lb, best) {
                    cands.push((lb, b as u32, o as u32, false));
                }
            };
            match &self.base_near[b] {
                // A body of the base frame: its obstacles by AABB gap, kept with the world.
                Some(list) => {
                    for &(gap, o) in list {
                        if prunable(gap, best) {
                            break;
                        }
                        near(o as usize);
                    }
                }
                None => {
                    self.for_obstacles_near(
                        b,
                        &s.aabbs[b],
                        || best,
                        |o| {
                            near(o);
                            true
                        },
                    );
                }
            }
        }
        cands.sort_unstable_by(by_bound);
        for &(lb, b, o, _) in &cands {
            if prunable(lb, best) {
                break;
            }
            let (b, o) = (b as usize, o as usize);
            if let Some(h) = self.body_obstacle(b, &s.poses[b], o, best) {
                if h.dist < best {
                    best = h.dist;
                    found = Some((b, Body::Obstacle(o), None, h));
                }
            }
        }
        s.cands = cands;
        found
    }

    /// Minimum signed distance (m) over arm-scene pairs and checked self pairs at `q`, with the
    /// witness of the closest pair; negative is penetration depth. `distance` is
    /// `f64::INFINITY` when nothing is checked (no obstacles, no self pairs).
    ///
    /// # Panics
    /// When `q.len() != self.dof()`.
    pub fn clearance(&self, q: &[f64]) -> Witness {
        self.with_scratch(|s| {
            self.place_bodies(q, s);
            match self.closest(s, FAR) {
                Some((a, b, _, h)) => self.witness(a, b, &h),
                None => Witness::none(),
            }
        })
    }

    /// Whether every checked pair is at least `margin` apart at `q` (stops at the first pair
    /// closer than `margin`).
    pub fn is_valid(&self, q: &[f64], margin: f64) -> bool {
        self.with_scratch(|s| {
            self.place_bodies(q, s);
            self.valid_placed(s, margin)
        })
    }

    pub(crate) fn valid_placed(&self, s: &Scratch, margin: f64) -> bool {
        self.first_violation(s, margin).is_none()
    }

    /// The first checked pair closer than `margin` at the placed configuration (`None`: the
    /// configuration is valid at `margin`). The violation's hit is the proof of
    /// [`Self::body_obstacle_within`]: witness points bounding the distance from above, a
    /// distance that bounds it from below (not necessarily converged).
    pub(crate) fn first_violation(&self, s: &Scratch, margin: f64) -> Option<Violation> {
        for b in 0..self.bodies.len() {
            let pose = s.poses[b];
            let mut found = None;
            self.for_obstacles_near(
                b,
                &s.aabbs[b],
                || margin,
                |o| match if prunable(self.obstacle_bound(s, b, o), margin) {
                    None
                } else {
                    self.body_obstacle_within(b, &pose, o, margin)
                } {
                    Some(h) => {
                        found = Some(Violation {
                            body: b,
                            other: Body::Obstacle(o),
                            other_body: None,
                            hit: h,
                        });
                        false
                    }
                    _ => true,
                },
            );
            if found.is_some() {
                return found;
            }
        }
        self.self_pairs.iter().find_map(|&(i, j)| {
            let (i, j) = (i as usize, j as usize);
            if prunable(self.self_bound(s, i, j), margin) {
                return None;
            }
            self.body_body_within(i, j, s, margin).map(|h| Violation {
                body: i,
                other: self.bodies[j].owner,
                other_body: Some(j),
                hit: h,
            })
        })
    }

    /// Gradient of a pair's distance w.r.t. q into `grad` (see the module doc).
    pub(crate) fn pair_gradient(
        &self,
        s: &mut Scratch,
        a: usize,
        bj: Option<usize>,
        h: &Hit,
        grad: &mut [f64],
    ) {
        let n = to_vector3(h.n);
        let fa = self.bodies[a].frame;
        self.chain
            .point_jacobian_into(&s.joints, fa, &to_point(h.pa), &mut s.jac_a);
        match bj {
            Some(j) => {
                let fb = self.bodies[j].frame;
                self.chain
                    .point_jacobian_into(&s.joints, fb, &to_point(h.pb), &mut s.jac_b);
            }
            None => s.jac_b.fill(0.0),
        }
        for (k, g) in grad.iter_mut().enumerate() {
            let ja = s.jac_a.fixed_view::<3, 1>(0, k);
            let jb = s.jac_b.fixed_view::<3, 1>(0, k);
            *g = n.dot(&(jb - ja));
        }
    }

    /// Every checked pair (arm-scene and self) closer than `activation` (m) at `q`, with the
    /// gradient of its distance w.r.t. q. Reuses the gradient buffers already in `out`.
    pub fn active_pairs(&self, q: &[f64], activation: f64, out: &mut Vec<PairDistance>) {
        let dof = self.dof();
        let mut n = 0usize;
        let mut emit = |w: Witness, out: &mut Vec<PairDistance>| -> usize {
            if n < out.len() {
                out[n].witness = w;
                out[n].gradient.resize(dof, 0.0);
            } else {
                out.push(PairDistance {
                    witness: w,
                    gradient: vec![0.0; dof],
                });
            }
            n += 1;
            n - 1
        };
        self.with_scratch(|s| {
            self.place_bodies(q, s);
            for b in 0..self.bodies.len() {
                let pose = s.poses[b];
                let mut hits: smallvec_like::Hits = Default::default();
                self.for_obstacles_near(
                    b,
                    &s.aabbs[b],
                    || activation,
                    |o| {
                        if let Some(h) = self.body_obstacle(b, &pose, o, activation) {
                            if h.dist < activation {
                                hits.push((o, h));
                            }
                        }
                        true
                    },
                );
                for &(o, h) in hits.iter() {
                    let k = emit(self.witness(b, Body::Obstacle(o), &h), out);
                    let mut grad = std::mem::take(&mut out[k].gradient);
                    self.pair_gradient(s, b, None, &h, &mut grad);
                    out[k].gradient = grad;
                }
            }
            for &(i, j) in &self.self_pairs {
                let (i, j) = (i as usize, j as usize);
                if prunable(aabb_gap(&s.aabbs[i], &s.aabbs[j]), activation) {
                    continue;
                }
                if let Some(h) = self.body_body(i, j, s, activation) {
                    if h.dist < activation {
                        let owner = self.bodies[j].owner;
                        let k = emit(self.witness(i, owner, &h), out);
                        let mut grad = std::mem::take(&mut out[k].gradient);
                        self.pair_gradient(s, i, Some(j), &h, &mut grad);
                        out[k].gradient = grad;
                    }
                }
            }
        });
        out.truncate(n);
    }

    /// The clearance at `q` with the gradient of the closest pair's distance w.r.t. q (zero
    /// gradient when nothing is checked).
    pub fn clearance_gradient(&self, q: &[f64]) -> (Witness, Vec<f64>) {
        let mut grad = vec![0.0; self.dof()];
        let w = self.with_scratch(|s| {
            self.place_bodies(q, s);
            match self.closest(s, FAR) {
                Some((a, b, bj, h)) => {
                    self.pair_gradient(s, a, bj, &h, &mut grad);
                    self.witness(a, b, &h)
                }
                None => Witness::none(),
            }
        });
        (w, grad)
    }
}

/// A tiny fixed-capacity-first list so that `active_pairs` does not allocate for the usual few
/// hits per body.
mod smallvec_like {
    use super::Hit;

    #[derive(Default)]
    pub struct Hits {
        fixed: [Option<(usize, Hit)>; 8],
        len: usize,
        more: Vec<(usize, Hit)>,
    }

    impl Hits {
        pub fn push(&mut self, x: (usize, Hit)) {
            if self.len < self.fixed.len() {
                self.fixed[self.len] = Some(x);
                self.len += 1;
            } else {
                self.more.push(x);
            }
        }
        pub fn iter(&self) -> impl Iterator<Item = &(usize, Hit)> {
            self.fixed[..self.len]
                .iter()
                .map(|x| x.as_ref().expect("filled"))
                .chain(self.more.iter())
        }
    }
}
