/* prophet's planning-service messages for C and C++ clients: the wire structs of docs/ipc.md
 * (protocol version 1), to use as the payload types of an iceoryx2 request-response service
 * (`prophet/plan` by default; payload type names "prophet::Request" and "prophet::Response").
 *
 * Little-endian, every field naturally aligned, every gap an explicit field: no packing
 * pragmas needed. Every size and offset below is checked against the Rust structs by
 * ipc/tests/c_header.rs, which compiles this header with the system C compiler.
 * Strings are UTF-8, NUL-padded (a string that fills its array has no NUL). Quaternions are
 * [x, y, z, w]. Metres, radians, seconds. */
#ifndef PROPHET_IPC_H
#define PROPHET_IPC_H

#include <stdint.h>

#define PROPHET_PROTOCOL_VERSION 1u
#define PROPHET_MAX_DOF 8
#define PROPHET_MAX_GOALS 16
#define PROPHET_MAX_UPDATES 64
#define PROPHET_NAME_LEN 64
#define PROPHET_KIND_LEN 32
#define PROPHET_DETAIL_LEN 256
#define PROPHET_SOURCE_LEN 32
#define PROPHET_POINTS_PER_CHUNK 64
#define PROPHET_MAX_CHUNKS 16

/* Request.kind */
#define PROPHET_REQUEST_PLAN 1u
#define PROPHET_REQUEST_UPDATE 2u
#define PROPHET_REQUEST_STATS 3u
/* Goal.kind */
#define PROPHET_GOAL_POSE 1u
#define PROPHET_GOAL_JOINTS 2u
/* ObstacleUpdate.op */
#define PROPHET_OP_ADD 1u
#define PROPHET_OP_MOVE 2u
#define PROPHET_OP_REMOVE 3u
/* ObstacleUpdate.shape (cylinders and capsules along local z) */
#define PROPHET_SHAPE_BOX 1u
#define PROPHET_SHAPE_SPHERE 2u
#define PROPHET_SHAPE_CYLINDER 3u
#define PROPHET_SHAPE_CAPSULE 4u
/* Request.flags */
#define PROPHET_FLAG_CLEARANCE 1u

/* Response.status (docs/ipc.md, "Status codes") */
#define PROPHET_STATUS_OK 0u
#define PROPHET_STATUS_INVALID_START 1u
#define PROPHET_STATUS_INVALID_GOAL 2u
#define PROPHET_STATUS_NO_PATH 3u
#define PROPHET_STATUS_TRAJECTORY_TOO_LONG 4u
#define PROPHET_STATUS_BAD_VERSION 100u
#define PROPHET_STATUS_UNKNOWN_KIND 101u
#define PROPHET_STATUS_COUNT_OUT_OF_RANGE 102u
#define PROPHET_STATUS_NOT_FINITE 103u
#define PROPHET_STATUS_NON_UNIT_QUATERNION 104u
#define PROPHET_STATUS_UNKNOWN_SCENE 105u
#define PROPHET_STATUS_WRONG_JOINT_COUNT 106u
#define PROPHET_STATUS_BAD_NAME 107u
#define PROPHET_STATUS_BAD_VALUE 108u
#define PROPHET_STATUS_NO_GOALS 109u
#define PROPHET_STATUS_BAD_UPDATE 110u
#define PROPHET_STATUS_INTERNAL 200u

/* Response.goal_failures, goal i: (goal_failures >> (2 * i)) & 3 */
#define PROPHET_GOAL_FAILURE_NONE 0u
#define PROPHET_GOAL_FAILURE_UNREACHABLE 1u
#define PROPHET_GOAL_FAILURE_IN_COLLISION 2u
#define PROPHET_GOAL_FAILURE_INVALID 3u

typedef struct prophet_Goal {
    uint32_t kind;                 /* PROPHET_GOAL_POSE or PROPHET_GOAL_JOINTS */
    uint32_t count;                /* 7 for a pose, the joint count for joints */
    double position_tolerance;     /* metres; 0 = 1e-3 */
    double orientation_tolerance;  /* radians; 0 = 1e-2 */
    double values[PROPHET_MAX_DOF]; /* [x, y, z, qx, qy, qz, qw] or joint values */
} prophet_Goal;

typedef struct prophet_ObstacleUpdate {
    uint32_t op;                   /* PROPHET_OP_* */
    uint32_t shape;                /* add only: PROPHET_SHAPE_* */
    uint8_t name[PROPHET_NAME_LEN];
    double pose[7];                /* add, move: world pose [x, y, z, qx, qy, qz, qw] */
    double dims[3];                /* box x, y, z; sphere r; cylinder / capsule r, length */
} prophet_ObstacleUpdate;

typedef struct prophet_Request {
    uint32_t version;              /* PROPHET_PROTOCOL_VERSION */
    uint32_t kind;                 /* PROPHET_REQUEST_* */
    uint64_t id;                   /* repeated in every response */
    uint8_t scene[PROPHET_NAME_LEN];
    uint32_t start_count;          /* 0 = the scene's start */
    uint32_t goal_count;
    uint32_t update_count;
    uint32_t flags;                /* PROPHET_FLAG_CLEARANCE; other bits 0 */
    double time_limit;             /* seconds, [1e-9, 60]; 0 = server default */
    double clearance;              /* metres, with PROPHET_FLAG_CLEARANCE */
    uint64_t seed;
    double start[PROPHET_MAX_DOF];
    prophet_Goal goals[PROPHET_MAX_GOALS];
    prophet_ObstacleUpdate updates[PROPHET_MAX_UPDATES];
} prophet_Request;

typedef struct prophet_TrajectoryPoint {
    double positions[PROPHET_MAX_DOF];
    double velocities[PROPHET_MAX_DOF];
    double accelerations[PROPHET_MAX_DOF];
    double time_from_start;
} prophet_TrajectoryPoint;

typedef struct prophet_Timings {
    double validate_us;
    double ik_us;
    double path_us;
    double certify_us;
    double timing_us;
    double total_us;
    double server_us;
} prophet_Timings;

typedef struct prophet_Stats {
    uint64_t requests;
    uint64_t solved;
    uint64_t no_plan;
    uint64_t rejected;
    uint64_t updates;
    uint64_t internal_errors;
    uint32_t workers;
    uint32_t scenes;
    double latency_p50_us;
    double latency_p99_us;
    double latency_max_us;
    double uptime_s;
} prophet_Stats;

typedef struct prophet_Response {
    uint32_t version;
    uint32_t status;               /* PROPHET_STATUS_* */
    uint64_t id;
    uint32_t kind;
    uint16_t chunk_index;
    uint16_t chunk_count;
    uint32_t point_count;
    uint32_t chunk_points;
    uint32_t first_point;
    uint32_t dof;
    int32_t goal_index;            /* -1 when none */
    uint32_t candidates;
    uint32_t waypoints;
    uint32_t goal_failures;        /* status 2 only: PROPHET_GOAL_FAILURE_*, 2 bits per goal */
    double min_clearance;          /* NaN when not solved */
    double duration;
    prophet_Timings timings;
    prophet_Stats stats;           /* stats requests only */
    uint8_t source[PROPHET_SOURCE_LEN];
    uint8_t error_kind[PROPHET_KIND_LEN];
    uint8_t detail[PROPHET_DETAIL_LEN];
    uint8_t joint_names[PROPHET_MAX_DOF][PROPHET_NAME_LEN];
    prophet_TrajectoryPoint points[PROPHET_POINTS_PER_CHUNK];
} prophet_Response;

#endif /* PROPHET_IPC_H */
