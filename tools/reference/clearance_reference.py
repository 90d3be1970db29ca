#!/usr/bin/env python3
"""Independent arm-to-scene clearance reference vectors, computed with coal + Pinocchio.

Robot: UR10 (scenes/robots/ur10/ur10.urdf), chain base_link -> tool0, base pose and
TCP identity. Its collision model is every chain link plus every link rigidly attached
to the chain by fixed joints that has a URDF <collision> element; each collision mesh
(STL, scale 1) is replaced by the convex hull of its vertices, placed at the
<collision> origin in the link frame. Link poses come from Pinocchio forward
kinematics (kinematic model only, as in fk_reference.py).

Distance of a (configuration, scene) case = minimum over all (robot link, obstacle)
pairs of coal's signed distance (negative = penetration depth, EPA). Self-collision
pairs are not part of it.

Outputs (relative to the repo root, all under safety/tests/data/):
  clearance_scenes/scene_XXX.json        50 random primitive scenes (prophet.scene/1)
  clearance_reference_primitives.json    25 configurations per scene -> 1,250 cases
  clearance_scenes/meshes/convex_X.stl   random convex polytopes (binary STL)
  clearance_scenes/mesh_scene_XXX.json   4 scenes with convex mesh obstacles
  clearance_reference_meshes.json        25 configurations per mesh scene -> 100 cases

Every stored distance is cross-checked by a second computation that does not use
coal (exact signed distance of the origin to the Minkowski difference polytope,
built with scipy's qhull; for cylinders, exact bounds from an inscribed and a
circumscribed polytope). The script fails if a difference exceeds CHECK_TOL.

Run from anywhere:  python3 tools/reference/clearance_reference.py
"""

import json
import math
import multiprocessing
import struct
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import scipy
import scipy.spatial
from scipy.spatial import ConvexHull

SEED = 20240917
N_SCENES = 50
N_MESH_SCENES = 4
N_CONFIGS = 25
N_MESHES = 4  # distinct convex STL polytopes shared by the mesh scenes

REPO = Path(__file__).resolve().parents[2]
URDF_REL = "scenes/robots/ur10/ur10.urdf"
BASE, TIP = "base_link", "tool0"
DATA = REPO / "safety" / "tests" / "data"
SCENES = DATA / "clearance_scenes"
MESHES = SCENES / "meshes"
URDF_FROM_SCENE = "../../../../scenes/robots/ur10/ur10.urdf"  # scene files live in SCENES

# Obstacle placement region (world frame) and sizes.
REGION_LO = np.array([-1.3, -1.3, -0.3])
REGION_HI = np.array([1.3, 1.3, 1.5])
SIZE_LO, SIZE_HI = 0.03, 0.4  # full box sizes, cylinder/capsule lengths
RADIUS_LO, RADIUS_HI = 0.015, 0.2  # sphere/cylinder/capsule radii (diameter 0.03-0.4)
P_NEAR = 0.8  # share of obstacles placed against a link surface of one configuration
GAP_LO, GAP_HI = -0.05, 0.1  # target gap to that surface point ...
P_NEGATIVE_GAP = 0.4  # ... negative (penetrating) with this probability
MAX_PLACEMENT_TRIES = 100  # redraws while an obstacle penetrates a non-anchor configuration

# coal query: tight tolerances, duality-gap stopping criterion (absolute).
GJK_TOL = 1e-12
EPA_TOL = 1e-12
EPA_TOL_LADDER = [EPA_TOL, 1e-11, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6]  # see checked_pair()
GJK_MAX_IT = 1000
EPA_MAX_IT = 1000

WORKERS = 2
CHECK_TOL = 1e-8
MAX_EPA_DIFF = 1e-6  # worst accepted |coal - independent| when EPA cannot reach CHECK_TOL  # max allowed |coal - independent| (metres)
ROUND = 12  # distances are stored rounded to 1e-12 m


# ----------------------------------------------------------------------------- geometry IO

def read_stl(path):
    """Vertex triples (3n x 3, float64 of the stored float32) of a binary or ASCII STL."""
    data = Path(path).read_bytes()
    if len(data) >= 84:
        n = struct.unpack("<I", data[80:84])[0]
        if len(data) == 84 + 50 * n:
            rec = np.frombuffer(
                data[84:],
                dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                count=n,
            )
            return rec["v"].reshape(-1, 3).astype(np.float64)
    verts = [
        [float(x) for x in line.split()[1:4]]
        for line in data.decode("ascii").splitlines()
        if line.strip().startswith("vertex")
    ]
    return np.array(verts, dtype=np.float32).astype(np.float64)


