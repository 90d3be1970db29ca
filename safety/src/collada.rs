//! COLLADA (`.dae`) meshes: the triangles of every geometry the file's visual scene places,
//! in the file's own frame, in metres.
//!
//! # What is read
//! - Geometry: `<triangles>`, `<polylist>` and `<polygons>` (each polygon fanned into
//!   triangles), indexed through their `VERTEX` input into the `POSITION` source of
//!   `<vertices>` (a `float_array` read through its accessor's `count`, `stride` and `offset`).
//!   Lines and points have no surface and are skipped.
//! - Placement: the node tree of the visual scene `<scene>` names (or the only one),
//!   each node's `<matrix>`, `<translate>`, `<rotate>` and `<scale>` composed in document order,
//!   a child's after its parent's; `<instance_node>` through `<library_nodes>`; a geometry
//!   placed twice is there twice; a geometry the scene never places is not collision geometry
//!   (as in RViz, which shows only what the scene places).
//! - Units: `<asset><unit meter>` scales the whole file (default 1).
//! - The up axis (`<up_axis>`) is not applied: a URDF's mesh is in its link's frame as drawn,
//!   the convention of ROS tools (RViz and MoveIt's geometric_shapes reset assimp's up-axis
//!   rotation for this reason).
//!
//! # Refused, with a message naming the element
//! Skinned or morphed geometry (`<instance_controller>`), `<lookat>` and `<skew>` transforms
//! above placed geometry (a camera's are no concern), polygons with holes (`<ph>`), strips and
//! fans, index or accessor references out of range, cycles of node instances. Refusing is safer
//! than a collision shape that silently differs from the file.
//!
//! Why not the `mesh-loader` crate: its 0.1.13 composes node transforms child-first (a node's
//! translation is rotated by its children's rotations and is not scaled by the unit), so a
//! millimetre file with nested nodes comes out misplaced. The test
//! `nested_nodes_in_millimetres_are_placed_as_pycollada_places_them` is the case that showed it.

use std::collections::HashMap;

use nalgebra::{Matrix4, Point3, Unit, Vector3};
use roxmltree::{Document, Node};

use crate::shape::TriangleMesh;

/// The deepest chain of nested nodes and node instances followed (a guard against cycles).
const MAX_DEPTH: usize = 256;
/// The most triangles a file may place (node instances can multiply a small file's geometry).
const MAX_TRIANGLES: usize = 20_000_000;
/// Input offsets are below this (a primitive has a handful of inputs: position, normal, texture
/// coordinates, colours).
const MAX_INPUT_OFFSET: usize = 1024;

/// Reads the COLLADA text `text`; the error is a message for [`crate::shape::MeshError`].
pub(crate) fn read(text: &str) -> Result<TriangleMesh, String> {
    let doc = Document::parse(text).map_err(|e| format!("XML: {e}"))?;
    let root = doc.root_element();
    if root.tag_name().name() != "COLLADA" {
        return Err(format!(
            "the root element is <{}>, not <COLLADA>",
            root.tag_name().name()
        ));
    }
    let unit = match child(root, "asset").and_then(|a| child(a, "unit")) {
        Some(u) => match u.attribute("meter") {
            Some(m) => parse_f64(m)
                .filter(|m| m.is_finite() && *m > 0.0)
                .ok_or_else(|| {
                    format!("<unit meter=\"{m}\"> is not a positive number of metres")
                })?,
            None => 1.0,
        },
        None => 1.0,
    };
    let mut reader = Reader::new(&doc);
    let scene = reader.visual_scene(root)?;
    let mut out = Builder::default();
    let scale = Ok(Matrix4::new_scaling(unit));
    for node in elements(scene, "node") {
        reader.place(node, &scale, &mut out, 0)?;
    }
    Ok(TriangleMesh {
        vertices: out.vertices,
        indices: out.indices,
    })
}

/// The elements of the document by id, and the geometries read so far.
struct Reader<'a, 'input> {
    ids: HashMap<&'a str, Node<'a, 'input>>,
    geometries: HashMap<&'a str, Geometry>,
}

