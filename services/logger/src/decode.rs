//! A message of a logged channel back into its typed sample, for a reader that gets the JSON from
//! a log or over the network (`delta-monitor --zenoh`, `deltactl plot`, `deltactl export`) and
//! wants the samples a local subscriber has. The decoding is `delta_protocol::json`'s, the inverse
//! of the encoding the logger writes: codes are read, not the names beside them; `null` comes back
//! as NaN, the -1 markers as the protocol's "none" values; a controller status written before the
//! JSON carried `machine_verdict_code` decodes with 0 (the check not run). A decoded sample is not
//! validated here: the reader validates it as it would a sample off shared memory.

use crate::json::Channel;
use delta_protocol::json::{self, JsonError, JsonSample};
use delta_protocol::{
    CameraStatus, ControllerStatus, DetectedItem, IoStatus, JointState, SetpointChunk,
    TorqueCommand,
};
use thiserror::Error;

/// A sample decoded from its channel's JSON.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    JointState(JointState),
    Torque(TorqueCommand),
    Setpoints(Box<SetpointChunk>),
    ControllerStatus(ControllerStatus),
    IoStatus(IoStatus),
    VisionItem(DetectedItem),
    CameraStatus(CameraStatus),
}

/// Why a message is not a sample of its channel.
#[derive(Debug, Error, PartialEq)]
pub enum DecodeError {
    /// Not the view's JSON (a syntax error, a missing field, a value of the wrong type or out of
    /// its type's range); `at` is the field the parser was in, when it was in one.
    #[error(
        "{schema}: not its JSON{}: {reason}",
        .at.as_ref().map(|f| format!(" at {f}")).unwrap_or_default()
    )]
    Json {
        schema: String,
        at: Option<String>,
        reason: String,
    },
    #[error("{schema}: {field} = {value}: allowed {allowed}")]
    Field {
        schema: String,
        field: &'static str,
        value: String,
        allowed: &'static str,
    },
}

/// The sample of `channel` that `json` (one message, as the logger writes it) encodes.
pub fn decode(channel: Channel, json: &[u8]) -> Result<Decoded, DecodeError> {
    fn sample<S: JsonSample>(channel: Channel, json: &[u8]) -> Result<S, DecodeError> {
        json::decode(json).map_err(|e| match e {
            JsonError::Syntax { reason } => DecodeError::Json {
                schema: channel.schema_name(),
                // serde's error says where, not in which field: parsed again for its position.
                at: serde_json::from_slice::<S::Json>(json)
                    .err()
                    .and_then(|e| field_at(json, e.line(), e.column())),
                reason,
            },
            JsonError::Field {
                field,
                value,
                allowed,
            } => DecodeError::Field {
                schema: channel.schema_name(),
                field,
                value,
                allowed,
            },
        })
    }
    Ok(match channel {
        Channel::IoState => Decoded::JointState(sample(channel, json)?),
        Channel::CtrlTorque => Decoded::Torque(sample(channel, json)?),
        Channel::PlanSetpoints => Decoded::Setpoints(Box::new(sample(channel, json)?)),
        Channel::CtrlStatus => Decoded::ControllerStatus(sample(channel, json)?),
        Channel::IoStatus => Decoded::IoStatus(sample(channel, json)?),
        Channel::VisionItems => Decoded::VisionItem(sample(channel, json)?),
        Channel::VisionStatus => Decoded::CameraStatus(sample(channel, json)?),
    })
}

impl Decoded {
    /// The message of this sample, as the logger writes it (`delta_protocol::json::encode`).
    pub fn encode(&self) -> Vec<u8> {
        fn encoded<S: JsonSample>(sample: &S) -> Vec<u8> {
            let mut out = Vec::new();
            json::encode(sample, &mut out).expect("a sample's view always serialises");
            out
        }
        match self {
            Decoded::JointState(s) => encoded(s),
            Decoded::Torque(s) => encoded(s),
            Decoded::Setpoints(s) => encoded(s.as_ref()),
            Decoded::ControllerStatus(s) => encoded(s),
            Decoded::IoStatus(s) => encoded(s),
            Decoded::VisionItem(s) => encoded(s),
            Decoded::CameraStatus(s) => encoded(s),
        }
    }
}