def write_stl(path, verts, tris):
    """Binary STL, outward normals; verts must already be float32-representable."""
    out = bytearray(b"prophet clearance reference convex polytope".ljust(80, b" "))
    out += struct.pack("<I", len(tris))
    for t in tris:
        a, b, c = verts[t[0]], verts[t[1]], verts[t[2]]
        nrm = np.cross(b - a, c - a)
        nrm /= np.linalg.norm(nrm)
        out += struct.pack("<12fH", *nrm, *a, *b, *c, 0)
    Path(path).write_bytes(bytes(out))


def hull_of(points):
    """Exact convex hull (qhull) of a point set: (vertices, outward triangles)."""
    pts = np.unique(points, axis=0)
    h = ConvexHull(pts)
    verts = pts[h.vertices]
    index = {int(v): i for i, v in enumerate(h.vertices)}
    tris = []
    for simplex, eq in zip(h.simplices, h.equations):
        t = [index[int(v)] for v in simplex]
        a, b, c = verts[t]
        if np.dot(np.cross(b - a, c - a), eq[:3]) < 0:
            t = [t[0], t[2], t[1]]
        tris.append(t)
    return verts, np.array(tris)


def coal_convex(verts):
    """coal.Convex of a point set, built by coal's own qhull call; checked against scipy's hull."""
    vec = coal.StdVec_Vec3s()
    for v in verts:
        vec.append(np.asarray(v, dtype=np.float64))
    cvx = coal.Convex.convexHull(vec, True, "Qt")
    got = np.unique(np.array(cvx.points()), axis=0)
    want = np.unique(hull_of(verts)[0], axis=0)
    if not np.array_equal(got, want):
        raise SystemExit("coal and scipy convex hulls differ")
    return cvx


def rpy_matrix(r, p, y):
    return pin.rpy.rpyToMatrix(r, p, y)


def quat_matrix(xyzw):
    x, y, z, w = xyzw
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def check_quaternion_convention():
    s = math.sqrt(0.5)
    assert np.allclose(quat_matrix([0, 0, s, s]), pin.utils.rotate("z", math.pi / 2), atol=1e-15)
    assert np.allclose(quat_matrix([s, 0, 0, s]), pin.utils.rotate("x", math.pi / 2), atol=1e-15)


def check_coal_conventions():
    # Cylinder/Capsule(radius, length) take the FULL length along local z; Box takes full sizes.
    assert coal.Cylinder(0.1, 1.0).halfLength == 0.5
    assert coal.Capsule(0.1, 1.0).halfLength == 0.5
    assert list(coal.Box(1.0, 2.0, 3.0).halfSide) == [0.5, 1.0, 1.5]
    # And distances agree with that: a sphere of radius 0.1 at z = 1 above each shape at the origin.
    req, res = distance_request(), coal.DistanceResult()
    ball, at = coal.Sphere(0.1), coal.Transform3s(np.eye(3), np.array([0.0, 0.0, 1.0]))
    for shape, top in [(coal.Cylinder(0.2, 1.0), 0.5), (coal.Capsule(0.2, 1.0), 0.7),
                       (coal.Box(0.3, 0.3, 1.0), 0.5)]:
        d = coal.distance(shape, coal.Transform3s(), ball, at, req, res)
        assert abs(d - (1.0 - 0.1 - top)) < 1e-12, (shape, d)


# ----------------------------------------------------------------------------- robot