/// A geometry's positions and triangles (indices into `positions`), in its own frame.
#[derive(Debug)]
struct Geometry {
    positions: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
}

/// The output mesh, grown one placed geometry at a time.
#[derive(Default)]
struct Builder {
    vertices: Vec<[f64; 3]>,
    indices: Vec<[u32; 3]>,
}

impl<'a, 'input> Reader<'a, 'input> {
    fn new(doc: &'a Document<'input>) -> Self {
        let ids = doc
            .descendants()
            .filter(|n| n.is_element())
            .filter_map(|n| n.attribute("id").map(|id| (id, n)))
            .collect();
        Reader {
            ids,
            geometries: Default::default(),
        }
    }

    /// The element `url` ("#id") points at, which must be a `<tag>`.
    fn resolve(&self, url: &str, tag: &str, from: &str) -> Result<Node<'a, 'input>, String> {
        let id = url
            .strip_prefix('#')
            .ok_or_else(|| format!("<{from}> refers to {url:?}, not to \"#id\" in this file"))?;
        match self.ids.get(id) {
            Some(n) if n.tag_name().name() == tag => Ok(*n),
            Some(n) => Err(format!(
                "<{from}> refers to \"{url}\", a <{}>, not a <{tag}>",
                n.tag_name().name()
            )),
            None => Err(format!(
                "<{from}> refers to \"{url}\", which is not in the file"
            )),
        }
    }

    /// The visual scene `<scene><instance_visual_scene url>` names, or the file's only one.
    fn visual_scene(&self, root: Node<'a, 'input>) -> Result<Node<'a, 'input>, String> {
        if let Some(i) = child(root, "scene").and_then(|s| child(s, "instance_visual_scene")) {
            let url = i
                .attribute("url")
                .ok_or("<instance_visual_scene> has no url")?;
            return self.resolve(url, "visual_scene", "instance_visual_scene");
        }
        let scenes: Vec<_> = child(root, "library_visual_scenes")
            .map(|l| elements(l, "visual_scene").collect())
            .unwrap_or_default();
        match scenes.as_slice() {
            [one] => Ok(*one),
            [] => Err("the file has no visual scene, so nothing is placed".into()),
            _ => Err(format!(
                "the file has {} visual scenes and no <scene> naming one",
                scenes.len()
            )),
        }
    }

