//! `deltactl snapshot`: asks the running cell's flight-mode loggers (`[logger].mode = "flight"`)
//! to write their flight recorder to a file, as a fault does: the last `flight_seconds` of every
//! service at full rate and `flight_seconds / 2` after the request. The request is an event on
//! `log/snapshot`; a logger says it has written one by counting it in `LoggerStatus::snapshots`,
//! and the file is the newest `delta-<cell>-*-flight-<NNN>-*.mcap` of the log directory. A request
//! that comes while a fault's snapshot is pending is that snapshot (it covers the request's
//! cycles); one that comes while an earlier snapshot is still being written may be answered with
//! that one's file (the count moves twice; the logger's summary lists both).

use anyhow::{Context, Result, bail};
use clap::Args;
use delta_protocol::registry::{LOG_SNAPSHOT, LOG_STATUS};
use delta_protocol::services;
use delta_service::{AtService, Cell};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Args, Debug)]
pub struct SnapshotArgs {
    #[command(flatten)]
    target: crate::cell::CellTarget,
    /// The loggers' directory, where the snapshot's file is looked for (default: `[logger].
    /// directory` of the configuration; `deltactl run` logs into its run directory).
    #[arg(long, value_name = "DIR")]
    dir: Option<PathBuf>,
}

/// How long the loggers' statuses are read before the request (they publish one per drain).
const LISTEN_FOR_LOGGERS: Duration = Duration::from_millis(300);

pub fn run(config_path: &Path, args: &SnapshotArgs) -> Result<ExitCode> {
    let common = args.target.common(config_path);
    let cell = Cell::open(&common)?;
    let logger = &cell.config.runtime.logger;
    let node = cell.node(delta_service::Role::Snapshot)?;
    let status = LOG_STATUS
        .open(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(LOG_STATUS.qos.subscriber_max_buffer_size)
        .create()
        .at(LOG_STATUS.leaf)?;
    // Each logger by its epoch, with its count of snapshots.
    let mut counts: BTreeMap<u64, u16> = BTreeMap::new();
    let read = |counts: &mut BTreeMap<u64, u16>| -> Result<Option<(u64, u16)>> {
        let mut changed = None;
        while let Some(s) = status.receive().at(LOG_STATUS.leaf)? {
            let s = *s.payload();
            let before = counts.insert(s.header.epoch, s.snapshots);
            if before.is_some_and(|n| n != s.snapshots) {
                changed = Some((s.header.epoch, s.snapshots));
            }
        }
        Ok(changed)
    };
    let start = Instant::now();
    while start.elapsed() < LISTEN_FOR_LOGGERS {
        read(&mut counts)?;
        std::thread::sleep(Duration::from_millis(5));
    }
    if counts.is_empty() {
        bail!(
            "no logger of cell '{}' publishes a status on {}: nothing keeps a flight recorder",
            cell.name,
            LOG_STATUS.name(&cell.name)
        );
    }
    let notifier = LOG_SNAPSHOT
        .open(&node, &cell.name)?
        .notifier_builder()
        .default_event_id(services::SNAPSHOT_REQUEST)
        .create()
        .at(LOG_SNAPSHOT.leaf)?;
    let listeners = notifier.notify().at(LOG_SNAPSHOT.leaf)?;
    if listeners == 0 {
        bail!(
            "no logger of cell '{}' runs with [logger].mode = \"flight\" (no listener on {}): \
             nothing keeps a flight recorder",
            cell.name,
            LOG_SNAPSHOT.name(&cell.name)
        );
    }
    // The seconds after the request, the writing, and a cell running slower than real time.
    let timeout = Duration::from_secs_f64(logger.flight_seconds * 2.0 + 10.0);
    let start = Instant::now();
    let (epoch, number) = loop {
        if let Some(changed) = read(&mut counts)? {
            break changed;
        }
        if start.elapsed() > timeout {
            bail!(
                "asked {listeners} flight-mode logger(s) of cell '{}' for a snapshot; none was \
                 written within {} s (see the logger's log: a full disk stops the writing)",
                cell.name,
                timeout.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let dir = args.dir.clone().unwrap_or_else(|| logger.directory.clone());
    match newest_snapshot_file(&dir, cell.name.as_str(), number)
        .with_context(|| format!("looking for the snapshot in {}", dir.display()))?
    {
        Some(file) => println!("{}", file.display()),
        None => println!(
            "cell '{}': the logger {epoch:016x} wrote snapshot {number}; its file is not in {} \
             (give its directory with --dir; the logger's log names it)",
            cell.name,
            dir.display()
        ),
    }
    Ok(ExitCode::SUCCESS)
}

/// The newest `delta-<cell>-*-flight-<NNN>-*.mcap` of `dir`.
fn newest_snapshot_file(dir: &Path, cell: &str, number: u16) -> Result<Option<PathBuf>> {
    let prefix = format!("delta-{cell}-");
    let mark = format!("-flight-{number:03}-");
    let mut newest: Option<(std::time::SystemTime, PathBuf)> = None;
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if !(name.starts_with(&prefix) && name.contains(&mark) && name.ends_with(".mcap")) {
            continue;
        }
        let modified = entry.metadata()?.modified()?;
        if newest.as_ref().is_none_or(|(t, _)| modified > *t) {
            newest = Some((modified, entry.path()));
        }
    }
    Ok(newest.map(|(_, p)| p))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_newest_file_of_the_snapshot_is_found() {
        let dir = std::env::temp_dir().join(format!("deltactl-snapshot-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let old = dir.join("delta-cell0-20260101T000000Z-flight-002-000.mcap");
        let new = dir.join("delta-cell0-20260102T000000Z-flight-002-000.mcap");
        std::fs::write(&old, b"x").unwrap();
        std::thread::sleep(Duration::from_millis(20));
        std::fs::write(&new, b"x").unwrap();
        std::fs::write(
            dir.join("delta-cell1-20260103T000000Z-flight-002-000.mcap"),
            b"x",
        )
        .unwrap();
        std::fs::write(dir.join("delta-cell0-20260103T000000Z-000.mcap"), b"x").unwrap();
        assert_eq!(newest_snapshot_file(&dir, "cell0", 2).unwrap(), Some(new));
        assert_eq!(newest_snapshot_file(&dir, "cell0", 3).unwrap(), None);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
