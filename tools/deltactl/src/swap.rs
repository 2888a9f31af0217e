//! `deltactl swap-planner`: replaces the running planner without a single hold cycle. A successor
//! starts with `--continue` (same trajectory and time base, from the last cycle its predecessor
//! published) or, with `--take-over`, with a jerk-limited move from the running stream into its
//! own motion; once the controller has taken its stream the predecessor is retired.

use crate::cell::{CellOptions, PLANNER, binary};
use anyhow::{Context, Result, bail};
use clap::Args;
use delta_protocol::registry::CTRL_STATUS;
use delta_service::AtService;

use delta_service::{Cell, list_nodes};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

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
}

const TAKEOVER_TIMEOUT: Duration = Duration::from_secs(10);

pub fn run(config_path: &Path, args: &SwapArgs) -> Result<ExitCode> {
    let common = args.target.common(config_path);
    let cell = Cell::open(&common)?;
    if let Some(path) = &args.job {
        // Refused here, before anything changes in the cell, with the job's own message.
        let period_s = cell.period_s(args.rate)?;
        delta_job::Job::load(path, &cell.config)?.plan(&cell.config, period_s)?;
    }
    let planner_node = format!("planner.{}", cell.name);
    let predecessors: Vec<i32> = list_nodes(&cell.ipc)?
        .into_iter()
        .filter(|n| n.state == "alive" && n.name == planner_node)
        .map(|n| n.pid)
        .collect();
    if predecessors.is_empty() {
        bail!(
            "no planner is running in cell '{}' (no live node {planner_node}); start one with \
             `delta-planner` or `deltactl run`",
            cell.name
        );
    }

    let node = cell.node("deltactl")?;
    let status_sub = CTRL_STATUS
        .open(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(256)
        .create()
        .at(CTRL_STATUS.leaf)?;
    // The stream epoch before the swap: a status must be there to compare against.
    let waited = Instant::now();
    let before = loop {
        if let Some(e) = newest_planner_epoch(&status_sub)? {
            break e;
        }
        if waited.elapsed() > Duration::from_secs(2) {
            bail!(
                "the controller of cell '{}' publishes no status; nothing to swap into",
                cell.name
            );
        }
        std::thread::sleep(Duration::from_millis(2));
    };

    let log = match &args.log {
        Some(p) => p.clone(),
        None => {
            std::fs::create_dir_all("runs").context("creating runs/")?;
            PathBuf::from("runs").join(format!(
                "planner-{}.log",
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)?
                    .as_secs()
            ))
        }
    };
    let out = std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
    let summary = log.with_extension("json");
    let mut cmd = Command::new(binary(PLANNER)?);
    CellOptions {
        config: config_path.to_path_buf(),
        ipc_root: args.target.ipc_root.clone(),
        ipc_prefix: args.target.ipc_prefix.clone(),
        cell: args.target.cell.clone(),
    }
    .apply(&mut cmd);
    cmd.arg("--summary").arg(&summary);
    if let Some(hz) = args.rate {
        cmd.arg("--rate").arg(hz.to_string());
    }
    match &args.job {
        Some(job) => cmd.arg("--job").arg(job),
        None => cmd.args(["--trajectory", &args.trajectory]),
    };
    cmd.arg(match args.take_over || args.job.is_some() {
        true => "--take-over",
        false => "--continue",
    });
    // Its own process group: the successor outlives this command and a Ctrl-C in its terminal.
    cmd.process_group(0)
        .stdin(Stdio::null())
        .stdout(out.try_clone()?)
        .stderr(out);
    let mut successor = cmd.spawn().context("starting the successor planner")?;

    let start = Instant::now();
    let taken = loop {
        if let Some(status) = successor.try_wait()? {
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            bail!(
                "the successor planner ended ({status}) before taking over:\n{}",
                text.trim_end()
            );
        }
        let now = newest_planner_epoch(&status_sub)?;
        if let Some(e) = now.filter(|e| *e != before && *e != 0) {
            break e;
        }
        if start.elapsed() > TAKEOVER_TIMEOUT {
            // Leave the cell as it was: the predecessor keeps planning.
            // SAFETY: signalling the child this command spawned and has not reaped.
            unsafe { libc::kill(successor.id() as libc::pid_t, libc::SIGTERM) };
            let _ = successor.wait();
            bail!(
                "the controller did not take the successor's stream within {TAKEOVER_TIMEOUT:?}; the running planner was left in place (successor log: {})",
                log.display()
            );
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    for pid in &predecessors {
        // SAFETY: `kill` on a pid that iceoryx2 reports as a live planner node of this cell.
        unsafe { libc::kill(*pid as libc::pid_t, libc::SIGTERM) };
    }
    println!(
        "planner swapped in cell '{}': pid {} → pid {} (stream epoch {taken:#x}); successor log: {}",
        cell.name,
        predecessors
            .iter()
            .map(|p| p.to_string())
            .collect::<Vec<_>>()
            .join(","),
        successor.id(),
        log.display()
    );
    Ok(ExitCode::SUCCESS)
}

type StatusSubscriber = iceoryx2::port::subscriber::Subscriber<
    iceoryx2::prelude::ipc::Service,
    delta_protocol::ControllerStatus,
    (),
>;

/// The planner epoch in the controller's newest status, if a status arrived.
fn newest_planner_epoch(sub: &StatusSubscriber) -> Result<Option<u64>> {
    let mut epoch = None;
    while let Some(s) = sub.receive().at(CTRL_STATUS.leaf)? {
        epoch = Some(s.payload().planner_epoch);
    }
    Ok(epoch)
}
