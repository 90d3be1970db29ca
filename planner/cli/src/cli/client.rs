//! `prophet client`: one request to `prophet serve` (docs/ipc.md). Plans print or write the
//! trajectory file of `prophet plan`, with the same summary and exit codes.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use prophet_ipc::client::{Client, ClientError, ClientSettings, MAX_TIMEOUT};
use prophet_ipc::messages::{
    fixed_str, Goal, GoalFailureKind, ObstacleUpdate, Request, Status, MAX_GOALS, OP_ADD, OP_MOVE,
    OP_REMOVE, SHAPE_BOX, SHAPE_CAPSULE, SHAPE_CYLINDER, SHAPE_SPHERE,
};
use prophet_ipc::DEFAULT_SERVICE;
use serde_json::{json, Value};

use super::common::{parse_numbers, print_json, seconds, CliError};

/// Sends a plan, update or stats request to a running `prophet serve`.
#[derive(Debug, clap::Args)]
pub struct ClientArgs {
    /// iceoryx2 service name.
    #[arg(long, default_value = DEFAULT_SERVICE)]
    pub service: String,
    /// Scene name (the scene file's `name`).
    #[arg(long, required_unless_present = "stats")]
    pub scene: Option<String>,
    /// A TCP pose goal x,y,z,qx,qy,qz,qw (repeatable; poses come before joint goals).
    #[arg(long, allow_hyphen_values = true)]
    pub pose: Vec<String>,
    /// A joint goal q1,q2,... (repeatable).
    #[arg(long, allow_hyphen_values = true)]
    pub joints: Vec<String>,
    /// Start configuration (default: the scene's).
    #[arg(long, allow_hyphen_values = true)]
    pub start: Option<String>,
    /// Planning budget in seconds (default: the server's, 1 s).
    #[arg(long, allow_hyphen_values = true)]
    pub time_limit: Option<f64>,
    /// Seed of the planner's random choices.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Seconds to wait for the answer, resends to a restarting server included.
    #[arg(long, default_value_t = 10.0, allow_hyphen_values = true)]
    pub timeout: f64,
    /// Write the trajectory here instead of stdout.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Apply the obstacle updates of this file (prophet.update/1) to the scene instead of planning.
    #[arg(long, conflicts_with_all = ["pose", "joints", "start", "output"])]
    pub update: Option<PathBuf>,
    /// Print the server's statistics.
    #[arg(long, conflicts_with_all = ["pose", "joints", "update"])]
    pub stats: bool,
    /// Request id (default: this process's id).
    #[arg(long)]
    pub id: Option<u64>,
    /// Send N plan requests one after another (ids ID, ID+1, ...) and print one JSON line per
    /// answer (the trajectory, or {"error": ..., "id": ...}): a load generator.
    #[arg(long, default_value_t = 1)]
    pub repeat: u64,
    /// With --repeat: add a seeded uniform offset in [-R, R] rad to every joint-goal value of
    /// request i (seed: --seed + i), so that the requests differ.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub vary: f64,
}

/// `goals`: how many goals the request had (the reasons of `invalid_goal` are listed for them,
/// as `prophet plan` lists them; the wire carries the reason, the detail text the rest).
fn client_error(e: ClientError, goals: usize) -> CliError {
    let detail = match &e {
        ClientError::Rejected {
            status: Status::InvalidGoal,
            goal_failures,
            ..
        } => json!({
            "status": Status::InvalidGoal as u32,
            "goals": (0..goals.min(MAX_GOALS))
                .map(|g| json!({"reason": GoalFailureKind::of(*goal_failures, g).map(GoalFailureKind::kind)}))
                .collect::<Vec<_>>(),
        }),
        ClientError::Rejected { status, .. } => json!({"status": *status as u32}),
        _ => Value::Null,
    };
    let message = match &e {
        ClientError::Rejected { detail, .. } => detail.clone(),
        other => other.to_string(),
    };
    let err = if e.exit_code() == 2 {
        CliError::bad_input(e.kind(), message)
    } else {
        CliError::no_answer(e.kind(), message)
    };
    err.with_detail(detail)
}

fn pose_array(field: &str, v: &Value) -> Result<[f64; 7], CliError> {
    let bad = || {
        CliError::bad_input(
            "bad_update",
            format!("{field}: expected {{\"position\": [x, y, z], \"orientation\": [x, y, z, w]}}"),
        )
    };
    let p = v
        .get("position")
        .and_then(Value::as_array)
        .ok_or_else(bad)?;
    let o = v
        .get("orientation")
        .and_then(Value::as_array)
        .ok_or_else(bad)?;
    if p.len() != 3 || o.len() != 4 {
        return Err(bad());
    }
    let mut out = [0.0; 7];
    for (dst, x) in out.iter_mut().zip(p.iter().chain(o)) {
        *dst = x.as_f64().ok_or_else(bad)?;
    }
    Ok(out)
}

