//! Cheap conservative lower bounds of pair distances, used to skip the narrow phase of pairs
//! that cannot be the closest or cannot come within a margin.
//!
//! Every robot body carries a bounding capsule ([`BoundingCapsule`]: a segment and a radius such
//! that every vertex of the body, hence the body, which is their convex hull, lies within the
//! radius of the segment), every obstacle a bounding sphere. The distance between two bounding
//! volumes minus nothing is a lower bound of the distance of their contents (and a negative
//! value bounds nothing, so a pair is only ever skipped on a positive bound). The capsule's axis
//! is the longest side of the body's local AABB (robot links are long along one of their frame
//! axes); its radius is computed from every vertex afterwards, so the containment holds whatever
//! the axis.

use parry3d_f64::math::{Pose, Vector};
use parry3d_f64::shape::SharedShape;

/// A segment `a`-`b` grown by `radius` containing a shape (shape-local coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundingCapsule {
    pub a: Vector,
    pub b: Vector,
    pub radius: f64,
}

impl BoundingCapsule {
    /// A bounding capsule of a convex parry shape from its vertices (polyhedra) or its local
    /// AABB's corners (other shapes, whose AABB contains them).
    pub fn of(shape: &SharedShape) -> Self {
        let aabb = shape.compute_local_aabb();
        let points: Vec<Vector> = match shape.as_convex_polyhedron() {
            Some(p) => p.points().to_vec(),
            None => {
                // Balls and capsules: their own exact bounding capsule.
                if let Some(b) = shape.as_ball() {
                    return BoundingCapsule {
                        a: Vector::ZERO,
                        b: Vector::ZERO,
                        radius: b.radius,
                    };
                }
                if let Some(c) = shape.as_capsule() {
                    return BoundingCapsule {
                        a: c.segment.a,
                        b: c.segment.b,
                        radius: c.radius,
                    };
                }
                (0..8)
                    .map(|i| {
                        Vector::new(
                            if i & 1 == 0 { aabb.mins.x } else { aabb.maxs.x },
                            if i & 2 == 0 { aabb.mins.y } else { aabb.maxs.y },
                            if i & 4 == 0 { aabb.mins.z } else { aabb.maxs.z },
                        )
                    })
                    .collect()
            }
        };
        let ext = aabb.maxs - aabb.mins;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            Vector::X
        } else if ext.y >= ext.z {
            Vector::Y
        } else {
            Vector::Z
        };
        let c = (aabb.mins + aabb.maxs) * 0.5;
        // Radius about the axis line, then the shortest segment that keeps every point within it.
        let perp = |p: &Vector| {
            let d = *p - c;
            (d - axis * d.dot(axis)).length()
        };
        let r = points.iter().map(perp).fold(0.0f64, f64::max);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in &points {
            let t = (*p - c).dot(axis);
            let e = (r * r - perp(p).powi(2)).max(0.0).sqrt();
            lo = lo.min(t + e);
            hi = hi.max(t - e);
        }
        if lo > hi {
            let m = 0.5 * (lo + hi);
            (lo, hi) = (m, m);
        }
        let (a, b) = (c + axis * lo, c + axis * hi);
        // The containment radius, measured (covers any rounding above).
        let radius = points
            .iter()
            .map(|p| point_segment(*p, a, b))
            .fold(0.0f64, f64::max)
            * (1.0 + 1e-12)
            + 1e-12;
        BoundingCapsule { a, b, radius }
    }

    /// The capsule's segment at a world pose.
    #[inline]
    pub fn placed(&self, pose: &Pose) -> (Vector, Vector) {
        (pose.transform_point(self.a), pose.transform_point(self.b))
    }
}

/// Distance from point `p` to segment `a`-`b`.
#[inline]
pub fn point_segment(p: Vector, a: Vector, b: Vector) -> f64 {
    let ab = b - a;
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).length()
}

/// Distance between segments `p1`-`q1` and `p2`-`q2`.
#[inline]
pub fn segment_segment(p1: Vector, q1: Vector, p2: Vector, q2: Vector) -> f64 {
    let (x, y) = segment_segment_points(p1, q1, p2, q2);
    (x - y).length()
}

/// The closest points of segments `p1`-`q1` and `p2`-`q2` (Ericson, Real-Time Collision
/// Detection, 5.1.9).
#[inline]
pub fn segment_segment_points(p1: Vector, q1: Vector, p2: Vector, q2: Vector) -> (Vector, Vector) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.length_squared();
    let e = d2.length_squared();
    let f = d2.dot(r);
    const EPS: f64 = 1e-18;
    let (s, t);
    if a <= EPS && e <= EPS {
        return (p1, p2);
    }
    if a <= EPS {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(r);
        if e <= EPS {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > 0.0 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    (p1 + d1 * s, p2 + d2 * t)
}

/// The point of segment `a`-`b` closest to `p`.
#[inline]
pub fn closest_on_segment(p: Vector, a: Vector, b: Vector) -> Vector {
    let ab = b - a;
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    a + ab * t
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn rv(rng: &mut ChaCha8Rng, s: f64) -> Vector {
        Vector::new(
            rng.random_range(-s..s),
            rng.random_range(-s..s),
            rng.random_range(-s..s),
        )
    }

    #[test]
    fn segment_distance_is_never_above_a_dense_sample_and_matches_it_closely() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..300 {
            let (p1, q1, p2, q2) = (
                rv(&mut rng, 1.0),
                rv(&mut rng, 1.0),
                rv(&mut rng, 1.0),
                rv(&mut rng, 1.0),
            );
            let d = segment_segment(p1, q1, p2, q2);
            let mut best = f64::INFINITY;
            for i in 0..=200 {
                let x = p1 + (q1 - p1) * (i as f64 / 200.0);
                best = best.min(point_segment(x, p2, q2));
            }
            assert!(d <= best + 1e-12, "{d} > {best}");
            assert!(best - d < 2e-2, "{d} vs {best}");
        }
    }

    #[test]
    fn a_bounding_capsule_contains_every_hull_vertex() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..20 {
            let pts: Vec<Vector> = (0..100)
                .map(|_| {
                    let v = rv(&mut rng, 1.0);
                    Vector::new(v.x * 0.1, v.y * 0.6, v.z * 0.15)
                })
                .collect();
            let hull = SharedShape::convex_hull(&pts).unwrap();
            let cap = BoundingCapsule::of(&hull);
            for p in &pts {
                assert!(point_segment(*p, cap.a, cap.b) <= cap.radius);
            }
            // Tighter than the bounding sphere for an elongated body.
            assert!(cap.radius < hull.compute_local_bounding_sphere().radius());
        }
    }
}
