#!/usr/bin/env python3
"""Writes the safety regression scenes, trajectories and meshes of this folder (run from anywhere).

Only arithmetic is done here; the expected outcomes in expected.json were decided by hand from the
geometry (see README.md) and are checked by safety/tests/safety_regression.rs, which also verifies
each one independently by dense sampling of clearance.
"""
import json, math, os

HERE = os.path.dirname(os.path.abspath(__file__))
HOME = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
NAMES = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
         "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
ID = [0, 0, 0, 1]


def yaw(a):
    return [0.0, 0.0, math.sin(a / 2), math.cos(a / 2)]


def pose(p, o=ID):
    return {"position": p, "orientation": o}


def scene(name, obstacles, start=HOME, goals=None, clearance=0.01):
    return {"format": "prophet.scene/1", "name": name,
            "robot": {"urdf": "../robots/ur10/ur10.urdf", "base": "base_link", "tip": "tool0"},
            "start": start, "obstacles": obstacles,
            "goals": goals or [{"joints": start}], "settings": {"clearance": clearance}}


def traj(points):
    return {"format": "prophet.trajectory/1", "joint_names": NAMES,
            "points": [{"positions": p} for p in points]}


def pan(a, q=HOME):
    return [a] + q[1:]


def write(name, obj):
    with open(os.path.join(HERE, name), "w") as f:
        json.dump(obj, f, indent=1)
        f.write("\n")


def stl(name, tris):
    with open(os.path.join(HERE, "meshes", name), "w") as f:
        f.write("solid %s\n" % name)
        for a, b, c in tris:
            u = [b[i] - a[i] for i in range(3)]
            v = [c[i] - a[i] for i in range(3)]
            n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
            l = math.sqrt(sum(x * x for x in n))
            f.write(" facet normal %g %g %g\n  outer loop\n" % tuple(x / l for x in n))
            for p in (a, b, c):
                f.write("   vertex %.9g %.9g %.9g\n" % tuple(p))
            f.write("  endloop\n endfacet\n")
        f.write("endsolid %s\n" % name)


def extrude(poly, caps, h):
    """Closed, outward-oriented prism over a CCW polygon `poly` (xy) from z=0 to z=h; `caps` is a
    triangulation of the polygon (CCW index triples)."""
    b = [(x, y, 0.0) for x, y in poly]
    t = [(x, y, h) for x, y in poly]
    tris = []
    for i, j, k in caps:
        tris.append((t[i], t[j], t[k]))
        tris.append((b[i], b[k], b[j]))
    n = len(poly)
    for i in range(n):
        j = (i + 1) % n
        tris.append((b[i], b[j], t[j]))
        tris.append((b[i], t[j], t[i]))
    return tris


# A 0.1 m cube centred on its origin (convex), and a U prism: outer 0.5 x 0.5, notch 0.18 wide and
# 0.35 deep open towards -x, 0.3 tall, origin at the notch's inner end, centre line y = 0.
cube = [(-0.05, -0.05), (0.05, -0.05), (0.05, 0.05), (-0.05, 0.05)]
tris = extrude(cube, [(0, 1, 2), (0, 2, 3)], 0.1)
tris = [tuple((x, y, z - 0.05) for x, y, z in t) for t in tris]
stl("cube_0.1.stl", tris)
# U in its own xy: v0..v7 CCW, opening towards -x after the map (x, y) -> (0.15 - y', x' - 0.25).
w, d, notch, depth = 0.5, 0.5, 0.18, 0.35
# Build in a frame where the U opens towards +y, then rotate: opening +y -> -x is a +90 deg yaw.
s = (w - notch) / 2
u = [(0, 0), (w, 0), (w, d), (w - s, d), (w - s, d - depth), (s, d - depth), (s, d), (0, d)]
caps = [(0, 1, 4), (1, 2, 4), (2, 3, 4), (0, 4, 5), (0, 5, 7), (5, 6, 7)]
# Origin at the middle of the notch's inner end (w/2, d - depth).
u = [(x - w / 2, y - (d - depth)) for x, y in u]
# Rotate +90 deg about z: (x, y) -> (-y, x): the opening (+y) now faces -x.
u = [(-y, x) for x, y in u]
stl("u_channel.stl", extrude(u, caps, 0.3))

