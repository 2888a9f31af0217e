//! Starting and stopping the processes of a cell: where the binaries are, how they are spawned,
//! and how a whole cell is shut down in order.

use anyhow::{Context, Result};
use delta_service::ServiceArgs;
use delta_service::outputs::{Output, PIPE_ENV};
use std::io::BufRead;
use std::os::fd::AsRawFd;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The service binaries `deltactl` starts.
pub const CONTROLLER: &str = <delta_controller::Args as ServiceArgs>::BINARY;
pub const PLANNER: &str = delta_handover::PLANNER;
pub const LOGGER: &str = <delta_logger::args::Args as ServiceArgs>::BINARY;
pub const BRIDGE: &str = <delta_bridge::Args as ServiceArgs>::BINARY;
pub const CAMERA_SIM: &str = <delta_camera_sim::Args as ServiceArgs>::BINARY;

/// Where a service binary is (see `delta_handover::binary`).
pub fn binary(name: &str) -> Result<PathBuf> {
    Ok(delta_handover::binary(name)?)
}

pub use delta_handover::CellOptions;

/// Whether a process that ended with `status` failed: a process that ran to its end and only
/// could not write an output (`delta_service::EXIT_NOT_WRITTEN`) did not.
pub fn failed(status: ExitStatus) -> bool {
    !status.success() && status.code() != Some(i32::from(delta_service::EXIT_NOT_WRITTEN))
}

/// One spawned process, its log file, its summary file and its output pipe
/// (`delta_service::outputs`: the summary and what it could not write, whatever the disk did).
pub struct Process {
    pub name: &'static str,
    pub child: Child,
    pub log: PathBuf,
    pub summary: PathBuf,
    pub status: Option<ExitStatus>,
    outputs: OutputPipe,
}

/// The messages of a process's output pipe, read by a thread until the process closes it.
enum OutputPipe {
    Reading(mpsc::Receiver<Vec<Output>>),
    Read(Vec<Output>),
}

/// How long, after a process has ended, its pipe's last messages may take to be read.
const OUTPUT_PIPE_GRACE: Duration = Duration::from_secs(2);

impl Process {
    /// Spawns the service `args` start, with stdout and stderr to `dir/<binary>.log` and its
    /// summary to `dir/<binary>.json`.
    pub fn spawn<A: ServiceArgs + Clone>(args: &A, dir: &Path) -> Result<Process> {
        Self::spawn_as(A::BINARY, args, dir)
    }

    /// Like [`Process::spawn`] for the `n`-th restart of the service: its log and summary are
    /// `dir/<binary>.<n>.log` and `.json`, beside its predecessors'.
    pub fn spawn_numbered<A: ServiceArgs + Clone>(n: u32, args: &A, dir: &Path) -> Result<Process> {
        Self::spawn_as(&format!("{}.{n}", A::BINARY), args, dir)
    }