    /// Adds the geometry under `node`, placed by `parent` and the node's own transforms.
    /// `parent` is an error when a transform above could not be read: that is refused only
    /// if geometry is placed under it (a camera's `<lookat>` is no concern of collision).
    fn place(
        &mut self,
        node: Node<'a, 'input>,
        parent: &Result<Matrix4<f64>, String>,
        out: &mut Builder,
        depth: usize,
    ) -> Result<(), String> {
        if depth > MAX_DEPTH {
            return Err(format!(
                "nodes nest deeper than {MAX_DEPTH} (a cycle of <instance_node>?)"
            ));
        }
        let pose = Self::pose(node, parent);
        for c in node.children().filter(|c| c.is_element()) {
            match c.tag_name().name() {
                "node" => self.place(c, &pose, out, depth + 1)?,
                "instance_node" => {
                    let url = c.attribute("url").ok_or("<instance_node> has no url")?;
                    let target = self.resolve(url, "node", "instance_node")?;
                    self.place(target, &pose, out, depth + 1)?;
                }
                "instance_geometry" => {
                    let url = c.attribute("url").ok_or("<instance_geometry> has no url")?;
                    let pose = pose.as_ref().map_err(|e| e.clone())?;
                    let g = self.geometry(url)?;
                    if out.indices.len() + g.triangles.len() > MAX_TRIANGLES {
                        return Err(format!(
                            "the scene places more than {MAX_TRIANGLES} triangles"
                        ));
                    }
                    out.add(g, pose);
                }
                "instance_controller" => {
                    return Err(format!(
                        "node {:?} places skinned or morphed geometry (<instance_controller>), \
                         which prophet does not read",
                        node.attribute("id").unwrap_or("")
                    ))
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// The pose of `node`: its parent's, then its own transforms in document order.
    fn pose(
        node: Node<'a, 'input>,
        parent: &Result<Matrix4<f64>, String>,
    ) -> Result<Matrix4<f64>, String> {
        let mut pose = parent.clone()?;
        for t in node.children().filter(|c| c.is_element()) {
            let name = t.tag_name().name();
            let local = match name {
                "matrix" => {
                    let v = floats(t, 16)?;
                    // Row-major in the file.
                    Matrix4::from_row_slice(&v)
                }
                "translate" => {
                    let v = floats(t, 3)?;
                    Matrix4::new_translation(&Vector3::new(v[0], v[1], v[2]))
                }
                "rotate" => {
                    let v = floats(t, 4)?;
                    let axis = Vector3::new(v[0], v[1], v[2]);
                    if axis.norm() == 0.0 {
                        // A zero axis rotates nothing (and is how some exporters write none).
                        Matrix4::identity()
                    } else {
                        nalgebra::Rotation3::from_axis_angle(
                            &Unit::new_normalize(axis),
                            v[3].to_radians(),
                        )
                        .to_homogeneous()
                    }
                }
                "scale" => {
                    let v = floats(t, 3)?;
                    Matrix4::new_nonuniform_scaling(&Vector3::new(v[0], v[1], v[2]))
                }
                "lookat" | "skew" => {
                    return Err(format!(
                        "node {:?} has a <{name}> transform, which prophet does not read",
                        node.attribute("id").unwrap_or("")
                    ))
                }
                _ => continue,
            };
            pose *= local;
        }
        Ok(pose)
    }

    /// The geometry `url` points at, read once.
    fn geometry(&mut self, url: &str) -> Result<&Geometry, String> {
        let node = self.resolve(url, "geometry", "instance_geometry")?;
        let id = node.attribute("id").unwrap_or("");
        if !self.geometries.contains_key(id) {
            let g = self
                .read_geometry(node)
                .map_err(|e| format!("geometry {id:?}: {e}"))?;
            self.geometries.insert(id, g);
        }
        Ok(&self.geometries[id])
    }

    fn read_geometry(&self, node: Node<'a, 'input>) -> Result<Geometry, String> {
        let Some(mesh) = child(node, "mesh") else {
            // <convex_mesh>, <spline>: no triangles of their own here.
            return Err("has no <mesh> (only <mesh> geometry is read)".into());
        };
        let mut positions: Option<(&str, Vec<[f64; 3]>)> = None;
        let mut triangles = Vec::new();
        for prim in mesh.children().filter(|c| c.is_element()) {
            let kind = prim.tag_name().name();
            match kind {
                "triangles" | "polylist" | "polygons" => {}
                "trifans" | "tristrips" => {
                    return Err(format!("<{kind}> primitives are not read"));
                }
                _ => continue,
            }
            let inputs: Vec<Node<'_, '_>> = elements(prim, "input").collect();
            let stride = inputs
                .iter()
                .map(|i| offset_of(i).map(|o| o + 1))
                .try_fold(0, |m, o| o.map(|o| m.max(o)))?
                .max(1);
            let vertex = inputs
                .iter()
                .find(|i| i.attribute("semantic") == Some("VERTEX"))
                .ok_or_else(|| format!("a <{kind}> has no VERTEX input"))?;
            let vertex_offset = offset_of(vertex)?;
            let vertices_url = vertex
                .attribute("source")
                .ok_or("a VERTEX input has no source")?;
            // Every primitive of a mesh shares the mesh's one <vertices>.
            let pos = match &positions {
                Some((url, p)) if *url == vertices_url => p,
                Some(_) => return Err("primitives index different <vertices>".into()),
                None => {
                    let p = self.positions(vertices_url)?;
                    &positions.insert((vertices_url, p)).1
                }
            };
            let n = pos.len();
            let corner = |index: &[u64], k: usize| -> Result<u32, String> {
                let i = *index
                    .get(k * stride + vertex_offset)
                    .ok_or_else(|| format!("a <{kind}>'s <p> ends inside a vertex"))?;
                if (i as usize) < n {
                    Ok(i as u32)
                } else {
                    Err(format!(
                        "a <{kind}> indexes position {i}, but there are {n} positions"
                    ))
                }
            };
            // Each polygon as its corner count and its <p> indices.
            let mut fan = |index: &[u64], start: usize, corners: usize| -> Result<(), String> {
                if corners < 3 {
                    return Ok(());
                }
                let end = start
                    .checked_add(corners)
                    .and_then(|e| e.checked_mul(stride));
                if end.is_none_or(|e| e > index.len()) {
                    return Err(format!("a <{kind}>'s <p> ends inside a polygon"));
                }
                let c0 = corner(index, start)?;
                for k in 1..corners - 1 {
                    triangles.push([c0, corner(index, start + k)?, corner(index, start + k + 1)?]);
                }
                Ok(())
            };
            match kind {
                "triangles" => {
                    let count = count_of(prim)?;
                    let index = match child(prim, "p") {
                        Some(p) => uints(p)?,
                        None => Vec::new(),
                    };
                    let needed = count.saturating_mul(3 * stride);
                    if index.len() < needed {
                        return Err(format!(
                            "a <triangles count=\"{count}\"> has {} indices, fewer than {}",
                            index.len(),
                            needed
                        ));
                    }
                    for t in 0..count {
                        fan(&index, 3 * t, 3)?;
                    }
                }
                "polylist" => {
                    let count = count_of(prim)?;
                    let vcount = match child(prim, "vcount") {
                        Some(v) => uints(v)?,
                        None => return Err("a <polylist> has no <vcount>".into()),
                    };
                    if vcount.len() < count {
                        return Err(format!(
                            "a <polylist count=\"{count}\"> has {} vertex counts",
                            vcount.len()
                        ));
                    }
                    let index = match child(prim, "p") {
                        Some(p) => uints(p)?,
                        None => Vec::new(),
                    };
                    let mut start: usize = 0;
                    for &c in &vcount[..count] {
                        let c = usize::try_from(c).unwrap_or(usize::MAX);
                        fan(&index, start, c)?;
                        start = start.saturating_add(c);
                    }
                }
                _ => {
                    if child(prim, "ph").is_some() {
                        return Err("<polygons> with holes (<ph>) are not read".into());
                    }
                    for p in elements(prim, "p") {
                        let index = uints(p)?;
                        fan(&index, 0, index.len() / stride)?;
                    }
                }
            }
        }
        Ok(Geometry {
            positions: positions.map(|(_, p)| p).unwrap_or_default(),
            triangles,
        })
    }

    /// The POSITION source of the `<vertices>` at `url`, as points.
    fn positions(&self, url: &str) -> Result<Vec<[f64; 3]>, String> {
        let vertices = self.resolve(url, "vertices", "input semantic=\"VERTEX\"")?;
        let input = elements(vertices, "input")
            .find(|i| i.attribute("semantic") == Some("POSITION"))
            .ok_or("<vertices> has no POSITION input")?;
        let source_url = input
            .attribute("source")
            .ok_or("a POSITION input has no source")?;
        let source = self.resolve(source_url, "source", "input semantic=\"POSITION\"")?;
        let accessor = child(source, "technique_common")
            .and_then(|t| child(t, "accessor"))
            .ok_or("a POSITION <source> has no <technique_common><accessor>")?;
        let array = match accessor.attribute("source") {
            Some(a) => self.resolve(a, "float_array", "accessor")?,
            None => {
                child(source, "float_array").ok_or("a POSITION <source> has no <float_array>")?
            }
        };
        let values = floats(array, 0)?;
        let attr = |name: &str, default: usize| -> Result<usize, String> {
            match accessor.attribute(name) {
                Some(v) => v
                    .parse()
                    .map_err(|_| format!("<accessor {name}=\"{v}\"> is not a count")),
                None => Ok(default),
            }
        };
        let count = attr("count", 0)?;
        let stride = attr("stride", 1)?;
        let offset = attr("offset", 0)?;
        if stride < 3 {
            return Err(format!(
                "a POSITION accessor has stride {stride}, fewer than 3 values"
            ));
        }
        let needed = match count {
            0 => 0,
            _ => (count - 1)
                .checked_mul(stride)
                .and_then(|n| n.checked_add(offset + 3))
                .unwrap_or(usize::MAX),
        };
        if values.len() < needed {
            return Err(format!(
                "a POSITION accessor reads {needed} values of a <float_array> of {}",
                values.len()
            ));
        }
        Ok((0..count)
            .map(|i| {
                let b = offset + i * stride;
                [values[b], values[b + 1], values[b + 2]]
            })
            .collect())
    }
}

impl Builder {
    /// Appends `g` placed by `pose` (the positions no triangle uses are left out).
    fn add(&mut self, g: &Geometry, pose: &Matrix4<f64>) {
        // Output index of each position, once placed (`u32::MAX`: not yet).
        let mut placed = vec![u32::MAX; g.positions.len()];
        for t in &g.triangles {
            let tri = t.map(|i| {
                let slot = &mut placed[i as usize];
                if *slot == u32::MAX {
                    let p = g.positions[i as usize];
                    let q = pose.transform_point(&Point3::new(p[0], p[1], p[2]));
                    self.vertices.push([q.x, q.y, q.z]);
                    *slot = (self.vertices.len() - 1) as u32;
                }
                *slot
            });
            self.indices.push(tri);
        }
    }
}

fn child<'a, 'input>(node: Node<'a, 'input>, tag: &str) -> Option<Node<'a, 'input>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == tag)
}

fn elements<'a, 'input: 'a>(
    node: Node<'a, 'input>,
    tag: &'a str,
) -> impl Iterator<Item = Node<'a, 'input>> + 'a {
    node.children()
        .filter(move |c| c.is_element() && c.tag_name().name() == tag)
}