fn number(field: &str, v: Option<&Value>) -> Result<f64, CliError> {
    v.and_then(Value::as_f64)
        .ok_or_else(|| CliError::bad_input("bad_update", format!("{field}: expected a number")))
}

/// Reads a `prophet.update/1` file into wire updates (validated again by the server).
pub fn read_updates(path: &Path) -> Result<Vec<ObstacleUpdate>, CliError> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        CliError::bad_input("unreadable_update", format!("{}: {e}", path.display()))
    })?;
    let v: Value = serde_json::from_str(&text).map_err(|e| {
        CliError::bad_input(
            "bad_update",
            format!("{}: invalid JSON: {e}", path.display()),
        )
    })?;
    if v.get("format").and_then(Value::as_str) != Some("prophet.update/1") {
        return Err(CliError::bad_input(
            "bad_update",
            format!("{}: `format` must be \"prophet.update/1\"", path.display()),
        ));
    }
    let list = v.get("updates").and_then(Value::as_array).ok_or_else(|| {
        CliError::bad_input(
            "bad_update",
            format!("{}: `updates` must be a list", path.display()),
        )
    })?;
    let mut out = Vec::new();
    for (i, u) in list.iter().enumerate() {
        let f = |s: &str| format!("updates[{i}].{s}");
        let mut w = ObstacleUpdate::EMPTY;
        if let Some(name) = u.get("remove") {
            w.op = OP_REMOVE;
            w.name = fixed_str(name.as_str().ok_or_else(|| {
                CliError::bad_input("bad_update", format!("{}: a name", f("remove")))
            })?);
        } else if let Some(m) = u.get("move") {
            w.op = OP_MOVE;
            w.name = fixed_str(m.get("name").and_then(Value::as_str).unwrap_or(""));
            w.pose = pose_array(&f("move.pose"), m.get("pose").unwrap_or(&Value::Null))?;
        } else if let Some(a) = u.get("add") {
            w.op = OP_ADD;
            w.name = fixed_str(a.get("name").and_then(Value::as_str).unwrap_or(""));
            w.pose = pose_array(&f("add.pose"), a.get("pose").unwrap_or(&Value::Null))?;
            if let Some(b) = a.get("box") {
                w.shape = SHAPE_BOX;
                let size = b.get("size").and_then(Value::as_array);
                for k in 0..3 {
                    w.dims[k] = number(&f("add.box.size"), size.and_then(|s| s.get(k)))?;
                }
            } else if let Some(s) = a.get("sphere") {
                w.shape = SHAPE_SPHERE;
                w.dims[0] = number(&f("add.sphere.radius"), s.get("radius"))?;
            } else {
                let (shape, key) = if a.get("cylinder").is_some() {
                    (SHAPE_CYLINDER, "cylinder")
                } else if a.get("capsule").is_some() {
                    (SHAPE_CAPSULE, "capsule")
                } else {
                    return Err(CliError::bad_input(
                        "bad_update",
                        format!(
                            "{}: one of box, sphere, cylinder, capsule (no meshes over IPC)",
                            f("add")
                        ),
                    ));
                };
                w.shape = shape;
                w.dims[0] = number(&f(&format!("add.{key}.radius")), a[key].get("radius"))?;
                w.dims[1] = number(&f(&format!("add.{key}.length")), a[key].get("length"))?;
            }
        } else {
            return Err(CliError::bad_input(
                "bad_update",
                format!("updates[{i}]: one of add, move, remove"),
            ));
        }
        out.push(w);
    }
    Ok(out)
}

