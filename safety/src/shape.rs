//! Shapes at the boundary: scene and URDF shapes (URDF conventions) to parry shapes, mesh
//! loading (STL, OBJ, COLLADA), and the nalgebra <-> glam conversions parry 0.31 needs.
//!
//! # Conventions
//! URDF and the scene format put the axis of cylinders and capsules along the shape's local z;
//! parry puts it along local y. [`to_parry`] is the ONLY place that converts: a cylinder becomes
//! a parry cylinder with the fixed local rotation [`y_to_z`] (parry's y axis onto URDF's z axis),
//! a capsule a parry capsule whose segment is built directly along z.
//!
//! # Meshes
//! - Robot link meshes become their convex hull ([`MeshPolicy::ConvexHull`]), as MoveIt does
//!   for collision checking; a hull contains the mesh, so distances to it never exceed the
//!   distances to the mesh (conservative).
//! - Obstacle meshes ([`MeshPolicy::Exact`]) stay exact: a closed mesh whose volume equals its
//!   hull's volume is convex and becomes a parry `ConvexPolyhedron` (exact signed distance with
//!   penetration depth by EPA). Any other mesh becomes a parry `TriMesh` with pseudo-normals
//!   (`ORIENTED`): its distance is the minimum over its triangles of the certified narrow
//!   phase (`narrow.rs`, a lower bound of the distance to the surface); a body cutting through
//!   the surface gets a negative distance; a robot body entirely inside a CLOSED non-convex mesh
//!   (touching no triangle) is detected by a point-containment test of an interior point of the
//!   body and reported as penetrating by its distance to the surface (see `clearance.rs`). An
//!   open non-convex mesh is a surface without an inside ([`ParryShape::solid`] false).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::math::{Pose, Rot3, Vector};
use parry3d_f64::shape::{Capsule, SharedShape, TriMeshFlags};

/// nalgebra isometry -> parry (glam) pose.
#[inline]
pub fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        to_vector(&iso.translation.vector),
        Rot3::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// parry (glam) pose -> nalgebra isometry.