fn parse_f64(s: &str) -> Option<f64> {
    s.parse().ok()
}

/// The numbers of an element's text; exactly `n` of them unless `n` is 0.
fn floats(node: Node<'_, '_>, n: usize) -> Result<Vec<f64>, String> {
    let tag = node.tag_name().name();
    let v = node
        .text()
        .unwrap_or("")
        .split_ascii_whitespace()
        .map(|s| parse_f64(s).ok_or_else(|| format!("<{tag}> holds {s:?}, not a number")))
        .collect::<Result<Vec<f64>, String>>()?;
    if n > 0 && v.len() != n {
        return Err(format!("<{tag}> holds {} numbers, not {n}", v.len()));
    }
    Ok(v)
}

fn uints(node: Node<'_, '_>) -> Result<Vec<u64>, String> {
    let tag = node.tag_name().name();
    node.text()
        .unwrap_or("")
        .split_ascii_whitespace()
        .map(|s| {
            s.parse()
                .map_err(|_| format!("<{tag}> holds {s:?}, not an index"))
        })
        .collect()
}

/// An input's offset in its primitive's index tuples (below [`MAX_INPUT_OFFSET`]).
fn offset_of(input: &Node<'_, '_>) -> Result<usize, String> {
    match input.attribute("offset") {
        Some(o) => o
            .parse()
            .ok()
            .filter(|&o| o < MAX_INPUT_OFFSET)
            .ok_or_else(|| {
                format!("<input offset=\"{o}\"> is not an index below {MAX_INPUT_OFFSET}")
            }),
        None => Ok(0),
    }
}

