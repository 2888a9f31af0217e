//! The logged channels of a cell: their topics, schema names and metadata. Each MCAP channel
//! carries `json` messages with a `jsonschema` schema, the one self-describing encoding that both
//! Foxglove and PlotJuggler decode without plugins. The messages and their schemas are those of
//! `delta_protocol::json`, where each sample's encoding is defined once.

use delta_protocol::json;
use delta_protocol::registry::{self, PayloadInfo, ServiceEntry};
use delta_protocol::samples::{LOG_CTRL_STATUS, LOG_CTRL_TORQUE, LOG_IO_STATE};
use delta_protocol::samples::{
    LOG_IO_STATUS, LOG_PLAN_SETPOINTS, LOG_VISION_ITEMS, LOG_VISION_STATUS,
};
use delta_protocol::{
    CameraStatus, CellName, ControllerStatus, DetectedItem, IoStatus, JointState, SetpointChunk,
    TorqueCommand,
};
use serde_json::Value;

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
    VisionItems,
    VisionStatus,
}

impl Channel {
    /// In the order of `LoggerStatus::channels`.
    pub const ALL: [Channel; 7] = [
        Channel::IoState,
        Channel::CtrlTorque,
        Channel::PlanSetpoints,
        Channel::CtrlStatus,
        Channel::IoStatus,
        Channel::VisionItems,
        Channel::VisionStatus,
    ];

