//! prophet's own GJK distance between two separated convex cores, with the support-gap lower
//! bound built in: the fast path of the narrow phase (`narrow.rs`).
//!
//! # What it computes
//! The cores `A` (frame 1) and `B` (placed in frame 1 by `rot12`, `t12`) are given by their
//! support maps. GJK (Gilbert, Johnson and Keerthi; the distance form of van den Bergen) walks a
//! simplex of the configuration-space obstacle `D = B - A` towards the origin. At every
//! iteration it holds
//! - an upper bound `ub = |v|`, `v` the point of the simplex closest to the origin (a point of
//!   `D`: its witness points `p1 in A`, `p2 in B` are the same convex combinations of the
//!   simplex's support points, and `v = p2 - p1`);
//! - a lower bound: for any unit direction `n`, `n . (s_B(-n) - s_A(n))` (the support gap of
//!   `narrow.rs`) bounds the signed distance from below, whatever `n` is. The support point GJK
//!   needs next, `s_D(-v)`, gives this gap along `n = v / |v|` for free; the best gap over all
//!   iterations is kept.
//!
//! The result is [`Outcome::Separated`] once `ub - lb <= ABS_TOLERANCE + REL_TOLERANCE ub`: the
//! reported distance is the lower bound `lb` (never larger than the truth, up to rounding in two
//! support points and a dot product), within that tolerance of the exact distance.
//! [`Outcome::Beyond`] as soon as the lower bound exceeds the cutoff (usually at the first
//! support point: the caller's guess direction is a good one). Everything else (intersecting or
//! touching cores, a degenerate simplex, no progress, too many iterations) is
//! [`Outcome::Unresolved`] and the caller runs its general path (parry's GJK and EPA), so this
//! fast path never decides anything it has not proven.
//!
//! # Simplex
//! The closest point of a segment, triangle or tetrahedron to the origin by its Voronoi regions
//! (Ericson, Real-Time Collision Detection, 5.1.2 and 5.1.6), reducing the simplex to the
//! vertices that carry it. A tetrahedron containing the origin means the cores intersect; a flat
//! tetrahedron is handled as its four faces.

use parry3d_f64::math::{Mat3, Vector};
use parry3d_f64::shape::SupportMap;

/// GJK stops once its upper bound exceeds its lower bound by at most
/// `ABS_TOLERANCE + REL_TOLERANCE * ub` (m, and relative).
pub const ABS_TOLERANCE: f64 = 1e-10;
/// See [`ABS_TOLERANCE`].
pub const REL_TOLERANCE: f64 = 1e-10;
/// Iterations before giving up (the caller's general path then decides).
const MAX_ITERATIONS: usize = 64;

/// The result of [`distance`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Outcome {
    /// The cores are separated: `lb` is a certified lower bound of their distance within the
    /// tolerance of the exact one, `p1` (on A) and `p2` (on B) are witness points (frame 1,
    /// `|p2 - p1| - lb` within the tolerance) and `n` is the unit direction from A towards B.
    Separated {
        lb: f64,
        p1: Vector,
        p2: Vector,
        n: Vector,
    },
    /// Proven farther apart than the cutoff.
    Beyond,
    /// Proven closer than [`distance_below`]'s `below`: `|p2 - p1| < below` (`p1` on A, `p2`
    /// on B, frame 1), `n` the unit direction of `p2 - p1` and `lb` a lower bound of the
    /// distance (not converged: possibly far below it).
    Closer {
        lb: f64,
        p1: Vector,
        p2: Vector,
        n: Vector,
    },
    /// Not decided here (intersecting, touching, degenerate or slow).
    Unresolved,
}

/// A vertex of the simplex: `w = b - a` with its support point `a` on A (frame 1) and the
/// support point on B in B's own frame (`b = a + w` in frame 1).
#[derive(Debug, Clone, Copy)]
struct Vert {
    w: Vector,
    a: Vector,
    b_local: Vector,
}

