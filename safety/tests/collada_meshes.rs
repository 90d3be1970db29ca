//! COLLADA (`.dae`) meshes as prophet reads them, against an independent reader and against the
//! robot maker's own collision meshes of the same links.
//!
//! The files are two of the UR5's visual meshes (ros-industrial/universal_robot, shipped in
//! `scenes/robots/ur5/meshes/visual/`): Blender exports with a VERTEX and a NORMAL input per
//! corner and a node `<matrix>` (the base's lifts it 3 mm).
//!
//! Reference values: pycollada 0.9.3 (Python 3.11, numpy), every triangle of
//! `scene.objects('geometry')` (node transforms applied by pycollada), times
//! `assetInfo.unitmeter`:
//! ```text
//! for bg in collada.Collada(f).scene.objects('geometry'):
//!     for prim in bg.primitives():
//!         ts = prim if isinstance(prim, BoundTriangleSet) else prim.triangleset()
//!         tris.append(ts.vertex[ts.vertex_index])
//! ```
//! pycollada keeps 32-bit floats, hence the tolerances.

use std::path::PathBuf;

use prophet_safety::shape::{load_mesh, MeshError, TriangleMesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn ur5(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes/robots/ur5/meshes")
        .join(rel)
}

struct Reference {
    file: &'static str,
    triangles: usize,
    area: f64,
    min: [f64; 3],
    max: [f64; 3],
}

const PYCOLLADA: [Reference; 2] = [
    Reference {
        file: "base",
        triangles: 1932,
        area: 0.046798386,
        min: [
            -0.07336580008268356,
            -0.10999999940395355,
            3.91155481338501e-08,
        ],
        max: [
            0.07336585968732834,
            0.07336580008268356,
            0.023999720811843872,
        ],
    },
    Reference {
        file: "wrist3",
        triangles: 1658,
        area: 0.019274158,
        min: [
            -0.037499960511922836,
            0.047324951738119125,
            -0.037499960511922836,
        ],
        max: [
            0.037499960511922836,
            0.081824891269207,
            0.042999979108572006,
        ],
    },
];

fn bounds(m: &TriangleMesh) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for v in &m.vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    (lo, hi)
}

fn area(m: &TriangleMesh) -> f64 {
    m.indices
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| nalgebra::Vector3::from(m.vertices[i as usize]));
            0.5 * (b - a).cross(&(c - a)).norm()
        })
        .sum()
}

#[test]
fn ur5_visual_meshes_have_the_triangles_area_and_bounds_pycollada_reads() {
    for r in &PYCOLLADA {
        let m = load_mesh(&ur5(&format!("visual/{}.dae", r.file)), [1.0; 3]).unwrap();
        assert_eq!(m.indices.len(), r.triangles, "{}", r.file);
        let a = area(&m);
        assert!(
            (a - r.area).abs() < 1e-5 * r.area,
            "{}: area {a} vs {}",
            r.file,
            r.area
        );
        let (lo, hi) = bounds(&m);
        for k in 0..3 {
            assert!(
                (lo[k] - r.min[k]).abs() < 1e-6,
                "{}: min {lo:?} vs {:?}",
                r.file,
                r.min
            );
            assert!(
                (hi[k] - r.max[k]).abs() < 1e-6,
                "{}: max {hi:?} vs {:?}",
                r.file,
                r.max
            );
        }
    }
}

#[test]
fn a_urdf_scale_applies_to_collada_meshes_per_axis() {
    let plain = load_mesh(&ur5("visual/wrist3.dae"), [1.0; 3]).unwrap();
    let scaled = load_mesh(&ur5("visual/wrist3.dae"), [2.0, 1.0, 0.5]).unwrap();
    assert_eq!(plain.indices, scaled.indices);
    for (p, s) in plain.vertices.iter().zip(&scaled.vertices) {
        assert_eq!([2.0 * p[0], p[1], 0.5 * p[2]], *s);
    }
}

/// The support function of a mesh's vertices (which is its convex hull's) in direction `u`.
fn support(m: &TriangleMesh, u: [f64; 3]) -> f64 {
    m.vertices
        .iter()
        .map(|v| v[0] * u[0] + v[1] * u[1] + v[2] * u[2])
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn the_visual_meshes_hulls_lie_within_a_millimetre_of_the_collision_meshes_hulls() {
    // prophet uses a link mesh's convex hull; the maker's collision STL of the same link is a
    // coarser mesh of the same part, in the same frame and units. A wrong axis, unit or node
    // transform would move the hull by centimetres.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for link in ["base", "wrist3"] {
        let dae = load_mesh(&ur5(&format!("visual/{link}.dae")), [1.0; 3]).unwrap();
        let stl = load_mesh(&ur5(&format!("collision/{link}.stl")), [1.0; 3]).unwrap();
        let mut worst: f64 = 0.0;
        for _ in 0..5000 {
            let u = loop {
                let v: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
                let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                if n > 0.1 && n <= 1.0 {
                    break v.map(|x| x / n);
                }
            };
            worst = worst.max((support(&dae, u) - support(&stl, u)).abs());
        }
        assert!(
            worst < 1e-3,
            "{link}: hull support differs by up to {worst} m"
        );
    }
}

#[test]
fn a_collada_file_that_is_not_utf8_is_invalid_and_an_absent_one_missing() {
    let dir = std::env::temp_dir().join(format!("prophet-collada-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // UTF-16 with a byte-order mark: some exporters write it; prophet reads UTF-8 only.
    let utf16 = dir.join("utf16.dae");
    std::fs::write(&utf16, b"\xff\xfe<\x00C\x00").unwrap();
    let e = load_mesh(&utf16, [1.0; 3]).unwrap_err();
    assert!(matches!(e, MeshError::Invalid { .. }), "{e}");
    assert!(e.to_string().contains("not UTF-8"), "{e}");
    let e = load_mesh(&dir.join("absent.dae"), [1.0; 3]).unwrap_err();
    assert!(matches!(e, MeshError::Missing { .. }), "{e}");
}
