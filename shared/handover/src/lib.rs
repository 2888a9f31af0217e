//! Replaces the running planner of a cell without a single hold cycle: the one code path of
//! `deltactl swap-planner` and of the bridge's job queryable (`delta-bridge`).
//!
//! A successor planner starts with `--continue` (same trajectory and time base, from the last
//! cycle its predecessor published) or `--take-over` (a jerk-limited move from the running stream
//! into its own motion, or into a job). Once the controller's status shows the successor's stream
//! epoch, the predecessors are stopped (SIGTERM). A job is validated and planned before anything
//! changes in the cell, and refused with the job's own message.

use delta_protocol::registry::CTRL_STATUS;
use delta_protocol::services::ServiceOpenError;
use delta_service::{AtService, Cell, CommonArgs, PortError, Role, ServiceArgs, ServiceError};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use thiserror::Error;

/// The planner binary.
pub const PLANNER: &str = <delta_planner::Args as ServiceArgs>::BINARY;

/// How long the controller has to take the successor's stream.
pub const TAKEOVER_TIMEOUT: Duration = Duration::from_secs(10);
/// How long a status of the running controller is waited for before the swap.
const STATUS_TIMEOUT: Duration = Duration::from_secs(2);

#[derive(Debug, Error)]
pub enum HandoverError {
    /// The job file is not valid, or the job cannot be done: nothing was changed.
    #[error(transparent)]
    Job(#[from] delta_job::JobError),
    #[error(transparent)]
    Service(#[from] ServiceError),
    #[error(
        "no planner is running in cell '{cell}' (no live node {node}); start one with \
         `delta-planner` or `deltactl run`"
    )]
    NoPlanner { cell: String, node: String },
    #[error("the controller of cell '{0}' publishes no status; nothing to swap into")]
    NoStatus(String),
    #[error(transparent)]
    Open(#[from] ServiceOpenError),
    #[error(transparent)]
    Port(#[from] PortError),
    #[error(
        "cannot find {0}: build the workspace (`cargo build --release`), install the cell \
         (`deltactl install`), or point DELTA_RT_BIN_DIR at the binaries"
    )]
    BinaryNotFound(String),
    #[error("{name} is not in DELTA_RT_BIN_DIR={dir}")]
    NotInBinDir { name: String, dir: String },
    #[error("{what}: {source}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
    #[error("the successor planner ended ({status}) before taking over:\n{log}")]
    SuccessorEnded { status: String, log: String },
    #[error(
        "the controller did not take the successor's stream within {timeout:?}; the running \
         planner was left in place (successor log: {log})"
    )]
    NotTaken { timeout: Duration, log: String },
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> HandoverError {
    let what = what.into();
    move |source| HandoverError::Io { what, source }
}

/// Where a service binary is: `$DELTA_RT_BIN_DIR`, else next to the running executable (a cargo
/// target directory or an install prefix), else the `PATH`.
pub fn binary(name: &str) -> Result<PathBuf, HandoverError> {
    if let Some(dir) = std::env::var_os("DELTA_RT_BIN_DIR") {
        let p = Path::new(&dir).join(name);
        if p.is_file() {
            return Ok(p);
        }
        return Err(HandoverError::NotInBinDir {
            name: name.to_string(),
            dir: Path::new(&dir).display().to_string(),
        });
    }
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
    {
        // Integration tests run from target/<profile>/deps; the binaries sit one level up.
        for d in [dir.clone(), dir.join("..")] {
            let p = d.join(name);
            if p.is_file() {
                return Ok(p);
            }
        }
    }
    if let Some(path) = std::env::var_os("PATH") {
        for d in std::env::split_paths(&path) {
            let p = d.join(name);
            if p.is_file() {
                return Ok(p);
            }
        }
    }
    Err(HandoverError::BinaryNotFound(name.to_string()))
}

/// The options every process of one cell gets.
#[derive(Debug, Clone)]
pub struct CellOptions {
    pub config: PathBuf,
    pub ipc_root: Option<PathBuf>,
    pub ipc_prefix: Option<String>,
    pub cell: Option<String>,
}

impl CellOptions {
    /// The same cell as the common arguments a process of it parses.
    pub fn common_args(&self) -> CommonArgs {
        CommonArgs {
            config: Some(self.config.clone()),
            cell: self.cell.clone(),
            ipc_root: self.ipc_root.clone(),
            ipc_prefix: self.ipc_prefix.clone(),
            summary: None,
        }
    }
}

/// What the successor plans.
#[derive(Debug, Clone)]
pub enum Successor {
    /// A trajectory of the configuration; `take_over: false` continues the running one.
    Trajectory { name: String, take_over: bool },
    /// A job file: taken over with a transition into the job.
    Job(PathBuf),
}

/// A swap to make.
#[derive(Debug, Clone)]
pub struct SwapPlan {
    pub successor: Successor,
    /// Cycle rate [Hz] of the cell, if it runs at another than the configured one.
    pub rate: Option<f64>,
    /// The successor's log; its summary goes beside it with the extension `.json`.
    pub log: PathBuf,
}

/// A swap made.
#[derive(Debug)]
pub struct Swapped {
    pub cell: String,
    pub predecessors: Vec<i32>,
    /// The successor planner, a child of this process (a long-running caller reaps it).
    pub process: std::process::Child,
    pub successor: u32,
    pub stream_epoch: u64,
    pub log: PathBuf,
}