class Robot:
    def __init__(self):
        urdf = REPO / URDF_REL
        root = ET.parse(urdf).getroot()
        joints = {}
        for j in root.findall("joint"):
            joints[j.find("child").get("link")] = (j.get("name"), j.get("type"), j.find("parent").get("link"))
        chain_links, chain_joints = [], []
        link = TIP
        while True:
            chain_links.append(link)
            if link == BASE:
                break
            name, jtype, parent = joints[link]
            if jtype != "fixed":
                chain_joints.append(name)
            link = parent
        chain_links.reverse()
        chain_joints.reverse()
        # Links rigidly attached to the chain through fixed joints (transitively).
        members = set(chain_links)
        grew = True
        while grew:
            grew = False
            for child, (_, jtype, parent) in joints.items():
                if jtype == "fixed" and (parent in members) != (child in members):
                    # fixed joint between a member and a non-member: the other end is rigid with it
                    members.add(child if parent in members else parent)
                    grew = True
        order = [l.get("name") for l in root.findall("link")]
        self.model = pin.buildModelFromUrdf(str(urdf))  # kinematics only
        self.data = self.model.createData()
        self.joint_names = chain_joints
        self.idx_q = []
        self.lower, self.upper = [], []
        for name in chain_joints:
            jm = self.model.joints[self.model.getJointId(name)]
            assert jm.nq == 1, name
            self.idx_q.append(jm.idx_q)
            self.lower.append(self.model.lowerPositionLimit[jm.idx_q])
            self.upper.append(self.model.upperPositionLimit[jm.idx_q])
        self.lower, self.upper = np.array(self.lower), np.array(self.upper)
        self.base_frame = self.model.getFrameId(BASE, pin.BODY)

        # Collision geometry: per link a list of (origin 4x4, hull vertices, hull tris, coal.Convex).
        self.links = []  # (name, frame id, [geometries])
        for l in root.findall("link"):
            name = l.get("name")
            if name not in members:
                continue
            geoms = []
            for c in l.findall("collision"):
                o = c.find("origin")
                xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
                rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
                mesh = c.find("geometry").find("mesh")
                if mesh is None:
                    raise SystemExit(f"{name}: only mesh collision geometry is handled")
                scale = [float(v) for v in mesh.get("scale", "1 1 1").split()]
                pts = read_stl(urdf.parent / mesh.get("filename")) * np.array(scale)
                hv, ht = hull_of(pts)
                origin = np.eye(4)
                origin[:3, :3] = rpy_matrix(*rpy)
                origin[:3, 3] = xyz
                geoms.append((origin, hv, ht, coal_convex(hv)))
            if geoms:
                self.links.append((name, self.model.getFrameId(name, pin.BODY), geoms))
        self.links.sort(key=lambda e: order.index(e[0]))

    def random_q(self, rng):
        return rng.uniform(self.lower, self.upper)

    def geometry_poses(self, qc):
        """[(link name, [(4x4 world pose, geometry)])] for chain configuration qc."""
        q = pin.neutral(self.model)
        for i, v in zip(self.idx_q, qc):
            q[i] = v
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        base_inv = self.data.oMf[self.base_frame].inverse()  # base pose = identity in the world
        out = []
        for name, fid, geoms in self.links:
            m = (base_inv * self.data.oMf[fid]).homogeneous
            out.append((name, [(m @ g[0], g) for g in geoms]))
        return out


# ----------------------------------------------------------------------------- obstacles