pub fn run(args: &ClientArgs) -> Result<ExitCode, CliError> {
    let timeout = seconds("--timeout", args.timeout, MAX_TIMEOUT)?;
    let id = args.id.unwrap_or(std::process::id() as u64);
    let mut client = Client::connect(ClientSettings {
        service: args.service.clone(),
        timeout,
        ..Default::default()
    })
    .map_err(|e| client_error(e, 0))?;
    if args.stats {
        let s = client.stats(id).map_err(|e| client_error(e, 0))?;
        return Ok(print_json(&json!({"stats": {
            "requests": s.requests, "solved": s.solved, "no_plan": s.no_plan,
            "rejected": s.rejected, "updates": s.updates, "internal_errors": s.internal_errors,
            "workers": s.workers, "scenes": s.scenes, "latency_p50_us": s.latency_p50_us,
            "latency_p99_us": s.latency_p99_us, "latency_max_us": s.latency_max_us,
            "uptime_s": s.uptime_s}})));
    }
    let scene = args
        .scene
        .as_deref()
        .expect("clap requires --scene without --stats");
    let mut request = Request::plan(id, scene);
    if scene.len() > prophet_ipc::messages::NAME_LEN {
        return Err(CliError::bad_input(
            "bad_arguments",
            "--scene: names are at most 64 bytes",
        ));
    }
    if let Some(file) = &args.update {
        let updates = read_updates(file)?;
        for u in updates {
            if !request.push_update(u) {
                return Err(CliError::bad_input(
                    "count_out_of_range",
                    format!(
                        "{}: more than {} updates",
                        file.display(),
                        prophet_ipc::messages::MAX_UPDATES
                    ),
                ));
            }
        }
        client.update(&request).map_err(|e| client_error(e, 0))?;
        eprintln!(
            "prophet client: {} update(s) applied to {scene}",
            request.update_count
        );
        return Ok(print_json(
            &json!({"updated": scene, "updates": request.update_count}),
        ));
    }
    if let Some(start) = &args.start {
        let q = parse_numbers("--start", start)?;
        if !request.set_start(&q) {
            return Err(CliError::bad_input(
                "count_out_of_range",
                "--start: at most 8 joints",
            ));
        }
    }
    let mut goals = Vec::new();
    for p in &args.pose {
        let v = parse_numbers("--pose", p)?;
        let arr: [f64; 7] = v.try_into().map_err(|v: Vec<f64>| {
            CliError::bad_input(
                "bad_arguments",
                format!("--pose: 7 numbers x,y,z,qx,qy,qz,qw, got {}", v.len()),
            )
        })?;
        goals.push(Goal::pose(arr));
    }
    for j in &args.joints {
        let q = parse_numbers("--joints", j)?;
        goals.push(Goal::joints(&q).ok_or_else(|| {
            CliError::bad_input("count_out_of_range", "--joints: at most 8 joints")
        })?);
    }
    if goals.is_empty() {
        return Err(CliError::bad_input(
            "bad_arguments",
            "give at least one --pose or --joints goal",
        ));
    }
    for g in goals {
        if !request.push_goal(g) {
            return Err(CliError::bad_input(
                "count_out_of_range",
                "at most 16 goals",
            ));
        }
    }
    if let Some(t) = args.time_limit {
        if !(t.is_finite() && t > 0.0) {
            return Err(CliError::bad_input(
                "bad_arguments",
                "--time-limit must be a positive number of seconds",
            ));
        }
        request.time_limit = t;
    }
    request.seed = args.seed;
    if args.repeat > 1 || args.vary != 0.0 {
        return repeat(&mut client, &request, args);
    }
    let goals = request.goal_count as usize;
    let traj = client.plan(&request).map_err(|e| client_error(e, goals))?;
    let text = serde_json::to_string_pretty(&traj.to_json()).expect("JSON");
    match &args.output {
        Some(path) => std::fs::write(path, text + "\n").map_err(|e| {
            CliError::bad_input("unwritable_output", format!("{}: {e}", path.display()))
        })?,
        None => super::common::print_stdout(&text),
    }
    let t = &traj.timings;
    eprintln!(
        "prophet client: reached goal {} via {}; min clearance {:.4} m; duration {:.3} s; planning {:.0} us (ik {:.0}, path {:.0}, certify {:.0}, timing {:.0}); server {:.0} us",
        traj.goal_index, traj.source, traj.min_clearance, traj.duration, t.total_us, t.ik_us,
        t.path_us, t.certify_us, t.timing_us, t.server_us
    );
    Ok(ExitCode::SUCCESS)
}

/// A small seeded generator (splitmix64) for `--vary`: no dependency for a load generator.
fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// `--repeat N`: one JSON line per answer; exit code the worst of the answers'.
fn repeat(client: &mut Client, base: &Request, args: &ClientArgs) -> Result<ExitCode, CliError> {
    if !(args.vary.is_finite() && args.vary >= 0.0) {
        return Err(CliError::bad_input(
            "bad_arguments",
            "--vary must be a non-negative number",
        ));
    }
    use std::io::Write;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut worst = 0u8;
    for i in 0..args.repeat {
        let mut r = *base;
        r.id = base.id + i;
        let mut rng = args.seed.wrapping_add(i);
        for g in r.goals[..r.goal_count as usize].iter_mut() {
            if g.kind == prophet_ipc::messages::GOAL_JOINTS {
                for v in g.values[..g.count as usize].iter_mut() {
                    *v += args.vary * (2.0 * splitmix(&mut rng) - 1.0);
                }
            }
        }
        let line = match client.plan(&r) {
            Ok(t) => t.to_json(),
            Err(e) => {
                worst = worst.max(e.exit_code());
                json!({"error": {"kind": e.kind(), "message": e.to_string()}, "id": r.id})
            }
        };
        writeln!(out, "{line}")
            .and_then(|_| out.flush())
            .map_err(|e| CliError::bad_input("unwritable_output", e.to_string()))?;
    }
    eprintln!("prophet client: {} request(s) answered", args.repeat);
    Ok(ExitCode::from(worst))
}
