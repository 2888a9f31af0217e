//! Hot-swap of the planner on real processes: a hand-over without a single hold cycle, and a
//! crashed planner that ends in a held reference and a replacement that is accepted only when it
//! starts where the reference is.

use delta_control::ControllerKind;
use delta_integration_tests::{
    Probe, Sandbox, bin_dir, offline, one_cell, read_json, read_torque_trace, shipped_config,
};
use delta_protocol::registry::{IO_STATE, IO_STATUS};
use delta_protocol::services;
use delta_protocol::{ControllerMode, PlannerVerdict};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

fn spawn(sandbox: &Sandbox, name: &str, args: &[&str]) -> Child {
    sandbox.spawn(name, args)
}

fn kill(child: &mut Child, signal: &str) {
    let _ = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(child.id().to_string())
        .status();
    let _ = child.wait();
}

fn max_step(series: &[[f64; 3]]) -> f64 {
    series
        .windows(2)
        .flat_map(|w| (0..3).map(move |j| (w[1][j] - w[0][j]).abs()))
        .fold(0.0, f64::max)
}

/// A lockstep cell of 20 s (ABF-NTSMC, table1, paper scenario) whose controller writes its
/// summary and torque trace into the sandbox.
struct LockstepCell {
    controller: Child,
    planner: Child,
    io: Child,
    summary: std::path::PathBuf,
    trace: std::path::PathBuf,
}

impl LockstepCell {
    fn start(sandbox: &Sandbox) -> LockstepCell {
        let summary = sandbox.out.join("ctrl.json");
        let trace = sandbox.out.join("torque.csv");
        let (s, t) = (summary.to_str().unwrap(), trace.to_str().unwrap());
        let controller_args = [
            "--clock",
            "lockstep",
            "--profile",
            "table1",
            "--summary",
            s,
            "--trace",
            t,
        ];
        let controller = spawn(sandbox, "delta-controller", &controller_args);
        let planner = spawn(sandbox, "delta-planner", &[]);
        let io = spawn(
            sandbox,
            "delta-sim-io",
            &["--clock", "lockstep", "--duration", "20"],
        );
        LockstepCell {
            controller,
            planner,
            io,
            summary,
            trace,
        }
    }
}

#[test]
fn swap_planner_hands_over_without_holding() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("swap");
    let mut status = sandbox.controller_status();
    let LockstepCell {
        mut controller,
        mut planner,
        mut io,
        summary,
        trace,
    } = LockstepCell::start(&sandbox);
    // The hand-over is of a running stream: swap once the controller tracks the first planner's.
    status.wait_for("tracking", Duration::from_secs(20), |s| {
        s.mode == ControllerMode::Tracking as u8
    });
    let (swap, successor) = sandbox.swap_planner(&[]);
    let swapped = String::from_utf8_lossy(&swap.stdout).into_owned();
    assert!(
        swap.status.success(),
        "swap-planner: {}{}",
        swapped,
        String::from_utf8_lossy(&swap.stderr)
    );
    let io_status = io.wait().unwrap();
    let ctrl_status = controller.wait().unwrap();
    let _ = planner.wait();
    // The successor ends by itself once the cell is gone; do not leave it behind.
    if let Some(pid) = successor {
        let _ = Command::new("kill").arg("-TERM").arg(pid).status();
    }
    assert!(io_status.success() && ctrl_status.success());
    let c = read_json(&summary);
    assert_eq!(c["handovers"], 1, "{c}");
    assert_eq!(c["hold_cycles"], 0, "no hold cycle at all: {c}");
    assert_eq!(c["cycles"], 40000);
    // The largest torque step is no larger than twice that of the same run without a swap; with
    // the successor continuing the very same stream, the torque series is the unswapped one.
    let (unswapped, _) = offline(ControllerKind::AbfNtsmc, "table1", "paper", 20.0);
    let swapped_series: Vec<[f64; 3]> = read_torque_trace(&trace)
        .into_iter()
        .map(|(_, t)| t)
        .collect();
    assert!(max_step(&swapped_series) <= 2.0 * max_step(&unswapped));
    assert_eq!(swapped_series, unswapped);
}

