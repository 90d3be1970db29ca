//! `prophet plan SCENE`: plan a scene file and write the trajectory (pinned format).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use prophet_planner::pipeline::{sources_text, GoalFailure};
use prophet_planner::{PlanStatus, PlannerSettings, MAX_TIME_LIMIT};
use prophet_safety::scene::Scene;
use prophet_safety::CollisionWorld;
use serde_json::{json, Value};

use super::common::{seconds, CliError};
use super::policy::{planner, PolicyArgs};

/// Plans a scene: certified, timed trajectory to any of its goals.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// Scene file (prophet.scene/1).
    pub scene: PathBuf,
    /// Write the trajectory here instead of stdout.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Plan to this goal only (index into the scene's goals).
    #[arg(long)]
    pub goal: Option<usize>,
    /// Planning time budget in seconds.
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    pub time_limit: f64,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub policy: PolicyArgs,
}

pub fn load_scene(path: &std::path::Path) -> Result<(Scene, CollisionWorld), CliError> {
    let scene = Scene::from_file(path).map_err(|e| {
        let mut detail = json!({"file": e.file().display().to_string()});
        if let Some(f) = e.field() {
            detail["field"] = json!(f);
        }
        CliError::bad_input(e.kind(), e.to_string()).with_detail(detail)
    })?;
    let world = CollisionWorld::from_scene(&scene)
        .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))?;
    Ok((scene, world))
}

fn failure_json(f: &GoalFailure) -> Value {
    match f {
        GoalFailure::Unreachable {
            position_error,
            rotation_error,
        } => {
            json!({"reason": "unreachable", "position_error": position_error, "rotation_error": rotation_error})
        }
        GoalFailure::InCollision {
            solutions,
            pair,
            distance,
        } => {
            json!({"reason": "in_collision", "ik_solutions": solutions, "pair": [pair.0, pair.1], "distance": distance})
        }
        GoalFailure::Invalid { message } => json!({"reason": "invalid", "message": message}),
        other => json!({"reason": format!("{other:?}")}),
    }
}

