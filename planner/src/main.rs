//! `prophet`: the motion planner's command-line program.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;

use cli::common::CliError;

/// prophet: certified motion planning for robot arms.
#[derive(Debug, Parser)]
#[command(name = "prophet", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Forward kinematics of every link and the TCP (JSON on stdout).
    Fk(cli::fk::FkArgs),
    /// Inverse kinematics of a TCP pose (JSON on stdout).
    Ik(cli::ik::IkArgs),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help and --version.
            e.exit();
        }
        Err(e) => {
            eprint!("{e}");
            return CliError::bad_input("bad_arguments", e.kind().to_string()).report();
        }
    };
    let result = match &cli.command {
        Command::Fk(args) => cli::fk::run(args),
        Command::Ik(args) => cli::ik::run(args),
    };
    result.unwrap_or_else(|e| e.report())
}