#[inline]
pub fn to_isometry(pose: &Pose) -> Isometry3<f64> {
    let r = pose.rotation;
    Isometry3::from_parts(
        Translation3::new(pose.translation.x, pose.translation.y, pose.translation.z),
        UnitQuaternion::new_unchecked(Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

/// nalgebra vector -> glam vector.
#[inline]
pub fn to_vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// nalgebra point -> glam vector.
#[inline]
pub fn point_to_vector(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

/// glam vector -> nalgebra point.
#[inline]
pub fn to_point(v: Vector) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

/// glam vector -> nalgebra vector.
#[inline]
pub fn to_vector3(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// The fixed rotation taking parry's cylinder axis (local y) onto the URDF axis (local z): +90
/// degrees about x.
pub fn y_to_z() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
}

/// A triangle mesh read from a file, scale applied, in the mesh's own frame (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleMesh {
    pub vertices: Vec<[f64; 3]>,
    pub indices: Vec<[u32; 3]>,
}

/// Why a mesh file could not be used.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum MeshError {
    #[error("mesh file {path} cannot be read: {message}")]
    Missing { path: PathBuf, message: String },
    #[error("mesh file {path} is not valid {format}: {message}")]
    Invalid {
        path: PathBuf,
        format: &'static str,
        message: String,
    },
    #[error("mesh file {path} has extension {extension:?}; supported: .stl, .obj, .dae")]
    UnsupportedFormat { path: PathBuf, extension: String },
    #[error("mesh file {path} {problem}")]
    Degenerate { path: PathBuf, problem: String },
}

impl MeshError {
    /// A short machine-readable name of the error kind.
    pub fn kind(&self) -> &'static str {
        match self {
            MeshError::Missing { .. } => "missing_mesh",
            MeshError::Invalid { .. } => "invalid_mesh",
            MeshError::UnsupportedFormat { .. } => "unsupported_mesh_format",
            MeshError::Degenerate { .. } => "degenerate_mesh",
        }
    }
}

/// Reads an STL (binary or ASCII), OBJ or COLLADA (`.dae`, see `collada.rs`) file and applies
/// `scale` per axis.
pub fn load_mesh(path: &Path, scale: [f64; 3]) -> Result<TriangleMesh, MeshError> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let missing = |e: std::io::Error| MeshError::Missing {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut mesh = match extension.as_str() {
        "stl" => {
            let mut file = std::fs::File::open(path).map_err(missing)?;
            let stl = stl_io::read_stl(&mut file).map_err(|e| MeshError::Invalid {
                path: path.to_path_buf(),
                format: "STL",
                message: e.to_string(),
            })?;
            TriangleMesh {
                vertices: stl
                    .vertices
                    .iter()
                    .map(|v| [v[0] as f64, v[1] as f64, v[2] as f64])
                    .collect(),
                indices: stl
                    .faces
                    .iter()
                    .map(|f| f.vertices.map(|i| i as u32))
                    .collect(),
            }
        }
        "obj" => {
            std::fs::metadata(path).map_err(missing)?;
            let options = tobj::LoadOptions {
                triangulate: true,
                single_index: true,
                ..Default::default()
            };
            let (models, _) = tobj::load_obj(path, &options).map_err(|e| MeshError::Invalid {
                path: path.to_path_buf(),
                format: "OBJ",
                message: e.to_string(),
            })?;
            let mut out = TriangleMesh {
                vertices: Vec::new(),
                indices: Vec::new(),
            };
            for m in models {
                let base = out.vertices.len() as u32;
                out.vertices.extend(
                    m.mesh
                        .positions
                        .chunks_exact(3)
                        .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]),
                );
                out.indices.extend(
                    m.mesh
                        .indices
                        .chunks_exact(3)
                        .map(|t| [base + t[0], base + t[1], base + t[2]]),
                );
            }
            out
        }
        "dae" => {
            let invalid = |message: String| MeshError::Invalid {
                path: path.to_path_buf(),
                format: "COLLADA",
                message,
            };
            // A file that is there but not UTF-8 is bad input, not a missing file.
            let text = String::from_utf8(std::fs::read(path).map_err(missing)?)
                .map_err(|e| invalid(format!("not UTF-8 text ({e})")))?;
            crate::collada::read(&text).map_err(invalid)?
        }
        _ => {
            return Err(MeshError::UnsupportedFormat {
                path: path.to_path_buf(),
                extension,
            })
        }
    };
    if mesh.indices.is_empty() {
        return Err(MeshError::Degenerate {
            path: path.to_path_buf(),
            problem: "has no triangles".into(),
        });
    }
    if mesh.vertices.iter().flatten().any(|x| !x.is_finite()) {
        return Err(MeshError::Degenerate {
            path: path.to_path_buf(),
            problem: "has a non-finite vertex coordinate".into(),
        });
    }
    for v in &mut mesh.vertices {
        for k in 0..3 {
            v[k] *= scale[k];
        }
    }
    Ok(mesh)
}

/// A shape in URDF / scene conventions (cylinder and capsule along local z, full lengths).
#[derive(Debug, Clone, PartialEq)]
pub enum ShapeSpec {
    /// Full extent along local x, y, z.
    Box {
        size: [f64; 3],
    },
    Sphere {
        radius: f64,
    },
    /// Axis along local z, full `length`.
    Cylinder {
        radius: f64,
        length: f64,
    },
    /// Axis along local z, `length` excludes the two hemispherical caps.
    Capsule {
        radius: f64,
        length: f64,
    },
    /// A loaded mesh (scale already applied); `path` is where it was read from.
    Mesh {
        path: PathBuf,
        scale: [f64; 3],
        mesh: Arc<TriangleMesh>,
    },
}

impl ShapeSpec {
    /// The shape of a URDF collision record, reading its mesh file if it has one.
    pub fn from_urdf(shape: &prophet_ik::Shape) -> Result<Self, MeshError> {
        Ok(match shape {
            prophet_ik::Shape::Box { size } => ShapeSpec::Box { size: *size },
            prophet_ik::Shape::Sphere { radius } => ShapeSpec::Sphere { radius: *radius },
            prophet_ik::Shape::Cylinder { radius, length } => ShapeSpec::Cylinder {
                radius: *radius,
                length: *length,
            },
            prophet_ik::Shape::Capsule { radius, length } => ShapeSpec::Capsule {
                radius: *radius,
                length: *length,
            },
            prophet_ik::Shape::Mesh { path, scale } => ShapeSpec::Mesh {
                path: path.clone(),
                scale: *scale,
                mesh: Arc::new(load_mesh(path, *scale)?),
            },
            other => {
                return Err(MeshError::Degenerate {
                    path: PathBuf::new(),
                    problem: format!("shape {other:?} is not supported"),
                })
            }
        })
    }
}