def random_quaternion(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return [float(v) for v in q]


def obstacle_support(ob, direction):
    """max over the obstacle (centred at its pose origin) of <x - centre, direction>."""
    u = quat_matrix(ob["pose"]["orientation"]).T @ direction  # local frame
    if "box" in ob:
        return float(np.abs(u) @ (np.array(ob["box"]["size"]) / 2))
    if "sphere" in ob:
        return ob["sphere"]["radius"] * float(np.linalg.norm(u))
    if "cylinder" in ob:
        r, h = ob["cylinder"]["radius"], ob["cylinder"]["length"] / 2
        return r * math.hypot(u[0], u[1]) + h * abs(u[2])
    if "capsule" in ob:
        r, h = ob["capsule"]["radius"], ob["capsule"]["length"] / 2
        return r * float(np.linalg.norm(u)) + h * abs(u[2])
    if "mesh" in ob:
        return float(np.max(ob["_verts"] @ u))
    raise ValueError(ob)


def random_shape(rng, kinds, meshes):
    kind = kinds[rng.integers(len(kinds))]
    if kind == "box":
        return {"box": {"size": [float(v) for v in rng.uniform(SIZE_LO, SIZE_HI, 3)]}}
    if kind == "sphere":
        return {"sphere": {"radius": float(rng.uniform(RADIUS_LO, RADIUS_HI))}}
    if kind in ("cylinder", "capsule"):
        return {kind: {"radius": float(rng.uniform(RADIUS_LO, RADIUS_HI)),
                       "length": float(rng.uniform(SIZE_LO, SIZE_HI))}}
    i = int(rng.integers(len(meshes)))
    return {"mesh": {"path": meshes[i]["path"], "scale": [1, 1, 1]}, "_verts": meshes[i]["verts"],
            "_mesh": i}


def surface_point(rng, world_verts, tris):
    """A random point on a hull (area-weighted facet, uniform inside it) and its outward normal."""
    a, b, c = world_verts[tris[:, 0]], world_verts[tris[:, 1]], world_verts[tris[:, 2]]
    cr = np.cross(b - a, c - a)
    area = np.linalg.norm(cr, axis=1)
    k = rng.choice(len(tris), p=area / area.sum())
    s, t = rng.uniform(size=2)
    if s + t > 1:
        s, t = 1 - s, 1 - t
    return a[k] + s * (b[k] - a[k]) + t * (c[k] - a[k]), cr[k] / area[k]


def penetrates(ob, cg, all_poses, skip):
    """Whether the obstacle overlaps a link in any configuration except index skip (sign only)."""
    req, tf = coal.DistanceRequest(), transform(pose_matrix(ob))
    for k, poses in enumerate(all_poses):
        if k == skip:
            continue
        for _, geoms in poses:
            for pose, g in geoms:
                if coal.distance(g[3], transform(pose), cg, tf, req, coal.DistanceResult()) < 0:
                    return True
    return False


def make_scene(rng, robot, name, kinds, meshes, mesh_convex, n_obs_range):
    """Obstacles: a share P_NEAR is placed against a link surface of one configuration (the
    anchor, distinct per obstacle while possible) at a random gap; an obstacle is redrawn while it
    penetrates any other configuration, so penetrations come from the anchors' negative gaps."""
    configs = [robot.random_q(rng) for _ in range(N_CONFIGS)]
    all_poses = [robot.geometry_poses(qc) for qc in configs]
    n_obs = int(rng.integers(n_obs_range[0], n_obs_range[1] + 1))
    shapes = [random_shape(rng, kinds, meshes) for _ in range(n_obs)]
    if meshes and not any("mesh" in s for s in shapes):
        shapes[0] = random_shape(rng, ["mesh"], meshes)
    anchors = list(rng.permutation(N_CONFIGS))
    obstacles = []
    for i, shape in enumerate(shapes):
        near = rng.uniform() < P_NEAR
        k = int(anchors.pop()) if near and anchors else int(rng.integers(N_CONFIGS))
        for attempt in range(MAX_PLACEMENT_TRIES):
            ob = {"name": f"{next(iter(c for c in shape if not c.startswith('_')))}_{i}",
                  "pose": {"position": None, "orientation": random_quaternion(rng)}}
            ob.update(shape)
            if near:
                lname, geoms = all_poses[k][int(rng.integers(len(all_poses[k])))]
                pose, g = geoms[0]
                wv = g[1] @ pose[:3, :3].T + pose[:3, 3]
                p, nrm = surface_point(rng, wv, g[2])
                gap = rng.uniform(GAP_LO, 0.0) if rng.uniform() < P_NEGATIVE_GAP else rng.uniform(0.0, GAP_HI)
                centre = p + nrm * (gap + obstacle_support(ob, -nrm))
            else:
                centre = rng.uniform(REGION_LO, REGION_HI)
            ob["pose"]["position"] = [float(v) for v in centre]
            if not penetrates(ob, coal_obstacle(ob, mesh_convex), all_poses, k if near else -1):
                break
        obstacles.append(ob)
    scene = {
        "format": "prophet.scene/1",
        "name": name,
        "robot": {
            "urdf": URDF_FROM_SCENE,
            "base": BASE,
            "tip": TIP,
            "tcp": {"position": [0.0, 0.0, 0.0], "orientation": [0.0, 0.0, 0.0, 1.0]},
            "base_pose": {"position": [0.0, 0.0, 0.0], "orientation": [0.0, 0.0, 0.0, 1.0]},
        },
        "start": [float(v) for v in configs[0]],
        "obstacles": [{c: v for c, v in ob.items() if not c.startswith("_")} for ob in obstacles],
        "goals": [{"joints": [float(v) for v in configs[0]]}],
        "settings": {"clearance": 0.0},
    }
    return scene, obstacles, configs


def coal_obstacle(ob, mesh_convex):
    if "box" in ob:
        return coal.Box(*ob["box"]["size"])
    if "sphere" in ob:
        return coal.Sphere(ob["sphere"]["radius"])
    if "cylinder" in ob:
        return coal.Cylinder(ob["cylinder"]["radius"], ob["cylinder"]["length"])
    if "capsule" in ob:
        return coal.Capsule(ob["capsule"]["radius"], ob["capsule"]["length"])
    return mesh_convex[ob["_mesh"]]


def pose_matrix(ob):
    m = np.eye(4)
    m[:3, :3] = quat_matrix(ob["pose"]["orientation"])
    m[:3, 3] = ob["pose"]["position"]
    return m


def distance_request():
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    req.gjk_tolerance = GJK_TOL
    req.gjk_max_iterations = GJK_MAX_IT
    req.gjk_convergence_criterion = coal.GJKConvergenceCriterion.DualityGap
    req.gjk_convergence_criterion_type = coal.GJKConvergenceCriterionType.Absolute
    req.epa_tolerance = EPA_TOL
    req.epa_max_iterations = EPA_MAX_IT
    return req


def transform(m):
    return coal.Transform3s(np.ascontiguousarray(m[:3, :3]), np.ascontiguousarray(m[:3, 3]))


# ----------------------------------------------------------------------------- independent check
#
# Signed distance of convex sets A, B = signed distance of the origin to D = A - B (Minkowski
# difference): distance outside, minus the distance to the boundary (translational penetration
# depth) inside. For polytopes D = conv{a_i - b_j} is computed exactly with qhull. Spheres and
# capsules are a point / a segment inflated by their radius. For any unit n, sd >= -h_D(n)
# (h = support function), and sd is monotone under inclusion, which gives exact bounds for
# cylinders from polytopes inscribed in them.

def point_triangle_closest(p, a, b, c):
    """Closest point to p on each triangle (a[i], b[i], c[i]); vectorised."""
    ab, ac, ap = b - a, c - a, p - a
    n = np.cross(ab, ac)
    nn = np.einsum("ij,ij->i", n, n)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.einsum("ij,ij->i", np.cross(ap, ac), n) / nn
        w = np.einsum("ij,ij->i", np.cross(ab, ap), n) / nn
    inside = (nn > 1e-30) & (v >= 0) & (w >= 0) & (v + w <= 1)
    proj = a + np.nan_to_num(v)[:, None] * ab + np.nan_to_num(w)[:, None] * ac

    def seg(p0, p1):
        d = p1 - p0
        dd = np.einsum("ij,ij->i", d, d)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.clip(np.einsum("ij,ij->i", p - p0, d) / dd, 0, 1)
        return p0 + np.where(dd > 0, t, 0)[:, None] * d

    best = seg(a, b)
    for cand in (seg(b, c), seg(c, a)):
        closer = np.linalg.norm(cand - p, axis=1) < np.linalg.norm(best - p, axis=1)
        best = np.where(closer[:, None], cand, best)
    return np.where(inside[:, None], proj, best)


def origin_signed_distance(points):
    """(sd, n): signed distance of the origin to conv(points), and a unit n with sd = -h_D(n)."""
    h = ConvexHull(points)
    if np.all(h.equations[:, 3] <= 0):  # inside: depth = distance to the nearest facet plane
        k = int(np.argmax(h.equations[:, 3]))
        return float(h.equations[k, 3]), h.equations[k, :3]
    tri = points[h.simplices]
    cp = point_triangle_closest(np.zeros(3), tri[:, 0], tri[:, 1], tri[:, 2])
    dist = np.linalg.norm(cp, axis=1)
    k = int(np.argmin(dist))
    return float(dist[k]), -cp[k] / dist[k]


def polytope_signed_distance(va, vb):
    return origin_signed_distance((va[:, None, :] - vb[None, :, :]).reshape(-1, 3))


def cylinder_support(r, h, u):
    return r * math.hypot(u[0], u[1]) + h * abs(u[2])


def rim_windows(t0):
    """Rim angles densely sampled around t0 (spacing down to 2e-6 rad)."""
    return np.concatenate([t0 + np.linspace(-half, half, n + 1)
                           for half, n in [(0.05, 20), (2e-3, 40), (5e-5, 50)]])


def cylinder_bounds(va, ob, near2):
    """Exact (lower, upper) bounds of sd(conv(va), cylinder); everything in the cylinder frame.

    Upper: sd(A, P) >= sd(A, cyl) for P a polytope inscribed in the cylinder (points on its
    two rim circles). Lower: -(h_A(n) + h_cyl(-n)) for the n of each upper bound. The rim is
    sampled densely around the angle of near2 (coal's witness point on the cylinder: it only
    steers where to look) and then around the rim angle of each new n until the bounds meet.
    """
    r, h = ob["cylinder"]["radius"], ob["cylinder"]["length"] / 2
    coarse = np.linspace(-math.pi, math.pi, 64, endpoint=False)
    windows = [rim_windows(math.atan2(near2[1], near2[0]))]
    lo, hi = -math.inf, math.inf
    for _ in range(8):
        a = np.unique(np.mod(np.concatenate([coarse] + windows[-3:]) + math.pi, 2 * math.pi) - math.pi)
        rim = np.concatenate([np.stack([r * np.cos(a), r * np.sin(a), np.full_like(a, z)], 1)
                              for z in (-h, h)])
        up, n = polytope_signed_distance(va, rim)
        hi = min(hi, up)
        lo = max(lo, -(float(np.max(va @ n)) + cylinder_support(r, h, -n)))
        if hi - lo <= 1e-11:
            break
        windows.append(rim_windows(math.atan2(-n[1], -n[0])))  # support point of cyl along -n
    return lo, hi


def cylinder_bounds_separated(va, tris, ob, near1, near2):
    """Cheap exact bounds when the shapes are apart: upper = distance from a point of the solid
    cylinder (coal's witness, clamped into it) to conv(va); lower = -(h_A(n) + h_cyl(-n)) with n
    along the witness points. Tight when coal's witness points are."""
    r, h = ob["cylinder"]["radius"], ob["cylinder"]["length"] / 2
    rho = math.hypot(near2[0], near2[1])
    p2 = np.array([near2[0], near2[1], min(max(near2[2], -h), h)])
    if rho > r:
        p2[:2] *= r / rho
    tri = va[tris]
    cp = point_triangle_closest(p2, tri[:, 0], tri[:, 1], tri[:, 2])
    hi = float(np.min(np.linalg.norm(cp - p2, axis=1)))
    n = near2 - near1
    n /= np.linalg.norm(n)
    lo = -(float(np.max(va @ n)) + cylinder_support(r, h, -n))
    return lo, hi


def obstacle_vertices_local(ob):
    """(V, rho) with obstacle = conv(V) (+) ball(rho), local frame; None for cylinders."""
    if "box" in ob:
        hs = np.array(ob["box"]["size"]) / 2
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * hs, 0.0
    if "sphere" in ob:
        return np.zeros((1, 3)), ob["sphere"]["radius"]
    if "capsule" in ob:
        h = ob["capsule"]["length"] / 2
        return np.array([[0.0, 0.0, -h], [0.0, 0.0, h]]), ob["capsule"]["radius"]
    if "mesh" in ob:
        return ob["_verts"], 0.0
    return None


def independent_bounds(va_world, tris, ob, near1_world, near2_world, separated):
    """(lower, upper) of the signed distance between conv(va_world) and the obstacle."""
    m = pose_matrix(ob)
    to_local = lambda x: (x - m[:3, 3]) @ m[:3, :3]  # noqa: E731
    va = to_local(va_world)
    vr = obstacle_vertices_local(ob)
    if vr is None:
        if separated:
            lo, hi = cylinder_bounds_separated(va, tris, ob, to_local(near1_world), to_local(near2_world))
            if hi - lo <= 1e-11:
                return lo, hi
        return cylinder_bounds(va, ob, to_local(near2_world))
    vb, rho = vr
    d = polytope_signed_distance(va, vb)[0] - rho
    return d, d


# ----------------------------------------------------------------------------- main computation

def shape_kind(ob):
    return next(k for k in ("box", "sphere", "cylinder", "capsule", "mesh") if k in ob)


def checked_pair(g, pose, ob, cg, tf, req, stats, rng):
    """coal's signed distance of one (link geometry, obstacle) pair, cross-checked.

    Pairs closer than 0.2 m (so every penetrating pair, the only ones EPA is involved in) and a
    10% sample of the others are compared with the independent bounds. coal's EPA occasionally
    fails at tight tolerances (returns -DBL_MAX or a wrong depth); then EPA is re-run with the
    looser tolerances of EPA_TOL_LADDER and the first value within CHECK_TOL of the bounds is
    kept, else the closest one (must be within MAX_EPA_DIFF). The stored value is always coal's.
    """
    va = g[1] @ pose[:3, :3].T + pose[:3, 3]
    kind = shape_kind(ob)
    tf1 = transform(pose)

    def run(tol):
        req.epa_tolerance = tol
        res = coal.DistanceResult()
        d = coal.distance(g[3], tf1, cg, tf, req, res)
        req.epa_tolerance = EPA_TOL
        return d, res

    d, res = run(EPA_TOL)
    if not (d < 0.2 or rng.uniform() < 0.1):
        return d
    bounds = None
    best = None  # (diff, tolerance, d)
    for tol in EPA_TOL_LADDER:
        if tol != EPA_TOL:
            d, res = run(tol)
        if not (math.isfinite(d) and abs(d) < 1e3):
            continue
        if bounds is None:
            near1, near2 = np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())
            bounds = independent_bounds(va, g[2], ob, near1, near2, separated=d > 1e-6)
            if bounds[1] - bounds[0] > 1e-10:
                raise RuntimeError(f"independent bounds not tight: {bounds} ({kind})")
        diff = max(bounds[0] - d, d - bounds[1], 0.0)
        if best is None or diff < best[0]:
            best = (diff, tol, d)
        if diff <= CHECK_TOL or d >= 0:  # accurate, or a GJK result (EPA not involved)
            break
    if best is None or best[0] > MAX_EPA_DIFF:
        raise RuntimeError(f"coal {best} disagrees with independent bounds {bounds} ({kind})")
    diff, tol, d = best
    s = stats["pairs"].setdefault(f"{kind}/{'penetrating' if d < 0 else 'separated'}",
                                  {"n": 0, "max_abs_diff": 0.0, "max_bound_width": 0.0})
    s["n"] += 1
    s["max_abs_diff"] = max(s["max_abs_diff"], diff)
    s["max_bound_width"] = max(s["max_bound_width"], bounds[1] - bounds[0])
    if tol != EPA_TOL or diff > CHECK_TOL:
        key = f"{kind}: epa_tolerance {tol:g}, diff {'<=' if diff <= CHECK_TOL else '>'} {CHECK_TOL:g}"
        stats["epa_retries"][key] = stats["epa_retries"].get(key, 0) + 1
    return d