#[test]
fn a_crashed_planner_ends_in_a_hold_and_only_a_continuous_replacement_is_accepted() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("crash");
    let summary = sandbox.out.join("ctrl.json");
    std::fs::create_dir_all(&sandbox.root).unwrap();
    let mut controller = spawn(
        &sandbox,
        "delta-controller",
        &[
            "--clock",
            "realtime",
            "--summary",
            summary.to_str().unwrap(),
        ],
    );
    let mut probe = sandbox.controller_status();
    let mut planner = spawn(&sandbox, "delta-planner", &[]);
    let mut io = spawn(
        &sandbox,
        "delta-sim-io",
        &["--clock", "realtime", "--duration", "30"],
    );
    let generous = Duration::from_secs(10);
    probe.wait_for("tracking", generous, |s| {
        s.mode == ControllerMode::Tracking as u8 && s.header.cycle > 2500
    });
    // Mid-move: kill -9 the planner. The buffered setpoints run out, then the reference comes to rest.
    kill(&mut planner, "KILL");
    let held = probe.wait_for("holding", generous, |s| {
        s.mode == ControllerMode::Holding as u8
    });
    assert_eq!(held.reference.qdot, [0.0; 3], "held at rest");
    assert!(
        held.fault.code == 0,
        "a planner crash is not a fault: {held:?}"
    );

    // A replacement that starts the trajectory without moving there first is refused, unless the
    // robot happens to hold at the start pose; the robot keeps holding.
    let cfg = shipped_config();
    let kin = delta_robot::DeltaKinematics::new(cfg.robot.geometry);
    let start = cfg
        .trajectory("door")
        .unwrap()
        .joint_reference(&kin, 0.0)
        .unwrap()
        .q;
    let away = (0..3).any(|j| {
        (start[j] - held.reference.q[j]).abs() > cfg.runtime.controller.continuity_position_rad
    });
    let mut jumpy = spawn(&sandbox, "delta-planner", &["--no-transfer"]);
    if away {
        let refused = probe.wait_for("refusal", generous, |s| {
            s.planner_verdict == PlannerVerdict::RejectedDiscontinuous as u8
        });
        assert_eq!(refused.mode, ControllerMode::Holding as u8);
        // 600 cycles (0.3 s) later it still holds.
        let still = probe.wait_for("600 cycles later", generous, |s| {
            s.header.cycle > refused.header.cycle + 600
        });
        assert_eq!(still.mode, ControllerMode::Holding as u8, "{still:?}");
        assert_eq!(
            still.reference.q, held.reference.q,
            "the held reference did not move"
        );
    }
    kill(&mut jumpy, "TERM");

    // A planner that plans from the current reference (transfer move, then the trajectory) is taken.
    let mut replacement = spawn(&sandbox, "delta-planner", &[]);
    let back = probe.wait_for("tracking again", generous, |s| {
        s.mode == ControllerMode::Tracking as u8
            && s.planner_verdict == PlannerVerdict::Accepted as u8
    });
    assert!(back.header.cycle > held.header.cycle);
    kill(&mut io, "TERM");
    assert!(controller.wait().unwrap().success());
    kill(&mut replacement, "TERM");
    let c = read_json(&summary);
    assert!(c["hold_cycles"].as_u64().unwrap() > 0, "{c}");
    assert!(c["fault"].is_null(), "{c}");
    if away {
        assert!(c["refused_streams"].as_u64().unwrap() >= 1, "{c}");
    }
}

