//! Faults of the controller on real processes. The test stands in for the I/O process (and, for
//! setpoints, for the planner) so that it can feed the real `delta-controller` exactly the samples
//! a fault needs: the limits of CONTROL.md §2.6, bad samples in a row, and a peer of another build.
//! What is asserted is the outcome: a controlled stop, the reason in the status, no torque after.

use delta_integration_tests::{
    FakePlanner, Probe, Sandbox, bin_dir, one_cell, read_json, shipped_config,
};
use delta_protocol::registry::{CTRL_STATUS, CTRL_TORQUE, IO_STATE, IO_STATE_READY};
use delta_protocol::services::{self, IpcNode};
use delta_protocol::{
    ControllerMode, ControllerStatus, Epoch, FaultCode, Header, JointSetpoint, JointState,
    PlannerVerdict, TorqueCommand,
};
use delta_rt_support::clock::monotonic_ns;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{ServiceName, SignalHandlingMode, ipc};
use nalgebra::Vector3;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

const GENEROUS: Duration = Duration::from_secs(10);

/// The I/O side of a cell, played by the test: publishes joint states, notifies, reads torque.
struct FakeIo {
    state: Publisher<ipc::Service, JointState, ()>,
    ready: Notifier<ipc::Service>,
    torque: Subscriber<ipc::Service, TorqueCommand, ()>,
    epoch: Epoch,
    next_cycle: u64,
    /// Pause after each state.
    gap: Duration,
    _node: IpcNode,
}

impl FakeIo {
    fn new(sandbox: &Sandbox) -> FakeIo {
        let cell = delta_protocol::CellName::new("cell0").unwrap();
        let node = sandbox.node("fake-io");
        let state = IO_STATE
            .open(&node, &cell)
            .unwrap()
            .publisher_builder()
            .create()
            .unwrap();
        let ready = IO_STATE_READY
            .open(&node, &cell)
            .unwrap()
            .notifier_builder()
            .default_event_id(services::STATE_READY)
            .create()
            .unwrap();
        let torque = CTRL_TORQUE
            .open(&node, &cell)
            .unwrap()
            .subscriber_builder()
            .buffer_size(64)
            .create()
            .unwrap();
        FakeIo {
            state,
            ready,
            torque,
            epoch: Epoch::generate(),
            next_cycle: 1,
            gap: Duration::from_millis(2),
            _node: node,
        }
    }

    /// Publishes the state of the next cycle and wakes the controller; returns its cycle.
    fn send(&mut self, q: [f64; 3], qdot: [f64; 3]) -> u64 {
        let k = self.next_cycle;
        let sample = JointState::new(
            Header::new(k, monotonic_ns(), self.epoch),
            q,
            qdot,
            [0.0; 3],
        );
        self.state.send_copy(sample).unwrap();
        self.ready.notify().unwrap();
        self.next_cycle += 1;
        // About the bus period of a slow cell; the controller answers well within it.
        std::thread::sleep(self.gap);
        k
    }

    /// Sends the next state and waits until the controller has computed it: the only cycles it
    /// does not compute are then the ones a test leaves out, however the two processes are
    /// scheduled (a controller descheduled between two states would take the newer one and skip
    /// the older).
    fn send_computed(
        &mut self,
        status: &mut Probe<ControllerStatus>,
        q: [f64; 3],
        qdot: [f64; 3],
    ) -> ControllerStatus {
        let k = self.send(q, qdot);
        status.wait_for("the state computed", GENEROUS, |s| s.header.cycle >= k)
    }

    /// Every torque command received since the last call.
    fn torques(&mut self) -> Vec<TorqueCommand> {
        let mut all = Vec::new();
        while let Some(t) = self.torque.receive().unwrap() {
            all.push(*t.payload());
        }
        all
    }
}

/// A controller of the sandbox's cell on the realtime clock, killed when dropped.
struct ControllerProcess {
    child: Child,
    summary: std::path::PathBuf,
}

impl ControllerProcess {
    fn start(sandbox: &Sandbox, config: &std::path::Path) -> ControllerProcess {
        let summary = sandbox.out.join("ctrl.json");
        let log = std::fs::File::create(sandbox.out.join("controller.log")).unwrap();
        let child = Command::new(bin_dir().join("delta-controller"))
            .arg("--config")
            .arg(config)
            .args(sandbox.ipc_args())
            .args(["--clock", "realtime", "--wake", "event", "--summary"])
            .arg(&summary)
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .expect("delta-controller starts");
        ControllerProcess { child, summary }
    }

