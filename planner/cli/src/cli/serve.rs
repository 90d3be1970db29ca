//! `prophet serve`: the planning service over iceoryx2 (docs/ipc.md).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use prophet_ik::Chain;
use prophet_ipc::server::{serve, PlannerFactory, ServerSettings};
use prophet_ipc::{SceneRegistry, DEFAULT_SERVICE};
use prophet_planner::policy_source::PolicySource;
use prophet_planner::{PlanError, Planner, PlannerSettings};
use serde_json::json;

use super::common::{print_json, CliError};
use super::policy::{with_policy, PolicyArgs};

/// Serves planning requests over iceoryx2 until SIGINT or SIGTERM.
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// A scene file, or a folder of scene files; requests name scenes by their `name`.
    #[arg(long, default_value = "scenes/ur10")]
    pub scene: PathBuf,
    /// iceoryx2 service name.
    #[arg(long, default_value = DEFAULT_SERVICE)]
    pub service: String,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub workers: usize,
    #[command(flatten)]
    pub policy: PolicyArgs,
}

/// Every worker's planner has the learned policy (when one is loaded) as its first source,
/// tried after the certified straight lines.
#[derive(Debug)]
struct PolicyPlanners(Option<PolicySource>);

impl PlannerFactory for PolicyPlanners {
    fn planner(&self, chain: &Chain, settings: PlannerSettings) -> Result<Planner, PlanError> {
        Ok(with_policy(Planner::new(chain, settings)?, self.0.as_ref()))
    }
}

pub fn run(args: &ServeArgs) -> Result<ExitCode, CliError> {
    let registry = SceneRegistry::load(&args.scene)
        .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))?;
    let settings = ServerSettings {
        service: args.service.clone(),
        workers: args.workers,
        ..Default::default()
    };
    eprintln!(
        "prophet serve: service {:?}, {} worker(s), scenes {:?}",
        settings.service,
        settings.worker_count(),
        registry.names()
    );
    let policy = args.policy.load()?;
    eprintln!(
        "prophet serve: policy {}",
        match &policy {
            None => "none".to_string(),
            Some(_) => args.policy.describe(),
        }
    );
    let stats = serve(
        &settings,
        Arc::new(registry),
        Arc::new(PolicyPlanners(policy)),
    )
    .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))?;
    eprintln!(
        "prophet serve: stopped after {} request(s) ({} solved, {} without plan, {} rejected, {} updates)",
        stats.requests, stats.solved, stats.no_plan, stats.rejected, stats.updates
    );
    Ok(print_json(&json!({"stats": {
        "requests": stats.requests, "solved": stats.solved, "no_plan": stats.no_plan,
        "rejected": stats.rejected, "updates": stats.updates,
        "internal_errors": stats.internal_errors, "workers": stats.workers,
        "latency_p50_us": stats.latency_p50_us, "latency_p99_us": stats.latency_p99_us,
        "latency_max_us": stats.latency_max_us, "uptime_s": stats.uptime_s}})))
}
