#!/usr/bin/env python3
"""A Python client of `prophet serve` over iceoryx2 (PyPI package iceoryx2==0.10.*).

The message structs mirror docs/ipc.md byte for byte with ctypes; iceoryx2 matches them to the
server's types by name (`type_name()`), size and alignment.

    prophet serve --scene scenes/ur10 &
    python3 examples/ipc_client.py --scene ur10_table_medium_demo \
        --joints 0.1,-1.4,1.5,-1.7,-1.57,0 -o demo.traj.json

Writes the trajectory file of `prophet plan` (prophet.trajectory/1) to stdout or `-o`; on an
error status prints {"error": {"kind", "message", "status"}} and exits 1 (no plan) or 2 (bad
request), as `prophet plan` does. `--nan` sends a start containing NaN (to see a typed error).
"""

import argparse
import ctypes
import json
import math
import sys
import time

import iceoryx2 as iox2

MAX_DOF, MAX_GOALS, MAX_UPDATES = 8, 16, 64
NAME_LEN, KIND_LEN, DETAIL_LEN, SOURCE_LEN = 64, 32, 256, 32
POINTS_PER_CHUNK, MAX_CHUNKS = 64, 16
GOAL_POSE, GOAL_JOINTS = 1, 2
KIND_PLAN, KIND_UPDATE, KIND_STATS = 1, 2, 3


def named(name):
    """Class decorator: the iceoryx2 type name shared with the Rust server."""

    def wrap(cls):
        cls.type_name = staticmethod(lambda: name)
        return cls

    return wrap


@named("prophet::Goal")
class Goal(ctypes.Structure):
    _fields_ = [
        ("kind", ctypes.c_uint32),
        ("count", ctypes.c_uint32),
        ("position_tolerance", ctypes.c_double),
        ("orientation_tolerance", ctypes.c_double),
        ("values", ctypes.c_double * MAX_DOF),
    ]


@named("prophet::ObstacleUpdate")
class ObstacleUpdate(ctypes.Structure):
    _fields_ = [
        ("op", ctypes.c_uint32),
        ("shape", ctypes.c_uint32),
        ("name", ctypes.c_char * NAME_LEN),
        ("pose", ctypes.c_double * 7),
        ("dims", ctypes.c_double * 3),
    ]


