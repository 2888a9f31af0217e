//! Retention (`[logger].max_total_mib`, `[logger].max_age_h`): the logger deletes its own oldest
//! closed files so that they and the open one stay within both.
//!
//! Its own: every file a logger of the cell closes in the directory is recorded in the
//! directory's ledger, `.delta-logger-<cell>.ledger` (one JSON line per file closed or deleted),
//! with its device, inode, size and modification time. Only a file of the ledger whose device,
//! inode, size and modification time are still those it was closed with is ever deleted: a file
//! the logger did not write, one replaced or grown since, and the open one (never in the ledger)
//! are left alone. The ledger survives restarts, so a logger that runs for months under systemd
//! bounds all it wrote, not one run.

use serde::{Deserialize, Serialize};
use std::io::Write;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// A closed file of the ledger.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Closed {
    path: PathBuf,
    bytes: u64,
    dev: u64,
    ino: u64,
    /// Its modification time [ns since the Unix epoch] as it was closed.
    mtime_ns: i128,
    closed_unix_ms: u64,
}

/// One line of the ledger.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Line {
    Closed(Closed),
    Deleted(PathBuf),
}

/// A file retention deleted, as the summary lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Deletion {
    pub file: PathBuf,
    pub bytes: u64,
    /// `max_total_mib` or `max_age_h`: the limit that required it.
    pub reason: String,
    /// When the file was closed and when it was deleted [ms since the Unix epoch].
    pub closed_unix_ms: u64,
    pub deleted_unix_ms: u64,
}

/// The retention of one directory's files of one cell.
#[derive(Debug)]
pub struct Retention {
    ledger: PathBuf,
    max_total_bytes: Option<u64>,
    max_age: Option<Duration>,
    /// Oldest first.
    closed: Vec<Closed>,
    deleted: Vec<Deletion>,
}

fn unix_ms(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// Whether `path` is still the file that was closed as `c`.
fn unchanged(path: &Path, c: &Closed) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| {
        m.is_file()
            && m.dev() == c.dev
            && m.ino() == c.ino
            && m.len() == c.bytes
            && mtime_ns(&m) == c.mtime_ns
    })
}

fn mtime_ns(m: &std::fs::Metadata) -> i128 {
    i128::from(m.mtime()) * 1_000_000_000 + i128::from(m.mtime_nsec())
}

impl Retention {
    /// The ledger file of `cell`'s logs in `directory`.
    pub fn ledger_path(directory: &Path, cell: &str) -> PathBuf {
        directory.join(format!(".delta-logger-{cell}.ledger"))
    }

    /// Reads the ledger (a missing one is empty) and keeps the files that are still as they were
    /// closed; `None` when neither limit is set (no ledger is kept then).
    pub fn open(
        directory: &Path,
        cell: &str,
        max_total_bytes: Option<u64>,
        max_age: Option<Duration>,
    ) -> Option<Retention> {
        if max_total_bytes.is_none() && max_age.is_none() {
            return None;
        }
        let ledger = Self::ledger_path(directory, cell);
        let mut closed: Vec<Closed> = Vec::new();
        if let Ok(text) = std::fs::read_to_string(&ledger) {
            for line in text.lines() {
                match serde_json::from_str::<Line>(line) {
                    Ok(Line::Closed(c)) => {
                        closed.retain(|o| o.path != c.path);
                        closed.push(c);
                    }
                    Ok(Line::Deleted(p)) => closed.retain(|o| o.path != p),
                    // A line cut by a full disk or a crash: what follows it is still read.
                    Err(_) => {}
                }
            }
        }
        let before = closed.len();
        closed.retain(|c| unchanged(&c.path, c));
        if closed.len() != before {
            tracing::info!(
                ledger = %ledger.display(),
                forgotten = before - closed.len(),
                "retention: files of the ledger that are gone or changed are no longer the logger's"
            );
        }
        closed.sort_by_key(|c| c.closed_unix_ms);
        Some(Retention {
            ledger,
            max_total_bytes,
            max_age,
            closed,
            deleted: Vec::new(),
        })
    }