    /// SIGTERM, wait, and the summary it wrote.
    fn stop(mut self) -> serde_json::Value {
        let _ = Command::new("kill")
            .arg("-TERM")
            .arg(self.child.id().to_string())
            .status();
        let status = self.child.wait().unwrap();
        assert!(status.success(), "the controller exits cleanly on SIGTERM");
        read_json(&self.summary)
    }
}

impl Drop for ControllerProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn status_probe(sandbox: &Sandbox) -> Probe<ControllerStatus> {
    sandbox.controller_status()
}

/// The door path's start pose: well inside every limit.
fn safe_pose() -> [f64; 3] {
    let cfg = shipped_config();
    let kin = delta_robot::DeltaKinematics::new(cfg.robot.geometry);
    cfg.trajectory("door")
        .unwrap()
        .joint_reference(&kin, 0.0)
        .unwrap()
        .q
        .into()
}

/// Feeds `healthy` cycles at the safe pose (the controller computes torque for them), then
/// `breach` once, and returns the stopped status and the summary. Asserts that the controller
/// sent torque before and none for the breaching cycle or after it.
fn stop_on(
    test: &str,
    config: impl FnOnce(String) -> String,
    breach: ([f64; 3], [f64; 3]),
) -> (ControllerStatus, serde_json::Value) {
    let sandbox = Sandbox::new(test);
    let path = sandbox.out.join("limits.toml");
    std::fs::write(
        &path,
        config(std::fs::read_to_string(sandbox.config()).unwrap()),
    )
    .unwrap();
    let controller = ControllerProcess::start(&sandbox, &path);
    let mut status = status_probe(&sandbox);
    status.wait_for("controller announced", GENEROUS, |_| true);
    let mut io = FakeIo::new(&sandbox);
    let pose = safe_pose();
    for _ in 0..50 {
        io.send_computed(&mut status, pose, [0.0; 3]);
    }
    status.wait_for("holding the measured pose", GENEROUS, |s| {
        s.header.cycle >= 40 && s.mode == ControllerMode::Holding as u8
    });
    let healthy_torques = io.torques();
    assert!(
        healthy_torques.len() >= 40,
        "torque for the healthy cycles: {}",
        healthy_torques.len()
    );
    // The breach is the newest state until the controller has stopped on it.
    let k = io.send(breach.0, breach.1);
    let stopped = status.wait_for("controlled stop", GENEROUS, |s| {
        s.mode == ControllerMode::Stopped as u8
    });
    for _ in 0..50 {
        io.send(pose, [0.0; 3]);
    }
    assert_eq!(stopped.fault.cycle, k, "stopped at the breaching cycle");
    std::thread::sleep(Duration::from_millis(200));
    let late: Vec<u64> = io
        .torques()
        .iter()
        .map(|t| t.header.cycle)
        .filter(|&c| c >= k)
        .collect();
    assert!(
        late.is_empty(),
        "no torque from the breaching cycle on: {late:?}"
    );
    let summary = controller.stop();
    (stopped, summary)
}

#[test]
fn a_joint_position_beyond_its_limit_is_a_controlled_stop_naming_joint_and_value() {
    let _cell = one_cell();
    let cfg = shipped_config();
    let mut q = safe_pose();
    q[1] = cfg.robot.limits.joint_max_rad + 0.05;
    let (stopped, summary) = stop_on("pos-limit", |c| c, (q, [0.0; 3]));
    assert_eq!(
        stopped.fault.code,
        FaultCode::PositionLimit as u16,
        "{stopped:?}"
    );
    assert_eq!(stopped.fault.joint, 1);
    assert_eq!(stopped.fault.value, q[1]);
    assert_eq!(stopped.fault.limit, cfg.robot.limits.joint_max_rad);
    let described = summary["fault"].as_str().unwrap_or_default().to_owned();
    assert!(
        described.starts_with(&format!(
            "PositionLimit at cycle {} on joint 2: value {}",
            stopped.fault.cycle, q[1]
        )),
        "{summary}"
    );
}