/// A pair's last simplex as points of the two cores in their own frames (`a` in A's, `b` in
/// B's): points of the shapes at any pose, so at the next query of the same pair (after a small
/// motion) they form a valid starting simplex, and GJK usually needs one or two iterations
/// instead of five to eight. Any content is sound (every vertex is a point of the
/// configuration-space obstacle); only the iteration count depends on it.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct WarmStart {
    a: [Vector; 4],
    b: [Vector; 4],
    len: usize,
}

impl WarmStart {
    /// Whether it holds no simplex (GJK then starts from its direction).
    #[inline]
    pub(crate) fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The simplex's vertices: (point of A in A's frame, point of B in B's frame).
    pub(crate) fn vertices(&self) -> impl Iterator<Item = (Vector, Vector)> + '_ {
        (0..self.len).map(|k| (self.a[k], self.b[k]))
    }

    /// The simplex of at most four vertices (point of A in A's frame, point of B in B's frame;
    /// any further ones are left out). Only points of the two cores make a sound start.
    pub(crate) fn from_vertices(vertices: impl IntoIterator<Item = (Vector, Vector)>) -> Self {
        let mut w = WarmStart::default();
        for (a, b) in vertices.into_iter().take(4) {
            w.a[w.len] = a;
            w.b[w.len] = b;
            w.len += 1;
        }
        w
    }

    fn store(&mut self, simplex: &[Vert]) {
        for (k, v) in simplex.iter().enumerate() {
            self.a[k] = v.a;
            self.b[k] = v.b_local;
        }
        self.len = simplex.len();
    }
}

/// Distance of the cores `s1` (frame 1) and `s2` (its points mapped into frame 1 by
/// `x -> rot12 x + t12`, `rot12` a rotation matrix), see the module doc. `cutoff` is in the
/// cores' distance (the caller adds the radii); `dir0` (unit, frame 1) is the first direction
/// tried, from A towards B. With `warm` holding a simplex, GJK starts from it instead of `dir0`
/// and leaves its final simplex there (emptied when undecided).
#[cfg(test)]
pub(crate) fn distance<S1: SupportMap + ?Sized, S2: SupportMap + ?Sized>(
    rot12: &Mat3,
    t12: Vector,
    s1: &S1,
    s2: &S2,
    cutoff: f64,
    dir0: Vector,
    warm: Option<&mut WarmStart>,
) -> Outcome {
    distance_below(rot12, t12, s1, s2, cutoff, f64::NEG_INFINITY, dir0, warm)
}

/// [`distance`] that also stops as soon as its upper bound `|v|` is below `below` (the
/// cores' distance, like `cutoff`), with [`Outcome::Closer`]: enough for a caller that only
/// needs to know whether the pair is closer than a threshold. Pairs that end otherwise get
/// the same outcome as from [`distance`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn distance_below<S1: SupportMap + ?Sized, S2: SupportMap + ?Sized>(
    rot12: &Mat3,
    t12: Vector,
    s1: &S1,
    s2: &S2,
    cutoff: f64,
    below: f64,
    dir0: Vector,
    warm: Option<&mut WarmStart>,
) -> Outcome {
    let out = run(rot12, t12, s1, s2, cutoff, below, dir0, warm.as_deref());
    let (outcome, simplex, len) = out;
    if let Some(w) = warm {
        match outcome {
            Outcome::Unresolved => w.len = 0,
            _ => w.store(&simplex[..len]),
        }
    }
    outcome
}

