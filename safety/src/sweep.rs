//! The bodies of links that hang from the end effector through joints the chain does not drive
//! (gripper fingers). The scene gives no position for those joints, so such a link is modelled
//! as everywhere its joints can take it: one convex body that contains the link's shape at every
//! position in the joints' ranges. For a prismatic joint that is exact (the hull of the shape at
//! both ends of its stroke); for a revolute joint the hull of the shape turned in steps of at
//! most 22.5 degrees, with a point between each two steps pushed out from the axis so that the
//! arcs between the steps stay inside (at most 2% of the distance from the axis too far out).
//! Primitives enter as points whose hull contains them (a box's corners, circumscribed polygons
//! and polyhedra for cylinders, spheres and capsules), meshes as their vertices.

use nalgebra::{Isometry3, Point3, Unit, UnitQuaternion, Vector3};
use parry3d_f64::shape::SharedShape;
use prophet_ik::{ChainLink, Motion, Sweep};

use crate::shape::{ShapeSpec, TriangleMesh};

/// Largest turn between two steps of a revolute sweep (radians).
const MAX_STEP: f64 = std::f64::consts::PI / 8.0;

/// Sides of the polygons that circumscribe a cylinder's end circles.
const CIRCLE_SIDES: usize = 16;

/// The vertices of a polyhedron that contains the unit ball: an icosahedron subdivided once
/// (42 vertices on the unit sphere, 80 faces), scaled so that its closest face is at distance 1.
fn unit_ball_cover() -> Vec<Vector3<f64>> {
    let g = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<Vector3<f64>> = [
        [-1.0, g, 0.0],
        [1.0, g, 0.0],
        [-1.0, -g, 0.0],
        [1.0, -g, 0.0],
        [0.0, -1.0, g],
        [0.0, 1.0, g],
        [0.0, -1.0, -g],
        [0.0, 1.0, -g],
        [g, 0.0, -1.0],
        [g, 0.0, 1.0],
        [-g, 0.0, -1.0],
        [-g, 0.0, 1.0],
    ]
    .iter()
    .map(|p| Vector3::from(*p).normalize())
    .collect();
    let faces: [[usize; 3]; 20] = [
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    let mut mid = std::collections::HashMap::new();
    let mut midpoint = |a: usize, b: usize, v: &mut Vec<Vector3<f64>>| -> usize {
        *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
            v.push(((v[a] + v[b]) / 2.0).normalize());
            v.len() - 1
        })
    };
    let mut fine = Vec::with_capacity(80);
    for [a, b, c] in faces {
        let (ab, bc, ca) = (
            midpoint(a, b, &mut v),
            midpoint(b, c, &mut v),
            midpoint(c, a, &mut v),
        );
        fine.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
    }
    // The distance of each face's plane from the centre; the smallest is the inradius.
    let inradius = fine
        .iter()
        .map(|&[a, b, c]| {
            let n = (v[b] - v[a]).cross(&(v[c] - v[a])).normalize();
            n.dot(&v[a]).abs()
        })
        .fold(f64::INFINITY, f64::min);
    v.iter().map(|p| p / inradius).collect()
}