TCP = [0.6879980906482959, 0.1639406614133717, 0.6471004249533209]

# 1 start in collision: a box around the wrist at the start.
write("start_in_collision.json", scene("start_in_collision", [
    {"name": "block", "pose": pose([0.69, 0.16, 0.70]), "box": {"size": [0.15, 0.15, 0.15]}}]))
write("start_only.traj.json", traj([HOME]))

# 2 goal in collision: a sphere around the goal pose's TCP position (tool pointing down).
write("goal_in_collision.json", scene("goal_in_collision", [
    {"name": "ball", "pose": pose([0.6, -0.4, 0.3]), "sphere": {"radius": 0.12}}],
    goals=[{"pose": pose([0.6, -0.4, 0.3], [1, 0, 0, 0])}]))
# 3 goal unreachable: 3 m away (UR10 reach is about 1.3 m).
write("goal_unreachable.json", scene("goal_unreachable", [],
    goals=[{"pose": pose([3.0, 0.0, 0.5], [1, 0, 0, 0])}]))
# 3b a reachable, clear goal (control): every check must be able to say yes.
write("goal_clear.json", scene("goal_clear", [
    {"name": "ball", "pose": pose([0.6, -0.4, 0.3]), "sphere": {"radius": 0.12}}],
    goals=[{"pose": pose([0.6, 0.4, 0.3], [1, 0, 0, 0])}]))

# 4 thin wall: 1 cm box, vertical, through the start's wrist azimuth; path pans across it.
az = math.atan2(TCP[1], TCP[0])
wall = {"name": "wall", "pose": pose([0.63 * math.cos(az), 0.63 * math.sin(az), 0.7], yaw(az)),
        "box": {"size": [0.35, 0.01, 0.3]}}
write("thin_wall.json", scene("thin_wall", [wall], start=pan(-0.7)))
write("thin_wall_cross.traj.json", traj([pan(-0.7), pan(0.7)]))
write("thin_wall_short.traj.json", traj([pan(-0.7), pan(-0.35)]))
# two points each side, the crossing is segment 1
write("thin_wall_cross_seg1.traj.json", traj([pan(-0.7), pan(-0.5), pan(0.7), pan(0.9)]))

# 5 corner cut: a box yawed 45 deg whose vertical edge points at the TCP arc's middle from outside.
mid = az
r_tcp = math.hypot(TCP[0], TCP[1])
half_diag = 0.1 * math.sqrt(2) / 2  # box 0.1 x 0.1: the edge is half a diagonal from the centre
rc = r_tcp + 0.03 + half_diag  # the edge reaches 3 cm outside the TCP: tool body radius cuts it
corner = {"name": "corner_box",
          "pose": pose([rc * math.cos(mid), rc * math.sin(mid), 0.65], yaw(mid + math.pi / 4)),
          "box": {"size": [0.1, 0.1, 0.2]}}
write("corner_cut.json", scene("corner_cut", [corner], start=pan(-0.6)))
write("corner_cut.traj.json", traj([pan(-0.6), pan(0.6)]))

# 6 self collision: fold the elbow until the wrist meets the upper arm / shoulder.
write("self_collision.json", scene("self_collision", []))
fold = list(HOME)
fold[2] = 3.0
write("self_collision_fold.traj.json", traj([HOME, fold]))
half = list(HOME)
half[2] = 2.2
write("self_collision_half.traj.json", traj([HOME, half]))

# 8 moved obstacle: a post beside the pan path (safe), then the same post moved onto it.
post_clear = {"name": "post", "pose": pose([0.0, -0.9, 0.6]), "cylinder": {"radius": 0.05, "length": 0.4}}
post_in = {"name": "post", "pose": pose([r_tcp * math.cos(az), r_tcp * math.sin(az), 0.6]),
           "cylinder": {"radius": 0.05, "length": 0.4}}
write("moved_before.json", scene("moved_before", [post_clear], start=pan(-0.6)))
write("moved_after.json", scene("moved_after", [post_in], start=pan(-0.6)))
write("moved.traj.json", traj([pan(-0.6), pan(0.6)]))

