//! The files a killed logger left unfinished in the directory, finalised on a thread of their own
//! while this logger logs (`delta_logger::repair` does the work).

use anyhow::{Context, Result};
use delta_logger::args::RepairLine;
use delta_logger::repair::{self, Outcome};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Finalises, on a thread of its own, the files a killed logger left in the directory (see
/// `delta_logger::repair`), so that a long repair never delays this logger's start. `files` were
/// listed before this logger opened its own. Each result is logged and added to the list as it
/// comes. A repair still running [`REPAIR_GRACE`] after the logger has finalised its own file is
/// stopped (the file stays as it was) and the next start does it.
pub(crate) struct Repairer {
    done: Arc<Mutex<Vec<RepairLine>>>,
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<()>,
}

impl Repairer {
    pub(crate) fn start(files: Vec<PathBuf>) -> Result<Repairer> {
        let done = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (results, stopped) = (done.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("mcap-repair".into())
            .spawn(move || {
                for file in files {
                    let result = repair::repair_file_unless(&file, &stopped);
                    let shown = file.display().to_string();
                    match &result {
                        Ok(Outcome::Finalised) => continue,
                        Err(e @ repair::RepairError::Stopped { .. }) => {
                            tracing::info!("{e}; the next start repairs it");
                            break;
                        }
                        Ok(done @ Outcome::Repaired(_)) => tracing::info!(file = shown, "{done}"),
                        Ok(other) => tracing::warn!(file = shown, "{other}"),
                        Err(e) => tracing::warn!("{e}"),
                    }
                    let line = RepairLine {
                        error: result.as_ref().err().map(ToString::to_string),
                        outcome: result.ok(),
                        file,
                    };
                    if let Ok(mut d) = results.lock() {
                        d.push(line);
                    }
                }
            })
            .context("starting the repair thread")?;
        Ok(Repairer { done, stop, thread })
    }

    /// What was done, waiting up to `grace` for the rest before stopping it.
    pub(crate) fn finish(self, grace: Duration) -> Vec<RepairLine> {
        let start = Instant::now();
        while !self.thread.is_finished() && start.elapsed() < grace {
            std::thread::sleep(Duration::from_millis(20));
        }
        self.stop.store(true, Ordering::Relaxed);
        if self.thread.join().is_err() {
            tracing::warn!("the repair thread panicked");
        }
        std::mem::take(&mut *self.done.lock().unwrap_or_else(|e| e.into_inner()))
    }
}

/// How long a stopping logger waits for the repair of the files it found unfinished.
pub(crate) const REPAIR_GRACE: Duration = Duration::from_secs(5);