/// [`distance_below`] without the write-back: the outcome and the last simplex.
#[allow(clippy::too_many_arguments)]
fn run<S1: SupportMap + ?Sized, S2: SupportMap + ?Sized>(
    rot12: &Mat3,
    t12: Vector,
    s1: &S1,
    s2: &S2,
    cutoff: f64,
    below: f64,
    dir0: Vector,
    warm: Option<&WarmStart>,
) -> (Outcome, [Vert; 4], usize) {
    let rot21 = rot12.transpose();
    let support = |n: Vector| -> Vert {
        let a = s1.local_support_point(n);
        let b_local = s2.local_support_point(rot21 * -n);
        let b = *rot12 * b_local + t12;
        Vert {
            w: b - a,
            a,
            b_local,
        }
    };
    let mut simplex;
    let mut bary = [1.0, 0.0, 0.0, 0.0];
    let mut len;
    let mut lb;
    let mut v;
    match warm.filter(|w| w.len > 0) {
        Some(w) => {
            let vert = |k: usize| {
                let b = *rot12 * w.b[k] + t12;
                Vert {
                    w: b - w.a[k],
                    a: w.a[k],
                    b_local: w.b[k],
                }
            };
            simplex = [vert(0); 4];
            for (k, s) in simplex.iter_mut().enumerate().take(w.len).skip(1) {
                *s = vert(k);
            }
            len = w.len;
            v = simplex[0].w;
            if len > 1 {
                let Some((point, n_used)) = reduce(&mut simplex, &mut bary, len, false) else {
                    return (Outcome::Unresolved, simplex, 0);
                };
                (v, len) = (point, n_used);
            }
            // No direction tried yet: the first iteration's support gap is the first bound.
            lb = f64::NEG_INFINITY;
        }
        None => {
            let first = support(dir0);
            lb = first.w.dot(dir0);
            simplex = [first; 4];
            len = 1;
            v = first.w;
            if lb > cutoff {
                return (Outcome::Beyond, simplex, len);
            }
        }
    }
    let mut ub = v.length();
    for _ in 0..MAX_ITERATIONS {
        let tol = ABS_TOLERANCE + REL_TOLERANCE * ub;
        if ub - lb <= tol {
            return (
                separated(&simplex[..len], &bary[..len], lb, v, ub),
                simplex,
                len,
            );
        }
        if ub < below {
            let Outcome::Separated { lb, p1, p2, n } =
                separated(&simplex[..len], &bary[..len], lb, v, ub)
            else {
                unreachable!("separated() gives Separated")
            };
            return (Outcome::Closer { lb, p1, p2, n }, simplex, len);
        }
        if !(ub > ABS_TOLERANCE) {
            // Touching or intersecting: EPA's business.
            return (Outcome::Unresolved, simplex, 0);
        }
        let n = v / ub;
        let new = support(n);
        let gap = new.w.dot(n);
        if gap > lb {
            lb = gap;
            if lb > cutoff {
                return (Outcome::Beyond, simplex, len);
            }
            if ub - lb <= tol {
                return (
                    separated(&simplex[..len], &bary[..len], lb, v, ub),
                    simplex,
                    len,
                );
            }
        }
        // A support point already in the simplex cannot make progress.
        if simplex[..len]
            .iter()
            .any(|s| (s.w - new.w).length_squared() <= 1e-24 * (1.0 + ub * ub))
        {
            return (Outcome::Unresolved, simplex, 0);
        }
        simplex[len] = new;
        len += 1;
        let Some((point, n_used)) = reduce(&mut simplex, &mut bary, len, true) else {
            return (Outcome::Unresolved, simplex, 0);
        };
        len = n_used;
        let new_ub = point.length();
        if !(new_ub < ub) {
            return (Outcome::Unresolved, simplex, 0);
        }
        v = point;
        ub = new_ub;
    }
    (Outcome::Unresolved, simplex, 0)
}

/// The separated outcome from the simplex carrying `v` (barycentric `bary`).
#[inline]
fn separated(simplex: &[Vert], bary: &[f64], lb: f64, v: Vector, ub: f64) -> Outcome {
    let mut p1 = Vector::ZERO;
    for (s, &l) in simplex.iter().zip(bary) {
        p1 += s.a * l;
    }
    Outcome::Separated {
        lb,
        p1,
        p2: p1 + v,
        n: v / ub,
    }
}

