//! The exact bytes of one message per channel: what every reader of the logs (the Python `mcap`
//! tests, Foxglove, the Zenoh clients) has been reading. Non-finite values, the "none" markers, a
//! partial setpoint chunk and every enum (by name and code, unknown codes included) are pinned.

use delta_protocol::json::{self, JsonSample};
use delta_protocol::samples::NO_JOINT;
use delta_protocol::{
    BackendKind, BeltRide, CameraStatus, ClockKind, ControllerKind, ControllerMode,
    ControllerStatus, DetectedItem, Epoch, FaultCode, FaultRecord, Header, IoStatus, JointState,
    MachineVerdict, PlannerVerdict, SetpointChunk, TorqueCommand, WatchdogState,
};

fn header(k: u64) -> Header {
    Header::new(
        k,
        1_700_000_000_123,
        Epoch::from_raw(0x00c0_ffee_0000_beef).unwrap(),
    )
}

fn text<S: JsonSample>(sample: &S) -> String {
    let mut out = Vec::new();
    json::encode(sample, &mut out).unwrap();
    String::from_utf8(out).unwrap()
}

fn joint_state() -> JointState {
    JointState::new(
        header(7),
        [0.1, -0.2, f64::NAN],
        [1.0, f64::INFINITY, -0.0],
        [0.1 + 0.2, 1e-300, -123456.789e10],
    )
    .with_belts(&[7, u32::MAX])
}

fn torque() -> TorqueCommand {
    TorqueCommand::new(header(8), 0x2a, [1.5, f64::NEG_INFINITY, -2.25])
}

fn setpoints() -> SetpointChunk {
    let mut chunk = SetpointChunk::empty(header(9), 100);
    chunk.count = 2;
    chunk.points[0].q = [0.5, -0.5, 0.25];
    chunk.points[1].qdot = [1.0, 2.0, f64::NAN];
    chunk.points[1].qddot = [-3.0, 0.0, 4.5];
    chunk.rides[1] = BeltRide {
        weight: 0.5,
        weight_rate: 2.0,
        speed_mps: 0.4,
        count: 123_456,
        conveyor: 1,
    };
    // Beyond `count`: never written.
    chunk.points[2].q = [9.0; 3];
    chunk
}

fn controller_status() -> ControllerStatus {
    let mut s = ControllerStatus::new(
        header(10),
        ControllerKind::AbfNtsmc,
        ControllerMode::RunningOut,
    );
    s.reference.q = [0.1, 0.2, 0.3];
    s.reference.qdot = [-0.1, 0.0, 0.1];
    s.reference.qddot = [1.0, -1.0, 0.5];
    s.error = [1e-6, -2e-6, f64::NAN];
    s.sliding = [0.01, -0.02, 0.03];
    s.b0 = 1.25;
    s.b1 = f64::INFINITY;
    s.wake_latency_ns = 12_345;
    s.compute_ns = 6_789;
    s.slack_ns = -42;
    s.deadline_misses = 3;
    s.consecutive_misses = 2;
    s.planner_epoch = 0xabc;
    s.setpoints_end = 132;
    s.planner_verdict = PlannerVerdict::RejectedGap as u8;
    s.machine_verdict = MachineVerdict::Degraded as u8;
    s.fault = FaultRecord::new(FaultCode::NonFiniteInput, 10, None, f64::NAN, 0.0);
    s
}

fn io_status() -> IoStatus {
    let mut s = IoStatus::new(
        header(11),
        BackendKind::EtherCat,
        ClockKind::Lockstep,
        250_000,
    );
    s.overruns = 4;
    s.bus_errors = 5;
    s.wake_latency_ns = 6_000;
    s.cycles_without_torque = 7;
    s.watchdog = WatchdogState::Tripped as u8;
    s.drives_enabled = 0b101;
    s.fault = FaultRecord::new(FaultCode::VelocityLimit, 11, Some(2), 3.5, 3.0);
    s
}

fn detected_item() -> DetectedItem {
    DetectedItem {
        header: header(12),
        id: 4_000_000_001,
        along_m: 0.1 + 0.2,
        across_m: -0.05,
        height_m: f64::NAN,
        yaw_rad: -1.5,
        latched_count: u32::MAX,
        conveyor: 1,
        camera: 2,
        has_yaw: 1,
        reserved: [0; 7],
    }
}

