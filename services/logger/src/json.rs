//! The JSON encoding of the five samples of a cell, and the JSON Schemas that describe it.
//!
//! Each MCAP channel carries `json` messages with a `jsonschema` schema, the one self-describing
//! encoding that both Foxglove and PlotJuggler decode without plugins. Field names are those of
//! the Rust samples (`delta_protocol::samples`); the differences are for JSON readers:
//!
//! - epochs (random 64-bit identifiers) are 16-digit hex strings: a JavaScript number would round
//!   them;
//! - coded enums are written twice, as their name (`mode: "Tracking"`) and their code
//!   (`mode_code: 2`), the first to read, the second to plot;
//! - "none" markers are -1 (`applied_torque_cycle`, `fault.joint`) instead of `u64::MAX` and 255;
//! - a setpoint chunk carries only its `count` valid points, each with its own `cycle`;
//! - a value that is not finite (only in a sample that failed `validate()`, or in the `value` of a
//!   `NonFiniteInput`/`InvalidSample` fault) is written as `null`.
//!
//! Every per-joint array has three numbers, joint 1 first. Units are in the schemas'
//! descriptions.

use delta_protocol::registry::{self, PayloadInfo, ServiceEntry};
use delta_protocol::samples::{FaultRecord, LOG_CTRL_STATUS, LOG_CTRL_TORQUE, LOG_IO_STATE};
use delta_protocol::samples::{LOG_IO_STATUS, LOG_PLAN_SETPOINTS, NO_JOINT};
use delta_protocol::{
    BackendKind, CellName, ClockKind, ControllerKind, ControllerMode, ControllerStatus, FaultCode,
    Header, IoStatus, JointSetpoint, JointState, MachineVerdict, PlannerVerdict, SetpointChunk,
    TorqueCommand, WatchdogState,
};
use serde::Serialize;
use serde_json::{Value, json};

/// The MCAP schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// The MCAP message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";

/// One logged service of a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    IoState,
    CtrlTorque,
    PlanSetpoints,
    CtrlStatus,
    IoStatus,
}

impl Channel {
    /// In the order of `LoggerStatus::channels`.
    pub const ALL: [Channel; 5] = [
        Channel::IoState,
        Channel::CtrlTorque,
        Channel::PlanSetpoints,
        Channel::CtrlStatus,
        Channel::IoStatus,
    ];

    /// Index in `LoggerStatus::channels`.
    pub const fn index(self) -> usize {
        match self {
            Channel::IoState => LOG_IO_STATE,
            Channel::CtrlTorque => LOG_CTRL_TORQUE,
            Channel::PlanSetpoints => LOG_PLAN_SETPOINTS,
            Channel::CtrlStatus => LOG_CTRL_STATUS,
            Channel::IoStatus => LOG_IO_STATUS,
        }
    }

    /// The service in the protocol's registry.
    pub const fn entry(self) -> ServiceEntry {
        match self {
            Channel::IoState => registry::IO_STATE.entry(),
            Channel::CtrlTorque => registry::CTRL_TORQUE.entry(),
            Channel::PlanSetpoints => registry::PLAN_SETPOINTS.entry(),
            Channel::CtrlStatus => registry::CTRL_STATUS.entry(),
            Channel::IoStatus => registry::IO_STATUS.entry(),
        }
    }

