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
    /// Plan a scene file: a certified, timed trajectory (prophet.trajectory/1).
    Plan(cli::plan::PlanArgs),
    /// Benchmark the planner on scene files: success, certification, timing per family.
    Bench(cli::bench::BenchArgs),
    /// Certify a trajectory file in a scene: exit 0 safe, 1 unsafe, 2 bad input.
    Check(cli::check::CheckArgs),
    /// Scene tools: `prophet scenes generate --family F --count N --seed S [-o DIR]`.
    Scenes(cli::scenes::ScenesArgs),
    /// Serve planning requests over iceoryx2 (docs/ipc.md) until SIGINT / SIGTERM.
    Serve(cli::serve::ServeArgs),
    /// Send a request to `prophet serve`: plan (same output and exit codes as `plan`), update, stats.
    Client(cli::client::ClientArgs),
    /// Train a policy: `prophet train --algo td3 --scenes FAMILY|FILES --steps N -o DIR`.
    Train(cli::train::TrainArgs),
    /// Re-run the paper's tables: `prophet experiment table5|table6|lambda2|nf [--quick]`.
    Experiment(cli::experiment::ExperimentArgs),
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
        Command::Plan(args) => cli::plan::run(args),
        Command::Bench(args) => cli::bench::run(args),
        Command::Check(args) => cli::check::run(args),
        Command::Scenes(args) => cli::scenes::run(args),
        Command::Serve(args) => cli::serve::run(args),
        Command::Client(args) => cli::client::run(args),
        Command::Train(args) => cli::train::run(args),
        Command::Experiment(args) => cli::experiment::run(args),
    };
    result.unwrap_or_else(|e| e.report())
}
