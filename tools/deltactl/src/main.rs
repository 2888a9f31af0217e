//! `deltactl`: the operator's tool of delta-rt, one subcommand per job.

mod args;
mod cell;
mod model;
mod reproduce;
mod run;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "deltactl",
    version,
    about = "Operate a delta-rt Delta robot cell"
)]
struct Cli {
    /// Cell configuration file (default: config/delta-rt.toml of the checkout, see README).
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Kinematics and dynamics of the configured robot at one pose.
    Model(model::ModelArgs),
    /// Re-run the four-law comparison of Zhu, He & Li (2024) offline (spec §7): tables,
    /// results.json, CSV files, figures and REPORT.md.
    Reproduce(reproduce::ReproduceArgs),
    /// Run the cell: controller, planner and simulated I/O as separate processes over iceoryx2.
    Run(run::RunArgs),
}

/// Exit code for input that is well-formed but physically impossible (unreachable, non-assemblable).
pub const EXIT_INVALID_INPUT: u8 = 2;

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("DELTA_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let config_path = cli
        .config
        .unwrap_or_else(delta_config::CellConfig::default_path);
    let result = match cli.command {
        Command::Model(a) => model::run(&config_path, &a),
        Command::Reproduce(a) => reproduce::run(&config_path, &a),
        Command::Run(a) => run::run(&config_path, &a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("deltactl: {e:#}");
            ExitCode::FAILURE
        }
    }
}
