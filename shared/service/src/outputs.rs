//! A process's outputs on disk (its summary, the controller's torque trace) and what becomes of
//! them when the disk cannot take them.
//!
//! A full disk must cost the file, never the figures, and never look like a failed process. So:
//! - [`write_summary`] writes through a temporary file that it removes when the write fails;
//! - the process that started this one (`deltactl run`) may hand it a pipe ([`PIPE_ENV`]): the
//!   summary and every output that could not be written ([`Output`]) also go through it, so the
//!   starter has the figures whatever the disk did;
//! - a process whose only error is an output it could not write ([`NotWritten`]) exits with
//!   [`EXIT_NOT_WRITTEN`], which its starter tells apart from a failure.

use serde::{Deserialize, Serialize};
use std::io::Write;
use std::os::fd::{FromRawFd, RawFd};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};
use thiserror::Error;

/// `<fd>:<pid>`: the write end of the starter's pipe, for the child of the process `<pid>` only
/// (a grandchild that inherits the variable ignores it).
pub const PIPE_ENV: &str = "DELTA_OUTPUT_PIPE";

/// The exit code of a process that ran to its end but could not write one of its outputs
/// (`EX_CANTCREAT` of sysexits.h).
pub const EXIT_NOT_WRITTEN: u8 = 73;

/// An output the process could not write.
#[derive(Debug, Error)]
#[error("cannot write {what} {path}: {source}")]
pub struct NotWritten {
    /// What the file is ("the summary", "the torque trace").
    pub what: String,
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

impl NotWritten {
    /// The error, also told to the starter (and logged).
    pub fn tell(what: &str, path: &Path, source: std::io::Error) -> NotWritten {
        let e = NotWritten {
            what: what.to_string(),
            path: path.to_path_buf(),
            source,
        };
        tracing::warn!("{e}");
        send(&Output::NotWritten {
            what: e.what.clone(),
            path: e.path.clone(),
            error: e.source.to_string(),
        });
        e
    }
}

/// One message on the starter's pipe (one JSON object a line).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Output {
    /// The summary the process writes to `path`, sent before the file is written.
    Summary {
        path: PathBuf,
        summary: serde_json::Value,
    },
    /// An output that could not be written, and the error.
    NotWritten {
        what: String,
        path: PathBuf,
        error: String,
    },
}

static PIPE: OnceLock<Option<Mutex<std::fs::File>>> = OnceLock::new();

/// Takes the starter's pipe, if [`PIPE_ENV`] names one meant for this process, and marks it
/// close-on-exec so that the processes this one starts do not hold it open. Called once at the
/// start (by [`crate::init_tracing`]), before any process is started.
pub fn claim() {
    PIPE.get_or_init(|| {
        let value = std::env::var(PIPE_ENV).ok()?;
        let (fd, pid) = value.split_once(':')?;
        let fd: RawFd = fd.parse().ok()?;
        let pid: libc::pid_t = pid.parse().ok()?;
        // SAFETY: getppid has no preconditions.
        if fd < 3 || unsafe { libc::getppid() } != pid {
            return None;
        }
        // SAFETY: F_SETFD on an fd number: fails with EBADF when it is not open, changes nothing
        // else.
        if unsafe { libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC) } != 0 {
            return None;
        }
        // SAFETY: the fd is open (fcntl succeeded), the parent named it for this process only
        // (its pid checked above), and nothing else in this process knows its number: this File
        // is its only owner.
        Some(Mutex::new(unsafe { std::fs::File::from_raw_fd(fd) }))
    });
}

/// Sends `message` to the starter, if there is one; a starter that has gone costs nothing.
pub fn send(message: &Output) {
    let Some(Some(pipe)) = PIPE.get() else {
        return;
    };
    let Ok(mut line) = serde_json::to_vec(message) else {
        return;
    };
    line.push(b'\n');
    if let Ok(mut f) = pipe.lock() {
        let _ = f.write_all(&line);
    }
}

/// Writes `summary` as pretty JSON to `path` through a temporary file, so that a reader never
/// sees a half-written summary and a failed write leaves none behind; the starter gets it too.
pub fn write_summary(path: &Path, summary: &impl Serialize) -> Result<(), NotWritten> {
    let value = serde_json::to_value(summary)
        .map_err(|e| NotWritten::tell("the summary", path, std::io::Error::other(e)))?;
    send(&Output::Summary {
        path: path.to_path_buf(),
        summary: value.clone(),
    });
    let text = serde_json::to_string_pretty(&value)
        .map_err(|e| NotWritten::tell("the summary", path, std::io::Error::other(e)))?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            NotWritten::tell("the summary", path, e)
        })
}

/// Whether `error` (or one of its causes) is only an output that could not be written.
pub fn is_not_written(error: &(dyn std::error::Error + 'static)) -> bool {
    std::iter::successors(Some(error), |e| e.source()).any(|e| e.is::<NotWritten>())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("delta-service-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_summary_that_cannot_be_renamed_leaves_no_temporary_file() {
        let d = dir("rename");
        // A directory in the way: the temporary file is written, the rename fails.
        let path = d.join("delta-controller.json");
        std::fs::create_dir(&path).unwrap();
        std::fs::write(path.join("x"), "keeps the directory non-empty").unwrap();
        let e = write_summary(&path, &serde_json::json!({"cycles": 3})).unwrap_err();
        assert_eq!(e.path, path);
        assert!(e.to_string().starts_with("cannot write the summary"), "{e}");
        assert!(!path.with_extension("json.tmp").exists());
        let left: Vec<_> = std::fs::read_dir(&d).unwrap().collect();
        assert_eq!(left.len(), 1, "only the directory in the way: {left:?}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_summary_is_written_whole() {
        let d = dir("whole");
        let path = d.join("s.json");
        write_summary(&path, &serde_json::json!({"cycles": 3})).unwrap();
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(v["cycles"], 3);
        assert!(!path.with_extension("json.tmp").exists());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn only_an_output_error_is_not_written() {
        let e: anyhow::Error = NotWritten {
            what: "the torque trace".into(),
            path: "/x/torque.csv".into(),
            source: std::io::Error::from_raw_os_error(libc::ENOSPC),
        }
        .into();
        let e = e.context("at the end of the run");
        assert!(is_not_written(e.as_ref()));
        let other = anyhow::anyhow!("the I/O process vanished");
        assert!(!is_not_written(other.as_ref()));
    }
}
