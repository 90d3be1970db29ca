#!/usr/bin/env python3
"""Independent forward-kinematics reference vectors, computed with Pinocchio.

For each robot: 101 configurations of the base->tip chain (case 0 is all zeros,
cases 1..100 are drawn uniformly within the URDF position limits with a fixed
seed) and, for each, the pose of every URDF <link> expressed in the chain's
base link frame. Joints not on the chain (e.g. the Panda fingers) stay at 0.

Output: ik/tests/data/fk_reference_<robot>.json (paths relative to repo root).
Run from anywhere:  python3 tools/reference/fk_reference.py
"""

import json
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

SEED = 20240611
N_RANDOM = 100

REPO = Path(__file__).resolve().parents[2]
OUT_DIR = REPO / "ik" / "tests" / "data"

ROBOTS = [
    # name, urdf (relative to repo root), base link, tip link, expected tip position at q=0
    ("ur10", "scenes/robots/ur10/ur10.urdf", "base_link", "tool0", (1.1843, 0.25614, 0.0116)),
    ("ur5", "scenes/robots/ur5/ur5.urdf", "base_link", "tool0", (0.81725, 0.19145, -0.00549)),
    ("panda", "scenes/robots/panda/panda.urdf", "panda_link0", "panda_hand_tcp", (0.088, 0.0, 0.8226)),
]
SANITY_TOL = 1e-3  # metres; the expected values above are given to ~4-5 digits

ACTUATED_TYPES = ("revolute", "continuous", "prismatic")


def parse_urdf(path):
    """Links in document order, and joints keyed by child link."""
    root = ET.parse(path).getroot()
    links = [l.get("name") for l in root.findall("link")]
    joints_by_child = {}
    for j in root.findall("joint"):  # only direct children: skips <transmission><joint>
        lim = j.find("limit")
        joints_by_child[j.find("child").get("link")] = {
            "name": j.get("name"),
            "type": j.get("type"),
            "parent": j.find("parent").get("link"),
            "lower": float(lim.get("lower", "nan")) if lim is not None else math.nan,
            "upper": float(lim.get("upper", "nan")) if lim is not None else math.nan,
            "mimic": j.find("mimic") is not None,
        }
    return links, joints_by_child


def chain_joints(joints_by_child, base, tip):
    """Actuated joints on the path base -> tip, in base-to-tip order."""
    path = []
    link = tip
    while link != base:
        if link not in joints_by_child:
            raise SystemExit(f"{tip} is not below {base}")
        j = joints_by_child[link]
        path.append(j)
        link = j["parent"]
    path.reverse()
    chain = [j for j in path if j["type"] in ACTUATED_TYPES]
    for j in chain:
        if j["mimic"]:
            raise SystemExit(f"mimic joint {j['name']} on the chain is not supported")
    return chain


def set_joint(model, q, name, value):
    jmodel = model.joints[model.getJointId(name)]
    if jmodel.nq == 1:
        q[jmodel.idx_q] = value
    elif jmodel.nq == 2:  # continuous joints are (cos, sin) in Pinocchio
        q[jmodel.idx_q] = math.cos(value)
        q[jmodel.idx_q + 1] = math.sin(value)
    else:
        raise SystemExit(f"unexpected nq={jmodel.nq} for {name}")


def xyzw(rotation):
    c = pin.Quaternion(rotation).coeffs()  # Eigen coeffs(): x, y, z, w
    return [float(c[0]), float(c[1]), float(c[2]), float(c[3])]


def check_quaternion_order():
    # A +90 degree rotation about z must be (x, y, z, w) = (0, 0, s, s), s = sqrt(1/2).
    r = pin.utils.rotate("z", math.pi / 2)
    q = xyzw(r)
    s = math.sqrt(0.5)
    assert np.allclose(q, [0, 0, s, s], atol=1e-12), q


def make(name, urdf_rel, base, tip, expected_tip, rng):
    urdf = REPO / urdf_rel
    links, joints_by_child = parse_urdf(urdf)
    chain = chain_joints(joints_by_child, base, tip)

    model = pin.buildModelFromUrdf(str(urdf))  # kinematics only, no geometry
    data = model.createData()

    frame_ids = {}
    for link in links:
        if not model.existFrame(link, pin.BODY):
            raise SystemExit(f"{name}: link {link} has no BODY frame in Pinocchio")
        frame_ids[link] = model.getFrameId(link, pin.BODY)

    for j in chain:
        jid = model.getJointId(j["name"])
        assert jid < model.njoints, j["name"]
        if j["type"] != "continuous":
            lo = model.lowerPositionLimit[model.joints[jid].idx_q]
            hi = model.upperPositionLimit[model.joints[jid].idx_q]
            assert (lo, hi) == (j["lower"], j["upper"]), (j["name"], lo, hi, j)

    lowers = np.array([j["lower"] if j["type"] != "continuous" else -math.pi for j in chain])
    uppers = np.array([j["upper"] if j["type"] != "continuous" else math.pi for j in chain])
    configs = [np.zeros(len(chain))] + [rng.uniform(lowers, uppers) for _ in range(N_RANDOM)]

    cases = []
    for qc in configs:
        q = pin.neutral(model)  # every joint at 0 (off-chain joints stay there)
        for j, v in zip(chain, qc):
            set_joint(model, q, j["name"], float(v))
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        base_inv = data.oMf[frame_ids[base]].inverse()
        poses = {}
        for link in links:
            m = base_inv * data.oMf[frame_ids[link]]
            poses[link] = {
                "position": [float(x) for x in m.translation],
                "orientation": xyzw(m.rotation),
            }
        cases.append({"q": [float(v) for v in qc], "links": poses})

    tip0 = np.array(cases[0]["links"][tip]["position"])
    err = float(np.max(np.abs(tip0 - np.array(expected_tip))))
    print(f"{name}: q=0 {tip} at ({tip0[0]:.6f}, {tip0[1]:.6f}, {tip0[2]:.6f}), "
          f"expected {expected_tip}, max |diff| {err:.2e}")
    if err > SANITY_TOL:
        raise SystemExit(f"{name}: zero-configuration sanity check failed")

    doc = {
        "generator": f"pinocchio {pin.__version__} via tools/reference/fk_reference.py",
        "seed": SEED,
        "urdf": urdf_rel,
        "base": base,
        "tip": tip,
        "joint_names": [j["name"] for j in chain],
        "cases": cases,
    }
    out = OUT_DIR / f"fk_reference_{name}.json"
    # One case per line: diff-friendly and still plain JSON with full float precision.
    head = json.dumps({k: v for k, v in doc.items() if k != "cases"})[:-1]
    body = ",\n".join(json.dumps(c) for c in cases)
    out.write_text(head + ', "cases": [\n' + body + "\n]}\n")
    assert json.loads(out.read_text()) == doc
    print(f"  wrote {out.relative_to(REPO)}: {len(cases)} cases, {len(links)} links, "
          f"joints {doc['joint_names']}")


def main():
    check_quaternion_order()
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)  # one stream, robots drawn in the order listed
    for robot in ROBOTS:
        make(*robot, rng)
    return 0


if __name__ == "__main__":
    sys.exit(main())
