//! The JSON encoding of the samples of a cell and its JSON Schemas, both derived from one view
//! type per sample (`serde` and `schemars` derives); the view's doc comments are the schema's
//! descriptions. The logger's MCAP files, the Zenoh bridge, the monitor's Foxglove server and
//! `deltactl` all encode and decode through [`encode`], [`decode`] and [`schema`].
//!
//! A view exists because the fixed layout of a sample is not the order nor the form a JSON
//! reader wants; the differences:
//!
//! - epochs (random 64-bit identifiers) are 16-digit hex strings: a JavaScript number would round
//!   them;
//! - coded enums are written twice, as their name (`mode: "Tracking"`, `unknown(<code>)` for a
//!   code this build does not know) and their code (`mode_code: 2`), the first to read, the second
//!   to plot; a fault's code is `code` and `code_id`;
//! - "none" markers are -1 (`applied_torque_cycle`, `fault.joint`) instead of `u64::MAX` and 255;
//! - a setpoint chunk carries only its `count` valid points, each with its own `cycle`;
//! - a value that is not finite (only in a sample that failed `validate()`, or in the `value` of a
//!   `NonFiniteInput`/`InvalidSample` fault) is written as `null`, and read back as NaN.
//!
//! Every per-joint array has three numbers, joint 1 first. Decoding reads the codes, not the names
//! beside them (a name is for people, the code is the value), and does not validate: a reader
//! validates a decoded sample as it would one off shared memory.

use schemars::generate::SchemaSettings;
use schemars::transform::RecursiveTransform;
use schemars::{JsonSchema, Schema};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize};
use thiserror::Error;

use crate::samples::{NO_JOINT, error_definition};
use crate::{
    BackendKind, BeltRide, CONVEYORS_MAX, CameraStatus, ClockKind, ControllerKind, ControllerMode,
    ControllerStatus, DetectedItem, FaultCode, FaultRecord, Header, IoStatus, JOINTS,
    JointSetpoint, JointState, MachineVerdict, PlannerVerdict, SETPOINT_CHUNK_LEN, SetpointChunk,
    TorqueCommand, WatchdogState,
};

/// Why a message is not the JSON of its sample.
#[derive(Debug, Error, PartialEq)]
pub enum JsonError {
    #[error("not its JSON: {reason}")]
    Syntax { reason: String },
    #[error("{field} = {value}: allowed {allowed}")]
    Field {
        field: &'static str,
        value: String,
        allowed: &'static str,
    },
}

/// A sample with a JSON encoding: its view, and the conversions to and from it.
pub trait JsonSample: Sized {
    /// The message as written, field for field.
    type Json: Serialize + DeserializeOwned + JsonSchema;

    fn to_json(&self) -> Self::Json;

    fn from_json(json: Self::Json) -> Result<Self, JsonError>;
}

/// Appends the JSON of `sample` to `out`.
pub fn encode<S: JsonSample>(sample: &S, out: &mut Vec<u8>) -> serde_json::Result<()> {
    serde_json::to_writer(out, &sample.to_json())
}

/// The sample that `json` (one message, as [`encode`] writes it) encodes.
pub fn decode<S: JsonSample>(json: &[u8]) -> Result<S, JsonError> {
    let view: S::Json = serde_json::from_slice(json).map_err(|e| JsonError::Syntax {
        reason: e.to_string(),
    })?;
    S::from_json(view)
}

/// The JSON Schema (2020-12) of the messages of `S`: every object inline (no `$ref`, which not
/// every reader resolves), every field required and described.
pub fn schema<S: JsonSample>() -> serde_json::Value {
    let mut settings = SchemaSettings::draft2020_12().for_serialize();
    settings.inline_subschemas = true;
    settings
        .transforms
        .push(Box::new(RecursiveTransform(one_line_description)));
    settings
        .into_generator()
        .into_root_schema_for::<S::Json>()
        .to_value()
}

/// A doc comment's line breaks are the source's wrapping, not the text's: a reader's tooltip shows
/// the description as one line.
fn one_line_description(schema: &mut Schema) {
    if let Some(text) = schema.get("description").and_then(|d| d.as_str())
        && text.contains('\n')
    {
        let text = text.replace('\n', " ");
        schema.insert("description".into(), text.into());
    }
}

/// A coded enum as JSON names it.
trait Coded: Sized + Copy + std::fmt::Debug + 'static {
    type Code: Copy + Into<u32>;

    fn all() -> &'static [Self];

    fn from_code(code: Self::Code) -> Option<Self>;

    /// The variant's name, or `unknown(<code>)`.
    fn name_of(code: Self::Code) -> String {
        match Self::from_code(code) {
            Some(v) => format!("{v:?}"),
            None => format!("unknown({})", code.into()),
        }
    }
}

macro_rules! coded {
    ($($ty:ty : $code:ty),+ $(,)?) => {
        $(impl Coded for $ty {
            type Code = $code;

            fn all() -> &'static [Self] {
                &<$ty>::ALL
            }

            fn from_code(code: $code) -> Option<Self> {
                <$ty>::from_code(code)
            }
        })+
    };
}