    fn spawn_as<A: ServiceArgs + Clone>(file_stem: &str, args: &A, dir: &Path) -> Result<Process> {
        let name = A::BINARY;
        let exe = binary(name)?;
        let log = dir.join(format!("{file_stem}.log"));
        let summary = dir.join(format!("{file_stem}.json"));
        let out =
            std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        let err = out.try_clone()?;
        let mut args = args.clone();
        args.common_mut().summary = Some(summary.clone());
        let mut cmd = Command::new(&exe);
        cmd.args(args.to_args());
        cmd.stdin(Stdio::null()).stdout(out).stderr(err);
        // Both ends are close-on-exec here; only the child's copy of the write end survives its
        // exec, so no other process started meanwhile holds the pipe open.
        let (reader, writer) = std::io::pipe().context("creating a process's output pipe")?;
        let fd = writer.as_raw_fd();
        cmd.env(PIPE_ENV, format!("{fd}:{}", std::process::id()));
        // SAFETY: between fork and exec the closure only calls fcntl (async-signal-safe) on an fd
        // that is open in the child (inherited from this process), and allocates nothing.
        unsafe {
            cmd.pre_exec(move || {
                let flags = libc::fcntl(fd, libc::F_GETFD);
                if flags < 0 || libc::fcntl(fd, libc::F_SETFD, flags & !libc::FD_CLOEXEC) < 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {}", exe.display()))?;
        drop(writer);
        let (tx, rx) = mpsc::channel();
        std::thread::Builder::new()
            .name(format!("{name}-outputs"))
            .spawn(move || {
                let messages = std::io::BufReader::new(reader)
                    .lines()
                    .map_while(Result::ok)
                    .filter_map(|line| serde_json::from_str(&line).ok())
                    .collect();
                let _ = tx.send(messages);
            })
            .context("starting a process's output pipe reader")?;
        Ok(Process {
            name,
            child,
            log,
            summary,
            status: None,
            outputs: OutputPipe::Reading(rx),
        })
    }

    /// What the process sent on its pipe: once it has ended, everything (the pipe is read to its
    /// end, or for [`OUTPUT_PIPE_GRACE`] at most); before, nothing.
    pub fn outputs(&mut self) -> &[Output] {
        if self.status.is_some()
            && let OutputPipe::Reading(rx) = &self.outputs
        {
            self.outputs = OutputPipe::Read(rx.recv_timeout(OUTPUT_PIPE_GRACE).unwrap_or_default());
        }
        match &self.outputs {
            OutputPipe::Read(m) => m,
            OutputPipe::Reading(_) => &[],
        }
    }

    /// The outputs the process could not write: `(what, path, error)`.
    pub fn not_written(&mut self) -> Vec<(String, PathBuf, String)> {
        self.outputs()
            .iter()
            .filter_map(|m| match m {
                Output::NotWritten { what, path, error } => {
                    Some((what.clone(), path.clone(), error.clone()))
                }
                Output::Summary { .. } => None,
            })
            .collect()
    }

    /// Polls for exit; returns the status once the process has ended.
    pub fn poll(&mut self) -> Result<Option<ExitStatus>> {
        if self.status.is_none() {
            self.status = self.child.try_wait()?;
        }
        Ok(self.status)
    }

    pub fn signal(&self, signal: i32) {
        if self.status.is_none() {
            // SAFETY: `kill` with a pid this process spawned and has not reaped yet (status is
            // None), so the pid cannot have been reused.
            unsafe { libc::kill(self.child.id() as libc::pid_t, signal) };
        }
    }

    /// Waits up to `timeout` for the process to end, then kills it.
    pub fn wait_or_kill(&mut self, timeout: Duration) -> Result<ExitStatus> {
        let start = Instant::now();
        loop {
            if let Some(s) = self.poll()? {
                return Ok(s);
            }
            if start.elapsed() > timeout {
                self.signal(libc::SIGKILL);
                let s = self.child.wait()?;
                self.status = Some(s);
                return Ok(s);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The last lines of the log, to quote when the process failed.
    pub fn log_tail(&self, lines: usize) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let all: Vec<&str> = text.lines().collect();
        all[all.len().saturating_sub(lines)..].join("\n")
    }

    /// The summary the process wrote when it ended, as its own type: the file, or, when the disk
    /// did not take it, the copy the process sent on its pipe.
    pub fn read_summary<T: serde::de::DeserializeOwned>(&mut self) -> Result<T> {
        let text = match std::fs::read_to_string(&self.summary) {
            Ok(text) => text,
            Err(e) => {
                let summary = self.summary.clone();
                let sent = self.outputs().iter().rev().find_map(|m| match m {
                    Output::Summary { path, summary: s } if *path == summary => Some(s.clone()),
                    _ => None,
                });
                let Some(sent) = sent else {
                    return Err(anyhow::Error::new(e).context(format!(
                        "{} wrote no summary ({})",
                        self.name,
                        self.summary.display()
                    )));
                };
                return serde_json::from_value(sent)
                    .with_context(|| format!("{} sent a summary that does not read", self.name));
            }
        };
        serde_json::from_str(&text).with_context(|| {
            format!(
                "{} wrote a summary that does not read ({})",
                self.name,
                self.summary.display()
            )
        })
    }
}

/// Which cell a command on a running cell talks to: the same overrides the cell was started with.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct CellTarget {
    /// iceoryx2 root path override (as given to the cell).
    #[arg(long, value_name = "DIR")]
    pub ipc_root: Option<PathBuf>,
    /// iceoryx2 prefix override (as given to the cell).
    #[arg(long, value_name = "PREFIX")]
    pub ipc_prefix: Option<String>,
    /// Cell name override.
    #[arg(long, value_name = "NAME")]
    pub cell: Option<String>,
}

impl CellTarget {
    /// The process options that reach this cell with the configuration at `config`.
    pub fn common(&self, config: &Path) -> delta_service::CommonArgs {
        delta_service::CommonArgs {
            config: Some(config.to_path_buf()),
            cell: self.cell.clone(),
            ipc_root: self.ipc_root.clone(),
            ipc_prefix: self.ipc_prefix.clone(),
            summary: None,
        }
    }
}

/// The I/O process's status, read by a command of `deltactl` on a running cell under its own
/// node `role`.
pub struct IoStatusReader {
    status: iceoryx2::port::subscriber::Subscriber<
        iceoryx2::service::ipc::Service,
        delta_protocol::IoStatus,
        (),
    >,
    /// Declared last: dropped after the port.
    node: delta_protocol::services::IpcNode,
}

impl IoStatusReader {
    pub fn open(cell: &delta_service::Cell, role: delta_service::Role) -> Result<Self> {
        use delta_protocol::registry::IO_STATUS;
        use delta_service::AtService;
        let node = cell.node(role)?;
        let status = IO_STATUS
            .open(&node, &cell.name)?
            .subscriber_builder()
            .buffer_size(16)
            .create()
            .at(IO_STATUS.leaf)?;
        Ok(Self { status, node })
    }

    /// The reader's node, for the command's other ports on the cell.
    pub fn node(&self) -> &delta_protocol::services::IpcNode {
        &self.node
    }

    /// The newest status received since the last call, if any.
    pub fn newest(&self) -> Result<Option<delta_protocol::IoStatus>> {
        use delta_service::AtService;
        let mut last = None;
        while let Some(s) = self
            .status
            .receive()
            .at(delta_protocol::registry::IO_STATUS.leaf)?
        {
            last = Some(*s.payload());
        }
        Ok(last)
    }
}