    /// The service name under `delta/<cell>/`.
    pub const fn leaf(self) -> &'static str {
        self.entry().leaf
    }

    /// The iceoryx2 service name, `delta/<cell>/<leaf>`.
    pub fn service(self, cell: &CellName) -> String {
        self.entry().name(cell)
    }

    /// The MCAP topic: the service name with a leading `/`, as Foxglove's message paths expect
    /// (`/delta/cell0/io/state.q[0]`).
    pub fn topic(self, cell: &CellName) -> String {
        format!("/{}", self.service(cell))
    }

    /// Whether the service carries one sample per cycle (all but the setpoint chunks).
    pub const fn per_cycle(self) -> bool {
        !matches!(self, Channel::PlanSetpoints)
    }

    fn payload(self) -> PayloadInfo {
        self.entry()
            .payload()
            .expect("every logged service is a publish-subscribe service")
    }

    /// The iceoryx2 type name of the payload.
    pub fn type_name(self) -> &'static str {
        self.payload().type_name()
    }

    /// The MCAP schema name, `delta.<sample>`.
    pub fn schema_name(self) -> String {
        format!("delta.{}", self.payload().name)
    }

    /// What the header's cycle means on this service (written into the channel metadata).
    pub const fn cycle_meaning(self) -> &'static str {
        match self {
            Channel::IoState => "the I/O cycle in which the state was sampled",
            Channel::CtrlTorque => {
                "the cycle of the joint state it answers; applied by the I/O process at cycle + 1"
            }
            Channel::PlanSetpoints => {
                "the newest controller cycle the planner had seen; the points cover \
                 first_cycle..first_cycle+count"
            }
            Channel::CtrlStatus => "the cycle whose torque the controller just published",
            Channel::IoStatus => "the I/O cycle",
        }
    }

    /// The JSON Schema of this channel's messages.
    pub fn schema(self) -> Value {
        match self {
            Channel::IoState => joint_state_schema(),
            Channel::CtrlTorque => torque_schema(),
            Channel::PlanSetpoints => setpoints_schema(),
            Channel::CtrlStatus => controller_status_schema(),
            Channel::IoStatus => io_status_schema(),
        }
    }
}

/// A 64-bit epoch as the 16 hex digits `Epoch`'s `Display` prints.
fn epoch_hex(raw: u64) -> String {
    format!("{raw:016x}")
}

/// The name of a coded enum's value, or `unknown(<code>)` for a code this build does not know.
fn code_name<T: std::fmt::Debug>(decoded: Option<T>, code: u32) -> String {
    match decoded {
        Some(v) => format!("{v:?}"),
        None => format!("unknown({code})"),
    }
}

#[derive(Serialize)]
struct HeaderJson {
    cycle: u64,
    stamp_ns: u64,
    epoch: String,
    protocol_version: u32,
}

impl From<&Header> for HeaderJson {
    fn from(h: &Header) -> Self {
        HeaderJson {
            cycle: h.cycle,
            stamp_ns: h.stamp_ns,
            epoch: epoch_hex(h.epoch),
            protocol_version: h.protocol_version,
        }
    }
}

#[derive(Serialize)]
struct FaultJson {
    code: String,
    code_id: u16,
    cycle: u64,
    joint: i32,
    value: f64,
    limit: f64,
}

impl From<&FaultRecord> for FaultJson {
    fn from(f: &FaultRecord) -> Self {
        FaultJson {
            code: code_name(FaultCode::from_code(f.code), u32::from(f.code)),
            code_id: f.code,
            cycle: f.cycle,
            joint: if f.joint == NO_JOINT {
                -1
            } else {
                i32::from(f.joint)
            },
            value: f.value,
            limit: f.limit,
        }
    }
}

#[derive(Serialize)]
struct SetpointJson<'a> {
    q: &'a [f64; 3],
    qdot: &'a [f64; 3],
    qddot: &'a [f64; 3],
}

impl<'a> From<&'a JointSetpoint> for SetpointJson<'a> {
    fn from(p: &'a JointSetpoint) -> Self {
        SetpointJson {
            q: &p.q,
            qdot: &p.qdot,
            qddot: &p.qddot,
        }
    }
}

#[derive(Serialize)]
struct JointStateJson<'a> {
    header: HeaderJson,
    q: &'a [f64; 3],
    qdot: &'a [f64; 3],
    tau_measured: &'a [f64; 3],
}

#[derive(Serialize)]
struct TorqueJson<'a> {
    header: HeaderJson,
    state_epoch: String,
    tau: &'a [f64; 3],
}

#[derive(Serialize)]
struct PointJson<'a> {
    cycle: u64,
    #[serde(flatten)]
    setpoint: SetpointJson<'a>,
}

#[derive(Serialize)]
struct SetpointsJson<'a> {
    header: HeaderJson,
    first_cycle: u64,
    count: u32,
    points: Vec<PointJson<'a>>,
}