def compute_scene(job):
    """Cases of one scene (runs in a worker process)."""
    scene_rel, obstacles, configs, meshes, check_seed = job
    rng = np.random.default_rng(check_seed)
    req = distance_request()
    mesh_convex = [coal_convex(m["verts"]) for m in meshes]
    stats = {"pairs": {}, "epa_retries": {}}
    obs = [(ob, coal_obstacle(ob, mesh_convex), transform(pose_matrix(ob))) for ob in obstacles]
    cases = []
    for qc in configs:
        pairs, best = {}, (math.inf, None, None)
        for lname, geoms in ROBOT.geometry_poses(qc):
            for ob, cg, tf in obs:
                try:
                    d = min(checked_pair(g, pose, ob, cg, tf, req, stats, rng) for pose, g in geoms)
                except RuntimeError as e:
                    raise RuntimeError(f"{scene_rel} {lname}|{ob['name']} q={[float(v) for v in qc]}: {e}") from e
                pairs[f"{lname}|{ob['name']}"] = round(d, ROUND)
                if d < best[0]:
                    best = (d, lname, ob["name"])
        cases.append({"scene": scene_rel, "q": [float(v) for v in qc], "clearance": round(best[0], ROUND),
                      "link": best[1], "obstacle": best[2], "pairs": pairs})
    return cases, stats


