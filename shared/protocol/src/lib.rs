//! The wire contract of a delta-rt cell: every sample that crosses iceoryx2 shared memory, the
//! names of the services that carry them, and the quality of service they are opened with.
//!
//! - [`samples`]: fixed-layout `#[repr(C)]` payloads with explicit, versioned iceoryx2 type names
//!   (`delta::JointState/v2`, ...). Every one starts with a [`Header`] (cycle `k`, monotonic
//!   timestamp, producer epoch, protocol version) and has a `validate()` that a consumer calls on
//!   receipt, so a NaN never reaches a drive.
//! - [`names`]: the cell name and the service names under `delta/<cell>/...`.
//! - [`registry`]: the table of a cell's services (leaf name, payload, QoS, event ids) that
//!   every process and tool lists them from.
//! - [`services`]: opens those services with the QoS that the runtime design asks for, in one
//!   place, and checks the limits that must hold exactly (one torque publisher); observers open
//!   existing ones only.
//! - [`ipc_config`](mod@ipc_config): builds the iceoryx2 [`Config`](iceoryx2::config::Config) from the project's own
//!   root path and prefix, never from iceoryx2's defaults in `/tmp`.
//!
//! - `json` (feature `json`): the samples' JSON encoding and JSON Schemas, from one
//!   view type per sample, for the processes that log or forward samples as JSON.
//!
//! A layout change is a protocol change: bump the type name's `/vN` and [`PROTOCOL_VERSION`], and
//! update the layout test (`tests/layout.rs`), which pins size, alignment and every field offset.

pub mod header;
pub mod ipc_config;
#[cfg(feature = "json")]
pub mod json;
pub mod registry;
pub mod samples;
pub mod services;
pub mod validate;

pub use delta_conveyor::CONVEYORS_MAX;
pub use delta_law::ControllerKind;
pub use delta_names::{CellName, CellNameError, Role};
pub use header::{Epoch, Header, PROTOCOL_VERSION};
pub use ipc_config::{IpcConfigError, ipc_config};
pub use samples::{
    BackendKind, BeltRide, CameraStatus, ClockKind, ControllerMode, ControllerStatus, DetectedItem,
    FaultCode, FaultRecord, IoStatus, JointSetpoint, JointState, LOGGED_CHANNELS,
    LOGGER_PACE_WINDOW, LoggerChannelStatus, LoggerState, LoggerStatus, MachineVerdict,
    PlannerVerdict, SETPOINT_CHUNK_LEN, SetpointChunk, TorqueCommand, WatchdogState,
};
pub use services::{BuildVersions, ICEORYX2_VERSION};
pub use validate::{Field, ValidationError};

/// Number of actuated joints of a Delta robot.
pub const JOINTS: usize = 3;