pub fn run(args: &PlanArgs) -> Result<ExitCode, CliError> {
    let (scene, world) = load_scene(&args.scene)?;
    let time_limit = seconds("--time-limit", args.time_limit, MAX_TIME_LIMIT)?;
    let goals = match args.goal {
        Some(g) if g >= scene.goals.len() => {
            return Err(CliError::bad_input(
                "bad_arguments",
                format!("--goal {g}: the scene has {} goal(s)", scene.goals.len()),
            ))
        }
        Some(g) => vec![scene.goals[g].clone()],
        None => scene.goals.clone(),
    };
    let settings = PlannerSettings {
        time_limit,
        seed: args.seed,
        ..Default::default()
    };
    let policy = args.policy.load()?;
    let planner = planner(world.chain(), settings, policy.as_ref())?;
    let result = planner
        .plan(&world, &scene.start, &goals, scene.clearance)
        .map_err(|e| CliError::bad_input("bad_input", e.to_string()))?;
    let t = &result.timings;
    let us = |d: Duration| d.as_secs_f64() * 1e6;
    let stages = json!({"validate_us": us(t.validate), "ik_us": us(t.ik), "path_us": us(t.path),
                        "certify_us": us(t.certify), "timing_us": us(t.timing)});
    match &result.status {
        PlanStatus::Solved => {}
        PlanStatus::InvalidStart { message } => {
            return Err(CliError::no_answer("invalid_start", message.clone()))
        }
        PlanStatus::InvalidGoal { failures } => {
            let detail = json!({"goals": failures.iter().map(failure_json).collect::<Vec<_>>()});
            return Err(
                CliError::no_answer("invalid_goal", invalid_goal_message(failures))
                    .with_detail(detail),
            );
        }
        PlanStatus::NoPath { tried } => {
            return Err(CliError::no_answer(
                "no_path",
                // The sources may give up before the budget (the sampler's iteration cap).
                format!(
                    "no certified path after {:.3} s (budget {} s); {}",
                    t.total.as_secs_f64(),
                    args.time_limit,
                    sources_text(tried, &result.skipped)
                ),
            )
            .with_detail(json!({"tried": tried, "skipped": result.skipped, "stages": stages})));
        }
        other => return Err(CliError::no_answer(other.kind(), format!("{other:?}"))),
    }
    let traj = result
        .trajectory
        .as_ref()
        .expect("solved plans carry a trajectory");
    // Goal index in the scene's numbering.
    let goal_index = args.goal.unwrap_or(result.goal_index.expect("solved"));
    let source = result.source.clone().expect("solved");
    let min_clearance = result.min_clearance.expect("solved");
    // Whether the policy (when one is loaded) produced the path: the straight lines are tried
    // before it, the optimiser and the sampler after it.
    let skipped = result.skip_reason("policy");
    let (policy_role, by) = if source.starts_with("policy") {
        ("reached", "the learned policy".to_string())
    } else if policy.is_none() {
        ("absent", "the planner without a policy".to_string())
    } else if let Some(reason) = skipped {
        (
            "skipped",
            format!("a fallback; the policy does not fit this robot: {reason}"),
        )
    } else if !result.tried.iter().any(|t| t == "policy") {
        (
            "not_needed",
            "a certified straight line, tried before the policy".to_string(),
        )
    } else {
        (
            "fallback",
            "a fallback (the policy did not reach a goal)".to_string(),
        )
    };
    let out = json!({
        "format": "prophet.trajectory/1",
        "joint_names": world.chain().joint_names(),
        "points": traj.points.iter().map(|p| json!({
            "positions": p.positions, "velocities": p.velocities,
            "accelerations": p.accelerations, "time_from_start": p.time})).collect::<Vec<_>>(),
        "goal_index": goal_index,
        "report": {
            "source": source,
            "min_clearance": min_clearance,
            "planning_time_us": us(t.total),
            "stages": stages,
            "duration_s": traj.duration(),
            "waypoints": result.path.as_ref().map_or(0, Vec::len),
            "goal_candidates": result.candidates,
            "policy": policy_role,
            "tried": result.tried,
            "skipped": result.skipped,
        }
    });
    let text = serde_json::to_string_pretty(&out).expect("JSON");
    match &args.output {
        Some(path) => std::fs::write(path, text + "\n").map_err(|e| {
            CliError::bad_input("unwritable_output", format!("{}: {e}", path.display()))
        })?,
        None => super::common::print_stdout(&text),
    }

    eprintln!(
        "prophet plan: reached goal {goal_index} via {source} ({by}); min clearance {min_clearance:.4} m; duration {:.3} s; planning {:.0} us (ik {:.0}, path {:.0}, certify {:.0}, timing {:.0})",
        traj.duration(),
        us(t.total),
        us(t.ik),
        us(t.path),
        us(t.certify),
        us(t.timing)
    );
    Ok(ExitCode::SUCCESS)
}

/// "no goal is usable:" and how many goals failed each way (the detail has each goal's reason).
fn invalid_goal_message(failures: &[GoalFailure]) -> String {
    let count = |f: fn(&GoalFailure) -> bool| failures.iter().filter(|g| f(g)).count();
    let parts: Vec<String> = [
        (
            count(|g| matches!(g, GoalFailure::Unreachable { .. })),
            "unreachable",
        ),
        (
            count(|g| matches!(g, GoalFailure::InCollision { .. })),
            "in collision",
        ),
        (
            count(|g| matches!(g, GoalFailure::Invalid { .. })),
            "outside the limits or of the wrong length",
        ),
    ]
    .into_iter()
    .filter(|(n, _)| *n > 0)
    .map(|(n, what)| format!("{n} {what}"))
    .collect();
    format!("no goal is usable: {}", parts.join(", "))
}
