//! A full disk, as a new user meets it: the run directory or the log directory on a small tmpfs
//! (made and removed by each test; without root the tests skip, saying so). A full disk costs the
//! files, never the report, and never looks like a failed process.

use delta_config::LogCompression;
use delta_integration_tests::python::python_or_skip;
use delta_integration_tests::tmpfs::Tmpfs;
use delta_integration_tests::{Sandbox, bin_dir, one_cell, run_report};
use delta_logger::sink::{Counters, Item, Sink, SinkOptions};
use delta_protocol::{CellName, Epoch, Header, TorqueCommand};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Opens FILE with the Python `mcap` package's `make_reader` (which needs the summary and the
/// footer) and prints the cycles of its messages as JSON, or exits 2 naming what it raised.
const CYCLES_WITH_PYTHON_MCAP: &str = r#"
import json, sys
from mcap.reader import make_reader
try:
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f)
        count = reader.get_summary().statistics.message_count
        cycles = [json.loads(m.data)["header"]["cycle"] for _s, _c, m in reader.iter_messages()]
except Exception as e:
    print(f"{type(e).__name__}: {e}", file=sys.stderr)
    sys.exit(2)
print(json.dumps({"cycles": cycles, "message_count": count}))
"#;

/// The cycles of `file` as `make_reader` reads them, or what it raised.
fn cycles_with_make_reader(python: &Path, file: &Path) -> Result<Vec<u64>, String> {
    let out = Command::new(python)
        .arg("-c")
        .arg(CYCLES_WITH_PYTHON_MCAP)
        .arg(file)
        .output()
        .unwrap();
    match out.status.code() {
        Some(0) => {
            let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            let cycles: Vec<u64> = v["cycles"]
                .as_array()
                .unwrap()
                .iter()
                .map(|c| c.as_u64().unwrap())
                .collect();
            assert_eq!(v["message_count"].as_u64().unwrap(), cycles.len() as u64);
            Ok(cycles)
        }
        Some(2) => Err(String::from_utf8_lossy(&out.stderr).into_owned()),
        _ => panic!(
            "the Python reader failed: {}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ),
    }
}

fn torque(k: u64) -> Item {
    Item::Torque(TorqueCommand::new(
        Header::new(k, 1_000 + k, Epoch::from_raw(5).unwrap()),
        9,
        [k as f64, 0.5, -0.25],
    ))
}

/// A sink writing uncompressed 16 KiB chunks into `dir`, with no limit unless the test sets one.
fn options(dir: &Path) -> SinkOptions {
    SinkOptions {
        directory: dir.to_path_buf(),
        base_name: "disk".into(),
        rotate_size_bytes: None,
        rotate_interval: None,
        chunk_size_bytes: 16 * 1024,
        flush_interval: Duration::from_secs(60),
        compression: LogCompression::None,
        cell: CellName::new("cell0").unwrap(),
        metadata: BTreeMap::new(),
        max_total_bytes: None,
        max_age: None,
        min_free_bytes: None,
    }
}

fn sink(opts: SinkOptions) -> (Sink, Arc<Counters>) {
    let counters = Arc::new(Counters::default());
    let s = Sink::new(opts, counters.clone(), Box::new(BTreeMap::new)).unwrap();
    (s, counters)
}

fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    v.sort();
    v
}

fn total_bytes(files: &[PathBuf]) -> u64 {
    files
        .iter()
        .map(|f| std::fs::metadata(f).map_or(0, |m| m.len()))
        .sum()
}

