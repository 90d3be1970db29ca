//! `prophet ik`: inverse kinematics of a TCP pose.

use std::process::ExitCode;

use prophet_ik::{Branches, IkError, IkSolver, IkTolerances, NumericIk, NumericIkSettings, UrIk};
use serde_json::json;

use super::common::{parse_numbers, parse_pose, print_json, CliError, RobotArgs};

/// Which IK solver to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SolverChoice {
    /// The closed-form UR solver when the chain is of UR structure, else the numerical one.
    Auto,
    /// The closed-form UR solver (all solutions).
    Ur,
    /// Damped least squares with seeded restarts.
    Numeric,
}

/// Which 2 pi branches the closed-form solver returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BranchChoice {
    Nearest,
    All,
}

/// Inverse kinematics: prints every solution found within the joint limits, nearest to the seed first.
#[derive(Debug, clap::Args)]
pub struct IkArgs {
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Target TCP pose in the world frame, x,y,z,qx,qy,qz,qw (quaternion w last).
    #[arg(long, allow_hyphen_values = true)]
    pub pose: String,
    /// Seed configuration; solutions are sorted by distance from it (default: middle of the limits).
    #[arg(long, allow_hyphen_values = true)]
    pub seed: Option<String>,
    #[arg(long, value_enum, default_value_t = SolverChoice::Auto)]
    pub solver: SolverChoice,
    /// Closed-form solver: per root, the 2 pi branch of each joint nearest the seed (at most 8
    /// solutions), or every branch within the limits.
    #[arg(long, value_enum, default_value_t = BranchChoice::Nearest)]
    pub branches: BranchChoice,
    /// Distinct solutions wanted from the numerical solver.
    #[arg(long, default_value_t = 8)]
    pub max_solutions: usize,
    /// Position tolerance, metres.
    #[arg(long, default_value_t = 1e-6)]
    pub position_tolerance: f64,
    /// Rotation tolerance, radians.
    #[arg(long, default_value_t = 1e-6)]
    pub rotation_tolerance: f64,
}

pub fn run(args: &IkArgs) -> Result<ExitCode, CliError> {
    let chain = args.robot.load()?;
    let target = parse_pose("--pose", &args.pose)?;
    let seed = args
        .seed
        .as_deref()
        .map(|s| parse_numbers("--seed", s))
        .transpose()?;
    if let Some(s) = &seed {
        chain
            .validate_finite(s)
            .map_err(|e| CliError::bad_input(e.kind(), format!("--seed: {e}")))?;
    }
    let tolerances = IkTolerances {
        position: args.position_tolerance,
        rotation: args.rotation_tolerance,
    };
    let bad = |e: IkError| CliError::bad_input(e.kind(), e.to_string());
    let branches = match args.branches {
        BranchChoice::Nearest => Branches::NearestToSeed,
        BranchChoice::All => Branches::All,
    };
    let numeric = |chain| {
        let settings = NumericIkSettings {
            tolerances,
            max_solutions: args.max_solutions,
            ..Default::default()
        };
        NumericIk::new(chain, settings)
            .map(|s| Box::new(s) as Box<dyn IkSolver>)
            .map_err(bad)
    };
    let solver: Box<dyn IkSolver> = match args.solver {
        SolverChoice::Ur => Box::new(
            UrIk::new(chain, tolerances)
                .map_err(bad)?
                .with_branches(branches),
        ),
        SolverChoice::Numeric => numeric(chain)?,
        SolverChoice::Auto => match UrIk::new(chain.clone(), tolerances) {
            Ok(s) => Box::new(s.with_branches(branches)),
            Err(IkError::NotUrStructure { .. }) => numeric(chain)?,
            Err(e) => return Err(bad(e)),
        },
    };
    match solver.solve(&target, seed.as_deref()) {
        Ok(solutions) => Ok(print_json(&json!({"solutions": solutions.to_vecs()}))),
        Err(
            e @ IkError::Unreachable {
                position_error,
                rotation_error,
                ..
            },
        ) => Err(CliError::no_answer(e.kind(), e.to_string()).with_detail(
            json!({"position_error": position_error, "rotation_error": rotation_error}),
        )),
        Err(e) => Err(bad(e)),
    }
}