fn count_of(prim: Node<'_, '_>) -> Result<usize, String> {
    let v = prim.attribute("count").unwrap_or("0");
    v.parse()
        .map_err(|_| format!("<{} count=\"{v}\"> is not a count", prim.tag_name().name()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A COLLADA file of `geometries` (inside `<library_geometries>`), `nodes` (inside the
    /// visual scene) and `extra` (more libraries), in `unit` metres.
    fn file(unit: f64, geometries: &str, nodes: &str, extra: &str) -> String {
        format!(
            r##"<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="u" meter="{unit}"/><up_axis>Y_UP</up_axis></asset>
  <library_geometries>{geometries}</library_geometries>
  {extra}
  <library_visual_scenes><visual_scene id="Scene">{nodes}</visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#Scene"/></scene>
</COLLADA>"##
        )
    }

    /// A geometry `id` with positions `pos` and one primitive `prim` (its inputs: VERTEX at
    /// offset 0 and a NORMAL at offset 1, so every corner has two indices).
    fn geometry(id: &str, pos: &[f64], prim: &str) -> String {
        let p: Vec<String> = pos.iter().map(|v| v.to_string()).collect();
        format!(
            r##"<geometry id="{id}"><mesh>
  <source id="{id}-pos"><float_array id="{id}-arr" count="{n}">{p}</float_array>
    <technique_common><accessor source="#{id}-arr" count="{c}" stride="3">
      <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
    </accessor></technique_common></source>
  <source id="{id}-nrm"><float_array id="{id}-narr" count="3">0 0 1</float_array>
    <technique_common><accessor source="#{id}-narr" count="1" stride="3"/></technique_common></source>
  <vertices id="{id}-vtx"><input semantic="POSITION" source="#{id}-pos"/></vertices>
  {prim}
</mesh></geometry>"##,
            n = pos.len(),
            p = p.join(" "),
            c = pos.len() / 3,
        )
    }

    const INPUTS: &str = r##"<input semantic="VERTEX" source="#g-vtx" offset="0"/><input semantic="NORMAL" source="#g-nrm" offset="1"/>"##;

    fn triangles(p: &str, count: usize) -> String {
        format!(r#"<triangles count="{count}">{INPUTS}<p>{p}</p></triangles>"#)
    }

    fn close(a: &[[f64; 3]], b: &[[f64; 3]]) -> bool {
        a.len() == b.len()
            && a.iter()
                .zip(b)
                .all(|(x, y)| (0..3).all(|k| (x[k] - y[k]).abs() < 1e-12))
    }

    const TRI: [f64; 9] = [0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 20.0, 0.0];

    #[test]
    fn nested_nodes_in_millimetres_are_placed_as_pycollada_places_them() {
        // The outer node moves 100 mm along x, the inner one turns 90 degrees about z: the
        // triangle (0,0,0), (10,0,0), (0,20,0) mm ends at (100,0,0), (100,10,0), (80,0,0) mm.
        // pycollada 0.9.3 on this file gives the same corners (min (0.08, 0, 0), max (0.1,
        // 0.01, 0) after the unit); mesh-loader 0.1.13 gives (0, 100, 0), (0, 100.01, 0),
        // (-0.02, 100, 0). The Y_UP axis is not applied.
        let g = geometry("g", &TRI, &triangles("0 0 1 0 2 0", 1));
        let nodes = r##"<node id="outer"><translate>100 0 0</translate>
            <node id="inner"><rotate>0 0 1 90</rotate><instance_geometry url="#g"/></node></node>"##;
        let m = read(&file(0.001, &g, nodes, "")).unwrap();
        assert!(
            close(
                &m.vertices,
                &[[0.1, 0.0, 0.0], [0.1, 0.01, 0.0], [0.08, 0.0, 0.0]]
            ),
            "{:?}",
            m.vertices
        );
        assert_eq!(m.indices, vec![[0, 1, 2]]);
    }

    #[test]
    fn transforms_compose_in_document_order_within_a_node() {
        // translate then scale: x -> T (S x); a matrix (row-major) is the same as its parts.
        let g = geometry("g", &TRI, &triangles("0 0 1 0 2 0", 1));
        let parts = r##"<node><translate>1 2 3</translate><scale>2 2 2</scale><instance_geometry url="#g"/></node>"##;
        let matrix = r##"<node><matrix>2 0 0 1 0 2 0 2 0 0 2 3 0 0 0 1</matrix><instance_geometry url="#g"/></node>"##;
        let a = read(&file(1.0, &g, parts, "")).unwrap();
        let b = read(&file(1.0, &g, matrix, "")).unwrap();
        let want = [[1.0, 2.0, 3.0], [21.0, 2.0, 3.0], [1.0, 42.0, 3.0]];
        assert!(close(&a.vertices, &want), "{:?}", a.vertices);
        assert!(close(&b.vertices, &want), "{:?}", b.vertices);
    }

    #[test]
    fn polylists_and_polygons_are_fanned_and_shared_corners_stay_shared() {
        // A unit square as one quad (polylist), then as a <polygons> quad: two triangles over
        // four vertices each time.
        let sq = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0];
        let poly = format!(
            r#"<polylist count="1">{INPUTS}<vcount>4</vcount><p>0 0 1 0 2 0 3 0</p></polylist>"#
        );
        let polygons = format!(r#"<polygons count="1">{INPUTS}<p>0 0 1 0 2 0 3 0</p></polygons>"#);
        for prim in [poly, polygons] {
            let g = geometry("g", &sq, &prim);
            let m = read(&file(
                1.0,
                &g,
                r##"<node><instance_geometry url="#g"/></node>"##,
                "",
            ))
            .unwrap();
            assert_eq!(m.vertices.len(), 4);
            assert_eq!(m.indices, vec![[0, 1, 2], [0, 2, 3]]);
        }
    }

    #[test]
    fn node_instances_and_repeated_geometry_are_placed_each_time_and_unplaced_geometry_never() {
        let g = geometry("g", &TRI, &triangles("0 0 1 0 2 0", 1));
        let unused = geometry(
            "unused",
            &TRI,
            &triangles("0 0 1 0 2 0", 1).replace("#g-", "#unused-"),
        );
        let library = r##"<library_nodes><node id="part"><translate>0 0 5</translate>
            <instance_geometry url="#g"/></node></library_nodes>"##;
        let nodes = r##"<node><instance_geometry url="#g"/></node>
            <node><translate>1 0 0</translate><instance_node url="#part"/></node>"##;
        let m = read(&file(1.0, &(g + &unused), nodes, library)).unwrap();
        assert_eq!(m.indices.len(), 2);
        assert!(close(
            &m.vertices,
            &[
                [0.0, 0.0, 0.0],
                [10.0, 0.0, 0.0],
                [0.0, 20.0, 0.0],
                [1.0, 0.0, 5.0],
                [11.0, 0.0, 5.0],
                [1.0, 20.0, 5.0]
            ]
        ));
    }

    #[test]
    fn thousands_of_corrupted_files_give_an_answer_or_an_error_never_a_panic() {
        use rand::{Rng, SeedableRng};
        let sq = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0];
        let prims = format!(
            r#"{}<polylist count="1">{INPUTS}<vcount>4</vcount><p>0 0 1 0 2 0 3 0</p></polylist><polygons count="1">{INPUTS}<p>0 0 1 0 2 0</p></polygons>"#,
            triangles("0 0 1 0 2 0 2 0 3 0 0 0", 2)
        );
        let g = geometry("g", &sq, &prims);
        let library = r##"<library_nodes><node id="part"><rotate>1 0 0 30</rotate><instance_geometry url="#g"/></node></library_nodes>"##;
        let nodes = r##"<node><matrix>1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1</matrix><scale>1 2 3</scale>
            <node><translate>1 0 0</translate><instance_node url="#part"/><instance_geometry url="#g"/></node></node>"##;
        let base = file(0.01, &g, nodes, library);
        assert_eq!(read(&base).unwrap().indices.len(), 2 + 2 + 1 + 2 + 2 + 1);
        let numbers = [
            "-1",
            "4294967296",
            "18446744073709551615",
            "18446744073709551616",
            "1023",
            "nan",
            "inf",
            "1e308",
            "",
            "7",
            "0",
        ];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut ok, mut refused) = (0, 0);
        for case in 0..4000 {
            let mut text = base.clone().into_bytes();
            for _ in 0..rng.random_range(1..4) {
                let at = rng.random_range(0..text.len());
                let len = rng.random_range(1..12).min(text.len() - at);
                if rng.random_bool(0.5) {
                    // Replace a stretch with a number (or nothing).
                    let n = numbers[rng.random_range(0..numbers.len())]
                        .as_bytes()
                        .to_vec();
                    text.splice(at..at + len, n);
                } else {
                    text.drain(at..at + len);
                }
            }
            let text = String::from_utf8_lossy(&text).into_owned();
            match std::panic::catch_unwind(|| read(&text)) {
                Ok(Ok(m)) => {
                    ok += 1;
                    assert!(
                        m.indices
                            .iter()
                            .flatten()
                            .all(|&i| (i as usize) < m.vertices.len()),
                        "case {case}"
                    );
                }
                Ok(Err(e)) => {
                    refused += 1;
                    assert!(!e.is_empty(), "case {case}");
                }
                Err(_) => panic!("case {case} panicked on:\n{text}"),
            }
        }
        // Both outcomes are exercised.
        assert!(ok > 100 && refused > 100, "{ok} read, {refused} refused");
    }

    #[test]
    fn transforms_not_read_are_no_concern_where_no_geometry_is_placed() {
        let g = geometry("g", &TRI, &triangles("0 0 1 0 2 0", 1));
        let nodes = r##"<node id="Camera"><lookat>2 2 2 0 0 0 0 0 1</lookat><instance_camera url="#c"/></node>
            <node><instance_geometry url="#g"/></node>"##;
        assert_eq!(read(&file(1.0, &g, nodes, "")).unwrap().indices.len(), 1);
    }

    #[test]
    fn what_is_not_read_is_refused_with_the_element_named() {
        let g = geometry("g", &TRI, &triangles("0 0 1 0 2 0", 1));
        let place = r##"<node><instance_geometry url="#g"/></node>"##;
        let cases: Vec<(String, &str)> = vec![
            ("<COLLADA><unclosed></COLLADA>".into(), "XML"),
            (
                file(
                    1.0,
                    &g.replace("offset=\"1\"", "offset=\"18446744073709551615\""),
                    place,
                    "",
                ),
                "offset=\"18446744073709551615\"> is not an index below 1024",
            ),
            ("<?xml version=\"1.0\"?><mesh/>".into(), "not <COLLADA>"),
            (file(-1.0, &g, place, ""), "unit meter"),
            (
                file(
                    1.0,
                    &g,
                    r##"<node><lookat>0 0 1 0 0 0 0 1 0</lookat><instance_geometry url="#g"/></node>"##,
                    "",
                ),
                "<lookat>",
            ),
            (
                file(
                    1.0,
                    &g,
                    r##"<node id="skin"><instance_controller url="#c"/></node>"##,
                    "",
                ),
                "instance_controller",
            ),
            (
                file(
                    1.0,
                    &g,
                    r##"<node><instance_geometry url="#nope"/></node>"##,
                    "",
                ),
                "\"#nope\", which is not in the file",
            ),
            (
                file(
                    1.0,
                    &geometry("g", &TRI, &triangles("0 0 1 0 7 0", 1)),
                    place,
                    "",
                ),
                "indexes position 7, but there are 3 positions",
            ),
            (
                file(
                    1.0,
                    &geometry("g", &TRI, &triangles("0 0 1 0 2 0", 2)),
                    place,
                    "",
                ),
                "count=\"2\"> has 6 indices, fewer than 12",
            ),
            (
                file(
                    1.0,
                    &geometry("g", &TRI[..6], &triangles("0 0 1 0 2 0", 1))
                        .replace("count=\"2\" stride", "count=\"3\" stride"),
                    place,
                    "",
                ),
                "reads 9 values of a <float_array> of 6",
            ),
            (
                file(
                    1.0,
                    &geometry("g", &TRI, &triangles("0 0 1 0 2 0", 1))
                        .replace("10 0 0", "10 zero 0"),
                    place,
                    "",
                ),
                "\"zero\", not a number",
            ),
            (
                file(
                    1.0,
                    &geometry(
                        "g",
                        &TRI,
                        &format!(r#"<trifans count="1">{INPUTS}<p>0 0 1 0 2 0</p></trifans>"#),
                    ),
                    place,
                    "",
                ),
                "<trifans>",
            ),
            (
                file(
                    1.0,
                    &g,
                    r##"<node><instance_node url="#loop"/></node>"##,
                    r##"<library_nodes><node id="loop"><instance_node url="#loop"/></node></library_nodes>"##,
                ),
                "deeper than 256",
            ),
        ];
        for (text, want) in cases {
            let e = read(&text).expect_err(want);
            assert!(e.contains(want), "{e:?} should name {want:?}");
        }
    }
}