#[test]
fn retention_holds_the_total_within_its_limit_and_deletes_only_its_own_oldest_files() {
    let Some(disk) = Tmpfs::mount_or_skip("retention", 16 * 1024) else {
        return;
    };
    let foreign = disk.path().join("not-the-loggers.mcap");
    std::fs::write(&foreign, vec![1u8; 100_000]).unwrap();
    let max_total = 1 << 20;
    let mut o = options(disk.path());
    o.rotate_size_bytes = Some(256 * 1024);
    o.max_total_bytes = Some(max_total);
    let (mut s, counters) = sink(o);
    let n = 40_000;
    let mut largest = 0;
    for k in 0..n {
        s.write(&torque(k)).unwrap();
        if k % 50 == 0 {
            let own: Vec<PathBuf> = mcap_files(disk.path())
                .into_iter()
                .filter(|f| *f != foreign)
                .collect();
            let total = total_bytes(&own);
            largest = largest.max(total);
            assert!(
                total <= max_total,
                "{total} bytes after {k} messages: {own:?}"
            );
        }
    }
    let summary = s.finish().unwrap();
    assert!(largest > max_total / 2, "the limit was reached: {largest}");
    assert!(foreign.exists(), "a file the logger did not write stays");
    assert!(
        summary.deleted.len() >= 3,
        "{} MB written in 256 KiB files: {:?}",
        summary.bytes_written / 1_000_000,
        summary.deleted
    );
    assert!(summary.deleted.iter().all(|d| d.reason == "max_total_mib"));
    assert_eq!(
        counters.deleted_files.load(Ordering::Relaxed),
        summary.deleted.len() as u64
    );
    // What was deleted is the oldest: the files left hold the newest cycles, up to the last.
    let kept: Vec<&PathBuf> = summary.files.iter().filter(|f| f.exists()).collect();
    for d in &summary.deleted {
        assert!(!d.file.exists());
        assert!(
            summary.files.iter().position(|f| *f == d.file)
                < summary.files.iter().position(|f| f == kept[0])
        );
    }
    let Some(python) = python_or_skip("retention: the files left open with make_reader") else {
        return;
    };
    let mut next: Option<u64> = None;
    for f in &kept {
        let cycles = cycles_with_make_reader(&python, f).unwrap_or_else(|e| panic!("{f:?}: {e}"));
        for c in cycles {
            assert!(next.is_none_or(|n| c == n), "contiguous in the files left");
            next = Some(c + 1);
        }
    }
    assert_eq!(next, Some(n), "the newest cycle is kept");
}

/// Writes zeros into `dir/filler` up to `bytes` (all the room there is when `None`).
fn filler(dir: &Path, bytes: Option<u64>) -> PathBuf {
    use std::io::Write;
    let path = dir.join("filler");
    let mut f = std::fs::File::create(&path).unwrap();
    let block = vec![0u8; 4096];
    let mut written = 0;
    while bytes.is_none_or(|b| written < b) {
        match f.write(&block) {
            Ok(0) | Err(_) => break,
            Ok(n) => written += n as u64,
        }
    }
    path
}

