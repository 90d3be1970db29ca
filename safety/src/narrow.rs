//! The narrow phase between two convex shapes: signed distance, witness points and normal, with
//! a certified lower bound.
//!
//! # Shapes
//! Every convex shape is a core grown by a radius ([`Convex`]): a ball is a point grown by its
//! radius, a capsule its axis segment grown by its radius, every other convex shape (box,
//! cylinder, convex polyhedron) itself with radius 0. The signed distance of two grown shapes is
//! the signed distance of their cores minus the two radii, exactly (Minkowski sums), and GJK on
//! the cores avoids most of its trouble with round shapes. Convex polyhedra (robot link hulls and
//! convex obstacle meshes) answer support queries from a cube map of directions ([`Hull`]):
//! each cell lists the few vertices that can be the farthest along one of its directions, and
//! the query compares only those (about two, instead of climbing over the vertex adjacency).
//!
//! # Fast path
//! [`contact`] first runs prophet's own GJK on the cores (`gjk.rs`): it keeps the support gap of
//! every direction it tries as a certified lower bound and stops once GJK's upper bound is within
//! 1e-10 m (plus 1e-10 relative) of it, or once the lower bound exceeds the cutoff. Pairs it does
//! not decide (intersecting or touching cores, degenerate simplices) go through the path below.
//!
//! # The certified bound
//! For any unit direction `n`, the support gap `-(h_A(n) + h_B(-n))` (`h` the support function,
//! `A - B` the configuration-space obstacle) is a lower bound of the signed distance of `A` and
//! `B`: for separated shapes every point of `A - B` has `-n . x >= -h_{A-B}(n)`, and the
//! penetration depth is the minimum of `h_{A-B}` over all directions. parry 0.31's GJK stops
//! early on curved cores (its simplex rejects a new support point with an absolute
//! duplicate-point test, measured up to 1.2e-5 m too far on cylinders against coal) and its EPA
//! can stop on a face plane short of the depth (2.3e-4 m too shallow on one mesh pair). Both
//! errors are in the unsafe direction. Two changes fix them: GJK and EPA run on the shapes
//! scaled by [`SCALE`] (parry's absolute tolerances then reject only points within about
//! 1e-11 m), and [`contact`] reports the support gap along the returned normal (and along the
//! witness points' direction, whichever is larger), never the GJK/EPA value. While that gap is
//! below GJK's upper bound `|p_b - p_a|` by more than [`GAP_TOLERANCE`] plus GJK's own relative
//! tolerance, GJK restarts from its best witness pair (at most [`MAX_RESTARTS`] times, stopping
//! when a restart improves nothing). The distance reported is the best lower bound found, so it
//! is never larger than the truth (up to rounding), whether or not GJK converged. Against the
//! coal reference vectors prophet is at most 6.5e-11 m above coal's own value (8.1e-9 m before
//! the fast path below).
//!
//! A GJK that ends "beyond the cutoff" is accepted only when the support gap along its last
//! direction proves it; otherwise (parry gives up after 100 iterations with the same answer) and
//! when EPA fails, the result is the best support gap over 26 fixed directions, a sound lower
//! bound.

use std::sync::{Arc, Mutex, OnceLock};

use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::{Mat3, Pose, Vector};
use parry3d_f64::partitioning::TraversalAction;
use parry3d_f64::query::epa::EPA;
use parry3d_f64::query::gjk::{self, CsoPoint, GJKResult, VoronoiSimplex};
use parry3d_f64::shape::{ConvexPolyhedron, Segment, SharedShape, SupportMap, TriMesh, Triangle};
use parry3d_f64::transformation::try_convex_hull;

use crate::clearance::{aabb_gap, prunable, Hit};
use crate::gjk::{distance_below as own_gjk, Outcome, WarmStart};

/// GJK restarts while its upper bound exceeds the certified lower bound by more than this (m).
pub const GAP_TOLERANCE: f64 = 1e-10;
/// GJK's own relative convergence test (`sqrt(10 eps)`): restarting below it changes nothing.
const GJK_RELATIVE: f64 = 4.8e-8;
/// At most this many GJK restarts per pair.
pub const MAX_RESTARTS: usize = 12;

/// A convex polyhedron with, for each cell of a cube map over directions, the vertices that can
/// be its farthest along a direction of that cell, for support queries that compare a few
/// vertices instead of scanning every vertex.
#[derive(Debug, Clone)]
pub struct Hull {
    points: Vec<Vector>,
    /// The candidates of cube-map cell `c` (`START_CELLS` x `START_CELLS` cells on each of the
    /// faces +x, -x, +y, -y, +z, -z, see [`start_cell`]): `cell_verts[cell_start[c]..cell_start[c
    /// + 1]]`, every vertex whose normal cone meets the cell (a superset, see [`Hull::new`]).
    cell_start: Vec<u32>,
    cell_verts: Vec<u32>,
}

/// Cells per side of each face of a hull's cube map.
const START_CELLS: usize = 32;

/// How far a cell is grown (in the face's coordinates) and how much a neighbour may beat a
/// vertex (relative to their distance) before the vertex is left out of a cell: both cover
/// rounding, so that a vertex is left out only where a neighbour is strictly farther.
const CELL_SLACK: f64 = 1e-9;

/// The cube-map cell of a direction: (face, row, column), `None` for a zero or NaN direction.
#[inline]
fn start_cell(dir: Vector) -> Option<usize> {
    let a = dir.abs();
    let (face, u, v, m) = if a.x >= a.y && a.x >= a.z {
        (usize::from(dir.x < 0.0), dir.y, dir.z, a.x)
    } else if a.y >= a.z {
        (2 + usize::from(dir.y < 0.0), dir.x, dir.z, a.y)
    } else {
        (4 + usize::from(dir.z < 0.0), dir.x, dir.y, a.z)
    };
    if !(m > 0.0) {
        return None;
    }
    let cell =
        |x: f64| (((x / m + 1.0) * (0.5 * START_CELLS as f64)) as usize).min(START_CELLS - 1);
    Some((face * START_CELLS + cell(u)) * START_CELLS + cell(v))
}