fn camera_status() -> CameraStatus {
    CameraStatus {
        header: header(13),
        images: 40,
        detections: 38,
        missed: 2,
        camera: 2,
        conveyor: 1,
        simulated: 1,
        reserved: [0; 3],
    }
}

#[test]
fn the_vision_messages_are_byte_for_byte_those_readers_know() {
    assert_eq!(text(&detected_item()), GOLDEN_DETECTED_ITEM);
    let mut no_yaw = detected_item();
    (no_yaw.has_yaw, no_yaw.yaw_rad, no_yaw.height_m) = (0, 0.0, 0.02);
    assert_eq!(text(&no_yaw), GOLDEN_DETECTED_ITEM_NO_YAW);
    assert_eq!(text(&camera_status()), GOLDEN_CAMERA_STATUS);
}

#[test]
fn the_messages_are_byte_for_byte_those_readers_know() {
    assert_eq!(text(&joint_state()), GOLDEN_JOINT_STATE);
    assert_eq!(text(&torque()), GOLDEN_TORQUE);
    assert_eq!(text(&setpoints()), GOLDEN_SETPOINTS);
    assert_eq!(text(&controller_status()), GOLDEN_CONTROLLER_STATUS);
    assert_eq!(text(&io_status()), GOLDEN_IO_STATUS);
}

#[test]
fn none_markers_and_unknown_codes_are_byte_for_byte_those_readers_know() {
    let mut s = controller_status();
    s.law = 200;
    s.mode = 99;
    s.planner_verdict = 77;
    s.machine_verdict = 66;
    s.fault = FaultRecord::NONE;
    let status = text(&s);
    let mut io = io_status();
    io.applied_torque_cycle = 10;
    io.watchdog = 9;
    io.backend = 8;
    io.clock = 7;
    io.fault = FaultRecord::new(FaultCode::BusError, 11, None, 1.0, 0.0);
    io.fault.code = 999;
    assert_eq!(io.fault.joint, NO_JOINT);
    let io = text(&io);
    assert_eq!(status, GOLDEN_CONTROLLER_STATUS_UNKNOWN);
    assert_eq!(io, GOLDEN_IO_STATUS_UNKNOWN);
}

/// `"<field>":"<name>","<field>_code":<code>` (a fault's code: `"code":..,"code_id":..`), as
/// written, for every value of every enum.
fn coded_fields(message: &str, fields: &[&str]) -> String {
    fields
        .iter()
        .map(|field| {
            let (key, code) = if *field == "code" {
                ("\"code\":".to_string(), "\"code_id\":")
            } else {
                (format!("\"{field}\":"), "")
            };
            let code_key = if code.is_empty() {
                format!("\"{field}_code\":")
            } else {
                code.to_string()
            };
            let from = message.find(&key).expect("the field is written");
            let to = message[from..].find(&code_key).expect("its code follows") + from;
            let end = message[to..].find([',', '}']).unwrap() + to;
            message[from..end].to_string()
        })
        .collect::<Vec<_>>()
        .join(",")
}

#[test]
fn every_enum_is_written_by_name_and_code() {
    let mut all = Vec::new();
    let mut status = |s: &ControllerStatus, fields: &[&str]| {
        all.push(coded_fields(&text(s), fields));
    };
    for law in ControllerKind::ALL {
        status(
            &ControllerStatus::new(header(1), law, ControllerMode::Starting),
            &["law"],
        );
    }
    for &mode in ControllerMode::ALL {
        status(
            &ControllerStatus::new(header(1), ControllerKind::Pid, mode),
            &["mode"],
        );
    }
    for &verdict in PlannerVerdict::ALL {
        let mut s = ControllerStatus::new(header(1), ControllerKind::Pid, ControllerMode::Tracking);
        s.planner_verdict = verdict.code();
        status(&s, &["planner_verdict"]);
    }
    for &verdict in MachineVerdict::ALL {
        let mut s = ControllerStatus::new(header(1), ControllerKind::Pid, ControllerMode::Tracking);
        s.machine_verdict = verdict.code();
        status(&s, &["machine_verdict"]);
    }
    for &code in FaultCode::ALL {
        let mut s = ControllerStatus::new(header(1), ControllerKind::Pid, ControllerMode::Stopped);
        s.fault = FaultRecord::new(code, 1, Some(0), 0.5, 0.25);
        status(&s, &["code"]);
    }
    for &watchdog in WatchdogState::ALL {
        for &backend in BackendKind::ALL {
            for &clock in ClockKind::ALL {
                let mut s = IoStatus::new(header(2), backend, clock, 1_000_000);
                s.watchdog = watchdog.code();
                all.push(coded_fields(&text(&s), &["watchdog", "backend", "clock"]));
            }
        }
    }
    assert_eq!(all, GOLDEN_EVERY_ENUM);
}

