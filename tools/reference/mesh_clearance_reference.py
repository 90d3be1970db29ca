#!/usr/bin/env python3
"""Independent arm-to-scene distances to NON-CONVEX mesh obstacles, computed with coal + Pinocchio.

Robot and link geometry exactly as in clearance_reference.py (UR10 base_link -> tool0, every
collision link mesh replaced by the convex hull of its vertices, Pinocchio forward kinematics).

Obstacles: closed, non-convex triangle meshes made of axis-aligned cells (a U channel, an L
bracket and a plus-shaped prism, written as binary STL; every edge is shared by exactly two
triangles and no two cells touch along an edge only). coal loads each as a BVHModelOBBRSS, so
its distance is the minimum over the mesh's triangles (a distance to the SURFACE), and in
contact its value is the deepest per-triangle penetration, not a depth into the volume.

Per (link, mesh) pair the output gives coal's distance, whether coal reports a collision
(coal.collide), and whether the link is entirely inside the mesh without touching it (every hull
vertex inside by a ray-parity test that does not use coal, and no collision): then the true
signed distance is negative although coal's surface distance is positive.

Cross-check without coal: for every separated pair closer than 0.2 m and a 10% sample of the
others, the exact distance to the surface is the minimum over triangles of the signed distance of
the origin to the Minkowski difference hull - triangle (qhull, as in clearance_reference.py); the
script fails if coal differs by more than CHECK_TOL. A colliding pair must have a triangle that
the hull overlaps by the same computation.

Outputs (under safety/tests/data/):
  clearance_scenes/meshes/concave_X.stl        the three meshes
  clearance_scenes/concave_scene_XXX.json      6 scenes, 3-5 mesh obstacles each
  clearance_reference_concave.json             25 configurations per scene -> 150 cases

Run from the repo root: python3 tools/reference/mesh_clearance_reference.py (same packages as
clearance_reference.py; deterministic).
"""

import json
import math
import multiprocessing
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import clearance_reference as cr  # noqa: E402
import coal  # noqa: E402
import pinocchio as pin  # noqa: E402
import scipy  # noqa: E402

SEED = 20261213
N_SCENES = 6
N_CONFIGS = 25
OBS_RANGE = (3, 5)
CHECK_TOL = 1e-8
ROUND = 12
NEAR_CHECK = 0.2  # separated pairs closer than this are always cross-checked
SAMPLE_CHECK = 0.1  # share of the others
GAP_LO, GAP_HI = -0.05, 0.1  # gap of an obstacle's hull to the anchor link surface point
P_NEAR = 0.85

# Cells (x, y, z) of each mesh on a grid of the given cell size (m).
SHAPES = [
    ("concave_0", 0.1, [(x, y, 0) for x in range(3) for y in range(2)]
     + [(x, y, z) for x in (0, 2) for y in range(2) for z in (1, 2)]),  # U channel
    ("concave_1", 0.12, [(x, 0, 0) for x in range(3)] + [(0, 0, z) for z in (1, 2)]
     + [(x, 1, 0) for x in range(3)] + [(0, 1, z) for z in (1, 2)]),  # L bracket
    ("concave_2", 0.08, [(1, y, z) for y in range(2) for z in range(3)]
     + [(x, y, 1) for x in (0, 2) for y in range(2)]),  # plus-shaped prism
]


def cell_mesh(cells, size):
    """Boundary of a union of grid cells: two triangles per cell face not shared with another
    cell, outward winding; vertices on the grid, centred, rounded to float32."""
    filled = set(cells)
    lo = np.min(np.array(cells), axis=0)
    hi = np.max(np.array(cells), axis=0) + 1
    centre = (lo + hi) / 2.0
    index, verts, tris = {}, [], []

    def vid(g):
        if g not in index:
            index[g] = len(verts)
            verts.append((np.array(g, dtype=np.float64) - centre) * size)
        return index[g]

    for c in cells:
        for axis in range(3):
            for side in (0, 1):
                nb = list(c)
                nb[axis] += 1 if side else -1
                if tuple(nb) in filled:
                    continue
                u, v = [a for a in range(3) if a != axis]
                corners = []
                for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
                    g = list(c)
                    g[axis] += side
                    g[u] += du
                    g[v] += dv
                    corners.append(vid(tuple(g)))
                a, b, cc, d = corners
                t1, t2 = [a, b, cc], [a, cc, d]
                # (u, v, axis) is right-handed when axis follows u, v cyclically.
                right = (u, v) == ((axis + 1) % 3, (axis + 2) % 3)
                if right != bool(side):
                    t1, t2 = [a, cc, b], [a, d, cc]
                tris += [t1, t2]
    verts = np.array(verts).astype(np.float32).astype(np.float64)
    tris = np.array(tris)
    edges = {}
    for t in tris:
        for k in range(3):
            e = tuple(sorted((int(t[k]), int(t[(k + 1) % 3]))))
            edges[e] = edges.get(e, 0) + 1
    assert all(n == 2 for n in edges.values()), "mesh not closed"
    vol = sum(np.dot(verts[t[0]], np.cross(verts[t[1]], verts[t[2]])) for t in tris) / 6.0
    assert abs(vol - len(cells) * size ** 3) < 1e-6 * len(cells) * size ** 3, vol
    return verts, tris


