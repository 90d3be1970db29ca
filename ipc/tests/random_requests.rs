//! Seeded random corruptions of valid requests, the way a buggy or hostile client would send
//! them: one to four fields of a valid request set to values a client could put there (any
//! `u32`, NaN, infinities, huge, tiny and negative numbers, names that are empty, not UTF-8 or
//! fill the whole field).
//!
//! - Validation never panics; what it accepts has finite values, counts within the arrays,
//!   positive tolerances and dimensions, a non-negative clearance and a time limit within the
//!   maximum; what it rejects names a field that was changed (the rest of the request is
//!   valid, so anything else would blame the wrong field).
//! - The server answers each of them once, with its id and never with `internal` (which would be
//!   a bug caught by the worker); a rejection carries the status validation gives. A quarter of
//!   them add, move and remove obstacles with any numbers, so later requests plan in scenes
//!   made that way. Afterwards a plain request is served as before.

use std::sync::Arc;
use std::time::Duration;

use prophet_ipc::client::{Client, ClientSettings};
use prophet_ipc::decode::{decode, Decoded, RequestError, Update, MAX_TIME_LIMIT_S};
use prophet_ipc::messages::*;
use prophet_ipc::server::{DefaultPlanners, ServerHandle, ServerSettings};
use prophet_ipc::SceneRegistry;
use prophet_safety::scene::{GoalTarget, Scene};
use prophet_safety::shape::ShapeSpec;
use prophet_safety::CollisionWorld;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SCENE: &str = "ur10_table_medium_demo";

fn scene_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes/ur10/ur10_table_medium_demo.json")
}

/// A valid plan request: the start, a pose goal and a joint goal near the start, a short
/// budget. The unused goal and update slots hold valid entries too, so that a larger count
/// reaches valid data as often as the empty slots.
fn base(id: u64, start: &[f64]) -> Request {
    let mut r = Request::plan(id, SCENE);
    r.time_limit = 0.02;
    assert!(r.set_start(start));
    assert!(r.push_goal(Goal::pose([0.6, 0.1, 0.4, 1.0, 0.0, 0.0, 0.0])));
    let mut q = start.to_vec();
    q[0] += 0.05;
    assert!(r.push_goal(Goal::joints(&q).unwrap()));
    for g in r.goals[2..MAX_GOALS / 2].iter_mut() {
        *g = Goal::joints(&q).unwrap();
    }
    for (i, u) in r.updates[..MAX_UPDATES / 2].iter_mut().enumerate() {
        *u = ObstacleUpdate {
            op: if i % 2 == 0 { OP_ADD } else { OP_REMOVE },
            shape: SHAPE_BOX,
            name: fixed_str("random_probe"),
            pose: [8.0, 8.0, 8.0, 0.0, 0.0, 0.0, 1.0],
            dims: [0.1, 0.2, 0.3],
        };
    }
    r
}

/// A number a client could write into an `f64` field. `budget` caps the valid positive values
/// drawn for a time limit (the server test keeps its plans short).
fn float(rng: &mut impl Rng, budget: f64) -> f64 {
    match rng.random_range(0..14) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 0.0,
        4 => -0.0,
        5 => f64::MAX,
        6 => -1e300,
        7 => 1e300,
        8 => 5e-324,
        9 => -1.0,
        10 => f64::from_bits(rng.random()),
        11 => rng.random_range(0.0..budget),
        12 => MAX_TIME_LIMIT_S + 1e-9,
        _ => rng.random_range(-10.0..10.0),
    }
}

fn word(rng: &mut impl Rng, small: u32) -> u32 {
    match rng.random_range(0..4) {
        0 => u32::MAX,
        1 => rng.random(),
        _ => rng.random_range(0..=small),
    }
}

fn name(rng: &mut impl Rng) -> [u8; NAME_LEN] {
    match rng.random_range(0..6) {
        0 => [0; NAME_LEN],
        1 => [0xff; NAME_LEN],
        2 => [b'a'; NAME_LEN],
        3 => fixed_str("no_such_scene"),
        4 => {
            // A multi-byte character cut by the end of the field.
            let mut b = [b'x'; NAME_LEN];
            b[NAME_LEN - 1] = 0xc3;
            b
        }
        _ => {
            let mut b = [0u8; NAME_LEN];
            rng.fill_bytes(&mut b);
            b
        }
    }
}