/// The closest point to the origin of the simplex `s[..len]`; keeps only the vertices that
/// carry it (in `s[..k]`, barycentric coordinates in `bary[..k]`) and returns it with `k`.
/// `None` when the origin is inside a (non-flat) tetrahedron. `grown`: `s[len - 1]` was just
/// added to a simplex whose closest point `v` it improves on (`w . v < v . v`), so the answer
/// is not on the old face (see [`tetrahedron`]).
fn reduce(
    s: &mut [Vert; 4],
    bary: &mut [f64; 4],
    len: usize,
    grown: bool,
) -> Option<(Vector, usize)> {
    let mut lambda = [0.0f64; 4];
    match len {
        2 => {
            let l = segment(s[0].w, s[1].w);
            lambda[..2].copy_from_slice(&l);
        }
        3 => {
            let l = triangle(s[0].w, s[1].w, s[2].w);
            lambda[..3].copy_from_slice(&l);
        }
        4 => lambda = tetrahedron(s[0].w, s[1].w, s[2].w, s[3].w, grown)?,
        _ => unreachable!("a simplex has 2 to 4 vertices here"),
    }
    let mut k = 0;
    let mut point = Vector::ZERO;
    for i in 0..len {
        if lambda[i] > 0.0 {
            point += s[i].w * lambda[i];
            if k != i {
                s[k] = s[i];
            }
            bary[k] = lambda[i];
            k += 1;
        }
    }
    (k > 0).then_some((point, k))
}

/// Barycentric coordinates of the point of segment `p q` closest to the origin.
#[inline]
fn segment(p: Vector, q: Vector) -> [f64; 2] {
    let d = q - p;
    let dd = d.dot(d);
    if !(dd > 0.0) {
        return [1.0, 0.0];
    }
    let t = -p.dot(d) / dd;
    if t <= 0.0 {
        [1.0, 0.0]
    } else if t >= 1.0 {
        [0.0, 1.0]
    } else {
        [1.0 - t, t]
    }
}

/// Barycentric coordinates of the point of triangle `a b c` closest to the origin (Voronoi
/// regions; a degenerate triangle is handled as its three edges).
fn triangle(a: Vector, b: Vector, c: Vector) -> [f64; 3] {
    let ab = b - a;
    let ac = c - a;
    let d1 = -ab.dot(a);
    let d2 = -ac.dot(a);
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let d3 = -ab.dot(b);
    let d4 = -ac.dot(b);
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let t = d1 / (d1 - d3);
        return [1.0 - t, t, 0.0];
    }
    let d5 = -ab.dot(c);
    let d6 = -ac.dot(c);
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let t = d2 / (d2 - d6);
        return [1.0 - t, 0.0, t];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - t, t];
    }
    let denom = va + vb + vc;
    if denom > 0.0 {
        let (v, w) = (vb / denom, vc / denom);
        return [1.0 - v - w, v, w];
    }
    // Degenerate (collinear) triangle: the best of its edges.
    let mut best = [1.0, 0.0, 0.0];
    let mut best_d = f64::INFINITY;
    for (i, j) in [(0usize, 1usize), (0, 2), (1, 2)] {
        let p = [a, b, c];
        let l = segment(p[i], p[j]);
        let d = (p[i] * l[0] + p[j] * l[1]).length_squared();
        if d < best_d {
            best_d = d;
            best = [0.0; 3];
            best[i] = l[0];
            best[j] = l[1];
        }
    }
    best
}