def write_json(path, doc):
    head = json.dumps({k: v for k, v in doc.items() if k != "cases"})[:-1]
    body = ",\n".join(json.dumps(c) for c in doc["cases"])
    path.write_text(head + ', "cases": [\n' + body + "\n]}\n")
    assert json.loads(path.read_text()) == doc


def write_scene(path, scene):
    path.write_text(json.dumps(scene, indent=1) + "\n")
    assert json.loads(path.read_text()) == scene


def random_convex_mesh(rng, i):
    """Random convex polytope: points on a random ellipsoid, float32-rounded, hull written as STL."""
    n = int(rng.integers(12, 40))
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    pts = (u * rng.uniform(0.06, 0.2, 3)).astype(np.float32).astype(np.float64)
    verts, tris = hull_of(pts)
    path = MESHES / f"convex_{i}.stl"
    write_stl(path, verts, tris)
    back = read_stl(path)
    assert np.array_equal(np.unique(back, axis=0), np.unique(verts, axis=0))
    # coal's own mesh loader reads back the same vertex set.
    loaded = np.unique(np.array(coal.MeshLoader().load(str(path), np.ones(3)).vertices()), axis=0)
    assert np.array_equal(loaded, np.unique(verts, axis=0))
    return {"path": f"meshes/convex_{i}.stl", "verts": verts}