#[test]
fn attaching_detaching_and_killing_subscribers_changes_nothing_the_controller_computes() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("attach");
    let LockstepCell {
        mut controller,
        mut planner,
        mut io,
        summary,
        trace,
    } = LockstepCell::start(&sandbox);
    let status = |extra: &[&str]| {
        Command::new(bin_dir().join("deltactl"))
            .arg("--config")
            .arg(sandbox.config())
            .arg("status")
            .args(sandbox.ipc_args())
            .args(extra)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    // 20 events while the loop runs: ten subscribers that attach, read and detach, ten that stay
    // attached and are killed with SIGKILL.
    let mut events = 0;
    for i in 0..10 {
        let mut short = status(&[]);
        // A hang here is a bug (it was one: iceoryx2 waiting forever on a segment a killed
        // watcher left half-created); fail instead of hanging CI.
        let started = Instant::now();
        while short.try_wait().unwrap().is_none() {
            assert!(
                started.elapsed() < Duration::from_secs(30),
                "deltactl status did not finish within 30 s"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        let mut watcher = status(&["--watch", "0.05"]);
        std::thread::sleep(Duration::from_millis(20 + 10 * i));
        kill(&mut watcher, "KILL");
        events += 2;
    }
    assert_eq!(events, 20);
    assert!(io.wait().unwrap().success());
    assert!(controller.wait().unwrap().success());
    kill(&mut planner, "TERM");
    let c = read_json(&summary);
    assert_eq!(c["cycles"], 40000, "{c}");
    let (alone, _) = offline(ControllerKind::AbfNtsmc, "table1", "paper", 20.0);
    let with_attachments: Vec<[f64; 3]> = read_torque_trace(&trace)
        .into_iter()
        .map(|(_, t)| t)
        .collect();
    assert_eq!(
        with_attachments, alone,
        "the torque series with 20 attach/detach/kill events equals the one without"
    );
}

#[test]
fn a_dead_controller_ends_in_the_safe_state_and_nothing_moves_until_reset() {
    let _cell = one_cell();
    use delta_protocol::{FaultCode, IoStatus, JointState, WatchdogState};
    let sandbox = Sandbox::new("ctrl-dies");
    std::fs::create_dir_all(&sandbox.root).unwrap();
    let cell = delta_protocol::CellName::new("cell0").unwrap();
    let mut controller = spawn(&sandbox, "delta-controller", &[]);
    let mut planner = spawn(&sandbox, "delta-planner", &[]);
    let mut io = spawn(&sandbox, "delta-sim-io", &["--duration", "60"]);
    let mut io_status =
        Probe::<IoStatus>::new(&sandbox, &IO_STATUS.name(&cell), &services::IO_STATUS_QOS);
    let mut state =
        Probe::<JointState>::new(&sandbox, &IO_STATE.name(&cell), &services::JOINT_STATE_QOS);
    let mut ctrl_status = sandbox.controller_status();
    let generous = Duration::from_secs(10);
    io_status.wait_for("armed", generous, |s| {
        s.watchdog == WatchdogState::Armed as u8 && s.header.cycle > 2000
    });
    let first_epoch = ctrl_status
        .wait_for("the first controller's status", generous, |_| true)
        .header
        .epoch;
    kill(&mut controller, "KILL");
    let tripped = io_status.wait_for("watchdog trip", generous, |s| {
        s.watchdog == WatchdogState::Tripped as u8
    });
    assert_eq!(
        tripped.fault.code,
        FaultCode::TorqueTimeout as u16,
        "{tripped:?}"
    );
    // Brakes in: the joints stand still.
    let a = state.wait_for("state", generous, |_| true);
    let b = state.wait_for("600 cycles (0.3 s) later", generous, |s| {
        s.header.cycle > a.header.cycle + 600
    });
    assert_eq!(a.q, b.q, "nothing moves in the safe state");
    assert_eq!(b.qdot, [0.0; 3]);
    // A restarted controller does not move the robot before a reset.
    let summary = sandbox.out.join("ctrl2.json");
    let mut restarted = spawn(
        &sandbox,
        "delta-controller",
        &["--summary", summary.to_str().unwrap()],
    );
    ctrl_status.wait_for("the restarted controller's status", generous, |s| {
        s.header.epoch != first_epoch
    });
    let since = state.wait_for("state with the new controller", generous, |_| true);
    let c = state.wait_for("1000 cycles (0.5 s) later", generous, |s| {
        s.header.cycle > since.header.cycle + 1000
    });
    assert_eq!(c.q, a.q, "the restarted controller did not move the robot");
    let still = io_status.wait_for("still tripped", generous, |_| true);
    assert_eq!(still.watchdog, WatchdogState::Tripped as u8);
    // The operator resets: the drives are released, the new controller holds the robot where it
    // stands (it refuses the old planner's moving stream) and nothing jumps.
    sandbox.deltactl_reset();
    let rearmed = io_status.wait_for("re-armed", generous, |s| {
        s.watchdog == WatchdogState::Armed as u8 && s.fault.code == 0
    });
    let d = state.wait_for("1000 cycles (0.5 s) after the re-arm", generous, |s| {
        s.header.cycle > rearmed.header.cycle + 1000
    });
    for j in 0..3 {
        assert!(
            (d.q[j] - a.q[j]).abs() < 5e-3,
            "held after reset: {:?} vs {:?}",
            d.q,
            a.q
        );
    }
    kill(&mut io, "TERM");
    let _ = restarted.wait();
    kill(&mut planner, "TERM");
    let s = read_json(&summary);
    assert!(
        s["refused_streams"].as_u64().unwrap() >= 1,
        "the old planner's stream was refused: {s}"
    );
}

#[test]
fn a_dead_io_process_stops_the_controller_with_the_reason_published() {
    let _cell = one_cell();
    use delta_protocol::FaultCode;
    let sandbox = Sandbox::new("io-dies");
    std::fs::create_dir_all(&sandbox.root).unwrap();
    let summary = sandbox.out.join("ctrl.json");
    let mut controller = spawn(
        &sandbox,
        "delta-controller",
        &["--summary", summary.to_str().unwrap()],
    );
    let mut status = sandbox.controller_status();
    let mut planner = spawn(&sandbox, "delta-planner", &[]);
    let mut io = spawn(&sandbox, "delta-sim-io", &["--duration", "60"]);
    let generous = Duration::from_secs(10);
    status.wait_for("tracking", generous, |s| {
        s.mode == ControllerMode::Tracking as u8 && s.header.cycle > 1000
    });
    kill(&mut io, "KILL");
    let stopped = status.wait_for("stale-state stop", generous, |s| {
        s.mode == ControllerMode::Stopped as u8
    });
    assert_eq!(
        stopped.fault.code,
        FaultCode::StaleState as u16,
        "{stopped:?}"
    );
    kill(&mut controller, "TERM");
    kill(&mut planner, "TERM");
    let c = read_json(&summary);
    assert!(
        c["fault"]
            .as_str()
            .unwrap_or_default()
            .contains("StaleState"),
        "{c}"
    );
}

#[test]
fn a_stream_that_does_not_continue_the_running_one_changes_nothing_and_a_third_planner_is_refused()
{
    let _cell = one_cell();
    let sandbox = Sandbox::new("rogue");
    let mut status = sandbox.controller_status();
    let LockstepCell {
        mut controller,
        mut planner,
        mut io,
        summary,
        trace,
    } = LockstepCell::start(&sandbox);
    // A second publisher that starts its own stream (a foreign or broken planner): setpoints at
    // rest somewhere else, a little ahead of the running cycle.
    let mut rogue = delta_integration_tests::FakePlanner::new(&sandbox);
    let elsewhere = delta_protocol::JointSetpoint::at_rest([0.1, 0.2, 0.3]);
    for _ in 0..20 {
        let s = status.wait_for("tracking", Duration::from_secs(10), |s| {
            s.mode == ControllerMode::Tracking as u8
        });
        rogue.send(s.header.cycle, s.header.cycle + 8, elsewhere);
        std::thread::sleep(Duration::from_millis(5));
    }
    // The two publisher slots are taken: a real planner is refused, and says why.
    let third = Command::new(bin_dir().join("delta-planner"))
        .arg("--config")
        .arg(sandbox.config())
        .args(sandbox.ipc_args())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&third.stderr);
    assert!(!third.status.success(), "a third planner started: {err}");
    assert!(err.contains("admits two planners"), "{err}");
    assert!(io.wait().unwrap().success());
    assert!(controller.wait().unwrap().success());
    kill(&mut planner, "TERM");
    let c = read_json(&summary);
    assert_eq!(c["handovers"], 0, "{c}");
    assert!(c["rejected_chunks"].as_u64().unwrap() >= 20, "{c}");
    let (alone, _) = offline(ControllerKind::AbfNtsmc, "table1", "paper", 20.0);
    let with_rogue: Vec<[f64; 3]> = read_torque_trace(&trace)
        .into_iter()
        .map(|(_, t)| t)
        .collect();
    assert_eq!(with_rogue, alone, "the foreign stream changed nothing");
}
