//! The learned policy as the planner's first path source: `--policy DIR` (a checkpoint folder
//! with `policy.safetensors` and `policy.json`), by default the shipped UR10 policy
//! `scenes/policies/ur10`, built into the binary (so that it is there whatever the current
//! directory, and is the one the binary was built with); `--policy none`
//! plans with the optimiser and the sampler only. Whatever the policy proposes is certified (and
//! repaired or replaced) by the planner like any other source's path.

use std::path::Path;

use prophet_ik::Chain;
use prophet_planner::policy_source::{PolicySource, PolicySourceSettings, CONNECT_EVERY_DEFAULT};
use prophet_planner::{Planner, PlannerSettings};

use super::common::CliError;

/// Where `prophet plan`, `bench` and `serve` look for the policy unless told otherwise.
pub const DEFAULT_POLICY: &str = "scenes/policies/ur10";

/// The default policy's checkpoint, as it was in the repository when the binary was built.
const DEFAULT_WEIGHTS: &[u8] =
    include_bytes!("../../../../scenes/policies/ur10/policy.safetensors");
const DEFAULT_MANIFEST: &str = include_str!("../../../../scenes/policies/ur10/policy.json");

#[derive(Debug, Clone, clap::Args)]
pub struct PolicyArgs {
    /// Policy checkpoint folder, the first path source after the certified straight lines, or
    /// `none`. Without it: the shipped UR10 policy (`scenes/policies/ur10`), built into the
    /// binary. A folder named explicitly is read from disk and must load.
    #[arg(long)]
    pub policy: Option<String>,
    /// Every this many rollout steps the policy source tries the certified straight segment to
    /// the nearest candidate and ends there when it certifies (0: never).
    #[arg(long, default_value_t = CONNECT_EVERY_DEFAULT)]
    pub policy_connect_every: usize,
}

impl PolicyArgs {
    /// The policy source, or `None` for `--policy none`.
    pub fn load(&self) -> Result<Option<PolicySource>, CliError> {
        let settings = PolicySourceSettings {
            connect_every: self.policy_connect_every,
            ..PolicySourceSettings::default()
        };
        match self.policy.as_deref() {
            Some("none") => Ok(None),
            None => PolicySource::from_checkpoint(
                DEFAULT_WEIGHTS,
                DEFAULT_MANIFEST,
                Path::new(DEFAULT_POLICY),
                settings,
            )
            .map(Some)
            .map_err(|e| CliError::bad_input(e.kind(), format!("built-in policy: {e}"))),
            Some(dir) => PolicySource::load_with(Path::new(dir), settings)
                .map(Some)
                .map_err(|e| CliError::bad_input(e.kind(), format!("policy {dir}: {e}"))),
        }
    }

    /// What `load` loads, for logs: the folder, "none", or the built-in policy.
    pub fn describe(&self) -> String {
        match &self.policy {
            Some(p) => p.clone(),
            None => format!("built in ({DEFAULT_POLICY})"),
        }
    }
}

/// A planner with `policy` (when given) as its first source.
pub fn planner(
    chain: &Chain,
    settings: PlannerSettings,
    policy: Option<&PolicySource>,
) -> Result<Planner, CliError> {
    let planner = Planner::new(chain, settings)
        .map_err(|e| CliError::bad_input("invalid_settings", e.to_string()))?;
    Ok(with_policy(planner, policy))
}

/// `planner` with `policy` (when given) tried before its own sources.
pub fn with_policy(planner: Planner, policy: Option<&PolicySource>) -> Planner {
    match policy {
        Some(p) => planner.with_first_source(Box::new(p.clone())),
        None => planner,
    }
}
