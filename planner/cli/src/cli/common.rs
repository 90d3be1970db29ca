//! Shared pieces of the subcommands: the robot arguments, number-list parsing, JSON output and
//! the error convention.

use std::path::PathBuf;
use std::process::ExitCode;

use nalgebra::Isometry3;
use prophet_ik::pose::{pose_from_slice, pose_to_array};
use prophet_ik::{Chain, RobotModel};
use serde_json::{json, Value};

/// A failure of a subcommand: exit code 1 (no answer) or 2 (bad input), with a kind and a message.
#[derive(Debug)]
pub struct CliError {
    pub exit: u8,
    pub kind: String,
    pub message: String,
    pub detail: Value,
}

impl CliError {
    pub fn bad_input(kind: &str, message: impl Into<String>) -> Self {
        CliError {
            exit: 2,
            kind: kind.to_string(),
            message: message.into(),
            detail: Value::Null,
        }
    }
    pub fn no_answer(kind: &str, message: impl Into<String>) -> Self {
        CliError {
            exit: 1,
            kind: kind.to_string(),
            message: message.into(),
            detail: Value::Null,
        }
    }
    pub fn with_detail(mut self, detail: Value) -> Self {
        self.detail = detail;
        self
    }
    /// Prints `{"error": {...}}` on stdout and a one-line summary on stderr.
    pub fn report(&self) -> ExitCode {
        let mut error = json!({"kind": self.kind, "message": self.message});
        if let Value::Object(extra) = &self.detail {
            for (k, v) in extra {
                error[k] = v.clone();
            }
        }
        print_stdout(&serde_json::to_string_pretty(&json!({ "error": error })).expect("JSON"));
        eprintln!("prophet: {}: {}", self.kind, self.message);
        ExitCode::from(self.exit)
    }
}

/// The robot and chain arguments shared by `fk` and `ik`.
#[derive(Debug, clap::Args)]
pub struct RobotArgs {
    /// URDF file of the robot.
    #[arg(long)]
    pub robot: PathBuf,
    /// Base link of the chain.
    #[arg(long)]
    pub base: String,
    /// Tip link of the chain.
    #[arg(long)]
    pub tip: String,
    /// TCP offset from the tip, x,y,z,qx,qy,qz,qw (quaternion w last).
    #[arg(long, allow_hyphen_values = true)]
    pub tcp: Option<String>,
    /// Pose of the base link in the world, x,y,z,qx,qy,qz,qw.
    #[arg(long = "base-pose", allow_hyphen_values = true)]
    pub base_pose: Option<String>,
}

impl RobotArgs {
    pub fn load(&self) -> Result<Chain, CliError> {
        let model = RobotModel::from_urdf_file(&self.robot)
            .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))?;
        let mut chain = model
            .chain(&self.base, &self.tip)
            .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))?;
        if let Some(tcp) = &self.tcp {
            chain = chain.with_tcp(parse_pose("--tcp", tcp)?);
        }
        if let Some(p) = &self.base_pose {
            chain = chain.with_base_pose(parse_pose("--base-pose", p)?);
        }
        Ok(chain)
    }
}

/// Parses a comma-separated list of finite numbers.
pub fn parse_numbers(flag: &str, text: &str) -> Result<Vec<f64>, CliError> {
    text.split(',')
        .map(|s| {
            let v: f64 = s.trim().parse().map_err(|_| {
                CliError::bad_input(
                    "bad_number",
                    format!("{flag}: {s:?} is not a number (expected comma-separated numbers)"),
                )
            })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(CliError::bad_input(
                    "not_finite",
                    format!("{flag}: {s:?} is not finite"),
                ))
            }
        })
        .collect()
}

/// A number of seconds given as `flag`, from a nanosecond up to `max`: NaN, infinities, values
/// outside the range and values too small to be a duration are refused, naming the flag.
pub fn seconds(
    flag: &str,
    value: f64,
    max: std::time::Duration,
) -> Result<std::time::Duration, CliError> {
    if value.is_finite() && (1e-9..=max.as_secs_f64()).contains(&value) {
        Ok(std::time::Duration::from_secs_f64(value))
    } else {
        Err(CliError::bad_input(
            "bad_arguments",
            format!(
                "{flag} must be a number of seconds from 1e-9 to {}: got {}",
                max.as_secs_f64(),
                prophet_ik::Number(value)
            ),
        ))
    }
}

/// Parses `x,y,z,qx,qy,qz,qw` (unit quaternion, w last).
pub fn parse_pose(flag: &str, text: &str) -> Result<Isometry3<f64>, CliError> {
    let v = parse_numbers(flag, text)?;
    pose_from_slice(&v).map_err(|e| CliError::bad_input(e.kind(), format!("{flag}: {e}")))
}

/// A pose as `{"position": [x, y, z], "orientation": [x, y, z, w]}`.
pub fn pose_json(p: &Isometry3<f64>) -> Value {
    let a = pose_to_array(p);
    json!({"position": [a[0], a[1], a[2]], "orientation": [a[3], a[4], a[5], a[6]]})
}

pub fn print_json(v: &Value) -> ExitCode {
    print_stdout(&serde_json::to_string_pretty(v).expect("JSON"));
    ExitCode::SUCCESS
}

/// Writes `text` and a newline to stdout. When the reader has gone (`prophet ik ... | head`)
/// the program ends quietly with 141, the status a shell gives a writer stopped by SIGPIPE,
/// instead of panicking as `println!` does.
pub fn print_stdout(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = writeln!(out, "{text}").and_then(|()| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(141);
        }
        panic!("cannot write to stdout: {e}");
    }
}
