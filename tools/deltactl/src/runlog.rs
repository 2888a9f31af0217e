//! The logger of `deltactl run`: started before every other process of the cell and stopped after
//! them, so that it is subscribed before the first sample and sees the last one.
//!
//! `delta-logger --ready-file` says when it is subscribed to every service (and where its first
//! file is); only then are the controller, planner and clock started. In lockstep it is started
//! with `--pace` and the clock with `--pace-logger`: the clock then never runs more than 128
//! cycles ahead of what the logger has drained, which makes lockstep logging lossless however fast
//! the loop runs. In realtime nothing waits for it (it drains every millisecond; its gap
//! accounting says whether anything was lost).

use crate::cell::{CellOptions, LOGGER, Process, failed};
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How long the logger may take to subscribe.
const READY_TIMEOUT: Duration = Duration::from_secs(30);
/// How long the logger may take to finalise its file once the cell has stopped.
const STOP_TIMEOUT: Duration = Duration::from_secs(20);

/// A running logger of one `deltactl run`.
pub struct RunLogger {
    process: Process,
    /// The file it started with.
    pub first_file: PathBuf,
}

/// What the logger reported.
#[derive(Debug, Clone)]
pub struct LogReport {
    pub files: Vec<PathBuf>,
    /// Cycles possibly lost (0: nothing was).
    pub gaps: u64,
    /// `Some(reason)` when the logger failed.
    pub failure: Option<String>,
    /// What it could not write.
    pub not_written: Vec<deltactl::run_report::NotWrittenReport>,
}

/// Starts the logger with the cell's options, writing into `out`, and waits until it is subscribed.
pub fn start(cell: &CellOptions, out: &Path, lockstep: bool) -> Result<RunLogger> {
    let ready = out.join("delta-logger.ready");
    let _ = std::fs::remove_file(&ready);
    let args = delta_logger::args::Args {
        out_dir: Some(out.to_path_buf()),
        ready_file: Some(ready.clone()),
        pace: lockstep,
        ..delta_logger::args::Args::new(cell.common_args())
    };
    let mut process = Process::spawn(&args, out)
        .context("starting the logger (`deltactl run --no-log` runs without one)")?;
    let start = Instant::now();
    loop {
        if let Ok(text) = std::fs::read_to_string(&ready) {
            let first_file = PathBuf::from(text.trim());
            return Ok(RunLogger {
                process,
                first_file,
            });
        }
        if let Some(status) = process.poll()? {
            bail!(
                "{LOGGER} ended before it was ready ({status}):\n{}",
                process.log_tail(15)
            );
        }
        if start.elapsed() > READY_TIMEOUT {
            process.signal(libc::SIGKILL);
            let _ = process.wait_or_kill(Duration::from_secs(1));
            bail!(
                "{LOGGER} was not subscribed within {READY_TIMEOUT:?}:\n{}",
                process.log_tail(15)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

impl RunLogger {
    /// The logger's exit status once it has ended.
    pub fn poll(&mut self) -> Result<Option<std::process::ExitStatus>> {
        self.process.poll()
    }

    /// After the cell has stopped: lets the logger finish by itself (it stops once the I/O process
    /// and the controller have gone), else asks it with SIGTERM; reads its summary.
    pub fn stop(&mut self) -> Result<LogReport> {
        let start = Instant::now();
        while self.process.poll()?.is_none() && start.elapsed() < Duration::from_secs(3) {
            std::thread::sleep(Duration::from_millis(20));
        }
        self.process.signal(libc::SIGTERM);
        let status = self.process.wait_or_kill(STOP_TIMEOUT)?;
        let not_written = self
            .process
            .not_written()
            .into_iter()
            .map(
                |(what, path, error)| deltactl::run_report::NotWrittenReport {
                    process: LOGGER.to_string(),
                    what,
                    path,
                    error,
                },
            )
            .collect();
        if failed(status) {
            return Ok(LogReport {
                files: vec![self.first_file.clone()],
                gaps: 0,
                failure: Some(format!("{status}:\n{}", self.process.log_tail(15))),
                not_written,
            });
        }
        let s: delta_logger::args::Summary = self
            .process
            .read_summary()
            .with_context(|| format!("{LOGGER} summary"))?;
        Ok(LogReport {
            files: s.files,
            gaps: s.gaps,
            failure: None,
            not_written,
        })
    }
}

impl Drop for RunLogger {
    /// `deltactl run` failing half-way never leaves its logger behind: SIGTERM (it finalises its
    /// file), then SIGKILL if it hangs.
    fn drop(&mut self) {
        if self.process.status.is_none() {
            self.process.signal(libc::SIGTERM);
            let _ = self.process.wait_or_kill(STOP_TIMEOUT);
        }
    }
}