    fn append(&self, line: &Line) {
        let Ok(mut text) = serde_json::to_vec(line) else {
            return;
        };
        text.push(b'\n');
        let r = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.ledger)
            .and_then(|mut f| f.write_all(&text));
        if let Err(e) = r {
            tracing::warn!(
                ledger = %self.ledger.display(),
                "retention: cannot write the ledger ({e}); this run's files are still bounded"
            );
        }
    }

    /// Records a file the logger has just closed (finalised, fsynced).
    pub fn closed(&mut self, path: &Path) {
        let Ok(m) = std::fs::symlink_metadata(path) else {
            return;
        };
        let c = Closed {
            path: path.to_path_buf(),
            bytes: m.len(),
            dev: m.dev(),
            ino: m.ino(),
            mtime_ns: mtime_ns(&m),
            closed_unix_ms: unix_ms(SystemTime::now()),
        };
        self.append(&Line::Closed(c.clone()));
        self.closed.push(c);
    }

    /// Bytes of the closed files the logger keeps.
    pub fn closed_bytes(&self) -> u64 {
        self.closed.iter().map(|c| c.bytes).sum()
    }

    /// Deletes the oldest closed files while they and `open_bytes` (the file being written)
    /// exceed `max_total_mib`, and every file closed longer ago than `max_age_h`. Returns how many
    /// it deleted.
    pub fn enforce(&mut self, open_bytes: u64, now: SystemTime) -> usize {
        let now_ms = unix_ms(now);
        let mut n = 0;
        if let Some(age) = self.max_age {
            let limit = age.as_millis() as u64;
            while let Some(c) = self.closed.first()
                && now_ms.saturating_sub(c.closed_unix_ms) > limit
            {
                n += usize::from(self.delete_oldest("max_age_h", now_ms));
            }
        }
        if let Some(max) = self.max_total_bytes {
            while !self.closed.is_empty() && self.closed_bytes() + open_bytes > max {
                n += usize::from(self.delete_oldest("max_total_mib", now_ms));
            }
        }
        n
    }

    /// Removes the oldest closed file from the ledger and deletes it if it is still the file the
    /// logger closed; whether it deleted one.
    fn delete_oldest(&mut self, reason: &str, now_ms: u64) -> bool {
        let c = self.closed.remove(0);
        self.append(&Line::Deleted(c.path.clone()));
        if !unchanged(&c.path, &c) {
            tracing::warn!(
                file = %c.path.display(),
                "retention: not deleted, it is no longer the file the logger closed"
            );
            return false;
        }
        match std::fs::remove_file(&c.path) {
            Ok(()) => {
                tracing::info!(
                    file = %c.path.display(),
                    bytes = c.bytes,
                    reason,
                    "retention: deleted the oldest log file"
                );
                self.deleted.push(Deletion {
                    file: c.path,
                    bytes: c.bytes,
                    reason: reason.to_string(),
                    closed_unix_ms: c.closed_unix_ms,
                    deleted_unix_ms: now_ms,
                });
                true
            }
            Err(e) => {
                tracing::warn!(file = %c.path.display(), "retention: cannot delete: {e}");
                false
            }
        }
    }

    /// Every file deleted so far.
    pub fn deletions(&self) -> &[Deletion] {
        &self.deleted
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("delta-retention-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn file(d: &Path, name: &str, bytes: usize) -> PathBuf {
        let p = d.join(name);
        std::fs::write(&p, vec![7u8; bytes]).unwrap();
        p
    }

    #[test]
    fn the_oldest_own_files_go_first_and_nothing_else() {
        let d = dir("total");
        let foreign = file(&d, "foreign.mcap", 5000);
        let mut r = Retention::open(&d, "cell0", Some(3000), None).unwrap();
        let a = file(&d, "a.mcap", 1000);
        r.closed(&a);
        let b = file(&d, "b.mcap", 1000);
        r.closed(&b);
        let c = file(&d, "c.mcap", 1000);
        r.closed(&c);
        // The open file's 1500 bytes count: a and b must go.
        assert_eq!(r.enforce(1500, SystemTime::now()), 2);
        assert!(!a.exists() && !b.exists() && c.exists() && foreign.exists());
        let gone: Vec<_> = r.deletions().iter().map(|x| x.file.clone()).collect();
        assert_eq!(gone, [a.clone(), b.clone()]);
        assert!(r.deletions().iter().all(|x| x.reason == "max_total_mib"));
        // A restarted logger reads the ledger: c is still its own, a and b are not listed.
        let mut again = Retention::open(&d, "cell0", Some(1000), None).unwrap();
        assert_eq!(again.closed_bytes(), 1000);
        assert_eq!(again.enforce(1, SystemTime::now()), 1);
        assert!(!c.exists() && foreign.exists());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_file_changed_since_it_was_closed_is_not_deleted() {
        let d = dir("changed");
        let mut r = Retention::open(&d, "cell0", Some(100), None).unwrap();
        let a = file(&d, "a.mcap", 1000);
        r.closed(&a);
        // Someone else's file now has the name (possibly the same inode number).
        std::fs::remove_file(&a).unwrap();
        let a2 = file(&d, "a.mcap", 1001);
        assert_eq!(r.enforce(0, SystemTime::now()), 0);
        assert!(a2.exists());
        assert!(r.deletions().is_empty());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn files_older_than_the_age_limit_go() {
        let d = dir("age");
        let mut r = Retention::open(&d, "cell0", None, Some(Duration::from_secs(3600))).unwrap();
        let a = file(&d, "a.mcap", 10);
        r.closed(&a);
        let b = file(&d, "b.mcap", 10);
        r.closed(&b);
        assert_eq!(r.enforce(0, SystemTime::now()), 0);
        // Two hours later.
        let later = SystemTime::now() + Duration::from_secs(7200);
        assert_eq!(r.enforce(0, later), 2);
        assert!(!a.exists() && !b.exists());
        assert!(r.deletions().iter().all(|x| x.reason == "max_age_h"));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn without_limits_no_ledger_is_kept() {
        let d = dir("none");
        assert!(Retention::open(&d, "cell0", None, None).is_none());
        assert!(!Retention::ledger_path(&d, "cell0").exists());
        let _ = std::fs::remove_dir_all(&d);
    }
}