impl std::fmt::Display for Swapped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "planner swapped in cell '{}': pid {} → pid {} (stream epoch {:#x}); successor log: {}",
            self.cell,
            self.predecessors
                .iter()
                .map(|p| p.to_string())
                .collect::<Vec<_>>()
                .join(","),
            self.successor,
            self.stream_epoch,
            self.log.display()
        )
    }
}

/// Validates and plans the job at `path` for `cell` (at `rate` Hz if given): what a swap into it
/// checks first.
pub fn check_job(cell: &Cell, path: &Path, rate: Option<f64>) -> Result<(), HandoverError> {
    let period_s = cell.period_s(rate)?;
    delta_job::Job::load(path, &cell.config)?.plan(&cell.config, period_s)?;
    Ok(())
}

type StatusSubscriber = iceoryx2::port::subscriber::Subscriber<
    iceoryx2::prelude::ipc::Service,
    delta_protocol::ControllerStatus,
    (),
>;

/// The planner epoch in the controller's newest status, if a status arrived.
fn newest_planner_epoch(sub: &StatusSubscriber) -> Result<Option<u64>, HandoverError> {
    let mut epoch = None;
    while let Some(s) = sub.receive().at(CTRL_STATUS.leaf)? {
        epoch = Some(s.payload().planner_epoch);
    }
    Ok(epoch)
}

/// The iceoryx2 node name of a cell's planners.
fn planner_node(cell: &Cell) -> String {
    cell.name.node_name(Role::Planner)
}

/// The process ids of the planners alive in `cell`, whoever started them: the swap's
/// predecessors, and what a supervisor stopping the cell must stop besides its own children (a
/// successor runs in its own process group and is no child of the supervisor).
pub fn live_planners(cell: &Cell) -> Result<Vec<i32>, ServiceError> {
    Ok(cell
        .nodes()?
        .into_iter()
        .filter(|n| {
            n.state == delta_service::NodeLiveness::Alive
                && n.role.as_deref() == Some(Role::Planner.name())
        })
        .map(|n| n.pid)
        .collect())
}

/// Makes the swap on the running `cell`, whose processes were started with `options`; `node_role`
/// names this process's iceoryx2 node (`deltactl`, `bridge`).
pub fn swap_planner(
    cell: &Cell,
    options: &CellOptions,
    plan: &SwapPlan,
    node_role: Role,
) -> Result<Swapped, HandoverError> {
    if let Successor::Job(path) = &plan.successor {
        // Refused here, before anything changes in the cell, with the job's own message.
        check_job(cell, path, plan.rate)?;
    }
    let predecessors = live_planners(cell)?;
    if predecessors.is_empty() {
        return Err(HandoverError::NoPlanner {
            cell: cell.name.to_string(),
            node: planner_node(cell),
        });
    }

    let node = cell.node(node_role)?;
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
        if waited.elapsed() > STATUS_TIMEOUT {
            return Err(HandoverError::NoStatus(cell.name.to_string()));
        }
        std::thread::sleep(Duration::from_millis(2));
    };

    let log = &plan.log;
    if let Some(dir) = log.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io(format!("creating {}", dir.display())))?;
    }
    let out = std::fs::File::create(log).map_err(io(format!("creating {}", log.display())))?;
    let out_err = out
        .try_clone()
        .map_err(io(format!("opening {}", log.display())))?;
    let (motion, take_over) = match &plan.successor {
        Successor::Job(job) => (delta_planner::Motion::Job(job.clone()), true),
        Successor::Trajectory { name, take_over } => {
            (delta_planner::Motion::Trajectory(name.clone()), *take_over)
        }
    };
    let mut args = delta_planner::Args::new(options.common_args(), motion);
    args.common.summary = Some(log.with_extension("json"));
    args.rate = plan.rate;
    args.take_over = take_over;
    args.continue_stream = !take_over;
    let mut cmd = Command::new(binary(PLANNER)?);
    cmd.args(args.to_args());
    // Its own process group: the successor outlives the command that started it and a Ctrl-C in
    // its terminal.
    cmd.process_group(0)
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(out_err);
    let mut successor = cmd.spawn().map_err(io("starting the successor planner"))?;

    let start = Instant::now();
    let taken = loop {
        if let Some(status) = successor
            .try_wait()
            .map_err(io("waiting for the successor planner"))?
        {
            let text = std::fs::read_to_string(log).unwrap_or_default();
            return Err(HandoverError::SuccessorEnded {
                status: status.to_string(),
                log: text.trim_end().to_string(),
            });
        }
        let now = newest_planner_epoch(&status_sub)?;
        if let Some(e) = now.filter(|e| *e != before && *e != 0) {
            break e;
        }
        if start.elapsed() > TAKEOVER_TIMEOUT {
            // Leave the cell as it was: the predecessor keeps planning.
            // SAFETY: signalling the child this function spawned and has not reaped.
            unsafe { libc::kill(successor.id() as libc::pid_t, libc::SIGTERM) };
            let _ = successor.wait();
            return Err(HandoverError::NotTaken {
                timeout: TAKEOVER_TIMEOUT,
                log: log.display().to_string(),
            });
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    for pid in &predecessors {
        // SAFETY: `kill` on a pid that iceoryx2 reports as a live planner node of this cell.
        unsafe { libc::kill(*pid as libc::pid_t, libc::SIGTERM) };
    }
    Ok(Swapped {
        cell: cell.name.to_string(),
        predecessors,
        successor: successor.id(),
        process: successor,
        stream_epoch: taken,
        log: log.clone(),
    })
}