/// A direction on cube face `face` (as in [`start_cell`]) at face coordinates `(u, v)`, as
/// `(major axis, sign, u axis, v axis)` indices.
fn face_axes(face: usize) -> (usize, f64, usize, usize) {
    let sign = if face.is_multiple_of(2) { 1.0 } else { -1.0 };
    match face / 2 {
        0 => (0, sign, 1, 2),
        1 => (1, sign, 0, 2),
        _ => (2, sign, 0, 1),
    }
}

/// The part of the convex polygon `poly` (face coordinates) where `a u + b v + c >= 0`
/// (Sutherland-Hodgman), into `out`.
fn clip(poly: &[(f64, f64)], a: f64, b: f64, c: f64, out: &mut Vec<(f64, f64)>) {
    out.clear();
    let f = |p: (f64, f64)| a * p.0 + b * p.1 + c;
    for (k, &p) in poly.iter().enumerate() {
        let q = poly[(k + 1) % poly.len()];
        let (fp, fq) = (f(p), f(q));
        if fp >= 0.0 {
            out.push(p);
        }
        if (fp >= 0.0) != (fq >= 0.0) {
            let t = fp / (fp - fq);
            out.push((p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1)));
        }
    }
}

/// Whether the convex polygon `poly` meets the square `[u0, u1] x [v0, v1]` (`tmp`, `tmp2`:
/// buffers).
fn meets_box(
    poly: &[(f64, f64)],
    (u0, u1, v0, v1): (f64, f64, f64, f64),
    tmp: &mut Vec<(f64, f64)>,
    tmp2: &mut Vec<(f64, f64)>,
) -> bool {
    clip(poly, 1.0, 0.0, -u0, tmp);
    clip(tmp, -1.0, 0.0, u1, tmp2);
    clip(tmp2, 0.0, 1.0, -v0, tmp);
    clip(tmp, 0.0, -1.0, v1, tmp2);
    !tmp2.is_empty()
}

/// Cube-map hulls already built in this process, by their input points (robot links are the
/// same in every world): at most [`HULL_CACHE`] of them.
fn shared_hull(poly: &ConvexPolyhedron) -> Arc<Hull> {
    /// Each hull with the points it was built from.
    type Hulls = Vec<(Vec<Vector>, Arc<Hull>)>;
    static CACHE: OnceLock<Mutex<Hulls>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(Vec::new()));
    let points = poly.points();
    if let Ok(c) = cache.lock() {
        if let Some((_, h)) = c.iter().find(|(p, _)| p.as_slice() == points) {
            return h.clone();
        }
    }
    let hull = Arc::new(Hull::new(poly));
    if let Ok(mut c) = cache.lock() {
        if c.len() < HULL_CACHE {
            c.push((points.to_vec(), hull.clone()));
        }
    }
    hull
}

/// At most this many hulls are kept by [`shared_hull`].
const HULL_CACHE: usize = 256;

impl Hull {
    /// The hull of a parry convex polyhedron with the candidates of every cube-map cell.
    ///
    /// The adjacency comes from the triangulated hull of the polyhedron's points (parry's
    /// polyhedron drops degenerate faces, which can leave extreme vertices without neighbours:
    /// measured on the UR5 upper arm). The farthest vertex `p` along `d` has `(p - w) . d >= 0`
    /// for every other vertex `w`, in particular for its neighbours: so `p` is a candidate of
    /// every cell whose directions meet the cone `{d : (p - w) . d >= 0, w a neighbour of p}`.
    /// On a cube face the directions are `d = (+-1, u, v)` (in the face's axes), linear in
    /// `(u, v)`: the cone is a convex polygon there, the face square cut by one half-plane per
    /// neighbour, and `p` goes into every cell that polygon meets. Each test leaves a vertex out
    /// only with [`CELL_SLACK`] to spare (cells grown, half-planes loosened), so the cell of a
    /// direction always holds its farthest vertex: the answer is exact, whether or not the
    /// triangulation is exactly convex (a vertex of a locally non-convex spot is one candidate
    /// more). A vertex that no triangle uses is a candidate everywhere.
    pub fn new(poly: &ConvexPolyhedron) -> Self {
        let (points, triangles) = match try_convex_hull(poly.points()) {
            Ok(h) => h,
            // No triangulation: every vertex is a candidate everywhere (a full scan).
            Err(_) => (poly.points().to_vec(), Vec::new()),
        };
        let n = points.len();
        let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
        for t in &triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if a != b && !adj[a as usize].contains(&b) {
                    adj[a as usize].push(b);
                    adj[b as usize].push(a);
                }
            }
        }
        let cells = 6 * START_CELLS * START_CELLS;
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); cells];
        let width = 2.0 / START_CELLS as f64;
        let edge = |i: usize| -1.0 + i as f64 * width;
        let index = |x: f64| (((x + 1.0) / width).floor().max(0.0) as usize).min(START_CELLS - 1);
        let (mut cone, mut next, mut tmp, mut tmp2) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (v, p) in points.iter().enumerate() {
            if adj[v].is_empty() {
                for l in &mut lists {
                    l.push(v as u32);
                }
                continue;
            }
            for face in 0..6 {
                let (major, sign, ua, va) = face_axes(face);
                let e = 1.0 + CELL_SLACK;
                cone.clear();
                cone.extend_from_slice(&[(-e, -e), (e, -e), (e, e), (-e, e)]);
                for &w in &adj[v] {
                    let g = *p - points[w as usize];
                    let slack = CELL_SLACK * g.length();
                    clip(&cone, g[ua], g[va], sign * g[major] + slack, &mut next);
                    std::mem::swap(&mut cone, &mut next);
                    if cone.is_empty() {
                        break;
                    }
                }
                if cone.is_empty() {
                    continue;
                }
                let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
                for &(u, w) in &cone {
                    (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(w), v1.max(w));
                }
                for i in index(u0 - CELL_SLACK)..=index(u1 + CELL_SLACK) {
                    for j in index(v0 - CELL_SLACK)..=index(v1 + CELL_SLACK) {
                        let cell = (
                            edge(i) - CELL_SLACK,
                            edge(i + 1) + CELL_SLACK,
                            edge(j) - CELL_SLACK,
                            edge(j + 1) + CELL_SLACK,
                        );
                        if meets_box(&cone, cell, &mut tmp, &mut tmp2) {
                            lists[(face * START_CELLS + i) * START_CELLS + j].push(v as u32);
                        }
                    }
                }
            }
        }
        let mut cell_start = Vec::with_capacity(cells + 1);
        let mut cell_verts = Vec::new();
        for l in &lists {
            cell_start.push(cell_verts.len() as u32);
            cell_verts.extend_from_slice(l);
        }
        cell_start.push(cell_verts.len() as u32);
        Hull {
            points,
            cell_start,
            cell_verts,
        }
    }

    /// Candidates per cell, on average.
    #[cfg(test)]
    pub fn mean_candidates(&self) -> f64 {
        self.cell_verts.len() as f64 / (self.cell_start.len() - 1) as f64
    }

    /// The vertex farthest along `dir`: the best of its cell's candidates (a full scan for a
    /// zero or NaN direction).
    #[inline]
    pub fn support(&self, dir: Vector) -> Vector {
        let Some(c) = start_cell(dir) else {
            return self.points[scan(&self.points, dir)];
        };
        let (s, e) = (self.cell_start[c] as usize, self.cell_start[c + 1] as usize);
        let cands = &self.cell_verts[s..e];
        let mut best = self.points[cands[0] as usize];
        let mut best_d = best.dot(dir);
        for &w in &cands[1..] {
            let p = self.points[w as usize];
            let d = p.dot(dir);
            if d > best_d {
                best_d = d;
                best = p;
            }
        }
        best
    }
}

