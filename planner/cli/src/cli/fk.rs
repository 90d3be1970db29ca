//! `prophet fk`: forward kinematics of every link and the TCP.

use std::process::ExitCode;

use serde_json::{json, Map};

use super::common::{parse_numbers, pose_json, print_json, CliError, RobotArgs};

/// Forward kinematics: prints the TCP pose and every link pose in the world frame.
#[derive(Debug, clap::Args)]
pub struct FkArgs {
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Joint positions, one per actuated joint base to tip, comma-separated (radians / metres).
    #[arg(long, allow_hyphen_values = true)]
    pub joints: String,
}

pub fn run(args: &FkArgs) -> Result<ExitCode, CliError> {
    let chain = args.robot.load()?;
    let q = parse_numbers("--joints", &args.joints)?;
    chain
        .validate_joints(&q)
        .map_err(|e| CliError::bad_input(e.kind(), format!("--joints: {e}")))?;
    let frames = chain.frames(&q);
    let links: Map<_, _> = chain
        .links()
        .iter()
        .zip(&frames.links)
        .map(|(l, p)| (l.name.clone(), pose_json(p)))
        .collect();
    Ok(print_json(
        &json!({"tcp": pose_json(&frames.tcp), "links": links}),
    ))
}
