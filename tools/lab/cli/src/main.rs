//! `delta-lab`: the lab of delta-rt, offline work on a development machine (the paper
//! reproduction, the gain tuner, the figures of a logged run, model identification). `deltactl
//! reproduce|tune|plot|identify` run
//! this binary; a cell PC does not need it.

mod identify;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "delta-lab",
    version,
    about = "The delta-rt lab: reproduce the paper, tune gains, plot logged runs, identify the model"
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
    /// Re-run the four-law comparison of Zhu, He & Li (2024) offline (docs/CONTROL.md §10):
    /// tables, results.json, CSV files, figures and REPORT.md.
    Reproduce(delta_reproduce::ReproduceArgs),
    /// Search one law's gains offline for the worst case over a set of plants (payload, mass
    /// error, friction, disturbance) and write them as a gain profile (profile.toml, REPORT.md).
    Tune(delta_tune::TuneArgs),
    /// Draw PNG figures of an MCAP log (delta-logger's): tracking, error, torque, sliding
    /// variable and adaptive estimates, controller timing histograms.
    Plot(delta_plot::PlotArgs),
    /// Identify the robot's lumped dynamics model from logged runs (model.toml, report.json,
    /// REPORT.md, torque.png), or write the excitation job to log for it (`--excite`).
    Identify(identify::IdentifyArgs),
}

fn main() -> ExitCode {
    delta_rt_support::log::init_stderr("warn");
    let cli = Cli::parse();
    let config_path = cli
        .config
        .unwrap_or_else(delta_config::CellConfig::default_path);
    let result = match cli.command {
        Command::Reproduce(a) => delta_reproduce::run(&config_path, &a),
        Command::Tune(a) => delta_tune::run(&config_path, &a),
        Command::Plot(a) => delta_plot::run(&a),
        Command::Identify(a) => identify::run(&config_path, &a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!(
                "{}: {}",
                program_name(),
                delta_rt_support::log::error_line(e.as_ref())
            );
            ExitCode::FAILURE
        }
    }
}

/// The name this process was started under: `deltactl` starts it as `deltactl`, so that its error
/// lines (like clap's usage lines) name the command the user typed.
fn program_name() -> String {
    std::env::args_os()
        .next()
        .as_deref()
        .map(std::path::Path::new)
        .and_then(std::path::Path::file_name)
        .map_or_else(
            || "delta-lab".to_string(),
            |name| name.to_string_lossy().into_owned(),
        )
}
