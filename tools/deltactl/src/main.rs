//! `deltactl`: the operator's tool of delta-rt, one subcommand per job.

mod args;
mod cell;
mod doctor;
mod export;
mod install;
mod jobrun;
mod lab;
mod linerun;
mod model;
mod plan;
mod reset;
mod run;
mod runlog;
mod snapshot;
mod status;
mod swap;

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
    /// Re-run the four-law comparison of Zhu, He & Li (2024) offline (docs/CONTROL.md §10):
    /// tables, results.json, CSV files, figures and REPORT.md. Runs delta-lab (the lab's binary).
    Reproduce(lab::LabArgs),
    /// Search one law's gains offline for the worst case over a set of plants (payload, mass
    /// error, friction, disturbance) and write them as a gain profile (profile.toml, REPORT.md).
    /// Runs delta-lab (the lab's binary).
    Tune(lab::LabArgs),
    /// Check and time a pick-and-place job without a cell (exit 2: it cannot be done).
    Plan(plan::PlanArgs),
    /// Run the cell: controller, planner and simulated I/O as separate processes over iceoryx2.
    Run(deltactl::run_args::RunArgs),
    /// Write the messages of an MCAP log (delta-logger's) as one CSV file per channel; `--repair`
    /// finalises logs a killed logger left unfinished.
    Export(export::ExportArgs),
    /// Draw PNG figures of an MCAP log (delta-logger's): tracking, error, torque, sliding
    /// variable and adaptive estimates, controller timing histograms. Runs delta-lab (the lab's
    /// binary).
    Plot(lab::LabArgs),
    /// Identify the robot's lumped dynamics model from MCAP logs (model.toml for the cell
    /// configuration, report.json, REPORT.md, torque.png); `--excite` writes the excitation job
    /// to run and log first. Runs delta-lab (the lab's binary).
    Identify(lab::LabArgs),
    /// Replace the running planner with a successor that continues its stream (no hold cycle).
    SwapPlanner(swap::SwapArgs),
    /// The cell's processes, services, controller mode, planner and faults.
    Status(status::StatusArgs),
    /// Clear the I/O process's latched fault so the drives move again (after a fault stop).
    Reset(reset::ResetArgs),
    /// Ask the running cell's flight-mode loggers ([logger].mode = "flight") to write their
    /// flight recorder to a file, as a fault does; prints the file.
    Snapshot(snapshot::SnapshotArgs),
    /// Check whether this machine fits the cell (kernel, real-time rights, isolation, IRQs,
    /// /dev/shm, iceoryx2 root, NIC, wake-up latency); exit 0 fit, 1 degraded, 2 unfit.
    Doctor(doctor::DoctorArgs),
    /// Install the release binaries, the config and systemd units generated from it.
    Install(install::InstallArgs),
}

/// Exit code for input that is well-formed but physically impossible (unreachable, non-assemblable).
pub const EXIT_INVALID_INPUT: u8 = 2;

fn main() -> ExitCode {
    delta_rt_support::log::init_stderr("warn");
    let cli = Cli::parse();
    let config = cli.config;
    let config_path = config
        .clone()
        .unwrap_or_else(delta_config::CellConfig::default_path);
    let result = match cli.command {
        Command::Model(a) => model::run(&config_path, &a),
        Command::Reproduce(a) => lab::run("reproduce", config.as_deref(), &a),
        Command::Tune(a) => lab::run("tune", config.as_deref(), &a),
        Command::Plan(a) => plan::run(&config_path, &a),
        Command::Run(a) => run::run(&config_path, &a),
        Command::Export(a) => export::run(&a),
        Command::Plot(a) => lab::run("plot", config.as_deref(), &a),
        Command::Identify(a) => lab::run("identify", config.as_deref(), &a),
        Command::SwapPlanner(a) => swap::run(&config_path, &a),
        Command::Status(a) => status::run(&config_path, &a),
        Command::Reset(a) => reset::run(&config_path, &a),
        Command::Snapshot(a) => snapshot::run(&config_path, &a),
        Command::Doctor(a) => doctor::run(&config_path, &a),
        Command::Install(a) => install::run(&config_path, &a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!(
                "deltactl: {}",
                delta_rt_support::log::error_line(e.as_ref())
            );
            ExitCode::FAILURE
        }
    }
}
