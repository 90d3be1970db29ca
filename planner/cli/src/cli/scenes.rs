//! `prophet scenes generate`: procedural scenes (the generator lives in the safety crate, where
//! the policy's training can use it too).

use std::path::PathBuf;
use std::process::ExitCode;

use prophet_safety::generate::{write_scenes, Family};
use serde_json::json;

use super::common::{print_json, CliError};

/// Scene tools.
#[derive(Debug, clap::Args)]
pub struct ScenesArgs {
    #[command(subcommand)]
    pub command: ScenesCommand,
}

#[derive(Debug, clap::Subcommand)]
pub enum ScenesCommand {
    /// Writes `<family>_<NNNN>.json` scenes (and `.meta.json` feasibility witnesses) to a folder.
    Generate {
        /// table_low, table_medium, table_high, shelf, bin or window.
        #[arg(long)]
        family: String,
        #[arg(long, default_value_t = 1)]
        count: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output folder (created if missing).
        #[arg(short, long, default_value = "scenes/generated")]
        output: PathBuf,
    },
}

pub fn run(args: &ScenesArgs) -> Result<ExitCode, CliError> {
    match &args.command {
        ScenesCommand::Generate {
            family,
            count,
            seed,
            output,
        } => {
            let fam = Family::ALL
                .into_iter()
                .find(|f| f.name() == family)
                .ok_or_else(|| {
                    let names: Vec<_> = Family::ALL.iter().map(|f| f.name()).collect();
                    CliError::bad_input(
                        "unknown_family",
                        format!("--family {family:?}: one of {}", names.join(", ")),
                    )
                })?;
            let files = write_scenes(fam, *count, *seed, output)
                .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))?;
            Ok(print_json(
                &json!({"scenes": files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>()}),
            ))
        }
    }
}