def summarize(cases):
    d = np.array([c["clearance"] for c in cases])
    allp = np.array([v for c in cases for v in c["pairs"].values()])
    return {
        "cases": len(cases),
        "pairs": int(allp.size),
        "clearance_negative": int(np.sum(d < 0)),
        "clearance_within_0.01": int(np.sum(np.abs(d) <= 0.01)),
        "clearance_in_[-0.05,0.1]": int(np.sum((d >= -0.05) & (d <= 0.1))),
        "clearance_min": float(d.min()),
        "clearance_max": float(d.max()),
        "pairs_negative": int(np.sum(allp < 0)),
        "pairs_within_0.01": int(np.sum(np.abs(allp) <= 0.01)),
    }


def merge_stats(total, stats):
    for k, v in stats["pairs"].items():
        t = total["pairs"].setdefault(k, {"n": 0, "max_abs_diff": 0.0, "max_bound_width": 0.0})
        t["n"] += v["n"]
        t["max_abs_diff"] = max(t["max_abs_diff"], v["max_abs_diff"])
        t["max_bound_width"] = max(t["max_bound_width"], v["max_bound_width"])
    for k, v in stats["epa_retries"].items():
        total["epa_retries"][k] = total["epa_retries"].get(k, 0) + v


ROBOT = None  # built in main() before the worker processes fork


