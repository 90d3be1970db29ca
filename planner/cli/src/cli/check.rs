//! `prophet check SCENE TRAJ`: certify a trajectory file against a scene (exit 0 safe, 1 unsafe,
//! 2 bad input; JSON on stdout).

use std::path::PathBuf;
use std::process::ExitCode;

use prophet_safety::certify::{check_files, CheckReport};

use super::common::{print_json, CliError};

/// Certifies a trajectory (prophet.trajectory/1) in a scene (prophet.scene/1): every straight
/// segment between consecutive points against the scene's clearance, and the joint limits.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    pub scene: PathBuf,
    pub trajectory: PathBuf,
}

pub fn run(args: &CheckArgs) -> Result<ExitCode, CliError> {
    match check_files(&args.scene, &args.trajectory) {
        Ok(report @ CheckReport::Safe { .. }) => {
            let v = report.to_json();
            eprintln!(
                "prophet check: certified safe; minimum clearance {} m (segment {}, pair {})",
                v["min_clearance"], v["segment"], v["pair"]
            );
            Ok(print_json(&v))
        }
        Ok(report) => {
            let v = report.to_json();
            super::common::print_stdout(&serde_json::to_string_pretty(&v).expect("JSON"));
            eprintln!("prophet check: unsafe: {}", v["error"]["message"]);
            Ok(ExitCode::from(1))
        }
        Err(e) => {
            println!(
                "{}",
                serde_json::to_string_pretty(&e.to_json()).expect("JSON")
            );
            eprintln!("prophet check: bad input: {e}");
            Ok(ExitCode::from(2))
        }
    }
}
