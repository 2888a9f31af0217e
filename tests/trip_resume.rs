//! A trip of the drives in a running realtime cell, and the operator's reset after it: the
//! controller freezes its law while the I/O process holds the drives (no torque, nothing adapts),
//! and after `deltactl reset` it resumes from the pose where the brakes held the robot, at the
//! holding torque of that pose. The trip is the torque watchdog's: the controller is stopped
//! (SIGSTOP) until the I/O process has latched it, then continued.

use delta_integration_tests::{Probe, Sandbox, read_json, shipped_config};
use delta_protocol::registry::IO_STATUS;
use delta_protocol::services;
use delta_protocol::{ControllerMode, FaultCode, IoStatus, WatchdogState};
use delta_robot::Vector3;
use std::process::{Child, Command};
use std::time::Duration;

const GENEROUS: Duration = Duration::from_secs(20);
/// Torques after the resume compared with the holding torque.
const CHECKED: usize = 200;

fn signal(child: &Child, signal: &str) {
    let status = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(child.id().to_string())
        .status()
        .unwrap();
    assert!(status.success(), "kill -{signal}");
}

/// (cycle, τ, q) of every computed cycle in the controller's trace.
fn trace_rows(path: &std::path::Path) -> Vec<(u64, [f64; 3], [f64; 3])> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|line| {
            let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
            (f[0] as u64, [f[1], f[2], f[3]], [f[4], f[5], f[6]])
        })
        .collect()
}

#[test]
fn a_trip_freezes_the_law_and_the_reset_resumes_at_the_holding_torque() {
    let sandbox = Sandbox::new("trip-resume");
    let cell = delta_protocol::CellName::new("cell0").unwrap();
    let trace = sandbox.out.join("trace.csv");
    let summary = sandbox.out.join("ctrl.json");
    let mut io_status =
        Probe::<IoStatus>::new(&sandbox, &IO_STATUS.name(&cell), &services::IO_STATUS_QOS);
    let mut ctrl_status = sandbox.controller_status();
    let controller = sandbox.spawn(
        "delta-controller",
        &[
            "--trace",
            trace.to_str().unwrap(),
            "--summary",
            summary.to_str().unwrap(),
        ],
    );
    let mut planner = sandbox.spawn("delta-planner", &[]);
    let mut io = sandbox.spawn("delta-sim-io", &["--duration", "60"]);
    ctrl_status.wait_for("tracking", GENEROUS, |s| {
        s.mode == ControllerMode::Tracking as u8 && s.header.cycle > 2000
    });

    // The controller stops answering until the watchdog has tripped: brakes in, fault latched.
    signal(&controller, "STOP");
    let tripped = io_status.wait_for("watchdog trip", GENEROUS, |s| {
        s.watchdog == WatchdogState::Tripped as u8
    });
    signal(&controller, "CONT");
    let frozen = ctrl_status.wait_for("frozen", GENEROUS, |s| {
        s.mode == ControllerMode::Frozen as u8
    });
    assert_eq!(
        frozen.fault.code,
        FaultCode::TorqueTimeout as u16,
        "ctrl/status names the I/O's fault: {frozen:?}"
    );
    assert!(frozen.header.cycle >= tripped.header.cycle, "{frozen:?}");
    // Without a planner the resume is at rest (a running stream that happens to be at rest
    // where the robot stopped would be taken up again, and move the robot within the torques
    // checked below).
    signal(&planner, "TERM");
    let _ = planner.wait();

    // Two seconds against braked joints: no torque goes out and nothing adapts.
    std::thread::sleep(Duration::from_secs(2));
    let still = ctrl_status.wait_for("still frozen", GENEROUS, |s| {
        s.header.cycle > frozen.header.cycle + 1000
    });
    assert_eq!(still.mode, ControllerMode::Frozen as u8, "{still:?}");
    assert_eq!(
        (still.b0, still.b1),
        (frozen.b0, frozen.b1),
        "the adaptive gains stay as at the trip"
    );
    let io_frozen = io_status.wait_for("I/O while frozen", GENEROUS, |_| true);
    assert!(
        io_frozen.applied_torque_cycle < frozen.header.cycle,
        "no torque from the frozen controller: {io_frozen:?}"
    );

    sandbox.deltactl_reset();
    io_status.wait_for("armed by the resumed controller", GENEROUS, |s| {
        s.watchdog == WatchdogState::Armed as u8 && s.fault.code == 0
    });
    let resumed = ctrl_status.wait_for("resumed and holding", GENEROUS, |s| {
        s.mode == ControllerMode::Holding as u8 && s.header.cycle > still.header.cycle + 2 * 200
    });
    assert_eq!(resumed.fault.code, 0, "{resumed:?}");

    signal(&io, "TERM");
    let _ = io.wait();
    let mut controller = controller;
    let _ = controller.wait();

    let s = read_json(&summary);
    assert_eq!(s["freezes"], 1, "{s}");
    assert!(s["frozen_cycles"].as_u64().unwrap() > 1000, "{s}");
    let rows: Vec<_> = trace_rows(&trace)
        .into_iter()
        .filter(|r| r.0 > still.header.cycle)
        .collect();
    assert!(
        rows.len() >= CHECKED,
        "{} cycles after the resume",
        rows.len()
    );
    let cfg = shipped_config();
    let model = cfg.model(0.0);
    let pose = Vector3::from(rows[0].2);
    let holding = model.gravity(&pose).unwrap();
    for (i, (cycle, tau, _)) in rows.iter().take(CHECKED).enumerate() {
        let off = (Vector3::from(*tau) - holding).norm();
        assert!(
            off <= 0.1 * holding.norm(),
            "torque {i} after the resume (cycle {cycle}) {tau:?} is {off:.3} N·m off the \
             holding torque {holding:?}"
        );
    }
}