/// Index of the point farthest along `dir` by a full scan.
fn scan(points: &[Vector], dir: Vector) -> usize {
    let mut best = 0;
    let mut best_d = f64::NEG_INFINITY;
    for (i, p) in points.iter().enumerate() {
        let d = p.dot(dir);
        if d > best_d {
            best_d = d;
            best = i;
        }
    }
    best
}

/// The core of a convex shape (see the module doc).
#[derive(Debug, Clone)]
pub(crate) enum Core {
    Point,
    Segment(Segment),
    Hull(Arc<Hull>),
    /// Any other convex parry shape with a support map (box, cylinder, cone...).
    Other(SharedShape),
}

/// A convex shape as a core grown by `radius`.
#[derive(Debug, Clone)]
pub(crate) struct Convex {
    pub core: Core,
    pub radius: f64,
}

impl Convex {
    /// The convex form of a parry shape, `None` when it is not convex with a support map
    /// (triangle meshes, compounds).
    pub fn of(shape: &SharedShape) -> Option<Self> {
        if let Some(b) = shape.as_ball() {
            return Some(Convex {
                core: Core::Point,
                radius: b.radius,
            });
        }
        if let Some(c) = shape.as_capsule() {
            return Some(Convex {
                core: Core::Segment(c.segment),
                radius: c.radius,
            });
        }
        if let Some(p) = shape.as_convex_polyhedron() {
            return Some(Convex {
                core: Core::Hull(shared_hull(p)),
                radius: 0.0,
            });
        }
        shape.as_support_map()?;
        Some(Convex {
            core: Core::Other(shape.clone()),
            radius: 0.0,
        })
    }

    fn support(&self) -> Support<'_> {
        match &self.core {
            Core::Point => Support::Point,
            Core::Segment(s) => Support::Segment(s),
            Core::Hull(h) => Support::Hull(h),
            Core::Other(s) => Support::Other(s.as_support_map().expect("checked in Convex::of")),
        }
    }
}

/// A support map over a core for one query.
enum Support<'a> {
    Point,
    Segment(&'a Segment),
    Hull(&'a Hull),
    Triangle(Triangle),
    Other(&'a dyn SupportMap),
}

impl SupportMap for Support<'_> {
    #[inline]
    fn local_support_point(&self, dir: Vector) -> Vector {
        match self {
            Support::Point => Vector::ZERO,
            Support::Segment(s) => s.local_support_point(dir),
            Support::Hull(h) => h.support(dir),
            Support::Triangle(t) => t.local_support_point(dir),
            Support::Other(s) => s.local_support_point(dir),
        }
    }
}

/// A support map scaled by [`SCALE`] (a power of two: exact), see [`contact`].
struct Scaled<'a>(Support<'a>);

impl SupportMap for Scaled<'_> {
    #[inline]
    fn local_support_point(&self, dir: Vector) -> Vector {
        self.0.local_support_point(dir) * SCALE
    }
}

/// GJK and EPA run on the shapes scaled by this factor: parry's simplex rejects a new support
/// point with absolute tolerances (`|ab x ap|^2 < 2.2e-15`) tuned for unit-sized shapes, which
/// stalls GJK 1e-5 m short on the millimetre-sized simplices of our link and obstacle pairs.
/// Scaled by 1024 the same tests reject only points within about 1e-11 m. A power of two keeps
/// every scaled coordinate exact.
const SCALE: f64 = 1024.0;

/// `-(h_1(n) + h_2(-n))` in frame 1: a lower bound of the cores' signed distance for any unit
/// `n`, with the two support points.
#[inline]
fn support_gap(pos12: &Pose, g1: &Scaled<'_>, g2: &Scaled<'_>, n: Vector) -> (f64, Vector, Vector) {
    let s1 = g1.local_support_point(n);
    let s2 = g2.support_point(pos12, -n);
    (n.dot(s2 - s1), s1, s2)
}