/// Barycentric coordinates of the point of tetrahedron `p0 p1 p2 p3` closest to the origin,
/// `None` when the origin is inside it (or on its boundary). A flat tetrahedron is handled as
/// its four faces. `skip_old_face`: `p3` was added to the triangle `p0 p1 p2` whose closest
/// point `v` (interior: GJK kept all three) it improves on, `p3 . v < v . v`; the origin and
/// `p3` are then on the same side of that triangle's plane (normal along `v`, offset `|v|`), so
/// the face is neither separating nor closer than `|v|`, and is not tested.
fn tetrahedron(
    p0: Vector,
    p1: Vector,
    p2: Vector,
    p3: Vector,
    skip_old_face: bool,
) -> Option<[f64; 4]> {
    let p = [p0, p1, p2, p3];
    let vol = (p1 - p0).dot((p2 - p0).cross(p3 - p0));
    let scale = (p1 - p0)
        .length_squared()
        .max((p2 - p0).length_squared())
        .max((p3 - p0).length_squared());
    let flat = vol.abs() <= 1e-12 * scale * scale.sqrt();
    const FACES: [([usize; 3], usize); 4] = [
        ([0, 1, 2], 3),
        ([0, 1, 3], 2),
        ([0, 2, 3], 1),
        ([1, 2, 3], 0),
    ];
    let mut best: Option<[f64; 4]> = None;
    let mut best_d = f64::INFINITY;
    for (f, opp) in FACES.iter().skip(usize::from(skip_old_face && !flat)) {
        let (f, opp) = (*f, *opp);
        let (a, b, c) = (p[f[0]], p[f[1]], p[f[2]]);
        if !flat {
            let n = (b - a).cross(c - a);
            let origin_side = -a.dot(n);
            let opposite_side = (p[opp] - a).dot(n);
            // Only faces whose plane separates the origin from the opposite vertex.
            if !(origin_side * opposite_side < 0.0) {
                continue;
            }
        }
        let l = triangle(a, b, c);
        let d = (a * l[0] + b * l[1] + c * l[2]).length_squared();
        if d < best_d {
            best_d = d;
            let mut full = [0.0; 4];
            for (k, &i) in f.iter().enumerate() {
                full[i] = l[k];
            }
            best = Some(full);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{random_dir, random_point};
    use parry3d_f64::math::Rot3;
    use parry3d_f64::shape::{Ball, Cuboid};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn two_balls_get_their_centre_distance_minus_the_radii() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        for _ in 0..500 {
            let (r1, r2) = (rng.random_range(0.01..0.5), rng.random_range(0.01..0.5));
            let c = random_dir(&mut rng) * rng.random_range(1.01..3.0);
            let want = c.length() - r1 - r2;
            let rot = Mat3::from_quat(Rot3::from_scaled_axis(random_dir(&mut rng)));
            let out = distance(
                &rot,
                c,
                &Ball::new(r1),
                &Ball::new(r2),
                10.0,
                random_dir(&mut rng),
                None,
            );
            match out {
                Outcome::Separated { lb, p1, p2, n } => {
                    assert!(lb <= want + 1e-12 && lb >= want - 1e-8, "{lb} vs {want}");
                    assert!((n - c.normalize()).length() < 1e-4);
                    assert!(((p2 - p1).length() - want).abs() < 1e-8);
                }
                // A round core may not converge within the iterations: undecided, not wrong.
                Outcome::Unresolved => {}
                Outcome::Beyond | Outcome::Closer { .. } => panic!("{out:?} at {want}"),
            }
        }
    }

    #[test]
    fn boxes_apart_along_an_axis_get_the_face_gap_and_a_far_pair_is_beyond() {
        let b = Cuboid::new(Vector::new(0.5, 0.2, 0.3));
        let mut rng = ChaCha8Rng::seed_from_u64(22);
        for _ in 0..500 {
            let gap = rng.random_range(0.001..1.0);
            let t = Vector::new(
                1.0 + gap,
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.5..0.5),
            );
            let dir0 = random_dir(&mut rng);
            let dir0 = if dir0.x < 0.0 { -dir0 } else { dir0 };
            match distance(&Mat3::IDENTITY, t, &b, &b, 10.0, dir0, None) {
                Outcome::Separated { lb, n, .. } => {
                    assert!((lb - gap).abs() <= 1e-9, "{lb} vs {gap}");
                    assert!((n - Vector::X).length() < 1e-6, "{n:?}");
                }
                other => panic!("{other:?} at gap {gap}"),
            }
            assert_eq!(
                distance(&Mat3::IDENTITY, t, &b, &b, 0.5 * gap, dir0, None),
                Outcome::Beyond
            );
        }
    }

    #[test]
    fn overlapping_cores_are_left_to_the_general_path() {
        let b = Cuboid::new(Vector::new(0.5, 0.5, 0.5));
        let out = distance(
            &Mat3::IDENTITY,
            Vector::new(0.9, 0.1, 0.0),
            &b,
            &b,
            1.0,
            Vector::X,
            None,
        );
        assert_eq!(out, Outcome::Unresolved);
    }

    /// `x` (barycentric `l` over `p`) is the point of the hull of `p` closest to the origin iff
    /// it lies in the hull and `x . (p_i - x) >= 0` for every vertex (the optimality condition
    /// of a projection onto a convex set).
    fn assert_closest(p: &[Vector], l: &[f64]) {
        assert!(l.iter().all(|&x| x >= 0.0), "{l:?}");
        assert!((l.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{l:?}");
        let x = p
            .iter()
            .zip(l)
            .fold(Vector::ZERO, |acc, (q, &w)| acc + *q * w);
        for q in p {
            assert!(x.dot(*q - x) >= -1e-12, "{x:?} {q:?}");
        }
    }

    #[test]
    fn skipping_the_old_face_of_a_grown_tetrahedron_changes_nothing() {
        let mut rng = ChaCha8Rng::seed_from_u64(24);
        let mut tested = 0;
        while tested < 5_000 {
            let p: Vec<Vector> = (0..4).map(|_| random_point(&mut rng)).collect();
            // The precondition: the triangle's closest point is interior and p3 improves on it.
            let l = triangle(p[0], p[1], p[2]);
            let v = p[0] * l[0] + p[1] * l[1] + p[2] * l[2];
            if l.iter().any(|&x| x <= 0.0) || p[3].dot(v) >= v.dot(v) {
                continue;
            }
            tested += 1;
            let full = tetrahedron(p[0], p[1], p[2], p[3], false);
            let skipped = tetrahedron(p[0], p[1], p[2], p[3], true);
            match (full, skipped) {
                (None, None) => {}
                (Some(a), Some(b)) => {
                    let pa = p.iter().zip(&a).fold(Vector::ZERO, |x, (q, &w)| x + *q * w);
                    let pb = p.iter().zip(&b).fold(Vector::ZERO, |x, (q, &w)| x + *q * w);
                    assert!((pa - pb).length() <= 1e-12, "{pa:?} {pb:?}");
                }
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn the_closest_point_of_a_segment_a_triangle_and_a_tetrahedron_is_optimal() {
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let mut inside = 0;
        for _ in 0..20_000 {
            let p: Vec<Vector> = (0..4).map(|_| random_point(&mut rng)).collect();
            assert_closest(&p[..2], &segment(p[0], p[1]));
            assert_closest(&p[..3], &triangle(p[0], p[1], p[2]));
            match tetrahedron(p[0], p[1], p[2], p[3], false) {
                Some(l) => assert_closest(&p, &l),
                None => {
                    // The origin is inside: the four tetrahedra it cuts off have the sign of
                    // the whole one.
                    let vol = |a: Vector, b: Vector, c: Vector, d: Vector| {
                        (b - a).dot((c - a).cross(d - a))
                    };
                    let o = Vector::ZERO;
                    let whole = vol(p[0], p[1], p[2], p[3]);
                    for part in [
                        vol(o, p[1], p[2], p[3]),
                        vol(p[0], o, p[2], p[3]),
                        vol(p[0], p[1], o, p[3]),
                        vol(p[0], p[1], p[2], o),
                    ] {
                        assert!(part * whole >= 0.0, "{part} {whole}");
                    }
                    inside += 1;
                }
            }
        }
        assert!(inside > 100, "{inside}");
    }
}
