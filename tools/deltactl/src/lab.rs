//! `deltactl reproduce|tune|plot|identify`: the lab's commands, which the `delta-lab` binary runs. They
//! are offline work on a development machine and bring plotting, CMA-ES and a thread pool that a
//! cell PC has no use for, so deltactl does not link them: it replaces itself with `delta-lab`,
//! which gets the same arguments (and `--config`), stdin, stdout, stderr and exit code.

use anyhow::{Result, anyhow};
use clap::Args;
use delta_handover::HandoverError;
use std::ffi::OsString;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, ExitCode};

/// The lab's binary, found like the service binaries (`delta_handover::binary`).
pub const LAB: &str = "delta-lab";

#[derive(Args, Debug)]
#[command(disable_help_flag = true)]
pub struct LabArgs {
    /// The command's arguments, as `delta-lab` takes them (`--help` lists them).
    #[arg(
        trailing_var_arg = true,
        allow_hyphen_values = true,
        value_name = "ARGS"
    )]
    args: Vec<OsString>,
}

/// Runs `delta-lab [--config FILE] <command> ARGS`; returns only if it cannot be started.
pub fn run(command: &str, config: Option<&Path>, args: &LabArgs) -> Result<ExitCode> {
    let lab = delta_handover::binary(LAB).map_err(not_found)?;
    let mut lab_command = Command::new(&lab);
    // Under deltactl's own name, so that usage and error lines name the command the user typed.
    if let Some(name) = std::env::args_os().next() {
        lab_command.arg0(name);
    }
    if let Some(config) = config {
        lab_command.arg("--config").arg(config);
    }
    let error = lab_command.arg(command).args(&args.args).exec();
    Err(anyhow!("starting {}: {error}", lab.display()))
}

fn not_found(error: HandoverError) -> anyhow::Error {
    let looked = match &error {
        HandoverError::NotInBinDir { dir, .. } => format!("{LAB} is not in DELTA_RT_BIN_DIR={dir}"),
        HandoverError::BinaryNotFound(_) => {
            let next_to = std::env::current_exe()
                .ok()
                .and_then(|p| p.parent().map(|d| d.display().to_string()))
                .unwrap_or_else(|| "deltactl".to_string());
            format!(
                "cannot find {LAB}: it is neither next to deltactl ({next_to}, or the directory \
                 above it) nor on the PATH, and DELTA_RT_BIN_DIR is not set"
            )
        }
        other => other.to_string(),
    };
    anyhow!(
        "{looked}. reproduce, tune, plot and identify are the lab's commands, run by {LAB}: build it with \
         `cargo build --release --workspace` (or point DELTA_RT_BIN_DIR at the directory that has \
         it); a cell PC does not have it, `deltactl install` does not install the lab"
    )
}