/// The larger support gap of GJK's direction `n` and the direction of its witness points'
/// difference `w` (when separated: the exact normal when the witnesses are exact), with it.
#[inline]
fn best_gap(pos12: &Pose, g1: &Scaled<'_>, g2: &Scaled<'_>, n: Vector, w: Vector) -> (f64, Vector) {
    let (l, _, _) = support_gap(pos12, g1, g2, n);
    match w.try_normalize() {
        Some(m) if w.dot(n) > 0.0 => {
            let (lm, _, _) = support_gap(pos12, g1, g2, m);
            if lm > l {
                (lm, m)
            } else {
                (l, n)
            }
        }
        _ => (l, n),
    }
}

/// The best support gap over 26 fixed directions (axes, edge and corner diagonals): a sound,
/// loose lower bound used when GJK/EPA give no usable answer.
fn fallback(pos12: &Pose, g1: &Scaled<'_>, g2: &Scaled<'_>) -> (f64, Vector, Vector, Vector) {
    let mut best = (f64::NEG_INFINITY, Vector::ZERO, Vector::ZERO, Vector::X);
    for x in -1i32..=1 {
        for y in -1i32..=1 {
            for z in -1i32..=1 {
                if x == 0 && y == 0 && z == 0 {
                    continue;
                }
                let n = Vector::new(x as f64, y as f64, z as f64).normalize();
                let (g, s1, s2) = support_gap(pos12, g1, g2, n);
                if g > best.0 {
                    best = (g, s1, s2, n);
                }
            }
        }
    }
    best
}

/// The support gap of `a` at `pos1` and `b` at `pos2` along the world unit direction `n` (from
/// `a` towards `b`): `min_b n.b - max_a n.a`, a lower bound of their signed distance for any
/// unit `n` (module doc), from two support points.
pub(crate) fn gap_along(pos1: &Pose, a: &Convex, pos2: &Pose, b: &Convex, n: Vector) -> f64 {
    let sa = a.support().local_support_point(pos1.rotation.inverse() * n);
    let sb = b
        .support()
        .local_support_point(pos2.rotation.inverse() * -n);
    n.dot(pos2.transform_point(sb) - pos1.transform_point(sa)) - a.radius - b.radius
}

/// [`gap_along`] with the direction given in `a`'s frame (`n_local`, unit).
#[inline]
pub(crate) fn gap_along_local(
    pos1: &Pose,
    a: &Convex,
    pos2: &Pose,
    b: &Convex,
    n_local: Vector,
) -> f64 {
    let n = pos1.rotation * n_local;
    let sa = a.support().local_support_point(n_local);
    let sb = b
        .support()
        .local_support_point(pos2.rotation.inverse() * -n);
    n.dot(pos2.transform_point(sb) - pos1.transform_point(sa)) - a.radius - b.radius
}

/// Signed distance of `a` at `pos1` and `b` at `pos2` (world poses), the witness points and the
/// unit normal from `a` towards `b` (world frame); `None` when proven farther than `cutoff`.
/// The distance is the certified lower bound of the module doc.
///
/// `guess` (world frame, any length) is where GJK starts looking: the direction from `a`
/// towards `b` (for instance between their bounding volumes' closest points); the result does
/// not depend on it beyond rounding, only the number of iterations does. With `warm` it starts
/// from the pair's last simplex there (when it holds one; `guess` otherwise) and leaves the new
/// one: the result is the same certified lower bound whatever `warm` holds.
#[allow(clippy::too_many_arguments)]
pub(crate) fn contact(
    pos1: &Pose,
    a: &Convex,
    pos2: &Pose,
    b: &Convex,
    cutoff: f64,
    guess: Vector,
    warm: Option<&mut WarmStart>,
) -> Option<Hit> {
    contact_of(
        pos1,
        a.support(),
        a.radius,
        pos2,
        b.support(),
        b.radius,
        cutoff,
        f64::NEG_INFINITY,
        guess,
        warm,
    )
}

/// Whether `a` at `pos1` and `b` at `pos2` are closer than `margin`: `Some` hit when they
/// are, `None` when they are not (at least `margin` apart by the certified lower bound),
/// exactly as `contact(.., margin, ..)` filtered to `dist < margin` decides it. The hit may
/// come before GJK converges, as soon as GJK's upper bound proves the pair closer than
/// `margin`: `pa`, `pb` are then points of the two shapes with `(pb - pa) . n = |pb - pa| <
/// margin` or, for cores closer than the two radii, `(pb - pa) . n < 0` (an upper bound of
/// the signed distance either way), and `dist` is only a lower bound of the distance.
///
/// `seed`: a starting simplex for GJK (see [`contact`]'s `warm`; only read here), which changes
/// the number of iterations and nothing else.
pub(crate) fn contact_within(
    pos1: &Pose,
    a: &Convex,
    pos2: &Pose,
    b: &Convex,
    margin: f64,
    guess: Vector,
    seed: Option<WarmStart>,
) -> Option<Hit> {
    let mut warm = seed;
    contact_of(
        pos1,
        a.support(),
        a.radius,
        pos2,
        b.support(),
        b.radius,
        margin,
        margin,
        guess,
        warm.as_mut(),
    )
    .filter(|h| h.dist < margin)
}

/// GJK's first direction in frame 1: `guess` (world frame) rotated there, else the direction
/// between the two frames' origins, else x. A zero guess (a caller that starts GJK from a kept
/// simplex) is not rotated.
#[inline]
fn first_direction(pos1: &Pose, pos12: &Pose, guess: Vector) -> Vector {
    let guess = if guess == Vector::ZERO {
        guess
    } else {
        pos1.rotation.inverse() * guess
    };
    guess
        .try_normalize()
        .or_else(|| pos12.translation.try_normalize())
        .unwrap_or(Vector::X)
}