/// How a mesh becomes a parry shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshPolicy {
    /// The convex hull (robot links).
    ConvexHull,
    /// Convex polyhedron when the mesh is convex, oriented `TriMesh` otherwise (obstacles).
    Exact,
}

/// A parry shape with the fixed pose that places it in its owner's frame convention.
#[derive(Debug, Clone)]
pub struct ParryShape {
    pub shape: SharedShape,
    /// Pose of the parry shape in the URDF-convention shape frame (the z-to-y fix for cylinders).
    pub local: Isometry3<f64>,
    /// Whether the parry shape is convex (false only for non-convex obstacle meshes).
    pub convex: bool,
    /// Whether the shape encloses a volume (false only for a non-convex mesh that is not
    /// closed: an open surface has no inside, so only its triangles count).
    pub solid: bool,
    /// A point inside the shape, in the parry shape's frame (for containment tests).
    pub interior_point: Point3<f64>,
}

/// Converts a URDF-convention shape into a parry shape. The z (URDF) -> y (parry) axis
/// conversion of cylinders and capsules happens here and nowhere else.
pub fn to_parry(spec: &ShapeSpec, policy: MeshPolicy) -> Result<ParryShape, MeshError> {
    let simple = |shape: SharedShape| ParryShape {
        shape,
        local: Isometry3::identity(),
        convex: true,
        solid: true,
        interior_point: Point3::origin(),
    };
    Ok(match spec {
        ShapeSpec::Box { size } => simple(SharedShape::cuboid(
            0.5 * size[0],
            0.5 * size[1],
            0.5 * size[2],
        )),
        ShapeSpec::Sphere { radius } => simple(SharedShape::ball(*radius)),
        ShapeSpec::Cylinder { radius, length } => ParryShape {
            shape: SharedShape::cylinder(0.5 * length, *radius),
            local: Isometry3::from_parts(Translation3::identity(), y_to_z()),
            convex: true,
            solid: true,
            interior_point: Point3::origin(),
        },
        ShapeSpec::Capsule { radius, length } => simple(SharedShape::new(Capsule::new(
            Vector::new(0.0, 0.0, -0.5 * length),
            Vector::new(0.0, 0.0, 0.5 * length),
            *radius,
        ))),
        ShapeSpec::Mesh { path, mesh, .. } => mesh_to_parry(path, mesh, policy)?,
    })
}

fn mesh_to_parry(
    path: &Path,
    mesh: &TriangleMesh,
    policy: MeshPolicy,
) -> Result<ParryShape, MeshError> {
    let points: Vec<Vector> = mesh
        .vertices
        .iter()
        .map(|v| Vector::new(v[0], v[1], v[2]))
        .collect();
    let degenerate = |problem: &str| MeshError::Degenerate {
        path: path.to_path_buf(),
        problem: problem.to_string(),
    };
    let hull = SharedShape::convex_hull(&points)
        .ok_or_else(|| degenerate("is flat or degenerate: no convex hull"))?;
    let hull_points = hull
        .as_convex_polyhedron()
        .expect("convex_hull gives a polyhedron")
        .points();
    let centroid = hull_points.iter().fold(Vector::ZERO, |a, p| a + *p) / hull_points.len() as f64;
    let convex_shape = ParryShape {
        shape: hull.clone(),
        local: Isometry3::identity(),
        convex: true,
        solid: true,
        interior_point: to_point(centroid),
    };
    if policy == MeshPolicy::ConvexHull {
        return Ok(convex_shape);
    }
    let hull_volume = hull.mass_properties(1.0).mass();
    let closed = is_closed(mesh);
    if closed {
        let volume = signed_volume(mesh).abs();
        if (volume - hull_volume).abs() <= 1e-6 * hull_volume.max(1e-12) {
            return Ok(convex_shape);
        }
    }
    let trimesh = SharedShape::trimesh_with_flags(
        points,
        mesh.indices.clone(),
        TriMeshFlags::ORIENTED | TriMeshFlags::MERGE_DUPLICATE_VERTICES,
    )
    .map_err(|e| degenerate(&format!("cannot become a triangle mesh: {e}")))?;
    Ok(ParryShape {
        shape: trimesh,
        local: Isometry3::identity(),
        convex: false,
        solid: closed,
        interior_point: to_point(centroid),
    })
}