#[derive(Serialize)]
struct ControllerStatusJson<'a> {
    header: HeaderJson,
    reference: SetpointJson<'a>,
    error: &'a [f64; 3],
    sliding: &'a [f64; 3],
    b0: f64,
    b1: f64,
    wake_latency_ns: u64,
    compute_ns: u64,
    slack_ns: i64,
    deadline_misses: u64,
    consecutive_misses: u32,
    planner_epoch: String,
    setpoints_end: u64,
    law: String,
    law_code: u8,
    mode: String,
    mode_code: u8,
    planner_verdict: String,
    planner_verdict_code: u8,
    machine_verdict: String,
    machine_verdict_code: u8,
    fault: FaultJson,
}

#[derive(Serialize)]
struct IoStatusJson {
    header: HeaderJson,
    bus_period_ns: u64,
    applied_torque_cycle: i64,
    overruns: u64,
    bus_errors: u64,
    wake_latency_ns: u64,
    cycles_without_torque: u32,
    watchdog: String,
    watchdog_code: u8,
    backend: String,
    backend_code: u8,
    clock: String,
    clock_code: u8,
    drives_enabled: u8,
    fault: FaultJson,
}

/// Appends the JSON of a joint state to `out`.
pub fn joint_state(s: &JointState, out: &mut Vec<u8>) -> serde_json::Result<()> {
    serde_json::to_writer(
        out,
        &JointStateJson {
            header: (&s.header).into(),
            q: &s.q,
            qdot: &s.qdot,
            tau_measured: &s.tau_measured,
        },
    )
}

/// Appends the JSON of a torque command to `out`.
pub fn torque(t: &TorqueCommand, out: &mut Vec<u8>) -> serde_json::Result<()> {
    serde_json::to_writer(
        out,
        &TorqueJson {
            header: (&t.header).into(),
            state_epoch: epoch_hex(t.state_epoch),
            tau: &t.tau,
        },
    )
}

/// Appends the JSON of a setpoint chunk (its valid points only) to `out`.
pub fn setpoints(c: &SetpointChunk, out: &mut Vec<u8>) -> serde_json::Result<()> {
    let points = c
        .valid_points()
        .iter()
        .enumerate()
        .map(|(i, p)| PointJson {
            cycle: c.first_cycle.saturating_add(i as u64),
            setpoint: p.into(),
        })
        .collect();
    serde_json::to_writer(
        out,
        &SetpointsJson {
            header: (&c.header).into(),
            first_cycle: c.first_cycle,
            count: c.count,
            points,
        },
    )
}

/// Appends the JSON of a controller status to `out`.
pub fn controller_status(s: &ControllerStatus, out: &mut Vec<u8>) -> serde_json::Result<()> {
    serde_json::to_writer(
        out,
        &ControllerStatusJson {
            header: (&s.header).into(),
            reference: (&s.reference).into(),
            error: &s.error,
            sliding: &s.sliding,
            b0: s.b0,
            b1: s.b1,
            wake_latency_ns: s.wake_latency_ns,
            compute_ns: s.compute_ns,
            slack_ns: s.slack_ns,
            deadline_misses: s.deadline_misses,
            consecutive_misses: s.consecutive_misses,
            planner_epoch: epoch_hex(s.planner_epoch),
            setpoints_end: s.setpoints_end,
            law: code_name(ControllerKind::from_code(s.law), u32::from(s.law)),
            law_code: s.law,
            mode: code_name(ControllerMode::from_code(s.mode), u32::from(s.mode)),
            mode_code: s.mode,
            planner_verdict: code_name(
                PlannerVerdict::from_code(s.planner_verdict),
                u32::from(s.planner_verdict),
            ),
            planner_verdict_code: s.planner_verdict,
            machine_verdict: code_name(
                MachineVerdict::from_code(s.machine_verdict),
                u32::from(s.machine_verdict),
            ),
            machine_verdict_code: s.machine_verdict,
            fault: (&s.fault).into(),
        },
    )
}

