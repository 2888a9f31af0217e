//! `deltactl swap-planner`: replaces the running planner without a single hold cycle. A successor
//! starts with `--continue` (same trajectory and time base, from the last cycle its predecessor
//! published) or, with `--take-over`, with a jerk-limited move from the running stream into its
//! own motion; once the controller has taken its stream the predecessor is retired
//! (`delta_handover`, the code path the bridge's job queryable shares).
//!
//! With `--zenoh ENDPOINT` the job goes over the network to the cell's bridge
//! (`delta/<cell>/job`), which validates it and makes the same swap, and the reply says whether
//! it was accepted and why not.

use anyhow::{Context, Result, bail};
use clap::Args;
use delta_fleet::{Endpoint, JobReply};
use delta_handover::{CellOptions, Successor, SwapPlan};
use delta_service::Cell;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct SwapArgs {
    /// Trajectory of the successor. Without --take-over it must be the running one: the
    /// successor continues it.
    #[arg(long, default_value = "door")]
    trajectory: String,
    /// A pick-and-place job file for the successor: it takes the running stream over with a
    /// transition into the job (implies --take-over).
    #[arg(long, value_name = "FILE")]
    job: Option<PathBuf>,
    /// The successor takes the running stream over at a cycle ahead of the controller with a
    /// jerk-limited move into its own motion, while the robot moves (no hold cycle).
    #[arg(long)]
    take_over: bool,
    /// Cycle rate [Hz] of the cell, if it runs at another than the configured one.
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    #[command(flatten)]
    target: crate::cell::CellTarget,
    /// Log file of the successor (default: runs/planner-<time>.log); its summary (where it took
    /// over, its transfer) goes beside it with the extension `.json` when it ends.
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
    /// Send the job (--job) to the cell's bridge at this Zenoh endpoint instead of swapping on
    /// this machine (tcp/HOST:PORT); the cell is --cell or [cell].name.
    #[arg(long, value_name = "ENDPOINT", requires = "job")]
    zenoh: Option<Endpoint>,
}

/// How long a remote cell has to answer a job (its hand-over included).
const REMOTE_JOB_TIMEOUT: Duration = Duration::from_secs(30);

pub fn run(config_path: &Path, args: &SwapArgs) -> Result<ExitCode> {
    if let (Some(endpoint), Some(job)) = (&args.zenoh, &args.job) {
        return remote(config_path, args, endpoint, job);
    }
    let common = args.target.common(config_path);
    let cell = Cell::open(&common)?;
    let log = match &args.log {
        Some(p) => p.clone(),
        None => PathBuf::from("runs").join(format!(
            "planner-{}.log",
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)?
                .as_secs()
        )),
    };
    let plan = SwapPlan {
        successor: match &args.job {
            Some(job) => Successor::Job(job.clone()),
            None => Successor::Trajectory {
                name: args.trajectory.clone(),
                take_over: args.take_over,
            },
        },
        rate: args.rate,
        log,
    };
    let options = CellOptions {
        config: config_path.to_path_buf(),
        ipc_root: args.target.ipc_root.clone(),
        ipc_prefix: args.target.ipc_prefix.clone(),
        cell: args.target.cell.clone(),
    };
    let swapped =
        delta_handover::swap_planner(&cell, &options, &plan, delta_service::Role::Deltactl)?;
    println!("{swapped}");
    Ok(ExitCode::SUCCESS)
}

/// The job over Zenoh: the reply is printed; a refusal is an error with the cell's reason.
fn remote(
    config_path: &Path,
    args: &SwapArgs,
    endpoint: &Endpoint,
    job: &Path,
) -> Result<ExitCode> {
    use delta_fleet::zenoh::Wait;
    let cell = match &args.target.cell {
        Some(c) => c.clone(),
        None => delta_config::CellConfig::load(config_path)?.cell.name,
    };
    let cell = delta_protocol::CellName::new(&cell).context("--cell")?;
    let text =
        std::fs::read_to_string(job).with_context(|| format!("reading {}", job.display()))?;
    let session = delta_fleet::open_observer(endpoint)?;
    let key = delta_fleet::job_key(&cell);
    let replies = session
        .get(key.clone())
        .payload(text)
        .timeout(REMOTE_JOB_TIMEOUT)
        .wait()
        .map_err(|e| anyhow::anyhow!("{key}: {e}"))?;
    let reply = match replies.recv() {
        Ok(r) => r,
        Err(_) => bail!(
            "no bridge of cell '{cell}' answered on {key} at {endpoint} within {REMOTE_JOB_TIMEOUT:?}"
        ),
    };
    let sample = reply.result().map_err(|e| {
        anyhow::anyhow!(
            "{key}: {}",
            String::from_utf8_lossy(&e.payload().to_bytes())
        )
    })?;
    let answer: JobReply = serde_json::from_slice(&sample.payload().to_bytes())
        .with_context(|| format!("{key}: the reply is not a job reply"))?;
    let _ = session.close().wait();
    match answer.accepted {
        true => {
            println!("job accepted by cell '{cell}': {}", answer.detail);
            Ok(ExitCode::SUCCESS)
        }
        false => bail!("job refused by cell '{cell}': {}", answer.reason),
    }
}