/// Changes one field of `r` and returns the prefixes of the error fields it may be blamed
/// under.
fn corrupt(rng: &mut impl Rng, r: &mut Request, budget: f64) -> Vec<String> {
    let g = rng.random_range(0..MAX_GOALS);
    let u = rng.random_range(0..MAX_UPDATES);
    let v = |s: &str| vec![s.to_string()];
    match rng.random_range(0..18) {
        0 => {
            r.version = word(rng, 3);
            v("version")
        }
        1 => {
            r.kind = word(rng, 4);
            v("kind")
        }
        2 => {
            r.scene = name(rng);
            v("scene")
        }
        3 => {
            r.start_count = word(rng, MAX_DOF as u32 + 2);
            vec!["start_count".into(), "start".into()]
        }
        4 => {
            r.start[rng.random_range(0..MAX_DOF)] = float(rng, budget);
            v("start")
        }
        5 => {
            r.goal_count = word(rng, MAX_GOALS as u32 + 1);
            vec!["goal_count".into(), "goals[".into()]
        }
        6 => {
            r.goals[g].kind = word(rng, 3);
            vec![format!("goals[{g}].")]
        }
        7 => {
            r.goals[g].count = word(rng, MAX_DOF as u32 + 1);
            vec![format!("goals[{g}].")]
        }
        8 => {
            r.goals[g].position_tolerance = float(rng, budget);
            vec![format!("goals[{g}].")]
        }
        9 => {
            r.goals[g].orientation_tolerance = float(rng, budget);
            vec![format!("goals[{g}].")]
        }
        10 => {
            r.goals[g].values[rng.random_range(0..MAX_DOF)] = float(rng, budget);
            vec![format!("goals[{g}].")]
        }
        11 => {
            r.update_count = word(rng, MAX_UPDATES as u32 + 1);
            vec!["update_count".into(), "updates[".into()]
        }
        12 => {
            let x = &mut r.updates[u];
            match rng.random_range(0..5) {
                0 => x.op = word(rng, 4),
                1 => x.shape = word(rng, 5),
                2 => x.name = name(rng),
                3 => x.pose[rng.random_range(0..7)] = float(rng, budget),
                _ => x.dims[rng.random_range(0..3)] = float(rng, budget),
            }
            vec![format!("updates[{u}].")]
        }
        13 => {
            r.time_limit = float(rng, budget);
            v("time_limit")
        }
        14 => {
            r.clearance = float(rng, budget);
            v("clearance")
        }
        15 => {
            r.flags = word(rng, 3);
            vec!["flags".into(), "clearance".into()]
        }
        16 => {
            r.seed = rng.random();
            Vec::new()
        }
        _ => {
            r.id = rng.random();
            Vec::new()
        }
    }
}

/// Makes `r` an update request (or, half the time, a plan request with updates) adding,
/// moving and removing obstacles from a small pool of names, with any numbers in their poses
/// and dimensions; valid ones change the scene that later requests plan in.
fn scene_updates(rng: &mut impl Rng, r: &mut Request) {
    if rng.random_bool(0.5) {
        r.kind = RequestKind::Update as u32;
    }
    r.update_count = rng.random_range(1..=3);
    for u in r.updates[..r.update_count as usize].iter_mut() {
        u.op = rng.random_range(OP_ADD..=OP_REMOVE);
        u.shape = rng.random_range(SHAPE_BOX..=SHAPE_CAPSULE);
        u.name = fixed_str(["random_a", "random_b", "random_c"][rng.random_range(0..3)]);
        for x in u.pose[..3].iter_mut().chain(u.dims.iter_mut()) {
            *x = if rng.random_bool(0.5) {
                float(rng, 0.05)
            } else {
                rng.random_range(0.0..1.5)
            };
        }
        if rng.random_bool(0.2) {
            u.pose[3 + rng.random_range(0..4)] = float(rng, 0.05);
        }
    }
}