def coal_bvh(verts, tris):
    m = coal.BVHModelOBBRSS()
    m.beginModel(len(tris), len(verts))
    for t in tris:
        m.addTriangle(verts[t[0]], verts[t[1]], verts[t[2]])
    m.endModel()
    return m


def points_inside(points, verts, tris):
    """Ray parity along a fixed irrational direction: whether each point is inside the closed
    mesh (numpy only)."""
    d = np.array([0.5773502691896258, 0.5345224838248488, 0.6172133998483676])
    d /= np.linalg.norm(d)
    a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    e1, e2 = b - a, c - a
    out = []
    for p in points:
        h = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, h)
        ok = np.abs(det) > 1e-15
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = p - a
        u = np.einsum("ij,ij->i", s, h) * inv
        q = np.cross(s, e1)
        v = (q @ d) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        out.append(int(np.sum(hit)) % 2 == 1)
    return np.array(out)


def surface_distance(va, tv):
    """Exact signed distance (qhull) of conv(va) to each triangle (rows of tv: 3x3)."""
    return np.array([cr.polytope_signed_distance(va, t)[0] for t in tv])


MESHES = []  # (name, verts, tris, bvh) built in main() before the workers fork
ROBOT = None


def make_scene(rng, name):
    configs = [ROBOT.random_q(rng) for _ in range(N_CONFIGS)]
    all_poses = [ROBOT.geometry_poses(qc) for qc in configs]
    n_obs = int(rng.integers(OBS_RANGE[0], OBS_RANGE[1] + 1))
    anchors = list(rng.permutation(N_CONFIGS))
    obstacles = []
    for i in range(n_obs):
        k_mesh = int(rng.integers(len(MESHES)))
        mname, mv, mt, _ = MESHES[k_mesh]
        near = rng.uniform() < P_NEAR
        k = int(anchors.pop()) if near and anchors else int(rng.integers(N_CONFIGS))
        for _attempt in range(100):
            ob = {"name": f"{mname}_{i}", "pose": {"position": None, "orientation": cr.random_quaternion(rng)},
                  "mesh": {"path": f"meshes/{mname}.stl", "scale": [1, 1, 1]}, "_verts": mv, "_mesh": k_mesh}
            if near:
                _, geoms = all_poses[k][int(rng.integers(len(all_poses[k])))]
                pose, g = geoms[0]
                wv = g[1] @ pose[:3, :3].T + pose[:3, 3]
                p, nrm = cr.surface_point(rng, wv, g[2])
                gap = rng.uniform(GAP_LO, GAP_HI)
                centre = p + nrm * (gap + cr.obstacle_support(ob, -nrm))
            else:
                centre = rng.uniform(cr.REGION_LO, cr.REGION_HI)
            ob["pose"]["position"] = [float(v) for v in centre]
            if not collides_elsewhere(ob, all_poses, k if near else -1):
                break
        obstacles.append(ob)
    scene = {
        "format": "prophet.scene/1",
        "name": name,
        "robot": {"urdf": cr.URDF_FROM_SCENE, "base": cr.BASE, "tip": cr.TIP,
                  "tcp": {"position": [0.0, 0.0, 0.0], "orientation": [0.0, 0.0, 0.0, 1.0]},
                  "base_pose": {"position": [0.0, 0.0, 0.0], "orientation": [0.0, 0.0, 0.0, 1.0]}},
        "start": [float(v) for v in configs[0]],
        "obstacles": [{c: v for c, v in ob.items() if not c.startswith("_")} for ob in obstacles],
        "goals": [{"joints": [float(v) for v in configs[0]]}],
        "settings": {"clearance": 0.0},
    }
    return scene, obstacles, configs


def collides_elsewhere(ob, all_poses, skip):
    bvh, tf = MESHES[ob["_mesh"]][3], cr.transform(cr.pose_matrix(ob))
    for k, poses in enumerate(all_poses):
        if k == skip:
            continue
        for _, geoms in poses:
            for pose, g in geoms:
                if coal.collide(g[3], cr.transform(pose), bvh, tf, coal.CollisionRequest(),
                                coal.CollisionResult()):
                    return True
    return False