@named("prophet::Request")
class Request(ctypes.Structure):
    _fields_ = [
        ("version", ctypes.c_uint32),
        ("kind", ctypes.c_uint32),
        ("id", ctypes.c_uint64),
        ("scene", ctypes.c_char * NAME_LEN),
        ("start_count", ctypes.c_uint32),
        ("goal_count", ctypes.c_uint32),
        ("update_count", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("time_limit", ctypes.c_double),
        ("clearance", ctypes.c_double),
        ("seed", ctypes.c_uint64),
        ("start", ctypes.c_double * MAX_DOF),
        ("goals", Goal * MAX_GOALS),
        ("updates", ObstacleUpdate * MAX_UPDATES),
    ]


@named("prophet::TrajectoryPoint")
class TrajectoryPoint(ctypes.Structure):
    _fields_ = [
        ("positions", ctypes.c_double * MAX_DOF),
        ("velocities", ctypes.c_double * MAX_DOF),
        ("accelerations", ctypes.c_double * MAX_DOF),
        ("time_from_start", ctypes.c_double),
    ]


@named("prophet::Timings")
class Timings(ctypes.Structure):
    _fields_ = [
        (n, ctypes.c_double)
        for n in ("validate_us", "ik_us", "path_us", "certify_us", "timing_us", "total_us", "server_us")
    ]


@named("prophet::Stats")
class Stats(ctypes.Structure):
    _fields_ = [(n, ctypes.c_uint64) for n in ("requests", "solved", "no_plan", "rejected", "updates", "internal_errors")] + [
        ("workers", ctypes.c_uint32),
        ("scenes", ctypes.c_uint32),
    ] + [(n, ctypes.c_double) for n in ("latency_p50_us", "latency_p99_us", "latency_max_us", "uptime_s")]


@named("prophet::Response")
class Response(ctypes.Structure):
    _fields_ = [
        ("version", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("id", ctypes.c_uint64),
        ("kind", ctypes.c_uint32),
        ("chunk_index", ctypes.c_uint16),
        ("chunk_count", ctypes.c_uint16),
        ("point_count", ctypes.c_uint32),
        ("chunk_points", ctypes.c_uint32),
        ("first_point", ctypes.c_uint32),
        ("dof", ctypes.c_uint32),
        ("goal_index", ctypes.c_int32),
        ("candidates", ctypes.c_uint32),
        ("waypoints", ctypes.c_uint32),
        ("goal_failures", ctypes.c_uint32),
        ("min_clearance", ctypes.c_double),
        ("duration", ctypes.c_double),
        ("timings", Timings),
        ("stats", Stats),
        ("source", ctypes.c_char * SOURCE_LEN),
        ("error_kind", ctypes.c_char * KIND_LEN),
        ("detail", ctypes.c_char * DETAIL_LEN),
        ("joint_names", (ctypes.c_char * NAME_LEN) * MAX_DOF),
        ("points", TrajectoryPoint * POINTS_PER_CHUNK),
    ]


# The sizes of docs/ipc.md: a mismatch here would make iceoryx2 refuse the service.
assert ctypes.sizeof(Request) == 11320 and ctypes.sizeof(Response) == 13848


class PlanClient:
    """One iceoryx2 client port on the planning service."""

    def __init__(self, service="prophet/plan"):
        self.node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
        self.service = (
            self.node.service_builder(iox2.ServiceName.new(service))
            .request_response(Request, Response)
            .max_active_requests_per_client(4)
            .max_response_buffer_size(MAX_CHUNKS)
            .max_servers(2)
            .max_clients(32)
            .max_nodes(48)
            .open_or_create()
        )
        self.client = self.service.client_builder().create()

    def call(self, request, timeout=10.0):
        """Sends `request`; returns the answer's chunks (copied out of shared memory)."""
        deadline = time.monotonic() + timeout
        pending = self.client.send_copy(request)
        chunks = {}
        while time.monotonic() < deadline:
            response = pending.receive()
            if response is None:
                time.sleep(0.0001)
                continue
            r = Response()
            ctypes.memmove(ctypes.byref(r), response.payload(), ctypes.sizeof(Response))
            response.delete()
            if r.id != request.id:
                raise RuntimeError(f"answer to request {r.id}, expected {request.id}")
            chunks[r.chunk_index] = r
            if len(chunks) == r.chunk_count:
                return [chunks[i] for i in range(r.chunk_count)]
        raise TimeoutError(f"no answer to request {request.id} within {timeout} s")


def plan_request(request_id, scene, joints=(), poses=(), start=None, time_limit=0.0):
    r = Request()
    r.version, r.kind, r.id = 1, KIND_PLAN, request_id
    r.scene = scene.encode()
    if start is not None:
        r.start_count = len(start)
        for i, v in enumerate(start):
            r.start[i] = v
    for kind, values in [(GOAL_POSE, p) for p in poses] + [(GOAL_JOINTS, q) for q in joints]:
        g = r.goals[r.goal_count]
        g.kind, g.count = kind, len(values)
        for i, v in enumerate(values):
            g.values[i] = v
        r.goal_count += 1
    r.time_limit = time_limit
    return r


def trajectory_json(chunks):
    """The trajectory file `prophet plan` writes, from the chunks of a solved answer."""
    head = chunks[0]
    dof = head.dof
    points = [p for c in chunks for p in c.points[: c.chunk_points]]
    t = head.timings
    return {
        "format": "prophet.trajectory/1",
        "joint_names": [head.joint_names[i].value.decode() for i in range(dof)],
        "points": [
            {
                "positions": list(p.positions[:dof]),
                "velocities": list(p.velocities[:dof]),
                "accelerations": list(p.accelerations[:dof]),
                "time_from_start": p.time_from_start,
            }
            for p in points
        ],
        "goal_index": head.goal_index,
        "report": {
            "source": head.source.decode(),
            "min_clearance": head.min_clearance,
            "planning_time_us": t.total_us,
            "stages": {k: getattr(t, k) for k in ("validate_us", "ik_us", "path_us", "certify_us", "timing_us")},
            "duration_s": head.duration,
            "waypoints": head.waypoints,
            "goal_candidates": head.candidates,
            "server_us": t.server_us,
            "request_id": head.id,
        },
    }


def numbers(text):
    return [float(x) for x in text.split(",")]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--service", default="prophet/plan")
    ap.add_argument("--scene", required=True)
    ap.add_argument("--joints", action="append", default=[], type=numbers)
    ap.add_argument("--pose", action="append", default=[], type=numbers)
    ap.add_argument("--start", type=numbers)
    ap.add_argument("--time-limit", type=float, default=0.0)
    ap.add_argument("--id", type=int, default=1)
    ap.add_argument("--nan", action="store_true", help="send a NaN start (malformed on purpose)")
    ap.add_argument("-o", "--output")
    args = ap.parse_args()

    client = PlanClient(args.service)
    start = args.start
    if args.nan:
        start = [math.nan] * 6
    request = plan_request(args.id, args.scene, args.joints, args.pose, start, args.time_limit)
    chunks = client.call(request)
    head = chunks[0]
    if head.status != 0:
        print(json.dumps({"error": {"kind": head.error_kind.decode(), "message": head.detail.decode(), "status": head.status}}))
        print(f"ipc_client.py: {head.error_kind.decode()}: {head.detail.decode()}", file=sys.stderr)
        return 2 if 100 <= head.status < 200 else 1
    text = json.dumps(trajectory_json(chunks), indent=2)
    if args.output:
        with open(args.output, "w") as f:
            f.write(text + "\n")
    else:
        print(text)
    print(
        f"ipc_client.py: request {head.id}: goal {head.goal_index} via {head.source.decode()}, "
        f"{head.point_count} points, {head.duration:.3f} s, server {head.timings.server_us:.0f} us",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