coded! {
    ControllerKind: u8,
    ControllerMode: u8,
    PlannerVerdict: u8,
    MachineVerdict: u8,
    WatchdogState: u8,
    BackendKind: u8,
    ClockKind: u8,
    FaultCode: u16,
}

/// Schema transform of a name field: its description lists the names it can hold. The field is
/// written, never read, but it is no more optional or defaulted in a message than any other.
fn names_of<E: Coded>(schema: &mut Schema) {
    schema.remove("default");
    schema.remove("readOnly");
    let names: Vec<String> = E::all().iter().map(|v| format!("{v:?}")).collect();
    let described = schema
        .get("description")
        .and_then(|d| d.as_str())
        .unwrap_or_default();
    let text = format!("{described}: {}, or unknown(<code>)", names.join(", "));
    schema.insert("description".into(), text.into());
}

/// A 64-bit epoch as the 16 hex digits `Epoch`'s `Display` prints.
fn epoch_text(raw: u64) -> String {
    format!("{raw:016x}")
}

fn epoch_of(field: &'static str, text: &str) -> Result<u64, JsonError> {
    let digits = text.len() == 16 && text.chars().all(|c| c.is_ascii_hexdigit());
    let raw = digits.then(|| u64::from_str_radix(text, 16).ok()).flatten();
    raw.ok_or_else(|| JsonError::Field {
        field,
        value: format!("{text:?}"),
        allowed: "16 hexadecimal digits",
    })
}

/// A number that is `null` when the value was not finite.
fn nullable<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn nullable_joints<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; JOINTS], D::Error> {
    Ok(<[Option<f64>; JOINTS]>::deserialize(d)?.map(|v| v.unwrap_or(f64::NAN)))
}

/// Common header of every sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "delta.Header")]
pub struct HeaderJson {
    /// Cycle index k the sample belongs to (see the channel's metadata for what k means there).
    pub cycle: u64,
    /// Producer's CLOCK_MONOTONIC when the sample was written (ns); also the message's log and
    /// publish time.
    pub stamp_ns: u64,
    /// Producer's random epoch (16 hex digits): a new one per process start.
    pub epoch: String,
    /// delta-rt protocol version of the producer.
    pub protocol_version: u32,
}

impl From<&Header> for HeaderJson {
    fn from(h: &Header) -> Self {
        HeaderJson {
            cycle: h.cycle,
            stamp_ns: h.stamp_ns,
            epoch: epoch_text(h.epoch),
            protocol_version: h.protocol_version,
        }
    }
}

impl HeaderJson {
    fn header(&self) -> Result<Header, JsonError> {
        Ok(Header {
            cycle: self.cycle,
            stamp_ns: self.stamp_ns,
            epoch: epoch_of("header.epoch", &self.epoch)?,
            protocol_version: self.protocol_version,
            reserved: 0,
        })
    }
}

/// The latched fault, if any (code None: no fault).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "delta.FaultRecord")]
pub struct FaultJson {
    /// Fault code
    #[serde(skip_deserializing)]
    #[schemars(transform = names_of::<FaultCode>)]
    pub code: String,
    /// Numeric fault code (0: none).
    pub code_id: u16,
    /// Cycle in which the fault was detected.
    pub cycle: u64,
    /// Joint index 0..2, or -1 for none.
    pub joint: i32,
    /// The offending value (null when not finite).
    #[serde(deserialize_with = "nullable")]
    pub value: f64,
    /// The limit it breached (0: none).
    #[serde(deserialize_with = "nullable")]
    pub limit: f64,
}