/// The request's field an error blames, as named in `docs/ipc.md`.
fn blamed(e: &RequestError) -> String {
    match e {
        RequestError::BadVersion { .. } => "version".into(),
        RequestError::NoGoals => "goal_count".into(),
        RequestError::UnknownScene { .. } => "scene".into(),
        RequestError::BadUpdate { index, .. } => format!("updates[{index}]."),
        RequestError::UnknownKind { field, .. }
        | RequestError::CountOutOfRange { field, .. }
        | RequestError::NotFinite { field, .. }
        | RequestError::NonUnitQuaternion { field, .. }
        | RequestError::WrongJointCount { field, .. }
        | RequestError::BadName { field, .. }
        | RequestError::BadValue { field, .. } => field.clone(),
        other => panic!("an error this test does not know: {other:?}"),
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn shape_is_valid(s: &ShapeSpec) -> bool {
    let pos = |x: &f64| x.is_finite() && *x > 0.0;
    match s {
        ShapeSpec::Box { size } => size.iter().all(pos),
        ShapeSpec::Sphere { radius } => pos(radius),
        ShapeSpec::Cylinder { radius, length } => pos(radius) && pos(length),
        ShapeSpec::Capsule { radius, length } => {
            pos(radius) && length.is_finite() && *length >= 0.0
        }
        other => panic!("the wire format has no mesh updates: {other:?}"),
    }
}

/// What validation accepted obeys the documented ranges, and matches the wire fields.
fn check_accepted(r: &Request, d: &Decoded) {
    assert_eq!(d.kind as u32, r.kind);
    assert_eq!(d.id, r.id);
    if d.kind == RequestKind::Stats {
        return;
    }
    assert!(!d.scene.is_empty());
    assert_eq!(Some(d.scene.as_str()), read_str(&r.scene));
    assert_eq!(d.updates.len(), r.update_count as usize);
    for u in &d.updates {
        let pose = match u {
            Update::Add { pose, shape, .. } => {
                assert!(shape_is_valid(shape), "{shape:?}");
                Some(pose)
            }
            Update::Move { pose, .. } => Some(pose),
            Update::Remove { .. } => None,
        };
        if let Some(p) = pose {
            assert!(finite(p.translation.vector.as_slice()));
            assert!((p.rotation.into_inner().norm() - 1.0).abs() < 1e-9);
        }
    }
    if d.kind == RequestKind::Update {
        return;
    }
    match &d.start {
        Some(q) => {
            assert_eq!(q.len(), r.start_count as usize);
            assert!(finite(q));
        }
        None => assert_eq!(r.start_count, 0),
    }
    assert!(!d.goals.is_empty());
    assert_eq!(d.goals.len(), r.goal_count as usize);
    for g in &d.goals {
        for t in [g.position_tolerance, g.orientation_tolerance] {
            assert!(t.is_finite() && t > 0.0, "tolerance {t}");
        }
        match &g.target {
            GoalTarget::Pose(p) => {
                assert!(finite(p.translation.vector.as_slice()));
                assert!((p.rotation.into_inner().norm() - 1.0).abs() < 1e-9);
            }
            GoalTarget::Joints(q) => assert!(q.len() <= MAX_DOF && finite(q)),
        }
    }
    if let Some(t) = d.time_limit {
        assert!(t > Duration::ZERO, "time limit {t:?} from {}", r.time_limit);
        assert!(t.as_secs_f64() <= MAX_TIME_LIMIT_S);
    }
    if let Some(c) = d.clearance {
        assert!(c.is_finite() && c >= 0.0);
    }
}

#[test]
fn validation_accepts_only_documented_ranges_and_blames_a_changed_field_over_20000_seeded_requests()
{
    let start = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0];
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0007);
    let (mut accepted, mut rejected) = (0, std::collections::BTreeMap::new());
    for i in 0..20_000u64 {
        let mut r = base(i, &start);
        let mut changed = Vec::new();
        for _ in 0..rng.random_range(1..=4) {
            changed.extend(corrupt(&mut rng, &mut r, MAX_TIME_LIMIT_S));
        }
        match decode(&r) {
            Ok(d) => {
                check_accepted(&r, &d);
                accepted += 1;
            }
            Err(e) => {
                let field = blamed(&e);
                assert!(
                    changed.iter().any(|c| field.starts_with(c.as_str())),
                    "case {i}: {e} blames {field:?}, but the changed fields were {changed:?}"
                );
                *rejected.entry(e.kind()).or_insert(0) += 1;
            }
        }
    }
    println!("accepted {accepted}, rejected by kind {rejected:?}");
    // Both outcomes, and every kind of rejection validation can give, occur in the set.
    assert!(accepted > 1000, "accepted {accepted}");
    for kind in [
        "bad_version",
        "unknown_kind",
        "count_out_of_range",
        "not_finite",
        "non_unit_quaternion",
        "bad_name",
        "bad_value",
        "no_goals",
    ] {
        assert!(
            rejected.get(kind).copied().unwrap_or(0) > 20,
            "{kind}: {rejected:?}"
        );
    }
}

