//! `deltactl run` as the cell's supervisor, tried as a new user would: `kill -9` of one of its
//! processes mid-run. A dead planner is started again and tracking resumes; a dead logger is
//! reported and the cell runs on; a dead controller leaves the drives to the I/O watchdog. Every
//! run prints its report, with the process that died and how.

use delta_integration_tests::{Sandbox, one_cell, read_json, run_report};
use delta_protocol::ControllerMode;
use std::process::Child;
use std::time::Duration;

const GENEROUS: Duration = Duration::from_secs(30);

/// `deltactl run --json` of this sandbox, started in the background.
fn start_run(sandbox: &Sandbox, duration_s: f64) -> Child {
    sandbox.spawn_deltactl_run(&["--duration", &duration_s.to_string()])
}

/// The pid of this sandbox's process running `binary` (its command line names the prefix).
fn pid_of(sandbox: &Sandbox, binary: &str) -> Option<i32> {
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: i32 = e.file_name().to_str()?.parse().ok()?;
        let cmdline = std::fs::read(e.path().join("cmdline")).ok()?;
        let args: Vec<&[u8]> = cmdline.split(|b| *b == 0).collect();
        let exe = std::path::Path::new(std::str::from_utf8(args.first()?).ok()?).file_name()?;
        let ours = args
            .windows(2)
            .any(|w| w[0] == b"--ipc-prefix" && w[1] == sandbox.prefix.as_bytes());
        (exe == binary && ours).then_some(pid)
    })
}

fn kill9(pid: i32) {
    // SAFETY: `kill` on a pid just read from /proc whose command line names this test's unique
    // iceoryx2 prefix.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
}

fn ended_of<'a>(report: &'a serde_json::Value, process: &str) -> Vec<&'a str> {
    report["processes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["process"] == process)
        .map(|p| p["ended"].as_str().unwrap())
        .collect()
}

#[test]
fn a_planner_killed_under_deltactl_run_is_started_again_and_tracking_resumes() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("restart-planner");
    let run = start_run(&sandbox, 6.0);
    let mut status = sandbox.controller_status();
    let tracking = status.wait_for("tracking", GENEROUS, |s| {
        s.mode() == Ok(ControllerMode::Tracking) && s.header.cycle > 1000
    });
    kill9(pid_of(&sandbox, "delta-planner").expect("the planner runs"));
    // The hold between the death and the successor's stream is short, and this test's own
    // stall could miss every status of it: the controller's summary counts it below.
    let resumed = status.wait_for("tracking a new planner's stream", GENEROUS, |s| {
        s.mode() == Ok(ControllerMode::Tracking) && s.planner_epoch != tracking.planner_epoch
    });
    assert_ne!(resumed.planner_epoch, 0);
    let (code, r) = run_report(run);
    assert_eq!(r["planner_restarts"], 1, "{r}");
    assert_eq!(r["failed_process"], serde_json::Value::Null, "{r}");
    assert_eq!(
        ended_of(&r, "delta-planner"),
        vec!["exit code 0", "signal 9 (SIGKILL)"],
        "the running planner and the one killed: {r}"
    );
    assert_eq!(r["faults"], serde_json::json!([]), "{r}");
    assert_eq!(code, Some(3), "completed with a restart: {r}");
    // The restarted planner planned from the held reference and its stream was followed.
    let successor: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(sandbox.out.join("delta-planner.1.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(successor["start"], "from-hold", "{successor}");
    assert!(successor["transfer_cycles"].as_u64().unwrap() > 0);
    let controller = read_json(&sandbox.out.join("delta-controller.json"));
    assert!(
        controller["hold_cycles"].as_u64().is_some_and(|n| n > 0),
        "the controller held between the two streams: {controller}"
    );
}

#[test]
fn a_logger_killed_under_deltactl_run_is_reported_and_the_cell_runs_to_the_end() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("kill-logger");
    let run = start_run(&sandbox, 3.0);
    let mut status = sandbox.controller_status();
    status.wait_for("tracking", GENEROUS, |s| {
        s.mode() == Ok(ControllerMode::Tracking) && s.header.cycle > 500
    });
    kill9(pid_of(&sandbox, "delta-logger").expect("the logger runs"));
    let (code, r) = run_report(run);
    assert_eq!(r["cycles"], 6000, "the whole run: {r}");
    assert_eq!(r["failed_process"], serde_json::Value::Null, "{r}");
    assert_eq!(r["observer_failures"][0]["process"], "delta-logger", "{r}");
    assert_eq!(
        r["observer_failures"][0]["ended"], "signal 9 (SIGKILL)",
        "{r}"
    );
    assert_eq!(r["faults"], serde_json::json!([]), "{r}");
    assert_eq!(code, Some(3), "{r}");
}