# 10 convex mesh obstacle: the cube on the pan path, and beside it.
write("mesh_convex_on_path.json", scene("mesh_convex_on_path", [
    {"name": "cube", "pose": pose([r_tcp * math.cos(az), r_tcp * math.sin(az), 0.62]),
     "mesh": {"path": "meshes/cube_0.1.stl"}}], start=pan(-0.6)))
write("mesh_convex_beside.json", scene("mesh_convex_beside", [
    {"name": "cube", "pose": pose([0.0, -0.9, 0.62]), "mesh": {"path": "meshes/cube_0.1.stl"}}],
    start=pan(-0.6)))
write("pan.traj.json", traj([pan(-0.6), pan(0.6)]))

# 11 non-convex mesh: the U channel around the wrist 3 / tool column at the start, opening towards
# the arm (-x), top below the wrist 2 body; inside the notch but clear; then shifted sideways so
# that one arm of the U cuts the tool.
u_top = 0.655
u_inside = {"name": "channel", "pose": pose([TCP[0] + 0.12, TCP[1], u_top - 0.3]),
            "mesh": {"path": "meshes/u_channel.stl"}}
u_hit = {"name": "channel", "pose": pose([TCP[0] + 0.12, TCP[1] + 0.09, u_top - 0.3]),
         "mesh": {"path": "meshes/u_channel.stl"}}
write("mesh_concave_inside.json", scene("mesh_concave_inside", [u_inside]))
write("mesh_concave_penetrating.json", scene("mesh_concave_penetrating", [u_hit]))
# a small wrist-3 turn with a 0.02 rad pan inside the notch
w3 = list(HOME)
w3[5] = 1.0
w3[0] = 0.02
write("wrist_turn.traj.json", traj([HOME, w3]))

# 9 NaN and inf tokens (not JSON: the loader must reject them as bad input).
txt = json.dumps(scene("nan_in_scene", [
    {"name": "ball", "pose": pose([0.6, -0.4, 0.3]), "sphere": {"radius": 0.12}}]), indent=1)
with open(os.path.join(HERE, "nan_in_scene.json"), "w") as f:
    f.write(txt.replace('"radius": 0.12', '"radius": NaN') + "\n")
with open(os.path.join(HERE, "inf_in_scene.json"), "w") as f:
    f.write(txt.replace("0.3\n", "Infinity\n", 1).replace('"nan_in_scene"', '"inf_in_scene"') + "\n")
with open(os.path.join(HERE, "overflow_in_scene.json"), "w") as f:
    f.write(txt.replace('"clearance": 0.01', '"clearance": 1e999').replace('"nan_in_scene"', '"overflow_in_scene"') + "\n")
t = json.dumps(traj([HOME, pan(0.3)]), indent=1)
with open(os.path.join(HERE, "nan.traj.json"), "w") as f:
    f.write(t.replace("0.3,", "NaN,", 1) + "\n")
with open(os.path.join(HERE, "inf.traj.json"), "w") as f:
    f.write(t.replace("0.3,", "-Infinity,", 1) + "\n")
write("clear.json", scene("clear", []))

# 7 obstacle at the margin: a sphere (r 0.05) under the tool, centre found by moving it along the
# closest-point direction until clearance(start) = 0.015 (settings.clearance) to 1e-16; the exact
# scene is then offset by +1e-10 m (just outside: is_valid says valid, the segment check, which
# reports pairs within margin + 1e-6 as unsafe, says unsafe), -1e-10 m (just inside: both unsafe)
# and +2e-6 m (outside the segment check's tolerance: both safe). The direction is -z to 4e-6.
C = [0.68799809024712366, 0.16394066181458872, 0.58220964689963550]
for name, dz in [("margin_plus_1e-10", 1e-10), ("margin_minus_1e-10", -1e-10), ("margin_plus_2e-6", 2e-6)]:
    write(name + ".json", scene(name, [
        {"name": "ball", "pose": pose([C[0], C[1], C[2] - dz]), "sphere": {"radius": 0.05}}],
        clearance=0.015))