#[test]
fn the_guard_closes_a_readable_file_before_the_limit_and_resumes_in_a_new_one() {
    let Some(disk) = Tmpfs::mount_or_skip("guard", 8 * 1024) else {
        return;
    };
    let room = filler(disk.path(), Some(3 << 20));
    let min_free = 2 << 20;
    let mut o = options(disk.path());
    o.min_free_bytes = Some(min_free);
    let (mut s, counters) = sink(o);
    let first = s.current_path().unwrap().to_path_buf();
    let mut k = 0;
    while !counters.disk_full.load(Ordering::Relaxed) {
        s.write(&torque(k)).unwrap();
        k += 1;
        assert!(k < 2_000_000, "the guard never stopped the writing");
    }
    let stopped_at = k;
    assert!(
        disk.free_bytes() >= min_free,
        "{} bytes free, {min_free} kept",
        disk.free_bytes()
    );
    assert_eq!(s.current_path(), None, "not writing");
    let stop = s.disk_full()[0].clone();
    assert_eq!(stop.file, first);
    assert!(stop.cause.starts_with("min_free_mib"), "{}", stop.cause);
    assert_eq!(stop.min_free_bytes, min_free);
    assert!(stop.free_bytes >= min_free, "{stop:?}");
    // Messages while stopped are counted, in no file; the logger goes on.
    for _ in 0..100 {
        s.write(&torque(k)).unwrap();
        k += 1;
    }
    assert_eq!(counters.messages_not_written.load(Ordering::Relaxed), 100);
    s.tick(Instant::now() + Duration::from_secs(2)).unwrap();
    assert_eq!(s.current_path(), None, "still no room");
    // Room again: the next look starts a new file.
    std::fs::remove_file(&room).unwrap();
    s.tick(Instant::now() + Duration::from_secs(4)).unwrap();
    let second = s.current_path().expect("writing again").to_path_buf();
    assert_ne!(second, first);
    assert!(!counters.disk_full.load(Ordering::Relaxed));
    let resumed_from = k;
    for _ in 0..1000 {
        s.write(&torque(k)).unwrap();
        k += 1;
    }
    let summary = s.finish().unwrap();
    assert_eq!(summary.disk_full.len(), 1);
    assert_eq!(summary.disk_full[0].resumed_in.as_ref(), Some(&second));
    assert_eq!(summary.messages_not_written, 100);
    let Some(python) = python_or_skip("guard: the closed file opens with make_reader") else {
        return;
    };
    let closed = cycles_with_make_reader(&python, &first).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        closed,
        (0..stopped_at).collect::<Vec<_>>(),
        "every message up to the stop"
    );
    let after = cycles_with_make_reader(&python, &second).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(after, (resumed_from..k).collect::<Vec<_>>());
}