#[test]
fn a_joint_rate_beyond_its_limit_is_a_controlled_stop_naming_joint_and_value() {
    let _cell = one_cell();
    let cfg = shipped_config();
    let mut qdot = [0.0; 3];
    qdot[2] = -(cfg.robot.limits.joint_rate_max_radps + 1.0);
    let (stopped, _) = stop_on("rate-limit", |c| c, (safe_pose(), qdot));
    assert_eq!(
        stopped.fault.code,
        FaultCode::VelocityLimit as u16,
        "{stopped:?}"
    );
    assert_eq!(stopped.fault.joint, 2);
    assert_eq!(stopped.fault.value, qdot[2]);
    assert_eq!(stopped.fault.limit, cfg.robot.limits.joint_rate_max_radps);
}

/// Within the shipped joint limits this robot stays far from both singularities (a scan of the
/// joint box gives μ_I ≥ 0.4, μ_II ≥ 0.22, cond(J) ≤ 4.5 against thresholds of 0.05, 0.05 and 100):
/// the joint limits are what keeps it away. To reach the singularity check, the test raises the
/// μ_II threshold between the safe pose's value and the box's lowest, then measures that pose.
#[test]
fn a_pose_near_a_singularity_is_a_controlled_stop() {
    let _cell = one_cell();
    let cfg = shipped_config();
    let kin = delta_robot::DeltaKinematics::new(cfg.robot.geometry);
    let limits = cfg.robot.limits;
    let mu_ii = |q: [f64; 3]| kin.singularity(&Vector3::from(q)).unwrap().mu_ii;
    let steps = 40;
    let at = |i: usize| {
        limits.joint_min_rad
            + (limits.joint_max_rad - limits.joint_min_rad) * i as f64 / steps as f64
    };
    let mut lowest = (f64::MAX, [0.0; 3]);
    for a in 0..=steps {
        for b in 0..=steps {
            for c in 0..=steps {
                let q = [at(a), at(b), at(c)];
                if kin.terms(&Vector3::from(q)).is_ok() && mu_ii(q) < lowest.0 {
                    lowest = (mu_ii(q), q);
                }
            }
        }
    }
    let at_safe = mu_ii(safe_pose());
    let threshold = lowest.0 + 0.25 * (at_safe - lowest.0);
    assert!(
        lowest.0 < threshold && threshold < at_safe,
        "{lowest:?} {at_safe}"
    );
    let shipped = "min_mu_ii = 0.05 ";
    let (stopped, _) = stop_on(
        "singular",
        |c| {
            assert!(c.contains(shipped), "the shipped config sets `{shipped}`");
            c.replacen(shipped, &format!("min_mu_ii = {threshold} "), 1)
        },
        (lowest.1, [0.0; 3]),
    );
    assert_eq!(
        stopped.fault.code,
        FaultCode::Singularity as u16,
        "{stopped:?}"
    );
    assert_eq!(stopped.fault.value, lowest.0, "the measured μ_II");
    assert_eq!(stopped.fault.limit, threshold);
}