/// Points, in the shape's frame, whose convex hull contains the shape.
fn enclosing_points(spec: &ShapeSpec) -> Vec<Vector3<f64>> {
    let circle = |r: f64, z: f64| -> Vec<Vector3<f64>> {
        let r = r / (std::f64::consts::PI / CIRCLE_SIDES as f64).cos();
        (0..CIRCLE_SIDES)
            .map(|k| {
                let a = 2.0 * std::f64::consts::PI * k as f64 / CIRCLE_SIDES as f64;
                Vector3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect()
    };
    match spec {
        ShapeSpec::Box { size } => {
            let h = Vector3::from(*size) / 2.0;
            (0..8)
                .map(|k| {
                    let s = |bit: usize| if k & bit == 0 { -1.0 } else { 1.0 };
                    Vector3::new(s(1) * h.x, s(2) * h.y, s(4) * h.z)
                })
                .collect()
        }
        ShapeSpec::Sphere { radius } => unit_ball_cover().iter().map(|p| p * *radius).collect(),
        ShapeSpec::Cylinder { radius, length } => {
            let mut p = circle(*radius, -length / 2.0);
            p.extend(circle(*radius, length / 2.0));
            p
        }
        ShapeSpec::Capsule { radius, length } => {
            let ball = unit_ball_cover();
            let end = |z: f64| {
                ball.iter()
                    .map(move |p| p * *radius + Vector3::new(0.0, 0.0, z))
            };
            end(-length / 2.0).chain(end(length / 2.0)).collect()
        }
        ShapeSpec::Mesh { mesh, .. } => mesh.vertices.iter().map(|v| Vector3::from(*v)).collect(),
    }
}

/// The vertices of the points' convex hull (the points themselves when they have no hull).
fn hull_vertices(points: Vec<Vector3<f64>>) -> Vec<Vector3<f64>> {
    let as_parry: Vec<_> = points
        .iter()
        .map(|p| parry3d_f64::math::Vector::new(p.x, p.y, p.z))
        .collect();
    match SharedShape::convex_hull(&as_parry) {
        Some(h) => h
            .as_convex_polyhedron()
            .expect("convex_hull gives a polyhedron")
            .points()
            .iter()
            .map(|p| Vector3::new(p.x, p.y, p.z))
            .collect(),
        None => points,
    }
}

/// Points whose hull contains every position of the hull of `points` in the joint's range.
fn sweep(points: &[Vector3<f64>], s: &Sweep) -> Vec<Vector3<f64>> {
    let axis = s.origin.rotation * s.axis.into_inner();
    match s.motion {
        Motion::Translation => points
            .iter()
            .flat_map(|p| [p + axis * s.lower, p + axis * s.upper])
            .collect(),
        Motion::Rotation => {
            let range = s.upper - s.lower;
            let steps = (range / MAX_STEP).ceil().max(1.0) as usize;
            let step = range / steps as f64;
            // A point's arc between two steps lies in the triangle of its two positions there
            // and the tangents' meeting point: halfway between them in angle, at
            // 1 / cos(step / 2) times the point's distance from the axis.
            let push = 1.0 / (step / 2.0).cos();
            let pivot = s.origin.translation.vector;
            let u = Unit::new_normalize(axis);
            let turn = |a: f64| UnitQuaternion::from_axis_angle(&u, a);
            let mut out = Vec::with_capacity(points.len() * (2 * steps + 1));
            for p in points {
                let r = p - pivot;
                let along = u.into_inner() * u.dot(&r);
                let radial = r - along;
                for k in 0..=steps {
                    let a = s.lower + k as f64 * step;
                    out.push(pivot + along + turn(a) * radial);
                    if k < steps {
                        out.push(pivot + along + turn(a + step / 2.0) * (radial * push));
                    }
                }
            }
            out
        }
    }
}

/// The shapes of a body on `link`, each posed in the link's frame (`link.offset` included), as
/// they go to `make_body`: as they are for a link rigid in its frame, else one point-set mesh
/// in that frame whose hull contains all of them at every position of the link's off-chain
/// joints (one body per link, which the checks pay for once).
pub(crate) fn link_shapes(
    link: &ChainLink,
    shapes: Vec<(ShapeSpec, Isometry3<f64>)>,
) -> Vec<(ShapeSpec, Isometry3<f64>)> {
    if link.sweeps.is_empty() || shapes.is_empty() {
        return shapes;
    }
    vec![(swept_shapes(&shapes, &link.sweeps), Isometry3::identity())]
}

/// The shapes, each posed in the frame the sweeps are given in, swept by `sweeps` (the
/// innermost joint first), as a point-set mesh in that frame: its convex hull is the body.
fn swept_shapes(shapes: &[(ShapeSpec, Isometry3<f64>)], sweeps: &[Sweep]) -> ShapeSpec {
    let mut points: Vec<Vector3<f64>> = shapes
        .iter()
        .flat_map(|(spec, pose)| {
            enclosing_points(spec)
                .into_iter()
                .map(move |p| (pose * Point3::from(p)).coords)
        })
        .collect();
    // Each sweep starts from the hull's vertices; the body takes the hull of the last one's.
    for s in sweeps {
        points = sweep(&hull_vertices(points), s);
    }
    let path = match shapes.first() {
        Some((ShapeSpec::Mesh { path, .. }, _)) => path.clone(),
        _ => std::path::PathBuf::new(),
    };
    ShapeSpec::Mesh {
        path,
        scale: [1.0; 3],
        mesh: std::sync::Arc::new(TriangleMesh {
            vertices: points.iter().map(|p| [p.x, p.y, p.z]).collect(),
            indices: Vec::new(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d_f64::math::Vector as PVector;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn unit(rng: &mut impl Rng) -> Unit<Vector3<f64>> {
        loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            if (0.1..=1.0).contains(&v.norm()) {
                return Unit::new_normalize(v);
            }
        }
    }

    fn pose(rng: &mut impl Rng, reach: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Vector3::new(
                rng.random_range(-reach..reach),
                rng.random_range(-reach..reach),
                rng.random_range(-reach..reach),
            )
            .into(),
            UnitQuaternion::from_axis_angle(&unit(rng), rng.random_range(-3.0..3.0)),
        )
    }

    /// Points on the surface of the shape (exactly, not through `enclosing_points`).
    fn surface_points(spec: &ShapeSpec, rng: &mut impl Rng, n: usize) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|_| match spec {
                ShapeSpec::Box { size } => {
                    let mut p = Vector3::new(
                        rng.random_range(-0.5..0.5) * size[0],
                        rng.random_range(-0.5..0.5) * size[1],
                        rng.random_range(-0.5..0.5) * size[2],
                    );
                    let k = rng.random_range(0..3);
                    p[k] = size[k] / 2.0 * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                    p
                }
                ShapeSpec::Sphere { radius } => unit(rng).into_inner() * *radius,
                ShapeSpec::Cylinder { radius, length } => {
                    let a = rng.random_range(0.0..std::f64::consts::TAU);
                    let (r, z) = if rng.random_bool(0.5) {
                        (*radius, rng.random_range(-0.5..0.5) * length)
                    } else {
                        (
                            radius * rng.random_range(0.0f64..1.0).sqrt(),
                            length / 2.0 * if rng.random_bool(0.5) { 1.0 } else { -1.0 },
                        )
                    };
                    Vector3::new(r * a.cos(), r * a.sin(), z)
                }
                ShapeSpec::Capsule { radius, length } => {
                    let d = unit(rng).into_inner() * *radius;
                    let z = rng.random_range(-0.5..0.5) * length;
                    let z = if d.z > 0.0 && rng.random_bool(0.5) {
                        length / 2.0
                    } else if d.z < 0.0 && rng.random_bool(0.5) {
                        -length / 2.0
                    } else {
                        z
                    };
                    d + Vector3::new(0.0, 0.0, z)
                }
                ShapeSpec::Mesh { mesh, .. } => {
                    Vector3::from(mesh.vertices[rng.random_range(0..mesh.vertices.len())])
                }
            })
            .collect()
    }

    fn random_shape(rng: &mut impl Rng) -> ShapeSpec {
        let d = |rng: &mut ChaCha8Rng| rng.random_range(0.005..0.1);
        let mut r = ChaCha8Rng::seed_from_u64(rng.random());
        match rng.random_range(0..5) {
            0 => ShapeSpec::Box {
                size: [d(&mut r), d(&mut r), d(&mut r)],
            },
            1 => ShapeSpec::Sphere { radius: d(&mut r) },
            2 => ShapeSpec::Cylinder {
                radius: d(&mut r),
                length: d(&mut r),
            },
            3 => ShapeSpec::Capsule {
                radius: d(&mut r),
                length: d(&mut r),
            },
            _ => ShapeSpec::Mesh {
                path: Default::default(),
                scale: [1.0; 3],
                mesh: std::sync::Arc::new(TriangleMesh {
                    vertices: (0..20).map(|_| [d(&mut r), d(&mut r), d(&mut r)]).collect(),
                    indices: Vec::new(),
                }),
            },
        }
    }

    fn random_sweep(rng: &mut impl Rng) -> Sweep {
        let motion = if rng.random_bool(0.5) {
            Motion::Translation
        } else {
            Motion::Rotation
        };
        let (lower, upper) = match motion {
            Motion::Translation => {
                let a = rng.random_range(-0.05..0.05);
                (a, a + rng.random_range(0.0..0.08))
            }
            Motion::Rotation => {
                let a = rng.random_range(-3.2..1.0);
                (
                    a,
                    a + rng.random_range(0.0..(std::f64::consts::PI - a).min(4.0)),
                )
            }
        };
        Sweep {
            name: "j".into(),
            motion,
            origin: pose(rng, 0.1),
            axis: unit(rng),
            lower,
            upper,
        }
    }

    /// The joint's motion at `q` in the link's frame: `origin * motion(q) * origin^-1`.
    fn moved(s: &Sweep, q: f64, p: &Vector3<f64>) -> Vector3<f64> {
        let m = match s.motion {
            Motion::Translation => {
                Isometry3::from_parts((s.axis.into_inner() * q).into(), UnitQuaternion::identity())
            }
            Motion::Rotation => Isometry3::from_parts(
                Vector3::zeros().into(),
                UnitQuaternion::from_axis_angle(&s.axis, q),
            ),
        };
        (s.origin * m * s.origin.inverse() * Point3::from(*p)).coords
    }

    #[test]
    fn the_ball_cover_contains_the_unit_ball_and_stays_within_ten_percent_of_it() {
        let v = unit_ball_cover();
        assert_eq!(v.len(), 42);
        let pts: Vec<_> = v.iter().map(|p| PVector::new(p.x, p.y, p.z)).collect();
        let hull = SharedShape::convex_hull(&pts).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..10_000 {
            // Every point of the unit sphere is inside (or on) the polyhedron.
            let d = unit(&mut rng).into_inner();
            let p = parry3d_f64::math::Vector::new(d.x, d.y, d.z);
            let proj = hull.project_local_point(p, true);
            assert!(proj.is_inside || (proj.point - p).length() < 1e-12, "{d:?}");
        }
        assert!(v.iter().all(|p| p.norm() < 1.1), "{v:?}");
    }

    #[test]
    fn swept_hulls_contain_the_shape_at_every_position_of_one_or_two_joints_over_3000_cases() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_f1a6);
        for case in 0..3_000 {
            let spec = random_shape(&mut rng);
            let at = pose(&mut rng, 0.1);
            let sweeps: Vec<Sweep> = (0..rng.random_range(1..=2))
                .map(|_| random_sweep(&mut rng))
                .collect();
            let ShapeSpec::Mesh { mesh, .. } = swept_shapes(&[(spec.clone(), at)], &sweeps) else {
                panic!("a swept shape is a point set")
            };
            let pts: Vec<_> = mesh
                .vertices
                .iter()
                .map(|p| PVector::new(p[0], p[1], p[2]))
                .collect();
            let hull = SharedShape::convex_hull(&pts).expect("a hull");
            for p in surface_points(&spec, &mut rng, 40) {
                let mut x = (at * Point3::from(p)).coords;
                for s in &sweeps {
                    x = moved(s, rng.random_range(s.lower..=s.upper), &x);
                }
                let v = PVector::new(x.x, x.y, x.z);
                let proj = hull.project_local_point(v, true);
                let gap = (proj.point - v).length();
                assert!(
                    proj.is_inside || gap < 1e-9,
                    "case {case}: {spec:?} swept by {sweeps:?}: a point {gap} m outside"
                );
            }
        }
    }

    #[test]
    fn a_box_along_a_prismatic_stroke_is_its_exact_hull() {
        let spec = ShapeSpec::Box {
            size: [0.02, 0.03, 0.04],
        };
        let s = Sweep {
            name: "finger".into(),
            motion: Motion::Translation,
            origin: Isometry3::identity(),
            axis: Vector3::y_axis(),
            lower: 0.0,
            upper: 0.04,
        };
        let ShapeSpec::Mesh { mesh, .. } = swept_shapes(&[(spec, Isometry3::identity())], &[s])
        else {
            panic!()
        };
        let pts: Vec<_> = mesh
            .vertices
            .iter()
            .map(|p| PVector::new(p[0], p[1], p[2]))
            .collect();
        let volume = SharedShape::convex_hull(&pts)
            .unwrap()
            .mass_properties(1.0)
            .mass();
        assert!((volume - 0.02 * 0.07 * 0.04).abs() < 1e-15, "{volume}");
    }
}