#[test]
fn a_sudden_enospc_names_the_file_and_leaves_it_for_deltactl_export_repair() {
    let Some(disk) = Tmpfs::mount_or_skip("enospc", 6 * 1024) else {
        return;
    };
    // What "another process" takes back at the end, so that the repair (which writes the
    // repaired file beside the cut one) has room to work.
    let other = filler(disk.path(), Some(4 << 20));
    let (mut s, counters) = sink(options(disk.path()));
    let file = s.current_path().unwrap().to_path_buf();
    let mut k = 0;
    while !counters.disk_full.load(Ordering::Relaxed) {
        s.write(&torque(k)).unwrap();
        k += 1;
        assert!(k < 2_000_000, "the disk never filled");
    }
    let flushed = counters.messages_flushed.load(Ordering::Relaxed);
    let stop = s.disk_full()[0].clone();
    assert_eq!(stop.file, file);
    assert!(stop.cause.contains("ENOSPC"), "{}", stop.cause);
    assert!(
        stop.cause.contains(file.to_str().unwrap()),
        "{}",
        stop.cause
    );
    let summary = s.finish().expect("a full disk is no error of the logger");
    assert_eq!(summary.disk_full.len(), 1);
    std::fs::remove_file(&other).unwrap();
    let Some(python) = python_or_skip("enospc: the repaired file opens with make_reader") else {
        return;
    };
    assert!(
        cycles_with_make_reader(&python, &file).is_err(),
        "the file the disk cut has no footer"
    );
    let out = Command::new(bin_dir().join("deltactl"))
        .args(["export", "--repair"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "deltactl export --repair: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cycles = cycles_with_make_reader(&python, &file).unwrap_or_else(|e| panic!("{e}"));
    // Every chunk the kernel took whole is kept.
    assert!(
        cycles.len() as u64 >= flushed,
        "{} of {flushed}",
        cycles.len()
    );
    assert_eq!(cycles, (0..cycles.len() as u64).collect::<Vec<_>>());
}

#[test]
fn a_run_on_a_full_disk_keeps_its_figures_and_names_no_failed_process() {
    let Some(disk) = Tmpfs::mount_or_skip("report-on-full-disk", 192) else {
        return;
    };
    let _cell = one_cell();
    let sandbox = Sandbox::new("report-on-full-disk");
    // 2 s at 2 kHz: a torque trace of about 1 MB, five times the disk.
    let run = sandbox.spawn_deltactl_run_in(
        disk.path(),
        &["--duration", "2", "--clock", "lockstep", "--no-log"],
    );
    let (code, r) = run_report(run);
    assert_eq!(r["failed_process"], serde_json::Value::Null, "{r}");
    assert_eq!(code, Some(3), "completed, with outputs not written: {r}");
    assert_eq!(r["cycles"], 4000, "{r}");
    for figure in [
        "rms_error_rad",
        "max_error_rad",
        "rms_torque_nm",
        "deadline_misses",
    ] {
        assert!(!r[figure].is_null(), "{figure}: {r}");
    }
    let not_written = r["not_written"].as_array().expect("not_written");
    let trace = not_written
        .iter()
        .find(|n| n["process"] == "delta-controller" && n["what"] == "the torque trace")
        .unwrap_or_else(|| panic!("the trace is reported not written: {r}"));
    assert_eq!(
        trace["path"].as_str().unwrap(),
        disk.path().join("torque.csv").to_str().unwrap()
    );
    assert!(
        trace["error"]
            .as_str()
            .unwrap()
            .contains("No space left on device"),
        "{trace}"
    );
    // Neither a cut trace nor a temporary summary is left behind.
    let names: Vec<String> = std::fs::read_dir(disk.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");
    assert!(!names.iter().any(|n| n == "torque.csv"), "{names:?}");
    // Every summary the disk did not take is named, with its reason.
    for process in ["delta-controller", "delta-planner", "delta-sim-io"] {
        let file = format!("{process}.json");
        assert!(
            names.contains(&file)
                || not_written
                    .iter()
                    .any(|n| n["process"] == process && n["what"] == "the summary"),
            "{process}: neither a summary nor its reason: {r}"
        );
    }
}

/// Writes zeros into `dir/filler` until the filesystem refuses more.
fn fill(dir: &std::path::Path) {
    use std::io::Write;
    let mut f = std::fs::File::create(dir.join("filler")).unwrap();
    let block = vec![0u8; 4096];
    loop {
        match f.write(&block) {
            Ok(0) | Err(_) => break,
            Ok(_) => {}
        }
    }
}

#[test]
fn summaries_the_disk_refuses_reach_the_report_through_deltactl() {
    let Some(disk) = Tmpfs::mount_or_skip("summaries-on-full-disk", 1024) else {
        return;
    };
    let _cell = one_cell();
    let sandbox = Sandbox::new("summaries-on-full-disk");
    let run = sandbox.spawn_deltactl_run_in(disk.path(), &["--duration", "3", "--no-log"]);
    // Once the cell tracks, another process takes every byte left.
    sandbox
        .controller_status()
        .wait_for("tracking", std::time::Duration::from_secs(30), |s| {
            s.mode() == Ok(delta_protocol::ControllerMode::Tracking)
        });
    fill(disk.path());
    let (code, r) = run_report(run);
    assert_eq!(r["failed_process"], serde_json::Value::Null, "{r}");
    assert_eq!(code, Some(3), "{r}");
    let not_written = r["not_written"].as_array().expect("not_written");
    for process in ["delta-controller", "delta-sim-io"] {
        let n = not_written
            .iter()
            .find(|n| n["process"] == process && n["what"] == "the summary")
            .unwrap_or_else(|| panic!("{process}'s summary is reported not written: {r}"));
        assert!(
            n["error"]
                .as_str()
                .unwrap()
                .contains("No space left on device"),
            "{n}"
        );
    }
    // The figures came through deltactl all the same.
    assert!(r["cycles"].as_u64().unwrap() > 0, "{r}");
    for figure in [
        "rms_error_rad",
        "max_error_rad",
        "rms_torque_nm",
        "deadline_misses",
    ] {
        assert!(!r[figure].is_null(), "{figure}: {r}");
    }
    let names: Vec<String> = std::fs::read_dir(disk.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");
}