def main():
    global ROBOT
    check_quaternion_convention()
    check_coal_conventions()
    SCENES.mkdir(parents=True, exist_ok=True)
    MESHES.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    ROBOT = Robot()
    generator = (f"coal {coal.__version__} + pinocchio {pin.__version__} "
                 f"via tools/reference/clearance_reference.py")
    request = {"gjk_tolerance": GJK_TOL, "gjk_convergence_criterion": "DualityGap/Absolute",
               "gjk_max_iterations": GJK_MAX_IT, "epa_tolerance": EPA_TOL,
               "epa_tolerance_retries": EPA_TOL_LADDER[1:], "epa_max_iterations": EPA_MAX_IT,
               "enable_signed_distance": True}
    print(generator, f"numpy {np.__version__} scipy {scipy.__version__}")
    print("collision links (hull vertices):", [(n, len(g[0][1])) for n, _, g in ROBOT.links])

    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(WORKERS) as pool:
        for label, n_scenes, kinds, n_obs_range, prefix in [
            ("primitives", N_SCENES, ["box", "sphere", "cylinder", "capsule"], (3, 12), "scene"),
            ("meshes", N_MESH_SCENES, ["mesh"] * 4 + ["box", "sphere", "cylinder", "capsule"], (8, 12),
             "mesh_scene"),
        ]:
            meshes = [random_convex_mesh(rng, i) for i in range(N_MESHES)] if label == "meshes" else []
            mesh_convex = [coal_convex(m["verts"]) for m in meshes]
            jobs = []
            for s in range(n_scenes):
                name = f"{prefix}_{s:03d}"
                scene, obstacles, configs = make_scene(rng, ROBOT, f"clearance_ref_{name}", kinds,
                                                       meshes, mesh_convex, n_obs_range)
                write_scene(SCENES / f"{name}.json", scene)
                jobs.append((f"clearance_scenes/{name}.json", obstacles, configs, meshes,
                             [SEED, 1 + (label == "meshes"), s]))
            cases, total = [], {"pairs": {}, "epa_retries": {}}
            for k, (scene_cases, stats) in enumerate(pool.imap(compute_scene, jobs)):
                print(f"  {jobs[k][0]}: {len(scene_cases)} cases", flush=True)
                cases += scene_cases
                merge_stats(total, stats)
            summary = summarize(cases)
            summary["epa_retries"] = total["epa_retries"]
            crosscheck = dict(sorted(total["pairs"].items()))
            doc = {"generator": generator, "seed": SEED, "coal_request": request,
                   "robot": {"urdf": URDF_REL, "base": BASE, "tip": TIP},
                   "links": [n for n, _, _ in ROBOT.links],
                   "summary": summary, "crosscheck": crosscheck, "cases": cases}
            out = DATA / f"clearance_reference_{label}.json"
            write_json(out, doc)
            print(f"{label}: wrote {out.relative_to(REPO)} ({out.stat().st_size} bytes)")
            print("  summary:", json.dumps(summary))
            for k, v in crosscheck.items():
                print(f"  crosscheck {k}: n={v['n']} max|diff|={v['max_abs_diff']:.3g} "
                      f"max bound width={v['max_bound_width']:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