    /// Index in `LoggerStatus::channels`.
    pub const fn index(self) -> usize {
        match self {
            Channel::IoState => LOG_IO_STATE,
            Channel::CtrlTorque => LOG_CTRL_TORQUE,
            Channel::PlanSetpoints => LOG_PLAN_SETPOINTS,
            Channel::CtrlStatus => LOG_CTRL_STATUS,
            Channel::IoStatus => LOG_IO_STATUS,
            Channel::VisionItems => LOG_VISION_ITEMS,
            Channel::VisionStatus => LOG_VISION_STATUS,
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
            Channel::VisionItems => registry::VISION_ITEMS.entry(),
            Channel::VisionStatus => registry::VISION_STATUS.entry(),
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

    /// Whether the service carries one sample per cycle (the I/O's, the controller's): a
    /// lockstep clock paced by an observer waits for these, and one in N is kept by cycle.
    pub const fn per_cycle(self) -> bool {
        !matches!(
            self,
            Channel::PlanSetpoints | Channel::VisionItems | Channel::VisionStatus
        )
    }

    /// Whether the service's samples come when something happens, not at every cycle (a
    /// detection, a camera's image): their cycles leave holes that are no loss, so none are
    /// counted, and nothing waits for them.
    pub const fn sporadic(self) -> bool {
        matches!(self, Channel::VisionItems | Channel::VisionStatus)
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
            Channel::VisionItems => {
                "the I/O cycle of the state whose belt count the camera latched (a real vision \
                 system's: the newest I/O cycle its publisher had seen)"
            }
            Channel::VisionStatus => {
                "the newest I/O cycle whose belt count the camera has looked at"
            }
        }
    }

    /// The channel whose MCAP schema is `name` (`delta.<sample>`, what [`Channel::schema_name`]
    /// writes), if it is one of a cell's.
    pub fn of_schema_name(name: &str) -> Option<Channel> {
        Channel::ALL.into_iter().find(|c| c.schema_name() == name)
    }

    /// The cell and channel of a topic `/delta/<cell>/<leaf>` (what [`Channel::topic`] writes),
    /// if it is one of a cell's.
    pub fn of_topic(topic: &str) -> Option<(&str, Channel)> {
        let (cell, leaf) = topic.strip_prefix("/delta/")?.split_once('/')?;
        let channel = Channel::ALL.into_iter().find(|c| c.leaf() == leaf)?;
        Some((cell, channel))
    }

    /// The JSON Schema of this channel's messages.
    pub fn schema(self) -> Value {
        match self {
            Channel::IoState => json::schema::<JointState>(),
            Channel::CtrlTorque => json::schema::<TorqueCommand>(),
            Channel::PlanSetpoints => json::schema::<SetpointChunk>(),
            Channel::CtrlStatus => json::schema::<ControllerStatus>(),
            Channel::IoStatus => json::schema::<IoStatus>(),
            Channel::VisionItems => json::schema::<DetectedItem>(),
            Channel::VisionStatus => json::schema::<CameraStatus>(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_protocol::{
        BackendKind, ClockKind, ControllerKind, ControllerMode, Epoch, FaultCode, FaultRecord,
        Header,
    };

    fn header(k: u64) -> Header {
        Header::new(
            k,
            123_456_789,
            Epoch::from_raw(0xdead_beef_0000_0001).unwrap(),
        )
    }

    fn message<S: json::JsonSample>(sample: &S) -> Value {
        let mut out = Vec::new();
        json::encode(sample, &mut out).unwrap();
        serde_json::from_slice(&out).unwrap()
    }

    #[test]
    fn the_status_schema_states_the_sign_of_the_error() {
        let schema = Channel::CtrlStatus.schema();
        let text = schema["properties"]["error"]["description"]
            .as_str()
            .expect("the error has a description");
        let definition = ControllerStatus::ERROR_DEFINITION;
        assert_eq!(definition, "q - q_ref");
        assert!(
            text.starts_with(&format!(
                "Tracking error {definition}: measured minus reference"
            )),
            "{text}"
        );
        assert!(text.ends_with("(rad)."), "{text}");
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
            "boolean" => assert!(value.is_boolean(), "{path}: {value}"),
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
    fn every_schema_is_one_inline_json_schema_with_a_title() {
        for channel in Channel::ALL {
            let schema = channel.schema();
            let text = schema.to_string();
            assert!(!text.contains("$ref") && !text.contains("$defs"), "{text}");
            assert_eq!(schema["title"], channel.schema_name().as_str());
            assert_eq!(
                schema["$schema"],
                "https://json-schema.org/draft/2020-12/schema"
            );
        }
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
        let item = DetectedItem {
            header: header(7),
            id: 3,
            along_m: 0.2,
            across_m: -0.05,
            height_m: 0.03,
            yaw_rad: 0.0,
            latched_count: 4096,
            conveyor: 0,
            camera: 1,
            has_yaw: 0,
            reserved: [0; 7],
        };
        let camera = CameraStatus {
            header: header(7),
            images: 2,
            detections: 1,
            missed: 0,
            camera: 1,
            conveyor: 0,
            simulated: 0,
            reserved: [0; 3],
        };
        let cases = [
            (Channel::IoState, message(&state)),
            (Channel::CtrlTorque, message(&command)),
            (Channel::PlanSetpoints, message(&chunk)),
            (Channel::CtrlStatus, message(&cs)),
            (Channel::IoStatus, message(&io)),
            (Channel::VisionItems, message(&item)),
            (Channel::VisionStatus, message(&camera)),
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
        assert_eq!(cases[5].1["latched_count"], 4096);
        assert_eq!(cases[5].1["has_yaw"], false);
        assert_eq!(cases[6].1["simulated"], false);
    }

    fn channel_cycle(c: Channel) -> u64 {
        if c == Channel::PlanSetpoints { 5 } else { 7 }
    }

    #[test]
    fn floats_round_trip_and_non_finite_is_null() {
        let tau = [0.1 + 0.2, -1e-300, 123456.789e10];
        let t = TorqueCommand::new(header(1), 1, tau);
        let v = message(&t);
        for j in 0..3 {
            assert_eq!(v["tau"][j].as_f64().unwrap(), tau[j], "bit for bit");
        }
        let mut io = IoStatus::new(header(1), BackendKind::Simulation, ClockKind::Realtime, 1);
        io.fault = FaultRecord::new(FaultCode::NonFiniteInput, 1, None, f64::NAN, 0.0);
        let v = message(&io);
        assert!(v["fault"]["value"].is_null());
        let mut odd =
            ControllerStatus::new(header(1), ControllerKind::Pid, ControllerMode::Holding);
        odd.mode = 99;
        let v = message(&odd);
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
        assert_eq!(
            Channel::VisionItems.service(&cell),
            "delta/cell0/vision/items"
        );
        assert_eq!(
            Channel::VisionStatus.topic(&cell),
            "/delta/cell0/vision/status"
        );
        assert!(
            Channel::ALL
                .iter()
                .all(|c| !(c.sporadic() && c.per_cycle()))
        );
        // What a pacing lockstep clock waits for: the I/O's and the controller's, never a camera.
        let paced: Vec<Channel> = Channel::ALL.into_iter().filter(|c| c.per_cycle()).collect();
        assert_eq!(
            paced,
            [
                Channel::IoState,
                Channel::CtrlTorque,
                Channel::CtrlStatus,
                Channel::IoStatus
            ]
        );
        for c in Channel::ALL {
            assert_eq!(Channel::of_schema_name(&c.schema_name()), Some(c));
            assert_eq!(Channel::of_topic(&c.topic(&cell)), Some(("cell0", c)));
        }
        assert_eq!(Channel::of_schema_name("delta.Camera"), None);
        assert_eq!(Channel::of_topic("/delta/cell0/camera"), None);
        assert_eq!(Channel::of_topic("/other/cell0/io/state"), None);
        assert_eq!(Channel::of_topic("/delta/cell0"), None);
        assert_eq!(Channel::IoState.type_name(), "delta::JointState/v2");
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