#[test]
fn bad_joint_states_are_counted_and_only_enough_in_a_row_stop_the_controller() {
    let _cell = one_cell();
    let max_bad = shipped_config()
        .runtime
        .controller
        .max_consecutive_bad_samples;
    assert!(max_bad >= 2, "the test needs room below the limit");
    let sandbox = Sandbox::new("bad-states");
    let controller = ControllerProcess::start(&sandbox, sandbox.config());
    let mut status = status_probe(&sandbox);
    status.wait_for("controller announced", GENEROUS, |_| true);
    let mut io = FakeIo::new(&sandbox);
    // The controller validates every state it receives. Each run below is a few states and
    // waits for the controller to have taken its last one, so its 16-state buffer never holds
    // more than a run, however long this VM stalls it: no state is overwritten unseen.
    io.gap = Duration::from_millis(10);
    let pose = safe_pose();
    let nan = [f64::NAN, pose[1], pose[2]];
    let out_of_range = [pose[0], 50.0, pose[2]];
    let mut bad = 0;
    for _ in 0..20 {
        io.send(pose, [0.0; 3]);
    }
    // Runs of bad samples one short of the limit, each followed by a good one: counted, no stop.
    for round in 0..3 {
        for i in 0..max_bad - 1 {
            match (round + i) % 3 {
                0 => io.send(nan, [0.0; 3]),
                1 => io.send(out_of_range, [0.0; 3]),
                _ => io.send(pose, [f64::INFINITY, 0.0, 0.0]),
            };
            bad += 1;
        }
        io.send_computed(&mut status, pose, [0.0; 3]);
    }
    let last_good = io.send(pose, [0.0; 3]);
    let running = status.wait_for("still running", GENEROUS, |s| s.header.cycle >= last_good);
    assert_ne!(running.mode, ControllerMode::Stopped as u8, "{running:?}");
    assert_eq!(running.fault.code, 0, "{running:?}");
    // A full run: a controlled stop with the reason published.
    for _ in 0..max_bad {
        io.send(nan, [0.0; 3]);
        bad += 1;
    }
    let stopped = status.wait_for("controlled stop", GENEROUS, |s| {
        s.mode == ControllerMode::Stopped as u8
    });
    assert_eq!(
        stopped.fault.code,
        FaultCode::InvalidSample as u16,
        "{stopped:?}"
    );
    assert_eq!(stopped.fault.limit, f64::from(max_bad));
    let before = io.torques().len();
    for _ in 0..20 {
        io.send(pose, [0.0; 3]);
    }
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(
        io.torques().len(),
        0,
        "no torque after the stop ({before} before)"
    );
    let summary = controller.stop();
    assert_eq!(summary["rejected_states"], bad, "{summary}");
}

#[test]
fn bad_setpoint_chunks_in_a_row_stop_the_controller_with_the_reason_published() {
    let _cell = one_cell();
    let max_bad = shipped_config()
        .runtime
        .controller
        .max_consecutive_bad_samples;
    let sandbox = Sandbox::new("bad-chunks");
    let controller = ControllerProcess::start(&sandbox, sandbox.config());
    let mut status = status_probe(&sandbox);
    status.wait_for("controller announced", GENEROUS, |_| true);
    let mut io = FakeIo::new(&sandbox);
    let mut planner = FakePlanner::new(&sandbox);
    let pose = safe_pose();
    let mut nan_point = JointSetpoint::at_rest(pose);
    nan_point.qdot[0] = f64::NAN;
    let mut rejected = 0;
    // Two runs one short of the limit, a good chunk between them: counted, no stop.
    for run in 0..2 {
        for _ in 0..max_bad - 1 {
            let k = io.send(pose, [0.0; 3]);
            planner.send(k, k + 10, nan_point);
            rejected += 1;
        }
        if run == 0 {
            let k = io.send(pose, [0.0; 3]);
            planner.send(k, k + 10, JointSetpoint::at_rest(pose));
        }
    }
    let k = io.send(pose, [0.0; 3]);
    let seen = status.wait_for("the bad chunks seen", GENEROUS, |s| {
        s.header.cycle >= k && s.planner_verdict == PlannerVerdict::RejectedInvalid as u8
    });
    assert_ne!(seen.mode, ControllerMode::Stopped as u8, "{seen:?}");
    assert_eq!(seen.fault.code, 0, "{seen:?}");
    for _ in 0..max_bad {
        let k = io.send(pose, [0.0; 3]);
        planner.send(k, k + 10, nan_point);
        rejected += 1;
    }
    for _ in 0..5 {
        io.send(pose, [0.0; 3]);
    }
    let stopped = status.wait_for("controlled stop", GENEROUS, |s| {
        s.mode == ControllerMode::Stopped as u8
    });
    assert_eq!(
        stopped.fault.code,
        FaultCode::InvalidSample as u16,
        "{stopped:?}"
    );
    assert_eq!(
        stopped.planner_verdict,
        PlannerVerdict::RejectedInvalid as u8
    );
    let summary = controller.stop();
    assert_eq!(summary["rejected_chunks"], rejected, "{summary}");
}