/// Whether `a` at `pos1` and `b` at `pos2` overlap or touch (signed distance at most 0), with
/// no penetration depth: for callers that only need the yes or no of "in contact" (the
/// allowed-collision sample, `collision_model.rs`), where EPA would cost most of the time.
///
/// prophet's GJK decides separated cores (its certified lower bound against the two radii) and
/// cores closer than the radii; what it leaves undecided goes to parry's GJK on the scaled
/// cores, as in [`contact`], whose "intersection" answer is what parry's exact distance reports
/// as 0.
pub(crate) fn overlaps(pos1: &Pose, a: &Convex, pos2: &Pose, b: &Convex, guess: Vector) -> bool {
    let (s1, s2) = (a.support(), b.support());
    let grow = a.radius + b.radius;
    let mut pos12 = pos1.inv_mul(pos2);
    let dir0 = first_direction(pos1, &pos12, guess);
    match own_gjk(
        &Mat3::from_quat(pos12.rotation),
        pos12.translation,
        &s1,
        &s2,
        grow,
        grow,
        dir0,
        None,
    ) {
        Outcome::Separated { lb, .. } => return lb - grow <= 0.0,
        Outcome::Closer { .. } => return true,
        Outcome::Beyond => return false,
        Outcome::Unresolved => {}
    }
    let (g1, g2) = (Scaled(s1), Scaled(s2));
    pos12.translation *= SCALE;
    let mut simplex = VoronoiSimplex::new();
    simplex.reset(CsoPoint::from_shapes(&pos12, &g1, &g2, dir0));
    match gjk::closest_points(&pos12, &g1, &g2, grow * SCALE, true, &mut simplex) {
        GJKResult::Intersection => true,
        GJKResult::ClosestPoints(p1, p2, n) => (p2 - p1).dot(n) / SCALE - grow <= 0.0,
        // Not returned with exact distances; "not in contact" keeps the pair checked.
        GJKResult::Proximity(_) | GJKResult::NoIntersection(_) => false,
    }
}

/// [`contact`] of two support maps grown by `r1` and `r2`; with a finite `closer_than` it
/// returns as soon as GJK proves the pair closer than that (see [`contact_within`]).
#[allow(clippy::too_many_arguments)]
fn contact_of(
    pos1: &Pose,
    s1: Support<'_>,
    r1: f64,
    pos2: &Pose,
    s2: Support<'_>,
    r2: f64,
    cutoff: f64,
    closer_than: f64,
    guess: Vector,
    warm: Option<&mut WarmStart>,
) -> Option<Hit> {
    let grow = r1 + r2;
    let mut pos12 = pos1.inv_mul(pos2);
    let dir0 = first_direction(pos1, &pos12, guess);
    // The fast path: prophet's own GJK with the support-gap lower bound (`gjk.rs`) decides
    // separated pairs and pairs beyond the cutoff; everything else goes on below.
    match own_gjk(
        &Mat3::from_quat(pos12.rotation),
        pos12.translation,
        &s1,
        &s2,
        cutoff + grow,
        closer_than + grow,
        dir0,
        warm,
    ) {
        Outcome::Separated { lb, p1, p2, n } | Outcome::Closer { lb, p1, p2, n } => {
            return Some(Hit {
                dist: lb - grow,
                pa: pos1.transform_point(p1 + n * r1),
                pb: pos1.transform_point(p2 - n * r2),
                n: pos1.rotation * n,
            })
        }
        Outcome::Beyond => return None,
        Outcome::Unresolved => {}
    }
    // Everything below is in frame 1 scaled by SCALE.
    let prediction = (cutoff + grow) * SCALE;
    let (g1, g2) = (Scaled(s1), Scaled(s2));
    pos12.translation *= SCALE;
    let mut simplex = VoronoiSimplex::new();
    simplex.reset(CsoPoint::from_shapes(&pos12, &g1, &g2, dir0));
    let mut res = gjk::closest_points(&pos12, &g1, &g2, prediction, true, &mut simplex);
    if res == GJKResult::Intersection {
        res = match EPA::new().closest_points(&pos12, &g1, &g2, &simplex) {
            Some((p1, p2, n)) => GJKResult::ClosestPoints(p1, p2, n),
            None => GJKResult::Intersection,
        };
    }
    let (lb, p1, p2, n) = match res {
        GJKResult::ClosestPoints(p1, p2, n) => {
            let (mut lb, _) = best_gap(&pos12, &g1, &g2, n, p2 - p1);
            let mut ub = (p2 - p1).dot(n);
            let (mut p1, mut p2, mut n_ub) = (p1, p2, n);
            let mut restarts = 0;
            // Only a separated pair's GJK can be continued; EPA's depth is reported by the
            // support gap along its normal.
            while ub > 0.0
                && ub - lb > GAP_TOLERANCE * SCALE + GJK_RELATIVE * ub
                && restarts < MAX_RESTARTS
            {
                restarts += 1;
                let before = (lb, ub);
                simplex.reset(CsoPoint::new(p1, p2));
                match gjk::closest_points(&pos12, &g1, &g2, prediction, true, &mut simplex) {
                    GJKResult::ClosestPoints(q1, q2, m) => {
                        let (l, _) = best_gap(&pos12, &g1, &g2, m, q2 - q1);
                        lb = lb.max(l);
                        let d = (q2 - q1).dot(m);
                        if d < ub {
                            ub = d;
                            (p1, p2, n_ub) = (q1, q2, m);
                        }
                    }
                    GJKResult::NoIntersection(dir) => {
                        let (l, _, _) = support_gap(&pos12, &g1, &g2, dir);
                        if l > prediction {
                            return None;
                        }
                        break;
                    }
                    _ => break,
                }
                if (lb, ub) == before {
                    break;
                }
            }
            (lb, p1, p2, n_ub)
        }
        GJKResult::NoIntersection(dir) => {
            let (l, s1, s2) = support_gap(&pos12, &g1, &g2, dir);
            if l > prediction {
                return None;
            }
            let (f, s1f, s2f, nf) = fallback(&pos12, &g1, &g2);
            if f > prediction {
                return None;
            }
            if l >= f {
                (l, s1, s2, dir)
            } else {
                (f, s1f, s2f, nf)
            }
        }
        _ => fallback(&pos12, &g1, &g2),
    };
    let pa = pos1.transform_point(p1 / SCALE + n * r1);
    let pb = pos1.transform_point(p2 / SCALE - n * r2);
    Some(Hit {
        dist: lb / SCALE - grow,
        pa,
        pb,
        n: pos1.rotation * n,
    })
}

