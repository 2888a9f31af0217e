//! The flight recorder of a real `delta-logger` (`[logger].mode = "flight"`). The test plays the
//! controller and the I/O process, publishing every cycle of the four per-cycle services paced to
//! what the logger has drained (so nothing can overflow), with a controller fault latched from
//! one cycle on. What is asserted, by cycle numbers read back from the files (the project's reader
//! and the standard Python `mcap` reader): the snapshot holds exactly the `flight_seconds` before
//! the fault and half as many after, every service at full rate; `deltactl snapshot` writes one
//! on demand and prints its file; the continuous file holds the `[logger.decimation]` of each
//! service; the summary says which file holds which fault.

use delta_integration_tests::python::{PythonRead, read_mcap};
use delta_integration_tests::{
    Sandbox, bin_dir, cell0, one_cell, python, read_summary, spawn_logger, topic,
};
use delta_logger::args::Summary;
use delta_logger::flight::TriggerSource;
use delta_protocol::registry::{self, CTRL_STATUS, CTRL_TORQUE, IO_STATE, IO_STATUS, LOG_STATUS};
use delta_protocol::services::IpcNode;
use delta_protocol::{
    BackendKind, ClockKind, ControllerKind, ControllerMode, ControllerStatus, Epoch, FaultCode,
    FaultRecord, Header, IoStatus, JointState, LOGGER_PACE_WINDOW, LoggerStatus, TorqueCommand,
};
use delta_rt_support::clock::monotonic_ns;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// 1000 cycles before a trigger at the shipped 2 kHz, 500 after.
const FLIGHT_SECONDS: &str = "0.5";
const PRE: u64 = 1000;
const POST: u64 = 500;
/// The controller's fault is latched from this cycle on.
const FAULT_CYCLE: u64 = 2000;
const GENEROUS: Duration = Duration::from_secs(30);

/// The controller and the I/O process of the cell, played by the test.
struct FakeCell {
    state: Publisher<ipc::Service, JointState, ()>,
    torque: Publisher<ipc::Service, TorqueCommand, ()>,
    ctrl: Publisher<ipc::Service, ControllerStatus, ()>,
    io: Publisher<ipc::Service, IoStatus, ()>,
    log_status: Subscriber<ipc::Service, LoggerStatus, ()>,
    epoch: Epoch,
    next: u64,
    /// The logger's newest `drained_cycle` (`u64::MAX`: none yet) and count of snapshots.
    drained: u64,
    snapshots: u16,
    _node: IpcNode,
}

impl FakeCell {
    fn new(sandbox: &Sandbox) -> FakeCell {
        let cell = cell0();
        let node = sandbox.node("fake-cell");
        let log_status = LOG_STATUS
            .open(&node, &cell)
            .unwrap()
            .subscriber_builder()
            .buffer_size(LOG_STATUS.qos.subscriber_max_buffer_size)
            .create()
            .unwrap();
        FakeCell {
            state: IO_STATE
                .open(&node, &cell)
                .unwrap()
                .publisher_builder()
                .create()
                .unwrap(),
            torque: CTRL_TORQUE
                .open(&node, &cell)
                .unwrap()
                .publisher_builder()
                .create()
                .unwrap(),
            ctrl: CTRL_STATUS
                .open(&node, &cell)
                .unwrap()
                .publisher_builder()
                .create()
                .unwrap(),
            io: IO_STATUS
                .open(&node, &cell)
                .unwrap()
                .publisher_builder()
                .create()
                .unwrap(),
            log_status,
            epoch: Epoch::generate(),
            next: 0,
            drained: u64::MAX,
            snapshots: 0,
            _node: node,
        }
    }

