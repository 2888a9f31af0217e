//! A full disk, as a new user meets it: the run directory or the log directory on a small tmpfs
//! (made and removed by each test; without root the tests skip, saying so). A full disk costs the
//! files, never the report, and never looks like a failed process.

use delta_integration_tests::tmpfs::Tmpfs;
use delta_integration_tests::{Sandbox, one_cell, run_report};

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