def compute_scene(job):
    scene_rel, obstacles, configs, check_seed = job
    rng = np.random.default_rng(check_seed)
    req = cr.distance_request()
    stats = {"checked_separated": 0, "checked_colliding": 0, "max_abs_diff": 0.0, "inside": 0}
    cases = []
    for qc in configs:
        pairs, colliding, inside = {}, [], []
        best = (math.inf, None, None)
        for lname, geoms in ROBOT.geometry_poses(qc):
            for ob in obstacles:
                _, mv, mt, bvh = MESHES[ob["_mesh"]]
                m = cr.pose_matrix(ob)
                tf = cr.transform(m)
                tv_world = (mv @ m[:3, :3].T + m[:3, 3])[mt]
                d_pair, hit_pair, in_pair = math.inf, False, False
                for pose, g in geoms:
                    res = coal.DistanceResult()
                    d = coal.distance(g[3], cr.transform(pose), bvh, tf, req, res)
                    hit = bool(coal.collide(g[3], cr.transform(pose), bvh, tf, coal.CollisionRequest(),
                                            coal.CollisionResult()))
                    va = g[1] @ pose[:3, :3].T + pose[:3, 3]
                    local = (va - m[:3, 3]) @ m[:3, :3]
                    ins = (not hit) and bool(np.all(points_inside(local, mv, mt)))
                    if hit or (d < NEAR_CHECK or rng.uniform() < SAMPLE_CHECK):
                        sd = surface_distance(va, tv_world)
                        if hit:
                            if not np.min(sd) <= 1e-9:
                                raise RuntimeError(f"{scene_rel} {lname}|{ob['name']}: coal collides, "
                                                   f"qhull minimum {np.min(sd)}")
                            stats["checked_colliding"] += 1
                        else:
                            diff = abs(float(np.min(sd)) - d)
                            if diff > CHECK_TOL:
                                raise RuntimeError(f"{scene_rel} {lname}|{ob['name']}: coal {d}, "
                                                   f"qhull {np.min(sd)}")
                            stats["checked_separated"] += 1
                            stats["max_abs_diff"] = max(stats["max_abs_diff"], diff)
                    d_pair = min(d_pair, d)
                    hit_pair |= hit
                    in_pair |= ins
                key = f"{lname}|{ob['name']}"
                pairs[key] = round(d_pair, ROUND)
                if hit_pair:
                    colliding.append(key)
                if in_pair:
                    inside.append(key)
                    stats["inside"] += 1
                if d_pair < best[0]:
                    best = (d_pair, lname, ob["name"])
        cases.append({"scene": scene_rel, "q": [float(v) for v in qc], "clearance": round(best[0], ROUND),
                      "link": best[1], "obstacle": best[2], "pairs": pairs, "colliding": colliding,
                      "inside": inside})
    return cases, stats


def main():
    global ROBOT
    cr.check_quaternion_convention()
    cr.check_coal_conventions()
    cr.MESHES.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    ROBOT = cr.Robot()
    cr.ROBOT = ROBOT
    for name, size, cells in SHAPES:
        verts, tris = cell_mesh(cells, size)
        path = cr.MESHES / f"{name}.stl"
        cr.write_stl(path, verts, tris)
        back = cr.read_stl(path)
        assert np.array_equal(np.unique(back, axis=0), np.unique(verts, axis=0))
        hull_vol = scipy.spatial.ConvexHull(verts).volume
        assert hull_vol > len(cells) * size ** 3 * 1.05, "mesh must be non-convex"
        MESHES.append((name, verts, tris, coal_bvh(verts, tris)))
    generator = (f"coal {coal.__version__} + pinocchio {pin.__version__} "
                 f"via tools/reference/mesh_clearance_reference.py")
    print(generator, f"numpy {np.__version__} scipy {scipy.__version__}")
    jobs = []
    for s in range(N_SCENES):
        name = f"concave_scene_{s:03d}"
        scene, obstacles, configs = make_scene(rng, f"clearance_ref_{name}")
        cr.write_scene(cr.SCENES / f"{name}.json", scene)
        jobs.append((f"clearance_scenes/{name}.json", obstacles, configs, [SEED, 3, s]))
    cases = []
    total = {"checked_separated": 0, "checked_colliding": 0, "max_abs_diff": 0.0, "inside": 0}
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(cr.WORKERS) as pool:
        for k, (scene_cases, stats) in enumerate(pool.imap(compute_scene, jobs)):
            print(f"  {jobs[k][0]}: {len(scene_cases)} cases {stats}", flush=True)
            cases += scene_cases
            for key in ("checked_separated", "checked_colliding", "inside"):
                total[key] += stats[key]
            total["max_abs_diff"] = max(total["max_abs_diff"], stats["max_abs_diff"])
    summary = cr.summarize(cases)
    summary["pairs_colliding"] = sum(len(c["colliding"]) for c in cases)
    summary["pairs_inside"] = sum(len(c["inside"]) for c in cases)
    doc = {"generator": generator, "seed": SEED, "coal_request": {
        "gjk_tolerance": cr.GJK_TOL, "gjk_convergence_criterion": "DualityGap/Absolute",
        "epa_tolerance": cr.EPA_TOL, "enable_signed_distance": True, "obstacle": "BVHModelOBBRSS"},
        "robot": {"urdf": cr.URDF_REL, "base": cr.BASE, "tip": cr.TIP},
        "links": [n for n, _, _ in ROBOT.links], "summary": summary, "crosscheck": total,
        "cases": cases}
    out = cr.DATA / "clearance_reference_concave.json"
    cr.write_json(out, doc)
    print(f"wrote {out.relative_to(cr.REPO)}: {json.dumps(summary)}; crosscheck {total}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