    /// Publishes cycle `next` on the four per-cycle services; from [`FAULT_CYCLE`] on the
    /// controller's status carries its latched fault.
    fn step(&mut self) {
        let k = self.next;
        let h = Header::new(k, monotonic_ns(), self.epoch);
        let q = [0.1, 0.2, 0.3];
        self.state
            .send_copy(JointState::new(h, q, [0.0; 3], [0.0; 3]))
            .unwrap();
        self.torque
            .send_copy(TorqueCommand::new(h, self.epoch.raw(), [0.5, 0.0, -0.5]))
            .unwrap();
        let mut c = ControllerStatus::new(h, ControllerKind::Pid, ControllerMode::Tracking);
        if k >= FAULT_CYCLE {
            c.mode = ControllerMode::Stopped as u8;
            c.fault = FaultRecord::new(FaultCode::PositionLimit, FAULT_CYCLE, Some(1), 1.35, 1.3);
        }
        self.ctrl.send_copy(c).unwrap();
        self.io
            .send_copy(IoStatus::new(
                h,
                BackendKind::Simulation,
                ClockKind::Lockstep,
                500_000,
            ))
            .unwrap();
        self.next += 1;
        self.pace();
    }

    /// Waits (sleeping) until the logger has drained to within half a pace window of the newest
    /// cycle, as a lockstep clock paced to it would.
    fn pace(&mut self) {
        let start = Instant::now();
        loop {
            while let Some(s) = self.log_status.receive().unwrap() {
                self.drained = s.payload().drained_cycle;
                self.snapshots = s.payload().snapshots;
            }
            let behind = match self.drained {
                u64::MAX => self.next,
                d => self.next.saturating_sub(d + 1),
            };
            if behind < LOGGER_PACE_WINDOW / 2 {
                return;
            }
            assert!(start.elapsed() < GENEROUS, "the logger stopped draining");
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

/// The `header.cycle`s of each topic of `file`, in file order, and the controller status's fault
/// code per cycle, read with the project's reader.
fn cycles_of(file: &Path) -> (BTreeMap<String, Vec<u64>>, BTreeMap<u64, String>) {
    let mut cycles: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    let mut faults = BTreeMap::new();
    for m in delta_logger::read::read_messages(file).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let k = v["header"]["cycle"].as_u64().unwrap();
        if m.channel.topic == topic(registry::CTRL_STATUS.leaf) {
            faults.insert(k, v["fault"]["code"].as_str().unwrap().to_string());
        }
        cycles.entry(m.channel.topic.clone()).or_default().push(k);
    }
    (cycles, faults)
}

fn per_cycle_topics() -> [String; 4] {
    [
        topic(registry::IO_STATE.leaf),
        topic(registry::CTRL_TORQUE.leaf),
        topic(registry::CTRL_STATUS.leaf),
        topic(registry::IO_STATUS.leaf),
    ]
}

/// Every per-cycle service of the snapshot `file` holds each cycle of `from..=to` once, in order.
fn assert_window(file: &Path, from: u64, to: u64) -> BTreeMap<u64, String> {
    let (cycles, faults) = cycles_of(file);
    let want: Vec<u64> = (from..=to).collect();
    for t in per_cycle_topics() {
        assert_eq!(
            cycles.get(&t).map(Vec::as_slice),
            Some(want.as_slice()),
            "{t} in {}: the cycles {from}..={to}",
            file.display()
        );
    }
    faults
}

#[test]
fn a_fault_in_flight_mode_leaves_the_seconds_before_it_and_deltactl_snapshot_another() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("flight");
    let text = std::fs::read_to_string(sandbox.config()).unwrap();
    for key in ["mode = \"continuous\"", "flight_seconds = 10.0"] {
        assert_eq!(text.matches(key).count(), 1, "{key} in the shipped config");
    }
    let text = text
        .replace("mode = \"continuous\"", "mode = \"flight\"")
        .replace(
            "flight_seconds = 10.0",
            &format!("flight_seconds = {FLIGHT_SECONDS}"),
        );
    std::fs::write(sandbox.config(), text).unwrap();
    let logs = sandbox.out.join("logs");
    let log = std::fs::File::create(sandbox.out.join("delta-logger.log")).unwrap();
    let (logger, continuous) =
        spawn_logger(&sandbox, &logs, &sandbox.out, "logger", &[], log.into());

    let mut cell = FakeCell::new(&sandbox);
    let start = Instant::now();
    while cell.next < FAULT_CYCLE + POST + 500 || cell.snapshots == 0 {
        cell.step();
        assert!(
            start.elapsed() < GENEROUS,
            "no snapshot counted on log/status"
        );
    }
    assert_eq!(cell.snapshots, 1, "the fault's snapshot");
    // On demand: the cell keeps running until deltactl has its file.
    let snapshot = Command::new(bin_dir().join("deltactl"))
        .arg("--config")
        .arg(sandbox.config())
        .arg("snapshot")
        .args(sandbox.ipc_args())
        .arg("--dir")
        .arg(&logs)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut snapshot = Some(snapshot);
    let start = Instant::now();
    let requested = loop {
        for _ in 0..10 {
            cell.step();
        }
        if let Some(done) = snapshot.as_mut().unwrap().try_wait().unwrap() {
            let out = snapshot.take().unwrap().wait_with_output().unwrap();
            assert!(
                done.success(),
                "deltactl snapshot: {}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            break PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
        }
        assert!(start.elapsed() < GENEROUS, "deltactl snapshot did not end");
        std::thread::sleep(Duration::from_millis(1));
    };
    let last_cycle = cell.next - 1;
    drop(cell);
    let out = logger.wait_with_output().unwrap();
    assert!(out.status.success(), "the logger ended with {}", out.status);
    let summary: Summary = read_summary(&sandbox.out.join("logger.json"));

    assert_eq!(summary.mode, delta_config::LoggerMode::Flight);
    assert_eq!(summary.gaps, 0, "paced: nothing lost");
    assert!(summary.flight_ring_bytes > 0);
    assert_eq!(summary.snapshots.len(), 2, "{:?}", summary.snapshots);
    let fault = &summary.snapshots[0];
    assert_eq!(fault.source, TriggerSource::Controller);
    assert_eq!(fault.cycle, FAULT_CYCLE);
    assert!(
        fault
            .fault
            .as_deref()
            .is_some_and(|f| f.starts_with("PositionLimit at cycle 2000 on joint 2")),
        "{fault:?}"
    );
    assert_eq!(
        (fault.from_cycle, fault.to_cycle),
        (FAULT_CYCLE - PRE, FAULT_CYCLE + POST)
    );
    assert_eq!(fault.error, None);
    let fault_file = fault.file.clone().expect("the fault's file");
    let faults = assert_window(&fault_file, FAULT_CYCLE - PRE, FAULT_CYCLE + POST);
    assert_eq!(faults[&(FAULT_CYCLE - 1)], "None");
    assert_eq!(faults[&FAULT_CYCLE], "PositionLimit");
    assert_eq!(fault.messages, 4 * (PRE + POST + 1));

    let request = &summary.snapshots[1];
    assert_eq!(request.source, TriggerSource::Request);
    assert_eq!(request.fault, None);
    assert_eq!(request.file.as_deref(), Some(requested.as_path()));
    assert!(request.cycle > FAULT_CYCLE + POST, "{request:?}");
    assert!(request.cycle + POST <= last_cycle);
    assert_window(&requested, request.cycle - PRE, request.cycle + POST);

    // The standard reader opens both and finds the same messages.
    if let Some(python) = python::python_or_skip("the snapshots with the Python mcap reader") {
        for s in &summary.snapshots {
            let file = s.file.as_deref().unwrap();
            match read_mcap(&python, file) {
                PythonRead::Read {
                    counts,
                    message_count,
                } => {
                    assert_eq!(message_count, s.messages, "{}", file.display());
                    for t in per_cycle_topics() {
                        assert_eq!(counts.get(&t), Some(&(PRE + POST + 1)), "{t}");
                    }
                }
                PythonRead::Refused(e) => panic!("make_reader refuses {}: {e}", file.display()),
            }
        }
    }

    // The continuous file: the shipped [logger.decimation], one cycle in 20 of every per-cycle
    // service.
    assert_eq!(summary.files, std::slice::from_ref(&continuous));
    let (cycles, _) = cycles_of(&continuous);
    let kept: Vec<u64> = (0..=last_cycle).step_by(20).collect();
    for t in per_cycle_topics() {
        assert_eq!(cycles[&t], kept, "{t} in the continuous file");
    }
}