thread_local! {
    /// Candidate triangles of [`contact_mesh`]: (AABB gap, triangle index).
    static TRIANGLES: std::cell::RefCell<Vec<(f64, u32)>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Signed distance of convex `a` at `pos1` (`a_aabb` its AABB in its own frame) to the SURFACE
/// of the triangle mesh `mesh` at `pos2`, the witness points and the normal from `a` towards
/// the mesh (world frame); `None` when proven farther than `cutoff`.
///
/// The distance to a surface is the minimum over its triangles, and each triangle (a convex
/// set) goes through the same certified narrow phase as every other pair ([`contact`]: the
/// support-gap lower bound), so the result is a certified lower bound of the distance to the
/// surface. The mesh's BVH prunes triangles: their AABB gap to the body's AABB (in the mesh
/// frame) bounds their distance from below, candidates are visited in increasing gap and the
/// visit stops at the first whose gap reaches the best distance so far. When the body cuts
/// through the surface the result is negative (the deepest per-triangle penetration): the
/// sign is exact, the depth is that of the triangles it crosses, not of the enclosed volume.
/// A body entirely inside a closed mesh touches no triangle; `clearance.rs` detects it with a
/// containment test.
pub(crate) fn contact_mesh(
    pos1: &Pose,
    a: &Convex,
    a_aabb: &Aabb,
    pos2: &Pose,
    mesh: &TriMesh,
    cutoff: f64,
) -> Option<Hit> {
    let rel = pos2.inv_mul(pos1);
    let body = a_aabb.transform_by(&rel);
    let centre = body.center();
    TRIANGLES.with(|cands| {
        let mut cands = cands.borrow_mut();
        cands.clear();
        mesh.bvh().traverse(|node| {
            let gap = aabb_gap(&node.aabb(), &body);
            if prunable(gap, cutoff) {
                return TraversalAction::Prune;
            }
            if let Some(i) = node.leaf_data() {
                cands.push((gap, i));
            }
            TraversalAction::Continue
        });
        cands.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
        let mut best = cutoff;
        let mut found = None;
        for &(gap, i) in cands.iter() {
            if prunable(gap, best) {
                break;
            }
            let tri = mesh.triangle(i);
            let guess = pos2.rotation * ((tri.a + tri.b + tri.c) / 3.0 - centre);
            let hit = contact_of(
                pos1,
                a.support(),
                a.radius,
                pos2,
                Support::Triangle(tri),
                0.0,
                best,
                f64::NEG_INFINITY,
                guess,
                None,
            );
            if let Some(h) = hit {
                if h.dist < best {
                    best = h.dist;
                    found = Some(h);
                }
            }
        }
        found
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{random_dir, random_point};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Random unit directions, and directions on and next to the cube map's cell edges and
    /// corners (where a cell's candidates are decided), axis directions and face diagonals.
    fn test_directions(rng: &mut ChaCha8Rng, n: usize) -> Vec<Vector> {
        let mut dirs: Vec<Vector> = (0..n).map(|_| random_dir(rng)).collect();
        let width = 2.0 / START_CELLS as f64;
        for _ in 0..n {
            let face = rng.random_range(0..6);
            let (major, sign, ua, va) = face_axes(face);
            let mut d = Vector::ZERO;
            d[major] = sign;
            let snap = |x: f64, rng: &mut ChaCha8Rng| {
                let k = ((x + 1.0) / width).round();
                -1.0 + k * width + rng.random_range(-1e-12..1e-12) * f64::from(rng.random_bool(0.5))
            };
            let (u, v) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
            d[ua] = if rng.random_bool(0.7) {
                snap(u, rng)
            } else {
                u
            };
            d[va] = if rng.random_bool(0.7) {
                snap(v, rng)
            } else {
                v
            };
            dirs.push(d.normalize());
        }
        for x in -1i32..=1 {
            for y in -1i32..=1 {
                for z in -1i32..=1 {
                    if (x, y, z) != (0, 0, 0) {
                        dirs.push(Vector::new(x as f64, y as f64, z as f64).normalize());
                    }
                }
            }
        }
        dirs
    }

    #[test]
    fn cube_map_candidates_give_the_same_support_value_as_a_full_scan() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for shape in 0..20 {
            // Points on and inside a squashed sphere, plus some coplanar points on a box face.
            let mut pts: Vec<Vector> = (0..200)
                .map(|_| {
                    let d = random_dir(&mut rng);
                    let r = if rng.random_bool(0.7) {
                        1.0
                    } else {
                        rng.random_range(0.0..1.0)
                    };
                    Vector::new(d.x * r * 0.3, d.y * r, d.z * r * (1.0 + shape as f64 * 0.1))
                })
                .collect();
            for i in 0..5 {
                for j in 0..5 {
                    pts.push(Vector::new(0.2 * i as f64 - 0.4, 0.2 * j as f64 - 0.4, 2.5));
                }
            }
            let poly = ConvexPolyhedron::from_convex_hull(&pts).unwrap();
            let hull = Hull::new(&poly);
            for d in test_directions(&mut rng, 2000) {
                let full = pts[scan(&pts, d)].dot(d);
                let mapped = hull.support(d).dot(d);
                assert!((full - mapped).abs() <= 1e-12, "{full} vs {mapped}");
            }
        }
    }

    #[test]
    fn cube_map_candidates_match_a_full_scan_on_every_robot_link_hull() {
        use crate::shape::{load_mesh, to_parry, MeshPolicy, ShapeSpec};
        let robots = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/robots");
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut hulls = 0;
        for robot in std::fs::read_dir(&robots).unwrap() {
            let dir = robot.unwrap().path().join("meshes/collision");
            let Ok(files) = std::fs::read_dir(&dir) else {
                continue;
            };
            for f in files {
                let path = f.unwrap().path();
                let mesh = std::sync::Arc::new(load_mesh(&path, [1.0; 3]).unwrap());
                let spec = ShapeSpec::Mesh {
                    path: path.clone(),
                    scale: [1.0; 3],
                    mesh,
                };
                let shape = to_parry(&spec, MeshPolicy::ConvexHull).unwrap().shape;
                let poly = shape.as_convex_polyhedron().unwrap();
                let hull = Hull::new(poly);
                assert!(
                    hull.mean_candidates() < 6.0,
                    "{}: {} candidates per cell",
                    path.display(),
                    hull.mean_candidates()
                );
                for d in test_directions(&mut rng, 5000) {
                    let full = poly.points()[scan(poly.points(), d)].dot(d);
                    let mapped = hull.support(d).dot(d);
                    assert!(
                        full - mapped <= 1e-15,
                        "{}: {full} vs {mapped}",
                        path.display()
                    );
                }
                hulls += 1;
            }
        }
        assert!(hulls >= 20, "{hulls} hulls");
    }

    #[test]
    fn separated_cylinders_get_the_exact_distance_or_less() {
        // Two parallel cylinders of radius 0.05 along y, axes 0.3 apart along x: distance 0.2.
        let cyl = Convex::of(&SharedShape::cylinder(0.2, 0.05)).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..200 {
            let shift = rng.random_range(-0.1..0.1);
            let p1 = Pose::translation(0.0, 0.0, 0.0);
            let p2 = Pose::translation(0.3, shift, 0.0);
            let h = contact(&p1, &cyl, &p2, &cyl, 1.0, Vector::ZERO, None).unwrap();
            assert!(h.dist <= 0.2 + 1e-12, "{}", h.dist);
            assert!(h.dist >= 0.2 - 1e-7, "{}", h.dist);
        }
    }

    #[test]
    fn balls_and_capsules_are_cores_grown_by_their_radius() {
        let ball = Convex::of(&SharedShape::ball(0.1)).unwrap();
        let cap = Convex::of(&SharedShape::capsule_y(0.5, 0.2)).unwrap();
        // Ball centre 1 m from the capsule axis, beside the segment: 1 - 0.1 - 0.2.
        let h = contact(
            &Pose::translation(1.0, 0.3, 0.0),
            &ball,
            &Pose::IDENTITY,
            &cap,
            10.0,
            Vector::ZERO,
            None,
        )
        .unwrap();
        assert!((h.dist - 0.7).abs() < 1e-12, "{}", h.dist);
        assert!((h.pa - Vector::new(0.9, 0.3, 0.0)).length() < 1e-9);
        assert!((h.pb - Vector::new(0.2, 0.3, 0.0)).length() < 1e-9);
        assert!((h.n - Vector::new(-1.0, 0.0, 0.0)).length() < 1e-9);
        // Penetrating by 0.05 beside the segment.
        let h = contact(
            &Pose::translation(0.25, 0.0, 0.0),
            &ball,
            &Pose::IDENTITY,
            &cap,
            10.0,
            Vector::ZERO,
            None,
        )
        .unwrap();
        assert!((h.dist + 0.05).abs() < 1e-9, "{}", h.dist);
        // Beyond the cutoff.
        assert!(contact(
            &Pose::translation(5.0, 0.0, 0.0),
            &ball,
            &Pose::IDENTITY,
            &cap,
            1.0,
            Vector::Y,
            None,
        )
        .is_none());
    }

    #[test]
    fn penetrating_boxes_report_the_support_depth() {
        let b = Convex::of(&SharedShape::cuboid(0.5, 0.5, 0.5)).unwrap();
        // Overlap 0.1 along x.
        let h = contact(
            &Pose::IDENTITY,
            &b,
            &Pose::translation(0.9, 0.2, -0.1),
            &b,
            1.0,
            Vector::X,
            None,
        )
        .unwrap();
        assert!((h.dist + 0.1).abs() < 1e-9, "{}", h.dist);
    }

    #[test]
    fn a_ball_against_a_non_convex_mesh_gets_its_surface_distance_minus_the_radius() {
        use parry3d_f64::query::PointQuery;
        use parry3d_f64::shape::TriMeshFlags;
        // A closed U channel (non-convex): its outer box minus a slot open towards +z.
        let (w, h, d, t) = (0.4f64, 0.3f64, 0.2f64, 0.05f64);
        let outline = [
            (-w / 2.0, 0.0),
            (w / 2.0, 0.0),
            (w / 2.0, h),
            (w / 2.0 - t, h),
            (w / 2.0 - t, t),
            (-w / 2.0 + t, t),
            (-w / 2.0 + t, h),
            (-w / 2.0, h),
        ];
        let mut verts = Vec::new();
        for &y in &[-d / 2.0, d / 2.0] {
            for &(x, z) in &outline {
                verts.push(Vector::new(x, y, z));
            }
        }
        let n = outline.len() as u32;
        let mut idx = Vec::new();
        for i in 0..n {
            let j = (i + 1) % n;
            idx.push([i, j, n + j]);
            idx.push([i, n + j, n + i]);
        }
        // End caps: the U outline as three rectangles on each side.
        for (base, flip) in [(0u32, false), (n, true)] {
            for q in [[0u32, 1, 4, 5], [1, 2, 3, 4], [5, 6, 7, 0]] {
                let [a, b, c, e] = q.map(|k| base + k);
                if flip {
                    idx.push([a, c, b]);
                    idx.push([a, e, c]);
                } else {
                    idx.push([a, b, c]);
                    idx.push([a, c, e]);
                }
            }
        }
        let mesh = TriMesh::with_flags(verts, idx, TriMeshFlags::empty()).unwrap();
        let r = 0.02;
        let ball = Convex::of(&SharedShape::ball(r)).unwrap();
        let ball_aabb = SharedShape::ball(r).compute_local_aabb();
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let mesh_pose = Pose::translation(0.3, -0.2, 0.1);
        let (mut separated, mut inside_slot) = (0, 0);
        for _ in 0..3000 {
            let local = Vector::new(
                rng.random_range(-0.35..0.35),
                rng.random_range(-0.25..0.25),
                rng.random_range(-0.1..0.45),
            );
            let proj = mesh.project_point(&Pose::IDENTITY, local, false);
            let surface = (proj.point - local).length();
            if surface <= r + 1e-6 {
                continue;
            }
            let at = Pose::translation(local.x + 0.3, local.y - 0.2, local.z + 0.1);
            let hit = contact_mesh(&at, &ball, &ball_aabb, &mesh_pose, &mesh, 10.0).unwrap();
            let want = surface - r;
            assert!(hit.dist <= want + 1e-12, "{} > {want}", hit.dist);
            assert!(hit.dist >= want - 1e-9, "{} < {want}", hit.dist);
            assert!((hit.pb - hit.pa).dot(hit.n) >= 0.0);
            separated += 1;
            // In the slot, between the walls: the convex hull would say "inside".
            if local.z > t && local.z < h && local.x.abs() < w / 2.0 - t && local.y.abs() < d / 2.0
            {
                inside_slot += 1;
            }
            // Beyond the cutoff: nothing.
            assert!(contact_mesh(&at, &ball, &ball_aabb, &mesh_pose, &mesh, 0.5 * want).is_none());
        }
        assert!(
            separated > 1000 && inside_slot > 50,
            "{separated} {inside_slot}"
        );
    }

    #[test]
    fn the_support_gap_along_any_direction_is_at_most_the_distance_and_meets_it_on_the_normal() {
        let shapes = [
            Convex::of(&SharedShape::cuboid(0.2, 0.1, 0.3)).unwrap(),
            Convex::of(&SharedShape::cylinder(0.2, 0.05)).unwrap(),
            Convex::of(&SharedShape::capsule_y(0.15, 0.04)).unwrap(),
            Convex::of(&SharedShape::ball(0.07)).unwrap(),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for _ in 0..2000 {
            let a = &shapes[rng.random_range(0..shapes.len())];
            let b = &shapes[rng.random_range(0..shapes.len())];
            let rot = |rng: &mut ChaCha8Rng| {
                parry3d_f64::math::Rot3::from_scaled_axis(
                    random_dir(rng) * rng.random_range(0.0..3.0),
                )
            };
            let p1 = Pose::from_parts(Vector::ZERO, rot(&mut rng));
            let p2 = Pose::from_parts(
                random_dir(&mut rng) * rng.random_range(0.0..1.0),
                rot(&mut rng),
            );
            let h = contact(&p1, a, &p2, b, 10.0, Vector::ZERO, None).unwrap();
            let n = random_dir(&mut rng);
            assert!(gap_along(&p1, a, &p2, b, n) <= h.dist + 1e-9);
            let on_normal = gap_along(&p1, a, &p2, b, h.n);
            assert!(
                on_normal <= h.dist + 1e-9 && on_normal >= h.dist - 1e-6,
                "{on_normal} {}",
                h.dist
            );
        }
    }

    #[test]
    fn overlaps_agrees_with_parrys_intersection_test() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let hull = |rng: &mut ChaCha8Rng| {
            let pts: Vec<Vector> = (0..rng.random_range(4..40))
                .map(|_| random_point(rng) * 0.2)
                .collect();
            SharedShape::convex_hull(&pts).unwrap()
        };
        let mut shapes = vec![
            SharedShape::cuboid(0.2, 0.1, 0.3),
            SharedShape::cuboid(0.02, 0.3, 0.01),
            SharedShape::cylinder(0.2, 0.05),
            SharedShape::capsule_y(0.15, 0.04),
            SharedShape::ball(0.07),
        ];
        for _ in 0..6 {
            shapes.push(hull(&mut rng));
        }
        let (mut yes, mut no) = (0, 0);
        for _ in 0..6000 {
            let (sa, sb) = (
                &shapes[rng.random_range(0..shapes.len())],
                &shapes[rng.random_range(0..shapes.len())],
            );
            let (a, b) = (Convex::of(sa).unwrap(), Convex::of(sb).unwrap());
            let rot = |rng: &mut ChaCha8Rng| {
                parry3d_f64::math::Rot3::from_scaled_axis(
                    random_dir(rng) * rng.random_range(0.0..3.0),
                )
            };
            let p1 = Pose::from_parts(random_point(&mut rng) * 0.1, rot(&mut rng));
            let p2 = Pose::from_parts(
                random_dir(&mut rng) * rng.random_range(0.0..0.6),
                rot(&mut rng),
            );
            let d = parry3d_f64::query::distance(&p1, sa.as_ref(), &p2, sb.as_ref())
                .unwrap()
                .distance;
            let parry = parry3d_f64::query::intersection_test(&p1, sa.as_ref(), &p2, sb.as_ref())
                .unwrap()
                .intersecting;
            // Touching within parry's own tolerance is undecided either way.
            if d > 0.0 && d < 1e-9 {
                continue;
            }
            let guess = random_dir(&mut rng);
            assert_eq!(overlaps(&p1, &a, &p2, &b, guess), parry, "distance {d}");
            if parry {
                yes += 1;
            } else {
                no += 1;
            }
        }
        assert!(yes > 1000 && no > 1000, "{yes} {no}");
    }
}
