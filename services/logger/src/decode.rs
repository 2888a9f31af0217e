//! A message of a logged channel back into its typed sample, for a reader that gets the JSON from
//! a log or over the network (`delta-monitor --zenoh`, `deltactl plot`) and wants the samples a
//! local subscriber has. The decoding is `delta_protocol::json`'s, the inverse of the encoding the
//! logger writes: codes are read, not the names beside them; `null` comes back as NaN, the -1
//! markers as the protocol's "none" values; a controller status written before the JSON carried
//! `machine_verdict_code` decodes with 0 (the check not run). A decoded sample is not validated
//! here: the reader validates it as it would a sample off shared memory.

use crate::json::Channel;
use delta_protocol::json::{self, JsonError, JsonSample};
use delta_protocol::{ControllerStatus, IoStatus, JointState, SetpointChunk, TorqueCommand};
use thiserror::Error;

/// A sample decoded from its channel's JSON.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    JointState(JointState),
    Torque(TorqueCommand),
    Setpoints(Box<SetpointChunk>),
    ControllerStatus(ControllerStatus),
    IoStatus(IoStatus),
}

/// Why a message is not a sample of its channel.
#[derive(Debug, Error, PartialEq)]
pub enum DecodeError {
    #[error("{schema}: not its JSON: {reason}")]
    Json { schema: String, reason: String },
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
    })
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
}