/// The field (`fault.joint`, `q[1]`) that the parser of `json` was in at `line` and `column`
/// (serde_json's 1-based position of an error: just past the offending token), or `None` outside
/// every field.
fn field_at(json: &[u8], line: usize, column: usize) -> Option<String> {
    enum Frame {
        Object { key: Option<String>, in_key: bool },
        Array { index: usize },
    }
    let line_start = if line <= 1 {
        0
    } else {
        json.iter()
            .enumerate()
            .filter(|(_, b)| **b == b'\n')
            .nth(line - 2)
            .map(|(i, _)| i + 1)?
    };
    let end = (line_start + column).min(json.len());
    let mut stack: Vec<Frame> = Vec::new();
    let mut i = 0;
    while i < end {
        match json[i] {
            b'"' => {
                let start = i + 1;
                i += 1;
                while i < json.len() && json[i] != b'"' {
                    i += if json[i] == b'\\' { 2 } else { 1 };
                }
                if let Some(Frame::Object { key, in_key: true }) = stack.last_mut() {
                    *key = Some(String::from_utf8_lossy(&json[start..i.min(json.len())]).into());
                }
            }
            b'{' => stack.push(Frame::Object {
                key: None,
                in_key: true,
            }),
            b'[' => stack.push(Frame::Array { index: 0 }),
            b'}' | b']' => {
                stack.pop();
            }
            b':' => {
                if let Some(Frame::Object { in_key, .. }) = stack.last_mut() {
                    *in_key = false;
                }
            }
            b',' => match stack.last_mut() {
                Some(Frame::Object { in_key, .. }) => *in_key = true,
                Some(Frame::Array { index }) => *index += 1,
                None => {}
            },
            _ => {}
        }
        i += 1;
    }
    let mut path = String::new();
    for frame in &stack {
        match frame {
            Frame::Object { key: Some(k), .. } => {
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(k);
            }
            Frame::Object { key: None, .. } => break,
            Frame::Array { index } => path.push_str(&format!("[{index}]")),
        }
    }
    (!path.is_empty()).then_some(path)
}