/// Whether every edge is shared by exactly two triangles (after merging equal vertices).
fn is_closed(mesh: &TriangleMesh) -> bool {
    use std::collections::HashMap;
    let mut ids: HashMap<[u64; 3], u32> = HashMap::new();
    let canon: Vec<u32> = mesh
        .vertices
        .iter()
        .map(|v| {
            let key = v.map(f64::to_bits);
            let n = ids.len() as u32;
            *ids.entry(key).or_insert(n)
        })
        .collect();
    let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
    for t in &mesh.indices {
        let t = t.map(|i| canon[i as usize]);
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    edges.values().all(|&c| c == 2)
}

/// Volume enclosed by a closed mesh (divergence theorem; sign depends on the winding).
fn signed_volume(mesh: &TriangleMesh) -> f64 {
    mesh.indices
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| Vector3::from(mesh.vertices[i as usize]));
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d_f64::query;

    #[test]
    fn pose_conversion_round_trips_and_agrees_on_points() {
        let iso = Isometry3::from_parts(
            Translation3::new(0.3, -1.2, 2.5),
            UnitQuaternion::from_euler_angles(0.3, -0.7, 1.9),
        );
        let pose = to_pose(&iso);
        let p = Point3::new(0.1, 0.2, -0.4);
        let a = iso * p;
        let b = to_point(pose.transform_point(point_to_vector(&p)));
        assert!((a - b).norm() < 1e-14);
        let back = to_isometry(&pose);
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-15);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-12);
        let v = Vector3::new(1.0, -2.0, 0.5);
        assert_eq!(to_vector3(to_vector(&v)), v);
    }

    /// Distance from a shape built from `spec` (at its own local pose) to the point `p`.
    fn distance_to_point(spec: &ShapeSpec, p: [f64; 3]) -> f64 {
        let s = to_parry(spec, MeshPolicy::Exact).unwrap();
        let ball = SharedShape::ball(1e-9);
        query::distance(
            &to_pose(&s.local),
            s.shape.as_ref(),
            &Pose::translation(p[0], p[1], p[2]),
            ball.as_ref(),
        )
        .unwrap()
        .distance
    }

    #[test]
    fn cylinder_axis_is_along_local_z() {
        // A cylinder of length 1 and radius 0.1 along z: the point (0, 0, 0.7) is 0.2 from its
        // cap; the point (0.7, 0, 0) is 0.6 from its side.
        let spec = ShapeSpec::Cylinder {
            radius: 0.1,
            length: 1.0,
        };
        let d_cap = distance_to_point(&spec, [0.0, 0.0, 0.7]);
        let d_side = distance_to_point(&spec, [0.7, 0.0, 0.0]);
        assert!((d_cap - 0.2).abs() < 1e-8, "{d_cap}");
        assert!((d_side - 0.6).abs() < 1e-8, "{d_side}");
    }

    #[test]
    fn capsule_axis_is_along_local_z_and_length_excludes_caps() {
        let spec = ShapeSpec::Capsule {
            radius: 0.1,
            length: 1.0,
        };
        let tip = distance_to_point(&spec, [0.0, 0.0, 0.9]);
        let side = distance_to_point(&spec, [0.0, 0.5, 0.0]);
        assert!((tip - 0.3).abs() < 1e-8, "{tip}");
        assert!((side - 0.4).abs() < 1e-8, "{side}");
    }

    #[test]
    fn a_closed_cube_mesh_is_convex_and_an_open_one_is_a_trimesh() {
        let cube = unit_cube();
        let s = to_parry(
            &ShapeSpec::Mesh {
                path: "cube.stl".into(),
                scale: [1.0; 3],
                mesh: Arc::new(cube.clone()),
            },
            MeshPolicy::Exact,
        )
        .unwrap();
        assert!(s.convex);
        let mut open = cube;
        open.indices.pop();
        let s = to_parry(
            &ShapeSpec::Mesh {
                path: "open.stl".into(),
                scale: [1.0; 3],
                mesh: Arc::new(open),
            },
            MeshPolicy::Exact,
        )
        .unwrap();
        assert!(!s.convex);
    }

    fn unit_cube() -> TriangleMesh {
        let vertices: Vec<[f64; 3]> = (0..8)
            .map(|i| [(i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64])
            .collect();
        let indices = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        TriangleMesh { vertices, indices }
    }
}