#[test]
fn the_server_answers_5000_seeded_corrupted_requests_once_each_with_typed_statuses_and_keeps_serving(
) {
    let service = format!("prophet-test/random/{}", std::process::id());
    let registry = Arc::new(SceneRegistry::load(&scene_path()).unwrap());
    let server = ServerHandle::spawn(
        ServerSettings {
            service: service.clone(),
            workers: 2,
            ..Default::default()
        },
        registry,
        Arc::new(DefaultPlanners),
    )
    .unwrap();
    let scene = Scene::from_file(scene_path()).unwrap();
    let self_clearance_limit = CollisionWorld::from_scene(&scene)
        .unwrap()
        .self_clearance_limit();
    let start = scene.start;
    let mut above_limit = 0;
    let mut client = Client::connect(ClientSettings {
        service,
        timeout: Duration::from_secs(120),
        ..Default::default()
    })
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0008);
    let n = 5_000u64;
    let mut statuses = std::collections::BTreeMap::new();
    let mut ids = std::collections::HashSet::new();
    for i in 0..n {
        let mut r = base(i, &start);
        if i % 4 == 0 {
            scene_updates(&mut rng, &mut r);
        } else {
            for _ in 0..rng.random_range(1..=4) {
                corrupt(&mut rng, &mut r, 0.05);
            }
        }
        // Ids stay distinct (a corrupted id is kept but for its low bits).
        r.id = (r.id << 12) | i;
        assert!(ids.insert(r.id));
        let reply = client.call(&r).unwrap();
        assert_eq!(reply.id, r.id, "request {i}");
        assert_ne!(
            reply.status,
            Status::Internal,
            "request {i}: {}",
            reply.detail
        );
        match decode(&r) {
            Err(e) => assert_eq!(reply.status, e.status(), "request {i}: {}", reply.detail),
            Ok(d) => {
                // A plan may ask for more clearance than the scene certifies between the
                // robot's own links: refused, naming the clearance.
                let above = d.kind == RequestKind::Plan
                    && d.clearance.is_some_and(|c| c > self_clearance_limit);
                assert!(
                    reply.status.exit_code() < 2
                        || matches!(
                            reply.status,
                            Status::UnknownScene | Status::WrongJointCount | Status::BadUpdate
                        )
                        || (above
                            && reply.status == Status::BadValue
                            && reply.detail.starts_with("clearance: ")),
                    "request {i} ({d:?}) is valid, answered {:?}: {}",
                    reply.status,
                    reply.detail
                );
                if reply.status == Status::BadValue {
                    above_limit += 1;
                }
            }
        }
        if reply.status == Status::Ok && r.kind == RequestKind::Plan as u32 {
            assert!(!reply.points.is_empty());
        }
        *statuses.entry(reply.status.kind()).or_insert(0) += 1;
    }
    println!("answers by status: {statuses:?}; {above_limit} above the self-clearance limit");
    assert!(above_limit > 0, "{above_limit} clearances above the limit");
    assert!(
        statuses.get("ok").copied().unwrap_or(0) > 100,
        "{statuses:?}"
    );

    // A plain request after all of them: the trivial one, answered as ever once the random
    // obstacles are gone (each removed on its own: a missing one refuses its whole request).
    for name in ["random_a", "random_b", "random_c"] {
        let mut r = Request {
            kind: RequestKind::Update as u32,
            ..Request::plan(u64::MAX - 1, SCENE)
        };
        r.push_update(ObstacleUpdate {
            op: OP_REMOVE,
            name: fixed_str(name),
            ..ObstacleUpdate::EMPTY
        });
        let status = client.call(&r).unwrap().status;
        assert!(
            matches!(status, Status::Ok | Status::BadUpdate),
            "{status:?}"
        );
    }
    let mut r = Request::plan(u64::MAX, SCENE);
    r.push_goal(Goal::joints(&start).unwrap());
    let t = client.plan(&r).unwrap();
    assert_eq!(t.id, u64::MAX);
    assert_eq!(t.points.len(), 1);
    let stats = server.stop();
    assert_eq!(stats.requests, n + 4);
    assert_eq!(stats.internal_errors, 0);
}