/// A controller status message `good` (its JSON as the logger writes it) spoilt three ways, each
/// with what its refusal must say: a field of the wrong type, a code out of its range, a marker
/// out of its range. The readers of log files (export, plot) hold their refusals to these.
#[doc(hidden)]
pub fn malformed_status_cases(good: &str) -> [(String, &'static str); 3] {
    [
        (
            good.replace("\"wake_latency_ns\":4321", "\"wake_latency_ns\":\"fast\""),
            "not its JSON at wake_latency_ns: invalid type: string \"fast\"",
        ),
        (
            good.replace("\"mode_code\":2", "\"mode_code\":300"),
            "not its JSON at mode_code: invalid value: integer `300`",
        ),
        (
            good.replace("\"joint\":-1", "\"joint\":300"),
            "fault.joint = 300: allowed -1 (none) or 0..254",
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_protocol::samples::NO_JOINT;
    use delta_protocol::{
        BackendKind, ClockKind, ControllerKind, ControllerMode, Epoch, FaultCode, FaultRecord,
        Header, MachineVerdict, PlannerVerdict,
    };

    fn header(k: u64) -> Header {
        Header::new(
            k,
            987_654_321,
            Epoch::from_raw(0x0123_4567_89ab_cdef).unwrap(),
        )
    }

    fn encoded<S: JsonSample>(sample: &S) -> Vec<u8> {
        let mut out = Vec::new();
        json::encode(sample, &mut out).unwrap();
        out
    }

    #[test]
    fn every_channel_round_trips_through_its_json() {
        let state = JointState::new(
            header(7),
            [0.1, -0.2, 0.3],
            [1.0, 2.0, 3.0],
            [4.0, 5.0, 6.5],
        );
        let got = decode(Channel::IoState, &encoded(&state));
        assert_eq!(got, Ok(Decoded::JointState(state)));

        let torque = TorqueCommand::new(header(7), 0xfeed, [1.5, -2.5, 0.1 + 0.2]);
        let got = decode(Channel::CtrlTorque, &encoded(&torque));
        assert_eq!(got, Ok(Decoded::Torque(torque)));

        let mut chunk = SetpointChunk::empty(header(9), 100);
        for i in 0..5 {
            chunk.points[i].q = [i as f64 * 0.01, -0.2, 0.3];
            chunk.points[i].qdot = [0.5, i as f64, 0.0];
        }
        chunk.count = 5;
        let got = decode(Channel::PlanSetpoints, &encoded(&chunk));
        assert_eq!(got, Ok(Decoded::Setpoints(Box::new(chunk))));

        let mut c = ControllerStatus::new(
            header(11),
            ControllerKind::AbfNtsmc,
            ControllerMode::Holding,
        );
        c.reference.q = [0.1, 0.2, 0.3];
        c.error = [1e-6, -2e-6, 3e-300];
        c.slack_ns = -42;
        c.planner_epoch = 0xabc;
        c.planner_verdict = PlannerVerdict::RejectedGap as u8;
        c.machine_verdict = MachineVerdict::Degraded as u8;
        c.fault = FaultRecord::new(FaultCode::VelocityLimit, 10, Some(2), 0.6, 0.5);
        let json = encoded(&c);
        let got = decode(Channel::CtrlStatus, &json);
        assert_eq!(got, Ok(Decoded::ControllerStatus(c)));
        // A status written before the encoding carried the machine verdict: the check not run.
        let mut older: serde_json::Value = serde_json::from_slice(&json).unwrap();
        assert_eq!(older["machine_verdict"], "Degraded");
        let fields = older.as_object_mut().unwrap();
        fields.remove("machine_verdict");
        fields.remove("machine_verdict_code");
        let Ok(Decoded::ControllerStatus(back)) =
            decode(Channel::CtrlStatus, &serde_json::to_vec(&older).unwrap())
        else {
            panic!("an older controller status still decodes");
        };
        assert_eq!(back.machine_verdict(), Ok(MachineVerdict::NotRun));

        let mut io = IoStatus::new(
            header(12),
            BackendKind::EtherCat,
            ClockKind::Lockstep,
            500_000,
        );
        io.drives_enabled = 0b101;
        let got = decode(Channel::IoStatus, &encoded(&io));
        assert_eq!(got, Ok(Decoded::IoStatus(io)), "no torque applied yet: -1");
        io.applied_torque_cycle = 11;
        io.fault = FaultRecord::new(FaultCode::NonFiniteInput, 12, None, f64::NAN, 0.0);
        let Ok(Decoded::IoStatus(back)) = decode(Channel::IoStatus, &encoded(&io)) else {
            panic!("an I/O status");
        };
        assert!(back.fault.value.is_nan(), "null is NaN again");
        assert_eq!(
            (back.applied_torque_cycle, back.fault.joint),
            (11, NO_JOINT)
        );
    }

    #[test]
    fn a_message_that_is_not_its_channels_is_refused_with_the_field() {
        let state = JointState::new(header(1), [0.0; 3], [0.0; 3], [0.0; 3]);
        let text = encoded(&state);
        let e = decode(Channel::CtrlStatus, &text).unwrap_err().to_string();
        assert!(e.starts_with("delta.ControllerStatus: not its JSON"), "{e}");
        let odd = String::from_utf8(text)
            .unwrap()
            .replace("0123456789abcdef", "12345");
        let e = decode(Channel::IoState, odd.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("header.epoch = \"12345\"") && e.contains("16 hexadecimal digits"),
            "{e}"
        );
        let mut chunk = SetpointChunk::empty(header(1), 10);
        chunk.count = 2;
        let text = String::from_utf8(encoded(&chunk)).unwrap();
        let e = decode(
            Channel::PlanSetpoints,
            text.replace("\"count\":2", "\"count\":3").as_bytes(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("points = 2 points, count 3"), "{e}");
    }

    #[test]
    fn a_value_of_the_wrong_type_or_range_is_refused_at_its_field() {
        let mut c = ControllerStatus::new(header(3), ControllerKind::Pid, ControllerMode::Holding);
        c.wake_latency_ns = 1234;
        let text = String::from_utf8(encoded(&c)).unwrap();
        let cases = [
            (
                text.replace("\"wake_latency_ns\":1234", "\"wake_latency_ns\":\"fast\""),
                "wake_latency_ns",
                "invalid type: string \"fast\"",
            ),
            (
                text.replace("\"mode_code\":4", "\"mode_code\":300"),
                "mode_code",
                "300",
            ),
            (
                text.replace("\"error\":[0.0,0.0,0.0]", "\"error\":[0.0,\"x\",0.0]"),
                "error[1]",
                "invalid type",
            ),
            (
                text.replace("\"cycle\":3,", "\"cycle\":-3,"),
                "header.cycle",
                "-3",
            ),
        ];
        for (bad, field, what) in cases {
            assert_ne!(bad, text, "{field}: the case changes the message");
            let e = decode(Channel::CtrlStatus, bad.as_bytes()).unwrap_err();
            let DecodeError::Json { at, .. } = &e else {
                panic!("{field}: {e}");
            };
            assert_eq!(at.as_deref(), Some(field), "{e}");
            let e = e.to_string();
            assert!(
                e.starts_with(&format!(
                    "delta.ControllerStatus: not its JSON at {field}: "
                )) && e.contains(what),
                "{e}"
            );
        }
        // A missing field is named by the parser itself; outside every field, no place is added.
        let e = decode(Channel::CtrlStatus, b"{}").unwrap_err().to_string();
        assert!(
            e.starts_with("delta.ControllerStatus: not its JSON: missing field"),
            "{e}"
        );
    }

    #[test]
    fn a_decoded_sample_encodes_to_the_message_it_came_from() {
        let mut c =
            ControllerStatus::new(header(4), ControllerKind::Instsmc, ControllerMode::Tracking);
        c.error = [0.1 + 0.2, -1e-300, f64::NAN];
        let text = encoded(&c);
        let back = decode(Channel::CtrlStatus, &text).unwrap();
        assert_eq!(back.encode(), text);
    }
}