const GOLDEN_JOINT_STATE: &str = "{\"header\":{\"cycle\":7,\"stamp_ns\":1700000000123,\"epoch\":\"00c0ffee0000beef\",\"protocol_version\":3},\"q\":[0.1,-0.2,null],\"qdot\":[1.0,null,-0.0],\"tau_measured\":[0.30000000000000004,1e-300,-1234567890000000.0],\"belt_counts\":[7,4294967295]}";
const GOLDEN_TORQUE: &str = "{\"header\":{\"cycle\":8,\"stamp_ns\":1700000000123,\"epoch\":\"00c0ffee0000beef\",\"protocol_version\":3},\"state_epoch\":\"000000000000002a\",\"tau\":[1.5,null,-2.25]}";
const GOLDEN_SETPOINTS: &str = "{\"header\":{\"cycle\":9,\"stamp_ns\":1700000000123,\"epoch\":\"00c0ffee0000beef\",\"protocol_version\":3},\"first_cycle\":100,\"count\":2,\"points\":[{\"cycle\":100,\"q\":[0.5,-0.5,0.25],\"qdot\":[0.0,0.0,0.0],\"qddot\":[0.0,0.0,0.0],\"ride\":{\"weight\":0.0,\"weight_rate\":0.0,\"speed_mps\":0.0,\"count\":0,\"conveyor\":0}},{\"cycle\":101,\"q\":[0.0,0.0,0.0],\"qdot\":[1.0,2.0,null],\"qddot\":[-3.0,0.0,4.5],\"ride\":{\"weight\":0.5,\"weight_rate\":2.0,\"speed_mps\":0.4,\"count\":123456,\"conveyor\":1}}]}";
const GOLDEN_CONTROLLER_STATUS: &str = "{\"header\":{\"cycle\":10,\"stamp_ns\":1700000000123,\"epoch\":\"00c0ffee0000beef\",\"protocol_version\":3},\"reference\":{\"q\":[0.1,0.2,0.3],\"qdot\":[-0.1,0.0,0.1],\"qddot\":[1.0,-1.0,0.5]},\"error\":[1e-6,-2e-6,null],\"sliding\":[0.01,-0.02,0.03],\"b0\":1.25,\"b1\":null,\"wake_latency_ns\":12345,\"compute_ns\":6789,\"slack_ns\":-42,\"deadline_misses\":3,\"consecutive_misses\":2,\"planner_epoch\":\"0000000000000abc\",\"setpoints_end\":132,\"law\":\"AbfNtsmc\",\"law_code\":4,\"mode\":\"RunningOut\",\"mode_code\":3,\"planner_verdict\":\"RejectedGap\",\"planner_verdict_code\":4,\"machine_verdict\":\"Degraded\",\"machine_verdict_code\":2,\"fault\":{\"code\":\"NonFiniteInput\",\"code_id\":6,\"cycle\":10,\"joint\":-1,\"value\":null,\"limit\":0.0}}";
const GOLDEN_IO_STATUS: &str = "{\"header\":{\"cycle\":11,\"stamp_ns\":1700000000123,\"epoch\":\"00c0ffee0000beef\",\"protocol_version\":3},\"bus_period_ns\":250000,\"applied_torque_cycle\":-1,\"overruns\":4,\"bus_errors\":5,\"wake_latency_ns\":6000,\"cycles_without_torque\":7,\"watchdog\":\"Tripped\",\"watchdog_code\":3,\"backend\":\"EtherCat\",\"backend_code\":2,\"clock\":\"Lockstep\",\"clock_code\":2,\"drives_enabled\":5,\"fault\":{\"code\":\"VelocityLimit\",\"code_id\":4,\"cycle\":11,\"joint\":2,\"value\":3.5,\"limit\":3.0}}";
const GOLDEN_CONTROLLER_STATUS_UNKNOWN: &str = "{\"header\":{\"cycle\":10,\"stamp_ns\":1700000000123,\"epoch\":\"00c0ffee0000beef\",\"protocol_version\":3},\"reference\":{\"q\":[0.1,0.2,0.3],\"qdot\":[-0.1,0.0,0.1],\"qddot\":[1.0,-1.0,0.5]},\"error\":[1e-6,-2e-6,null],\"sliding\":[0.01,-0.02,0.03],\"b0\":1.25,\"b1\":null,\"wake_latency_ns\":12345,\"compute_ns\":6789,\"slack_ns\":-42,\"deadline_misses\":3,\"consecutive_misses\":2,\"planner_epoch\":\"0000000000000abc\",\"setpoints_end\":132,\"law\":\"unknown(200)\",\"law_code\":200,\"mode\":\"unknown(99)\",\"mode_code\":99,\"planner_verdict\":\"unknown(77)\",\"planner_verdict_code\":77,\"machine_verdict\":\"unknown(66)\",\"machine_verdict_code\":66,\"fault\":{\"code\":\"None\",\"code_id\":0,\"cycle\":0,\"joint\":-1,\"value\":0.0,\"limit\":0.0}}";
const GOLDEN_IO_STATUS_UNKNOWN: &str = "{\"header\":{\"cycle\":11,\"stamp_ns\":1700000000123,\"epoch\":\"00c0ffee0000beef\",\"protocol_version\":3},\"bus_period_ns\":250000,\"applied_torque_cycle\":10,\"overruns\":4,\"bus_errors\":5,\"wake_latency_ns\":6000,\"cycles_without_torque\":7,\"watchdog\":\"unknown(9)\",\"watchdog_code\":9,\"backend\":\"unknown(8)\",\"backend_code\":8,\"clock\":\"unknown(7)\",\"clock_code\":7,\"drives_enabled\":5,\"fault\":{\"code\":\"unknown(999)\",\"code_id\":999,\"cycle\":11,\"joint\":-1,\"value\":1.0,\"limit\":0.0}}";
const GOLDEN_EVERY_ENUM: &[&str] = &[
    "\"law\":\"Pid\",\"law_code\":1",
    "\"law\":\"Fopid\",\"law_code\":2",
    "\"law\":\"Instsmc\",\"law_code\":3",
    "\"law\":\"AbfNtsmc\",\"law_code\":4",
    "\"mode\":\"Starting\",\"mode_code\":1",
    "\"mode\":\"Tracking\",\"mode_code\":2",
    "\"mode\":\"RunningOut\",\"mode_code\":3",
    "\"mode\":\"Holding\",\"mode_code\":4",
    "\"mode\":\"Degraded\",\"mode_code\":5",
    "\"mode\":\"Stopped\",\"mode_code\":6",
    "\"mode\":\"Frozen\",\"mode_code\":7",
    "\"planner_verdict\":\"NoPlanner\",\"planner_verdict_code\":0",
    "\"planner_verdict\":\"Accepted\",\"planner_verdict_code\":1",
    "\"planner_verdict\":\"RejectedDiscontinuous\",\"planner_verdict_code\":2",
    "\"planner_verdict\":\"RejectedLate\",\"planner_verdict_code\":3",
    "\"planner_verdict\":\"RejectedGap\",\"planner_verdict_code\":4",
    "\"planner_verdict\":\"RejectedInvalid\",\"planner_verdict_code\":5",
    "\"machine_verdict\":\"NotRun\",\"machine_verdict_code\":0",
    "\"machine_verdict\":\"Fit\",\"machine_verdict_code\":1",
    "\"machine_verdict\":\"Degraded\",\"machine_verdict_code\":2",
    "\"machine_verdict\":\"Unfit\",\"machine_verdict_code\":3",
    "\"code\":\"None\",\"code_id\":0",
    "\"code\":\"DeadlineMiss\",\"code_id\":1",
    "\"code\":\"TorqueLimit\",\"code_id\":2",
    "\"code\":\"PositionLimit\",\"code_id\":3",
    "\"code\":\"VelocityLimit\",\"code_id\":4",
    "\"code\":\"Singularity\",\"code_id\":5",
    "\"code\":\"NonFiniteInput\",\"code_id\":6",
    "\"code\":\"InvalidSample\",\"code_id\":7",
    "\"code\":\"StaleState\",\"code_id\":8",
    "\"code\":\"TorqueTimeout\",\"code_id\":9",
    "\"code\":\"DriveFault\",\"code_id\":10",
    "\"code\":\"BusError\",\"code_id\":11",
    "\"code\":\"BeltNotMeasured\",\"code_id\":12",
    "\"code\":\"Collision\",\"code_id\":13",
    "\"watchdog\":\"Disarmed\",\"watchdog_code\":1,\"backend\":\"Simulation\",\"backend_code\":1,\"clock\":\"Realtime\",\"clock_code\":1",
    "\"watchdog\":\"Disarmed\",\"watchdog_code\":1,\"backend\":\"Simulation\",\"backend_code\":1,\"clock\":\"Lockstep\",\"clock_code\":2",
    "\"watchdog\":\"Disarmed\",\"watchdog_code\":1,\"backend\":\"EtherCat\",\"backend_code\":2,\"clock\":\"Realtime\",\"clock_code\":1",
    "\"watchdog\":\"Disarmed\",\"watchdog_code\":1,\"backend\":\"EtherCat\",\"backend_code\":2,\"clock\":\"Lockstep\",\"clock_code\":2",
    "\"watchdog\":\"Armed\",\"watchdog_code\":2,\"backend\":\"Simulation\",\"backend_code\":1,\"clock\":\"Realtime\",\"clock_code\":1",
    "\"watchdog\":\"Armed\",\"watchdog_code\":2,\"backend\":\"Simulation\",\"backend_code\":1,\"clock\":\"Lockstep\",\"clock_code\":2",
    "\"watchdog\":\"Armed\",\"watchdog_code\":2,\"backend\":\"EtherCat\",\"backend_code\":2,\"clock\":\"Realtime\",\"clock_code\":1",
    "\"watchdog\":\"Armed\",\"watchdog_code\":2,\"backend\":\"EtherCat\",\"backend_code\":2,\"clock\":\"Lockstep\",\"clock_code\":2",
    "\"watchdog\":\"Tripped\",\"watchdog_code\":3,\"backend\":\"Simulation\",\"backend_code\":1,\"clock\":\"Realtime\",\"clock_code\":1",
    "\"watchdog\":\"Tripped\",\"watchdog_code\":3,\"backend\":\"Simulation\",\"backend_code\":1,\"clock\":\"Lockstep\",\"clock_code\":2",
    "\"watchdog\":\"Tripped\",\"watchdog_code\":3,\"backend\":\"EtherCat\",\"backend_code\":2,\"clock\":\"Realtime\",\"clock_code\":1",
    "\"watchdog\":\"Tripped\",\"watchdog_code\":3,\"backend\":\"EtherCat\",\"backend_code\":2,\"clock\":\"Lockstep\",\"clock_code\":2",
];
const GOLDEN_DETECTED_ITEM: &str = "{\"header\":{\"cycle\":12,\"stamp_ns\":1700000000123,\"epoch\":\"00c0ffee0000beef\",\"protocol_version\":3},\"id\":4000000001,\"conveyor\":1,\"camera\":2,\"along_m\":0.30000000000000004,\"across_m\":-0.05,\"height_m\":null,\"has_yaw\":true,\"yaw_rad\":-1.5,\"latched_count\":4294967295}";
const GOLDEN_DETECTED_ITEM_NO_YAW: &str = "{\"header\":{\"cycle\":12,\"stamp_ns\":1700000000123,\"epoch\":\"00c0ffee0000beef\",\"protocol_version\":3},\"id\":4000000001,\"conveyor\":1,\"camera\":2,\"along_m\":0.30000000000000004,\"across_m\":-0.05,\"height_m\":0.02,\"has_yaw\":false,\"yaw_rad\":0.0,\"latched_count\":4294967295}";
const GOLDEN_CAMERA_STATUS: &str = "{\"header\":{\"cycle\":13,\"stamp_ns\":1700000000123,\"epoch\":\"00c0ffee0000beef\",\"protocol_version\":3},\"images\":40,\"detections\":38,\"missed\":2,\"camera\":2,\"conveyor\":1,\"simulated\":true}";