#[test]
fn every_process_refuses_a_cell_of_another_build_naming_both_versions() {
    let _cell = one_cell();
    use iceoryx2::prelude::{AttributeSpecifier, SemanticString as _};
    use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
    let sandbox = Sandbox::new("versions");
    std::fs::create_dir_all(&sandbox.root).unwrap();
    let cell = delta_protocol::CellName::new("cell0").unwrap();
    let ipc = delta_protocol::ipc_config(&sandbox.root, &sandbox.prefix).unwrap();
    let node =
        delta_service::node::create_node("other-build.cell0", &ipc, SignalHandlingMode::Disabled)
            .unwrap();
    let key = |k: &str| AttributeKey::new(k.as_bytes()).unwrap();
    let value = |v: &str| AttributeValue::new(v.as_bytes()).unwrap();
    let version = delta_protocol::PROTOCOL_VERSION;
    let theirs = AttributeSpecifier::new()
        .define(
            &key(services::PROTOCOL_ATTRIBUTE),
            &value(&version.to_string()),
        )
        .unwrap()
        .define(&key(services::ICEORYX2_ATTRIBUTE), &value("0.10.0"))
        .unwrap();
    // The status services of a cell run by a build on another iceoryx2: every process opens them.
    let _controller_status = node
        .service_builder(&ServiceName::new(&CTRL_STATUS.name(&cell)).unwrap())
        .publish_subscribe::<ControllerStatus>()
        .create_with_attributes(&theirs)
        .unwrap();
    let _state = node
        .service_builder(&ServiceName::new(&IO_STATE.name(&cell)).unwrap())
        .publish_subscribe::<JointState>()
        .create_with_attributes(&theirs)
        .unwrap();
    for binary in [
        "delta-controller",
        "delta-sim-io",
        "delta-planner",
        "delta-logger",
    ] {
        let out = Command::new(bin_dir().join(binary))
            .arg("--config")
            .arg(sandbox.config())
            .args(sandbox.ipc_args())
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{binary} started: {err}");
        for part in [
            &format!("delta-rt protocol {version} with iceoryx2 0.10.0"),
            &format!(
                "this process is delta-rt protocol {version} with iceoryx2 {}",
                delta_protocol::ICEORYX2_VERSION
            ),
        ] {
            assert!(err.contains(part), "{binary}: {part:?} missing from: {err}");
        }
    }
}

#[test]
fn states_the_controller_never_computed_are_misses_and_a_long_run_of_them_stops_it() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("skipped");
    let shipped = "max_consecutive_misses = 0 ";
    let text = std::fs::read_to_string(sandbox.config()).unwrap();
    assert!(
        text.contains(shipped),
        "the shipped config sets `{shipped}`"
    );
    let config = sandbox.out.join("misses.toml");
    std::fs::write(
        &config,
        text.replacen(shipped, "max_consecutive_misses = 5 ", 1),
    )
    .unwrap();
    let controller = ControllerProcess::start(&sandbox, &config);
    let mut status = status_probe(&sandbox);
    status.wait_for("controller announced", GENEROUS, |_| true);
    let mut io = FakeIo::new(&sandbox);
    let pose = safe_pose();
    for _ in 0..30 {
        io.send_computed(&mut status, pose, [0.0; 3]);
    }
    // A late cycle of this VM's own (slack < 0) also counts in the run of misses: start the
    // short run from an on-time cycle, so that only the skipped states and at most one late
    // cycle after them count, whatever the machine did before.
    let mut settled = false;
    for _ in 0..1000 {
        if io
            .send_computed(&mut status, pose, [0.0; 3])
            .consecutive_misses
            == 0
        {
            settled = true;
            break;
        }
    }
    assert!(settled, "no on-time cycle in 1000");
    // Three states the controller never sees (as if overwritten while it was late): misses,
    // but a run shorter than 5 (3, and 4 if the next is late too) when the next one comes.
    io.next_cycle += 3;
    let after_short = io.send_computed(&mut status, pose, [0.0; 3]);
    assert!(after_short.deadline_misses >= 3, "{after_short:?}");
    assert_eq!(after_short.fault.code, 0, "{after_short:?}");
    // Seven in a row: a controlled stop at the next state.
    io.next_cycle += 7;
    io.send(pose, [0.0; 3]);
    let stopped = status.wait_for("controlled stop", GENEROUS, |s| {
        s.mode == ControllerMode::Stopped as u8
    });
    assert_eq!(
        stopped.fault.code,
        FaultCode::DeadlineMiss as u16,
        "{stopped:?}"
    );
    assert!(stopped.fault.value >= 7.0, "{stopped:?}");
    let summary = controller.stop();
    assert_eq!(summary["skipped_cycles"], 10, "{summary}");
    assert!(
        summary["deadline_misses"].as_u64().unwrap() >= 10,
        "{summary}"
    );
}