#[test]
fn a_controller_killed_under_deltactl_run_trips_the_watchdog_and_the_report_says_so() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("kill-controller");
    let run = start_run(&sandbox, 6.0);
    let mut status = sandbox.controller_status();
    status.wait_for("tracking", GENEROUS, |s| {
        s.mode() == Ok(ControllerMode::Tracking) && s.header.cycle > 500
    });
    kill9(pid_of(&sandbox, "delta-controller").expect("the controller runs"));
    let (code, r) = run_report(run);
    assert_eq!(r["failed_process"], "delta-controller", "{r}");
    assert_eq!(ended_of(&r, "delta-controller"), vec!["signal 9 (SIGKILL)"]);
    assert_eq!(
        r["watchdog_tripped"], true,
        "the drives went to the safe state: {r}"
    );
    assert!(
        r["faults"][0]
            .as_str()
            .is_some_and(|f| f.starts_with("sim-io: ") && f.contains("TorqueTimeout")),
        "{r}"
    );
    // What the dead controller could not report is null, what the clock measured is there.
    assert_eq!(r["rms_error_rad"], serde_json::Value::Null, "{r}");
    assert!(r["cycles"].as_u64().unwrap() > 500, "{r}");
    assert_eq!(code, Some(1), "{r}");
}

/// Whether `pid` still runs: a zombie has ended, only its parent has not reaped it yet.
fn running(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        // The state follows the parenthesised command name: "pid (comm) S ...".
        .and_then(|stat| stat.rsplit_once(") ").map(|(_, rest)| rest.to_string()))
        .is_some_and(|rest| !rest.starts_with('Z') && !rest.starts_with('X'))
}

#[test]
fn a_planner_swapped_in_under_deltactl_run_is_stopped_with_the_cell() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("swap-under-run");
    let run = start_run(&sandbox, 4.0);
    let mut status = sandbox.controller_status();
    status.wait_for("tracking", GENEROUS, |s| {
        s.mode() == Ok(ControllerMode::Tracking) && s.header.cycle > 500
    });
    let (swap, successor) = sandbox.swap_planner(&[]);
    assert!(
        swap.status.success(),
        "swap-planner: {}{}",
        String::from_utf8_lossy(&swap.stdout),
        String::from_utf8_lossy(&swap.stderr)
    );
    let pid: i32 = successor
        .expect("swap-planner names the successor's pid")
        .parse()
        .unwrap();
    let (code, r) = run_report(run);
    // Its own process group makes it no child of the run; the run still owns the cell's planner.
    assert!(!running(pid), "the successor {pid} outlived the run: {r}");
    assert_eq!(
        ended_of(&r, &format!("delta-planner (swapped in, pid {pid})")),
        vec!["stopped with the cell"],
        "{r}"
    );
    assert_eq!(
        ended_of(&r, "delta-planner"),
        vec!["exit code 0"],
        "the run's own planner, retired by the swap: {r}"
    );
    assert_eq!(r["failed_process"], serde_json::Value::Null, "{r}");
    assert_eq!(r["planner_restarts"], 0, "{r}");
    assert_eq!(code, Some(0), "{r}");
}