impl From<&FaultRecord> for FaultJson {
    fn from(f: &FaultRecord) -> Self {
        FaultJson {
            code: FaultCode::name_of(f.code),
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

impl FaultJson {
    fn fault(&self) -> Result<FaultRecord, JsonError> {
        let joint = match self.joint {
            -1 => NO_JOINT,
            j => u8::try_from(j)
                .ok()
                .filter(|&j| j != NO_JOINT)
                .ok_or_else(|| JsonError::Field {
                    field: "fault.joint",
                    value: j.to_string(),
                    allowed: "-1 (none) or 0..254",
                })?,
        };
        Ok(FaultRecord {
            cycle: self.cycle,
            value: self.value,
            limit: self.limit,
            code: self.code_id,
            joint,
            reserved: [0; 5],
        })
    }
}

/// One cycle's joint reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "delta.JointSetpoint")]
pub struct SetpointJson {
    /// Joint angle reference, joints 1, 2, 3 (rad).
    #[serde(deserialize_with = "nullable_joints")]
    pub q: [f64; JOINTS],
    /// Joint velocity reference, joints 1, 2, 3 (rad/s).
    #[serde(deserialize_with = "nullable_joints")]
    pub qdot: [f64; JOINTS],
    /// Joint acceleration reference, joints 1, 2, 3 (rad/s²).
    #[serde(deserialize_with = "nullable_joints")]
    pub qddot: [f64; JOINTS],
}

impl From<&JointSetpoint> for SetpointJson {
    fn from(p: &JointSetpoint) -> Self {
        SetpointJson {
            q: p.q,
            qdot: p.qdot,
            qddot: p.qddot,
        }
    }
}

impl From<&SetpointJson> for JointSetpoint {
    fn from(p: &SetpointJson) -> Self {
        JointSetpoint {
            q: p.q,
            qdot: p.qdot,
            qddot: p.qddot,
        }
    }
}

/// Joint state measured by the I/O process (delta::JointState/v2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "delta.JointState")]
pub struct JointStateJson {
    /// Common header; cycle: the I/O cycle in which the state was sampled.
    pub header: HeaderJson,
    /// Joint angles, joints 1, 2, 3 (rad).
    #[serde(deserialize_with = "nullable_joints")]
    pub q: [f64; JOINTS],
    /// Joint velocities, joints 1, 2, 3 (rad/s).
    #[serde(deserialize_with = "nullable_joints")]
    pub qdot: [f64; JOINTS],
    /// Measured (simulation: applied) joint torque, joints 1, 2, 3 (N·m).
    #[serde(deserialize_with = "nullable_joints")]
    pub tau_measured: [f64; JOINTS],
    /// Encoder counts of the cell's conveyors, in `[[conveyors]]` order, latched with the joints
    /// (32-bit counters that wrap).
    #[schemars(length(max = CONVEYORS_MAX))]
    pub belt_counts: Vec<u32>,
}

impl JsonSample for JointState {
    type Json = JointStateJson;

    fn to_json(&self) -> JointStateJson {
        JointStateJson {
            header: (&self.header).into(),
            q: self.q,
            qdot: self.qdot,
            tau_measured: self.tau_measured,
            belt_counts: self.belt_counts[..(self.belts as usize).min(CONVEYORS_MAX)].to_vec(),
        }
    }

    fn from_json(m: JointStateJson) -> Result<Self, JsonError> {
        if m.belt_counts.len() > CONVEYORS_MAX {
            return Err(JsonError::Field {
                field: "belt_counts",
                value: format!("{} counts", m.belt_counts.len()),
                allowed: "at most 4 counts, one per conveyor",
            });
        }
        Ok(
            JointState::new(m.header.header()?, m.q, m.qdot, m.tau_measured)
                .with_belts(&m.belt_counts),
        )
    }
}

/// Torque computed by the controller (delta::TorqueCommand/v1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "delta.TorqueCommand")]
pub struct TorqueCommandJson {
    /// Common header; cycle: that of the joint state it answers (applied at cycle + 1).
    pub header: HeaderJson,
    /// Epoch of the I/O process whose state this answers (16 hex digits).
    pub state_epoch: String,
    /// Joint torques, joints 1, 2, 3 (N·m).
    #[serde(deserialize_with = "nullable_joints")]
    pub tau: [f64; JOINTS],
}

impl JsonSample for TorqueCommand {
    type Json = TorqueCommandJson;

    fn to_json(&self) -> TorqueCommandJson {
        TorqueCommandJson {
            header: (&self.header).into(),
            state_epoch: epoch_text(self.state_epoch),
            tau: self.tau,
        }
    }

    fn from_json(m: TorqueCommandJson) -> Result<Self, JsonError> {
        Ok(TorqueCommand {
            header: m.header.header()?,
            state_epoch: epoch_of("state_epoch", &m.state_epoch)?,
            tau: m.tau,
        })
    }
}

/// One cycle's joint reference, with its cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "delta.JointSetpoint")]
pub struct SetpointPointJson {
    /// Cycle this setpoint is for.
    pub cycle: u64,
    #[serde(flatten)]
    pub setpoint: SetpointJson,
    /// How the reference rides a conveyor (all zero: fixed in the base frame).
    pub ride: BeltRideJson,
}

/// How one cycle's reference rides a conveyor (delta::BeltRide/v1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "delta.BeltRide")]
pub struct BeltRideJson {
    /// How much of the belt's measured deviation from the forecast the reference takes, 0..1.
    pub weight: f64,
    /// d(weight)/dt (1/s).
    pub weight_rate: f64,
    /// The belt speed the plan assumed (m/s).
    pub speed_mps: f64,
    /// The encoder count the plan assumed (32 bits, wrapping).
    pub count: u32,
    /// The conveyor, an index into `[[conveyors]]`.
    pub conveyor: u32,
}

impl From<&BeltRide> for BeltRideJson {
    fn from(r: &BeltRide) -> Self {
        BeltRideJson {
            weight: r.weight,
            weight_rate: r.weight_rate,
            speed_mps: r.speed_mps,
            count: r.count,
            conveyor: r.conveyor,
        }
    }
}

impl From<&BeltRideJson> for BeltRide {
    fn from(r: &BeltRideJson) -> Self {
        BeltRide {
            weight: r.weight,
            weight_rate: r.weight_rate,
            speed_mps: r.speed_mps,
            count: r.count,
            conveyor: r.conveyor,
        }
    }
}

/// Setpoints for count consecutive cycles from first_cycle, from the planner
/// (delta::SetpointChunk/v2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "delta.SetpointChunk")]
pub struct SetpointChunkJson {
    /// Common header; cycle: the newest controller cycle the planner had seen.
    pub header: HeaderJson,
    /// Cycle of points[0].
    pub first_cycle: u64,
    /// Number of points, 1..32.
    pub count: u32,
    /// The count valid setpoints, in cycle order.
    #[schemars(length(max = SETPOINT_CHUNK_LEN))]
    pub points: Vec<SetpointPointJson>,
}

impl JsonSample for SetpointChunk {
    type Json = SetpointChunkJson;

    fn to_json(&self) -> SetpointChunkJson {
        SetpointChunkJson {
            header: (&self.header).into(),
            first_cycle: self.first_cycle,
            count: self.count,
            points: self
                .valid_points()
                .iter()
                .zip(&self.rides)
                .zip(self.first_cycle..)
                .map(|((p, ride), cycle)| SetpointPointJson {
                    cycle,
                    setpoint: p.into(),
                    ride: ride.into(),
                })
                .collect(),
        }
    }

    fn from_json(m: SetpointChunkJson) -> Result<Self, JsonError> {
        let mut chunk = SetpointChunk::empty(m.header.header()?, m.first_cycle);
        if m.points.len() > SETPOINT_CHUNK_LEN || m.points.len() != m.count as usize {
            return Err(JsonError::Field {
                field: "points",
                value: format!("{} points, count {}", m.points.len(), m.count),
                allowed: "count points, at most 32",
            });
        }
        for (i, p) in m.points.iter().enumerate() {
            if p.cycle != m.first_cycle.saturating_add(i as u64) {
                return Err(JsonError::Field {
                    field: "points[].cycle",
                    value: p.cycle.to_string(),
                    allowed: "first_cycle + the point's index",
                });
            }
            chunk.points[i] = (&p.setpoint).into();
            chunk.rides[i] = (&p.ride).into();
        }
        chunk.count = m.count;
        Ok(chunk)
    }
}

/// The controller's per-cycle report (delta::ControllerStatus/v1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "delta.ControllerStatus")]
pub struct ControllerStatusJson {
    /// Common header; cycle: the cycle whose torque the controller just published.
    pub header: HeaderJson,
    /// The reference tracked in this cycle (a new planner plans from here).
    pub reference: SetpointJson,
    #[doc = concat!("Tracking error ", error_definition!(), ": measured minus reference, joints 1, 2, 3 (rad).")]
    #[serde(deserialize_with = "nullable_joints")]
    pub error: [f64; JOINTS],
    /// The law's sliding variable (zero for PID and FOPID), joints 1, 2, 3.
    #[serde(deserialize_with = "nullable_joints")]
    pub sliding: [f64; JOINTS],
    /// Adaptive estimate B̂0 (ABF-NTSMC; zero otherwise) (N·m).
    #[serde(deserialize_with = "nullable")]
    pub b0: f64,
    /// Adaptive estimate B̂1 (ABF-NTSMC; zero otherwise).
    #[serde(deserialize_with = "nullable")]
    pub b1: f64,
    /// From the state's arrival (or the timer's deadline) to the controller running (ns).
    pub wake_latency_ns: u64,
    /// Time spent computing this cycle's torque (ns).
    pub compute_ns: u64,
    /// Time left before the deadline when the torque was published; negative on a miss (ns).
    pub slack_ns: i64,
    /// Deadline misses since start.
    pub deadline_misses: u64,
    /// Deadline misses in a row, up to this cycle.
    pub consecutive_misses: u32,
    /// Epoch of the planner whose setpoints are buffered (16 hex digits; 0: none).
    pub planner_epoch: String,
    /// First cycle not covered by buffered setpoints.
    pub setpoints_end: u64,
    /// Control law
    #[serde(skip_deserializing)]
    #[schemars(transform = names_of::<ControllerKind>)]
    pub law: String,
    /// Numeric control law.
    pub law_code: u8,
    /// Controller mode
    #[serde(skip_deserializing)]
    #[schemars(transform = names_of::<ControllerMode>)]
    pub mode: String,
    /// Numeric controller mode.
    pub mode_code: u8,
    /// Verdict on the newest planner
    #[serde(skip_deserializing)]
    #[schemars(transform = names_of::<PlannerVerdict>)]
    pub planner_verdict: String,
    /// Numeric planner verdict.
    pub planner_verdict_code: u8,
    /// The machine check at controller start
    #[serde(skip_deserializing)]
    #[schemars(transform = names_of::<MachineVerdict>)]
    pub machine_verdict: String,
    /// Numeric machine verdict (absent from messages older than the field: read as 0, not run).
    #[serde(default)]
    pub machine_verdict_code: u8,
    /// The latched fault, if any (code None: no fault).
    pub fault: FaultJson,
}

impl JsonSample for ControllerStatus {
    type Json = ControllerStatusJson;

    fn to_json(&self) -> ControllerStatusJson {
        ControllerStatusJson {
            header: (&self.header).into(),
            reference: (&self.reference).into(),
            error: self.error,
            sliding: self.sliding,
            b0: self.b0,
            b1: self.b1,
            wake_latency_ns: self.wake_latency_ns,
            compute_ns: self.compute_ns,
            slack_ns: self.slack_ns,
            deadline_misses: self.deadline_misses,
            consecutive_misses: self.consecutive_misses,
            planner_epoch: epoch_text(self.planner_epoch),
            setpoints_end: self.setpoints_end,
            law: ControllerKind::name_of(self.law),
            law_code: self.law,
            mode: ControllerMode::name_of(self.mode),
            mode_code: self.mode,
            planner_verdict: PlannerVerdict::name_of(self.planner_verdict),
            planner_verdict_code: self.planner_verdict,
            machine_verdict: MachineVerdict::name_of(self.machine_verdict),
            machine_verdict_code: self.machine_verdict,
            fault: (&self.fault).into(),
        }
    }

    fn from_json(m: ControllerStatusJson) -> Result<Self, JsonError> {
        Ok(ControllerStatus {
            header: m.header.header()?,
            reference: (&m.reference).into(),
            error: m.error,
            sliding: m.sliding,
            b0: m.b0,
            b1: m.b1,
            wake_latency_ns: m.wake_latency_ns,
            compute_ns: m.compute_ns,
            slack_ns: m.slack_ns,
            deadline_misses: m.deadline_misses,
            planner_epoch: epoch_of("planner_epoch", &m.planner_epoch)?,
            setpoints_end: m.setpoints_end,
            fault: m.fault.fault()?,
            consecutive_misses: m.consecutive_misses,
            law: m.law_code,
            mode: m.mode_code,
            planner_verdict: m.planner_verdict_code,
            machine_verdict: m.machine_verdict_code,
        })
    }
}

/// The I/O process's per-cycle report (delta::IoStatus/v1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "delta.IoStatus")]
pub struct IoStatusJson {
    /// Common header; cycle: the I/O cycle.
    pub header: HeaderJson,
    /// Bus (or simulation step) period (ns).
    pub bus_period_ns: u64,
    /// Header cycle of the torque applied in this cycle (-1: none yet).
    pub applied_torque_cycle: i64,
    /// Timer overruns (periods skipped) since start.
    pub overruns: u64,
    /// Bus errors (lost frames, working-counter mismatches) since start.
    pub bus_errors: u64,
    /// Wake-up latency of this cycle (ns).
    pub wake_latency_ns: u64,
    /// Cycles in a row without fresh torque.
    pub cycles_without_torque: u32,
    /// Torque watchdog
    #[serde(skip_deserializing)]
    #[schemars(transform = names_of::<WatchdogState>)]
    pub watchdog: String,
    /// Numeric watchdog state.
    pub watchdog_code: u8,
    /// What the I/O process drives
    #[serde(skip_deserializing)]
    #[schemars(transform = names_of::<BackendKind>)]
    pub backend: String,
    /// Numeric backend.
    pub backend_code: u8,
    /// How the I/O process keeps time
    #[serde(skip_deserializing)]
    #[schemars(transform = names_of::<ClockKind>)]
    pub clock: String,
    /// Numeric clock kind.
    pub clock_code: u8,
    /// Bit j set: drive j enabled (CiA 402 Operation enabled).
    pub drives_enabled: u8,
    /// The latched fault, if any (code None: no fault).
    pub fault: FaultJson,
}

impl JsonSample for IoStatus {
    type Json = IoStatusJson;

    fn to_json(&self) -> IoStatusJson {
        IoStatusJson {
            header: (&self.header).into(),
            bus_period_ns: self.bus_period_ns,
            applied_torque_cycle: i64::try_from(self.applied_torque_cycle).unwrap_or(-1),
            overruns: self.overruns,
            bus_errors: self.bus_errors,
            wake_latency_ns: self.wake_latency_ns,
            cycles_without_torque: self.cycles_without_torque,
            watchdog: WatchdogState::name_of(self.watchdog),
            watchdog_code: self.watchdog,
            backend: BackendKind::name_of(self.backend),
            backend_code: self.backend,
            clock: ClockKind::name_of(self.clock),
            clock_code: self.clock,
            drives_enabled: self.drives_enabled,
            fault: (&self.fault).into(),
        }
    }

    fn from_json(m: IoStatusJson) -> Result<Self, JsonError> {
        let applied_torque_cycle = match m.applied_torque_cycle {
            -1 => u64::MAX,
            k => u64::try_from(k).map_err(|_| JsonError::Field {
                field: "applied_torque_cycle",
                value: k.to_string(),
                allowed: "-1 (none) or a cycle >= 0",
            })?,
        };
        Ok(IoStatus {
            header: m.header.header()?,
            bus_period_ns: m.bus_period_ns,
            applied_torque_cycle,
            overruns: m.overruns,
            bus_errors: m.bus_errors,
            wake_latency_ns: m.wake_latency_ns,
            fault: m.fault.fault()?,
            cycles_without_torque: m.cycles_without_torque,
            watchdog: m.watchdog_code,
            backend: m.backend_code,
            clock: m.clock_code,
            drives_enabled: m.drives_enabled,
        })
    }
}

/// One item a camera saw on a conveyor (delta::DetectedItem/v1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "delta.DetectedItem")]
pub struct DetectedItemJson {
    /// Common header; cycle: the I/O cycle of the state whose belt count the camera latched (a
    /// real vision system's: the newest I/O cycle its publisher had seen).
    pub header: HeaderJson,
    /// The camera's identifier of the item (a duplicate sighting may repeat it or not).
    pub id: u64,
    /// The conveyor, an index into `[[conveyors]]`.
    pub conveyor: u16,
    /// The camera, an index into `[[cameras]]` (or the vision system's own number).
    pub camera: u16,
    /// Along the belt's frame, from its origin, when the image was taken (m).
    #[serde(deserialize_with = "nullable")]
    pub along_m: f64,
    /// Across the belt, from its centre line, positive to the left of the direction of travel
    /// (m).
    #[serde(deserialize_with = "nullable")]
    pub across_m: f64,
    /// Height of the item's top above the belt surface (m).
    #[serde(deserialize_with = "nullable")]
    pub height_m: f64,
    /// Whether the camera measured the item's orientation (`yaw_rad`).
    pub has_yaw: bool,
    /// Orientation about the vertical when `has_yaw` (rad); 0 otherwise.
    #[serde(deserialize_with = "nullable")]
    pub yaw_rad: f64,
    /// The conveyor's encoder count latched with the image (32 bits, wrapping).
    pub latched_count: u32,
}

impl JsonSample for DetectedItem {
    type Json = DetectedItemJson;

    fn to_json(&self) -> DetectedItemJson {
        DetectedItemJson {
            header: (&self.header).into(),
            id: self.id,
            conveyor: self.conveyor,
            camera: self.camera,
            along_m: self.along_m,
            across_m: self.across_m,
            height_m: self.height_m,
            // An out-of-range code (a sample that fails `validate()`) reads as measured: the
            // value is written either way.
            has_yaw: self.has_yaw != 0,
            yaw_rad: self.yaw_rad,
            latched_count: self.latched_count,
        }
    }

    fn from_json(m: DetectedItemJson) -> Result<Self, JsonError> {
        Ok(DetectedItem {
            header: m.header.header()?,
            id: m.id,
            along_m: m.along_m,
            across_m: m.across_m,
            height_m: m.height_m,
            yaw_rad: m.yaw_rad,
            latched_count: m.latched_count,
            conveyor: m.conveyor,
            camera: m.camera,
            has_yaw: u8::from(m.has_yaw),
            reserved: [0; 7],
        })
    }
}

/// A camera's progress and counts (delta::CameraStatus/v1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "delta.CameraStatus")]
pub struct CameraStatusJson {
    /// Common header; cycle: the newest I/O cycle whose belt count the camera has looked at
    /// (every detection latched at or before it has been published).
    pub header: HeaderJson,
    /// Images taken so far.
    pub images: u64,
    /// Detections published so far.
    pub detections: u64,
    /// Sightings missed so far (a simulated camera's miss rate; 0 for a real one).
    pub missed: u64,
    /// The camera, an index into `[[cameras]]`.
    pub camera: u16,
    /// The conveyor it sees, an index into `[[conveyors]]`.
    pub conveyor: u16,
    /// Whether it is a simulated camera (delta-camera-sim), which a lockstep planner waits for.
    pub simulated: bool,
}

impl JsonSample for CameraStatus {
    type Json = CameraStatusJson;

    fn to_json(&self) -> CameraStatusJson {
        CameraStatusJson {
            header: (&self.header).into(),
            images: self.images,
            detections: self.detections,
            missed: self.missed,
            camera: self.camera,
            conveyor: self.conveyor,
            simulated: self.simulated != 0,
        }
    }

    fn from_json(m: CameraStatusJson) -> Result<Self, JsonError> {
        Ok(CameraStatus {
            header: m.header.header()?,
            images: m.images,
            detections: m.detections,
            missed: m.missed,
            camera: m.camera,
            conveyor: m.conveyor,
            simulated: u8::from(m.simulated),
            reserved: [0; 3],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Epoch;

    fn item() -> DetectedItem {
        DetectedItem {
            header: header(12),
            id: u64::MAX - 1,
            along_m: -0.25,
            across_m: 0.1 + 0.2,
            height_m: 0.04,
            yaw_rad: 1.5,
            latched_count: u32::MAX,
            conveyor: 1,
            camera: 3,
            has_yaw: 1,
            reserved: [0; 7],
        }
    }

    fn camera() -> CameraStatus {
        CameraStatus {
            header: header(13),
            images: 100,
            detections: 97,
            missed: 3,
            camera: 2,
            conveyor: 1,
            simulated: 1,
            reserved: [0; 3],
        }
    }

    #[test]
    fn vision_samples_round_trip_with_their_flags() {
        round_trip(item());
        let mut no_yaw = item();
        (no_yaw.has_yaw, no_yaw.yaw_rad) = (0, 0.0);
        round_trip(no_yaw);
        round_trip(camera());
        let mut real = camera();
        real.simulated = 0;
        round_trip(real);
        let mut out = Vec::new();
        encode(&no_yaw, &mut out).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
        assert_eq!((&v["has_yaw"], &v["yaw_rad"]), (&false.into(), &0.0.into()));
        assert_eq!(v["latched_count"], u32::MAX);
        assert_eq!(v["id"], u64::MAX - 1);
    }

    #[test]
    fn a_non_finite_place_is_null_and_comes_back_as_nan() {
        let mut bad = item();
        bad.along_m = f64::NAN;
        let mut out = Vec::new();
        encode(&bad, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains(r#""along_m":null"#), "{text}");
        let back: DetectedItem = decode(text.as_bytes()).unwrap();
        assert!(back.along_m.is_nan());
        assert!(
            back.validate().is_err(),
            "a reader validates it as one off shared memory"
        );
        let e = refused::<DetectedItem>(&edited(&item(), "0123456789abcdef", "xyz"));
        assert_eq!(e, "header.epoch = \"xyz\": allowed 16 hexadecimal digits");
        let e = refused::<CameraStatus>(&edited(
            &camera(),
            r#""simulated":true"#,
            r#""simulated":2"#,
        ));
        assert!(e.starts_with("not its JSON: invalid type"), "{e}");
    }

    fn header(k: u64) -> Header {
        Header::new(k, 42, Epoch::from_raw(0x0123_4567_89ab_cdef).unwrap())
    }

    fn round_trip<S: JsonSample + PartialEq + std::fmt::Debug>(sample: S) {
        let mut out = Vec::new();
        encode(&sample, &mut out).unwrap();
        assert_eq!(decode::<S>(&out), Ok(sample));
    }

    fn full_status() -> ControllerStatus {
        let mut s = ControllerStatus::new(header(3), ControllerKind::Fopid, ControllerMode::Frozen);
        s.reference = JointSetpoint {
            q: [0.1, 0.2, 0.3],
            qdot: [-1.0, 0.0, 1.0],
            qddot: [5.0, -5.0, 0.5],
        };
        s.error = [1e-9, -0.1 - 0.2, 3.0];
        s.sliding = [0.5; 3];
        s.b0 = 2.5;
        s.b1 = -0.125;
        s.wake_latency_ns = 1;
        s.compute_ns = 2;
        s.slack_ns = -3;
        s.deadline_misses = 4;
        s.planner_epoch = u64::MAX;
        s.setpoints_end = 6;
        s.consecutive_misses = 7;
        s.planner_verdict = PlannerVerdict::RejectedLate.code();
        s.machine_verdict = MachineVerdict::Unfit.code();
        s.fault = FaultRecord::new(FaultCode::PositionLimit, 3, Some(1), 1.35, 1.3);
        s
    }

    #[test]
    fn every_sample_round_trips_through_its_json() {
        round_trip(JointState::new(
            header(1),
            [0.1, -0.2, 0.3],
            [1.0, 2.0, 3.0],
            [4.0, 5.0, 6.5],
        ));
        round_trip(TorqueCommand::new(
            header(2),
            0xfeed,
            [1.5, -2.5, 0.1 + 0.2],
        ));
        let mut chunk = SetpointChunk::empty(header(3), 100);
        for (i, p) in chunk.points.iter_mut().enumerate() {
            p.q = [i as f64 * 0.01, -0.2, 0.3];
            p.qddot = [0.0, 0.0, -(i as f64)];
        }
        for count in [1, 5, SETPOINT_CHUNK_LEN as u32] {
            let mut partial = chunk;
            partial.count = count;
            // Points past `count` are not written: they come back as zero.
            for p in &mut partial.points[count as usize..] {
                *p = JointSetpoint::ZERO;
            }
            round_trip(partial);
        }
        round_trip(full_status());
        let mut unknown = full_status();
        (unknown.law, unknown.mode, unknown.fault.code) = (99, 98, 999);
        round_trip(unknown);
        let mut io = IoStatus::new(header(4), BackendKind::EtherCat, ClockKind::Realtime, 1);
        round_trip(io);
        io.applied_torque_cycle = 3;
        io.watchdog = WatchdogState::Armed.code();
        io.drives_enabled = 0b111;
        io.fault = FaultRecord::new(FaultCode::DriveFault, 4, Some(0), 1.0, 0.0);
        round_trip(io);
    }

    #[test]
    fn non_finite_values_are_null_and_come_back_as_nan() {
        let state = JointState::new(
            header(1),
            [f64::NAN, 0.0, 0.0],
            [f64::INFINITY; 3],
            [0.0; 3],
        );
        let mut out = Vec::new();
        encode(&state, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(
            text.contains(r#""q":[null,0.0,0.0],"qdot":[null,null,null]"#),
            "{text}"
        );
        let back: JointState = decode(text.as_bytes()).unwrap();
        assert!(back.q[0].is_nan() && back.qdot.iter().all(|v| v.is_nan()));
        let mut io = IoStatus::new(header(1), BackendKind::Simulation, ClockKind::Lockstep, 1);
        io.fault = FaultRecord::new(FaultCode::NonFiniteInput, 1, None, f64::NAN, 0.0);
        let mut out = Vec::new();
        encode(&io, &mut out).unwrap();
        let back: IoStatus = decode(&out).unwrap();
        assert!(back.fault.value.is_nan());
        assert_eq!(
            (back.applied_torque_cycle, back.fault.joint),
            (u64::MAX, NO_JOINT)
        );
    }

    fn refused<S: JsonSample + std::fmt::Debug>(json: &str) -> String {
        decode::<S>(json.as_bytes()).unwrap_err().to_string()
    }

    fn edited<S: JsonSample>(sample: &S, from: &str, to: &str) -> String {
        let mut out = Vec::new();
        encode(sample, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains(from), "{text} has {from}");
        text.replacen(from, to, 1)
    }

    #[test]
    fn a_refused_message_names_the_field_the_value_and_what_is_allowed() {
        let status = full_status();
        let io = IoStatus::new(header(4), BackendKind::EtherCat, ClockKind::Realtime, 1);
        let mut chunk = SetpointChunk::empty(header(1), 10);
        chunk.count = 2;
        let cases = [
            (
                refused::<ControllerStatus>(&edited(&status, "0123456789abcdef", "12345")),
                "header.epoch = \"12345\": allowed 16 hexadecimal digits",
            ),
            (
                refused::<ControllerStatus>(&edited(
                    &status,
                    "ffffffffffffffff",
                    "fffffffffffffffg",
                )),
                "planner_epoch = \"fffffffffffffffg\": allowed 16 hexadecimal digits",
            ),
            (
                refused::<TorqueCommand>(&edited(
                    &TorqueCommand::new(header(1), 1, [0.0; 3]),
                    "0000000000000001",
                    "1",
                )),
                "state_epoch = \"1\": allowed 16 hexadecimal digits",
            ),
            (
                refused::<ControllerStatus>(&edited(&status, r#""joint":1"#, r#""joint":255"#)),
                "fault.joint = 255: allowed -1 (none) or 0..254",
            ),
            (
                refused::<IoStatus>(&edited(
                    &io,
                    r#""applied_torque_cycle":-1"#,
                    r#""applied_torque_cycle":-2"#,
                )),
                "applied_torque_cycle = -2: allowed -1 (none) or a cycle >= 0",
            ),
            (
                refused::<SetpointChunk>(&edited(&chunk, r#""count":2"#, r#""count":3"#)),
                "points = 2 points, count 3: allowed count points, at most 32",
            ),
            (
                refused::<SetpointChunk>(&edited(&chunk, r#""cycle":11"#, r#""cycle":12"#)),
                "points[].cycle = 12: allowed first_cycle + the point's index",
            ),
        ];
        for (got, want) in cases {
            assert_eq!(got, want);
        }
        let e = refused::<IoStatus>(r#"{"header":{}}"#);
        assert!(e.starts_with("not its JSON: missing field"), "{e}");
    }

    #[test]
    fn the_schemas_describe_what_is_written() {
        let status = schema::<ControllerStatus>();
        let props = &status["properties"];
        assert_eq!(
            props["error"]["description"],
            format!(
                "Tracking error {}: measured minus reference, joints 1, 2, 3 (rad).",
                ControllerStatus::ERROR_DEFINITION
            )
        );
        assert_eq!(
            props["mode"]["description"],
            "Controller mode: Starting, Tracking, RunningOut, Holding, Degraded, Stopped, \
             Frozen, or unknown(<code>)"
        );
        assert_eq!(props["mode"]["type"], "string");
        assert_eq!(
            props["mode"].as_object().unwrap().len(),
            2,
            "{}",
            props["mode"]
        );
        let stamp = &status["properties"]["header"]["properties"]["stamp_ns"]["description"];
        assert!(!stamp.as_str().unwrap().contains('\n'), "{stamp}");
        assert_eq!(props["mode_code"]["type"], "integer");
        assert_eq!(props["fault"]["title"], "delta.FaultRecord");
        assert_eq!(props["fault"]["properties"]["joint"]["type"], "integer");
        let required = status["required"].as_array().unwrap();
        assert_eq!(required.len(), props.as_object().unwrap().len());
        assert!(required.contains(&"machine_verdict_code".into()));
        let chunk = schema::<SetpointChunk>();
        let points = &chunk["properties"]["points"];
        assert_eq!(points["maxItems"], SETPOINT_CHUNK_LEN);
        let point = &points["items"];
        let mut keys: Vec<&String> = point["properties"].as_object().unwrap().keys().collect();
        keys.sort();
        assert_eq!(keys, ["cycle", "q", "qddot", "qdot", "ride"]);
        assert_eq!(point["required"].as_array().unwrap().len(), 5);
        assert_eq!(point["properties"]["ride"]["title"], "delta.BeltRide");
        let state = schema::<JointState>();
        assert_eq!(
            state["properties"]["belt_counts"]["maxItems"],
            CONVEYORS_MAX
        );
        assert_eq!(point["properties"]["q"]["minItems"], JOINTS);
        assert_eq!(point["properties"]["q"]["maxItems"], JOINTS);
        for (vision, title) in [
            (schema::<DetectedItem>(), "delta.DetectedItem"),
            (schema::<CameraStatus>(), "delta.CameraStatus"),
        ] {
            assert_eq!(vision["title"], title);
            let props = vision["properties"].as_object().unwrap();
            assert_eq!(vision["required"].as_array().unwrap().len(), props.len());
            assert!(
                props.values().all(|p| p["description"].is_string()),
                "{vision}"
            );
        }
        let item = schema::<DetectedItem>();
        assert_eq!(item["properties"]["has_yaw"]["type"], "boolean");
        assert_eq!(item["properties"]["latched_count"]["type"], "integer");
    }
}