/// Appends the JSON of an I/O status to `out`.
pub fn io_status(s: &IoStatus, out: &mut Vec<u8>) -> serde_json::Result<()> {
    serde_json::to_writer(
        out,
        &IoStatusJson {
            header: (&s.header).into(),
            bus_period_ns: s.bus_period_ns,
            applied_torque_cycle: i64::try_from(s.applied_torque_cycle).unwrap_or(-1),
            overruns: s.overruns,
            bus_errors: s.bus_errors,
            wake_latency_ns: s.wake_latency_ns,
            cycles_without_torque: s.cycles_without_torque,
            watchdog: code_name(WatchdogState::from_code(s.watchdog), u32::from(s.watchdog)),
            watchdog_code: s.watchdog,
            backend: code_name(BackendKind::from_code(s.backend), u32::from(s.backend)),
            backend_code: s.backend,
            clock: code_name(ClockKind::from_code(s.clock), u32::from(s.clock)),
            clock_code: s.clock,
            drives_enabled: s.drives_enabled,
            fault: (&s.fault).into(),
        },
    )
}

// ---- schemas ------------------------------------------------------------------------------

fn number(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn integer(description: &str) -> Value {
    json!({ "type": "integer", "description": description })
}

fn string(description: &str) -> Value {
    json!({ "type": "string", "description": description })
}

fn joints(description: &str) -> Value {
    json!({
        "type": "array",
        "description": format!("{description}; joints 1, 2, 3"),
        "items": { "type": "number" },
        "minItems": 3,
        "maxItems": 3,
    })
}

fn object(title: &str, description: &str, properties: &[(&str, Value)]) -> Value {
    let props: serde_json::Map<String, Value> = properties
        .iter()
        .map(|(k, v)| ((*k).to_string(), v.clone()))
        .collect();
    let required: Vec<&str> = properties.iter().map(|(k, _)| *k).collect();
    json!({
        "type": "object",
        "title": title,
        "description": description,
        "properties": props,
        "required": required,
    })
}

fn coded(name_description: &str, values: &[String]) -> Value {
    json!({
        "type": "string",
        "description": format!(
            "{name_description}: {}, or unknown(<code>)",
            values.join(", ")
        ),
    })
}

fn names<T: std::fmt::Debug>(all: &[T]) -> Vec<String> {
    all.iter().map(|v| format!("{v:?}")).collect()
}

fn header_schema() -> Value {
    object(
        "delta.Header",
        "Common header of every sample",
        &[
            (
                "cycle",
                integer("Cycle index k the sample belongs to (see the channel's metadata)"),
            ),
            (
                "stamp_ns",
                integer(
                    "Producer's CLOCK_MONOTONIC when the sample was written [ns]; also the \
                     message's log and publish time",
                ),
            ),
            (
                "epoch",
                string("Producer's random epoch (16 hex digits): a new one per process start"),
            ),
            ("protocol_version", integer("delta-rt protocol version")),
        ],
    )
}

fn fault_schema() -> Value {
    let codes = names(FaultCode::ALL);
    object(
        "delta.FaultRecord",
        "The latched fault, if any (code None: no fault)",
        &[
            ("code", coded("Fault code", &codes)),
            ("code_id", integer("Numeric fault code (0: none)")),
            ("cycle", integer("Cycle in which the fault was detected")),
            ("joint", integer("Joint index 0..2, or -1 for none")),
            (
                "value",
                number("The offending value (null when not finite)"),
            ),
            ("limit", number("The limit it breached (0: none)")),
        ],
    )
}

fn setpoint_properties() -> Vec<(&'static str, Value)> {
    vec![
        ("q", joints("Joint angle reference [rad]")),
        ("qdot", joints("Joint velocity reference [rad/s]")),
        ("qddot", joints("Joint acceleration reference [rad/s^2]")),
    ]
}

fn joint_state_schema() -> Value {
    object(
        "delta.JointState",
        "Joint state measured by the I/O process (delta::JointState/v1)",
        &[
            ("header", header_schema()),
            ("q", joints("Joint angles [rad]")),
            ("qdot", joints("Joint velocities [rad/s]")),
            (
                "tau_measured",
                joints("Measured (simulation: applied) joint torque [N m]"),
            ),
        ],
    )
}

fn torque_schema() -> Value {
    object(
        "delta.TorqueCommand",
        "Torque computed by the controller (delta::TorqueCommand/v1)",
        &[
            ("header", header_schema()),
            (
                "state_epoch",
                string("Epoch of the I/O process whose state this answers (16 hex digits)"),
            ),
            ("tau", joints("Joint torques [N m]")),
        ],
    )
}

fn setpoints_schema() -> Value {
    let mut point = vec![("cycle", integer("Cycle this setpoint is for"))];
    point.extend(setpoint_properties());
    json!({
        "type": "object",
        "title": "delta.SetpointChunk",
        "description": "Setpoints for count consecutive cycles from first_cycle, from the planner (delta::SetpointChunk/v1)",
        "properties": {
            "header": header_schema(),
            "first_cycle": integer("Cycle of points[0]"),
            "count": integer("Number of points, 1..32"),
            "points": {
                "type": "array",
                "description": "The count valid setpoints, in cycle order",
                "items": object("delta.JointSetpoint", "One cycle's joint reference", &point),
                "maxItems": delta_protocol::SETPOINT_CHUNK_LEN,
            },
        },
        "required": ["header", "first_cycle", "count", "points"],
    })
}

fn controller_status_schema() -> Value {
    let laws = names(&ControllerKind::ALL);
    let modes = names(ControllerMode::ALL);
    let verdicts = names(PlannerVerdict::ALL);
    let machine = names(MachineVerdict::ALL);
    object(
        "delta.ControllerStatus",
        "The controller's per-cycle report (delta::ControllerStatus/v1)",
        &[
            ("header", header_schema()),
            (
                "reference",
                object(
                    "delta.JointSetpoint",
                    "The reference tracked in this cycle",
                    &setpoint_properties(),
                ),
            ),
            (
                "error",
                joints(&format!(
                    "Tracking error {} [rad]",
                    delta_protocol::ControllerStatus::ERROR_DEFINITION
                )),
            ),
            (
                "sliding",
                joints("The law's sliding variable (zero for PID and FOPID)"),
            ),
            (
                "b0",
                number("Adaptive estimate B0 (ABF-NTSMC; zero otherwise) [N m]"),
            ),
            (
                "b1",
                number("Adaptive estimate B1 (ABF-NTSMC; zero otherwise)"),
            ),
            (
                "wake_latency_ns",
                integer("From the state's arrival to the controller running [ns]"),
            ),
            (
                "compute_ns",
                integer("Time spent computing the torque [ns]"),
            ),
            (
                "slack_ns",
                integer("Time left before the deadline; negative on a miss [ns]"),
            ),
            ("deadline_misses", integer("Deadline misses since start")),
            (
                "consecutive_misses",
                integer("Deadline misses in a row up to this cycle"),
            ),
            (
                "planner_epoch",
                string("Epoch of the planner whose setpoints are buffered (0: none)"),
            ),
            (
                "setpoints_end",
                integer("First cycle not covered by buffered setpoints"),
            ),
            ("law", coded("Control law", &laws)),
            ("law_code", integer("Numeric control law")),
            ("mode", coded("Controller mode", &modes)),
            ("mode_code", integer("Numeric controller mode")),
            (
                "planner_verdict",
                coded("Verdict on the newest planner", &verdicts),
            ),
            ("planner_verdict_code", integer("Numeric planner verdict")),
            (
                "machine_verdict",
                coded("The machine check at controller start", &machine),
            ),
            ("machine_verdict_code", integer("Numeric machine verdict")),
            ("fault", fault_schema()),
        ],
    )
}

fn io_status_schema() -> Value {
    let watchdog = names(WatchdogState::ALL);
    let backend = names(BackendKind::ALL);
    let clock = names(ClockKind::ALL);
    object(
        "delta.IoStatus",
        "The I/O process's per-cycle report (delta::IoStatus/v1)",
        &[
            ("header", header_schema()),
            (
                "bus_period_ns",
                integer("Bus (or simulation step) period [ns]"),
            ),
            (
                "applied_torque_cycle",
                integer("Header cycle of the torque applied in this cycle (-1: none yet)"),
            ),
            (
                "overruns",
                integer("Timer overruns (periods skipped) since start"),
            ),
            ("bus_errors", integer("Bus errors since start")),
            (
                "wake_latency_ns",
                integer("Wake-up latency of this cycle [ns]"),
            ),
            (
                "cycles_without_torque",
                integer("Cycles in a row without fresh torque"),
            ),
            ("watchdog", coded("Torque watchdog", &watchdog)),
            ("watchdog_code", integer("Numeric watchdog state")),
            ("backend", coded("What the I/O process drives", &backend)),
            ("backend_code", integer("Numeric backend")),
            ("clock", coded("How the I/O process keeps time", &clock)),
            ("clock_code", integer("Numeric clock kind")),
            (
                "drives_enabled",
                integer("Bit j set: drive j enabled (CiA 402 Operation enabled)"),
            ),
            ("fault", fault_schema()),
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_protocol::{Epoch, FaultCode, FaultRecord};

    fn header(k: u64) -> Header {
        Header::new(
            k,
            123_456_789,
            Epoch::from_raw(0xdead_beef_0000_0001).unwrap(),
        )
    }

    fn encode(f: impl FnOnce(&mut Vec<u8>) -> serde_json::Result<()>) -> Value {
        let mut out = Vec::new();
        f(&mut out).unwrap();
        serde_json::from_slice(&out).unwrap()
    }

    #[test]
    fn the_status_schema_states_the_sign_of_the_error() {
        let schema = controller_status_schema();
        let text = schema["properties"]["error"]["description"]
            .as_str()
            .expect("the error has a description");
        assert!(text.starts_with("Tracking error q - q_ref [rad]"), "{text}");
    }

    /// Every message matches its schema: the same keys (all required), the declared types.
    fn conforms(value: &Value, schema: &Value, path: &str) {
        let ty = schema["type"]
            .as_str()
            .unwrap_or_else(|| panic!("{path}: no type"));
        match ty {
            "object" => {
                let obj = value
                    .as_object()
                    .unwrap_or_else(|| panic!("{path}: {value}"));
                let props = schema["properties"].as_object().unwrap();
                let mut want: Vec<&String> = props.keys().collect();
                let mut got: Vec<&String> = obj.keys().collect();
                want.sort();
                got.sort();
                assert_eq!(got, want, "{path}: keys");
                let required: Vec<&str> = schema["required"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_str().unwrap())
                    .collect();
                assert_eq!(required.len(), props.len(), "{path}: all required");
                for (k, v) in obj {
                    conforms(v, &props[k], &format!("{path}.{k}"));
                }
            }
            "array" => {
                let items = value
                    .as_array()
                    .unwrap_or_else(|| panic!("{path}: {value}"));
                if let Some(n) = schema["minItems"].as_u64() {
                    assert!(items.len() as u64 >= n, "{path}: minItems");
                }
                if let Some(n) = schema["maxItems"].as_u64() {
                    assert!(items.len() as u64 <= n, "{path}: maxItems");
                }
                for (i, v) in items.iter().enumerate() {
                    conforms(v, &schema["items"], &format!("{path}[{i}]"));
                }
            }
            "number" => assert!(value.is_number(), "{path}: {value}"),
            "integer" => assert!(value.is_i64() || value.is_u64(), "{path}: {value}"),
            "string" => assert!(value.is_string(), "{path}: {value}"),
            other => panic!("{path}: type {other} is not one Foxglove reads"),
        }
        // Every field is described (array items by their array).
        assert!(
            path.ends_with(']')
                || schema["description"]
                    .as_str()
                    .is_some_and(|d| !d.is_empty()),
            "{path}: every field is described"
        );
    }

    #[test]
    fn every_message_matches_its_schema() {
        let state = JointState::new(header(7), [0.1, -0.2, 0.3], [1.0, 2.0, 3.0], [4.0; 3]);
        let command = TorqueCommand::new(header(7), 42, [1.5, -2.5, 3.25]);
        let mut chunk = SetpointChunk::empty(header(5), 100);
        chunk.count = 3;
        chunk.points[1].q = [0.5; 3];
        let mut cs = ControllerStatus::new(
            header(7),
            ControllerKind::AbfNtsmc,
            ControllerMode::Tracking,
        );
        cs.slack_ns = -5;
        let mut io = IoStatus::new(
            header(7),
            BackendKind::Simulation,
            ClockKind::Lockstep,
            500_000,
        );
        io.fault = FaultRecord::new(FaultCode::TorqueTimeout, 9, Some(2), 0.02, 0.01);
        let cases = [
            (Channel::IoState, encode(|o| joint_state(&state, o))),
            (Channel::CtrlTorque, encode(|o| torque(&command, o))),
            (Channel::PlanSetpoints, encode(|o| setpoints(&chunk, o))),
            (Channel::CtrlStatus, encode(|o| controller_status(&cs, o))),
            (Channel::IoStatus, encode(|o| io_status(&io, o))),
        ];
        for (channel, value) in &cases {
            conforms(value, &channel.schema(), &channel.schema_name());
            assert_eq!(value["header"]["cycle"], channel_cycle(*channel));
            assert_eq!(value["header"]["epoch"], "deadbeef00000001");
        }
        let sp = &cases[2].1;
        assert_eq!(
            sp["points"].as_array().unwrap().len(),
            3,
            "valid points only"
        );
        assert_eq!(sp["points"][1]["cycle"], 101);
        assert_eq!(sp["points"][1]["q"][2], 0.5);
        assert_eq!(cases[1].1["tau"][2], 3.25);
        assert_eq!(cases[1].1["state_epoch"], "000000000000002a");
        assert_eq!(cases[3].1["mode"], "Tracking");
        assert_eq!(cases[3].1["mode_code"], 2);
        assert_eq!(cases[3].1["law"], "AbfNtsmc");
        assert_eq!(cases[3].1["slack_ns"], -5);
        assert_eq!(cases[3].1["fault"]["joint"], -1);
        assert_eq!(cases[4].1["applied_torque_cycle"], -1);
        assert_eq!(cases[4].1["fault"]["code"], "TorqueTimeout");
        assert_eq!(cases[4].1["fault"]["joint"], 2);
        assert_eq!(cases[4].1["clock"], "Lockstep");
    }

    fn channel_cycle(c: Channel) -> u64 {
        if c == Channel::PlanSetpoints { 5 } else { 7 }
    }

    #[test]
    fn floats_round_trip_and_non_finite_is_null() {
        let tau = [0.1 + 0.2, -1e-300, 123456.789e10];
        let t = TorqueCommand::new(header(1), 1, tau);
        let v = encode(|o| torque(&t, o));
        for j in 0..3 {
            assert_eq!(v["tau"][j].as_f64().unwrap(), tau[j], "bit for bit");
        }
        let mut io = IoStatus::new(header(1), BackendKind::Simulation, ClockKind::Realtime, 1);
        io.fault = FaultRecord::new(FaultCode::NonFiniteInput, 1, None, f64::NAN, 0.0);
        let v = encode(|o| io_status(&io, o));
        assert!(v["fault"]["value"].is_null());
        let mut odd =
            ControllerStatus::new(header(1), ControllerKind::Pid, ControllerMode::Holding);
        odd.mode = 99;
        let v = encode(|o| controller_status(&odd, o));
        assert_eq!(v["mode"], "unknown(99)");
    }

    #[test]
    fn channels_are_in_status_order() {
        for (i, c) in Channel::ALL.iter().enumerate() {
            assert_eq!(c.index(), i);
        }
        let cell = CellName::new("cell0").unwrap();
        assert_eq!(Channel::IoState.topic(&cell), "/delta/cell0/io/state");
        assert_eq!(
            Channel::CtrlTorque.service(&cell),
            "delta/cell0/ctrl/torque"
        );
        assert_eq!(
            Channel::PlanSetpoints.service(&cell),
            "delta/cell0/plan/setpoints"
        );
        assert_eq!(
            Channel::CtrlStatus.service(&cell),
            "delta/cell0/ctrl/status"
        );
        assert_eq!(Channel::IoStatus.service(&cell), "delta/cell0/io/status");
        assert_eq!(Channel::IoState.type_name(), "delta::JointState/v1");
        assert_eq!(Channel::CtrlStatus.schema_name(), "delta.ControllerStatus");
    }

    #[test]
    fn the_logger_records_every_data_service_of_the_registry_but_its_own() {
        let recorded: Vec<&str> = Channel::ALL.iter().map(|c| c.leaf()).collect();
        let data: Vec<&str> = registry::SERVICES
            .iter()
            .filter(|s| !s.is_event() && s.leaf != registry::LOG_STATUS.leaf)
            .map(|s| s.leaf)
            .collect();
        assert_eq!(recorded, data);
    }
}
