//! The inverse of [`crate::json`]: a message of a logged channel back into its sample, for a
//! reader that gets the JSON over the network (`delta-monitor --zenoh`) and wants the same typed
//! samples a local subscriber has.
//!
//! The codes (`mode_code`, `law_code`, ...) are read, the names beside them are not: a name is
//! for people, the code is the value. `null` (a value that was not finite) comes back as NaN,
//! the -1 markers as the protocol's "none" values. A controller status written before the JSON
//! carried `machine_verdict_code` decodes with 0 (the check not run). A decoded sample is not
//! validated here: the reader validates it as it would a sample off shared memory.

use crate::json::Channel;
use delta_protocol::samples::{FaultRecord, NO_JOINT, SETPOINT_CHUNK_LEN};
use delta_protocol::{
    ControllerStatus, Header, IoStatus, JointSetpoint, JointState, SetpointChunk, TorqueCommand,
};
use serde::{Deserialize, Deserializer};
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

/// A number that is `null` when the value was not finite.
#[derive(Debug, Clone, Copy)]
struct Num(f64);

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Num, D::Error> {
        Ok(Num(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN)))
    }
}

fn joints(v: [Num; 3]) -> [f64; 3] {
    v.map(|n| n.0)
}

#[derive(Deserialize)]
struct HeaderIn {
    cycle: u64,
    stamp_ns: u64,
    epoch: String,
    protocol_version: u32,
}

#[derive(Deserialize)]
struct FaultIn {
    code_id: u16,
    cycle: u64,
    joint: i32,
    value: Num,
    limit: Num,
}

#[derive(Deserialize)]
struct SetpointIn {
    q: [Num; 3],
    qdot: [Num; 3],
    qddot: [Num; 3],
}

#[derive(Deserialize)]
struct JointStateIn {
    header: HeaderIn,
    q: [Num; 3],
    qdot: [Num; 3],
    tau_measured: [Num; 3],
}

#[derive(Deserialize)]
struct TorqueIn {
    header: HeaderIn,
    state_epoch: String,
    tau: [Num; 3],
}

#[derive(Deserialize)]
struct PointIn {
    cycle: u64,
    #[serde(flatten)]
    setpoint: SetpointIn,
}

#[derive(Deserialize)]
struct SetpointsIn {
    header: HeaderIn,
    first_cycle: u64,
    count: u32,
    points: Vec<PointIn>,
}

#[derive(Deserialize)]
struct ControllerStatusIn {
    header: HeaderIn,
    reference: SetpointIn,
    error: [Num; 3],
    sliding: [Num; 3],
    b0: Num,
    b1: Num,
    wake_latency_ns: u64,
    compute_ns: u64,
    slack_ns: i64,
    deadline_misses: u64,
    consecutive_misses: u32,
    planner_epoch: String,
    setpoints_end: u64,
    law_code: u8,
    mode_code: u8,
    planner_verdict_code: u8,
    /// Added within version 1 of the encoding: absent from older messages.
    #[serde(default)]
    machine_verdict_code: u8,
    fault: FaultIn,
}

#[derive(Deserialize)]
struct IoStatusIn {
    header: HeaderIn,
    bus_period_ns: u64,
    applied_torque_cycle: i64,
    overruns: u64,
    bus_errors: u64,
    wake_latency_ns: u64,
    cycles_without_torque: u32,
    watchdog_code: u8,
    backend_code: u8,
    clock_code: u8,
    drives_enabled: u8,
    fault: FaultIn,
}

struct Ctx {
    schema: String,
}

impl Ctx {
    fn field(&self, field: &'static str, value: String, allowed: &'static str) -> DecodeError {
        DecodeError::Field {
            schema: self.schema.clone(),
            field,
            value,
            allowed,
        }
    }

    /// An epoch as the 16 hex digits the encoder writes (0 for "none" where a field allows it).
    fn epoch(&self, field: &'static str, hex: &str) -> Result<u64, DecodeError> {
        let digits = hex.len() == 16 && hex.chars().all(|c| c.is_ascii_hexdigit());
        let raw = digits.then(|| u64::from_str_radix(hex, 16).ok()).flatten();
        raw.ok_or_else(|| self.field(field, format!("{hex:?}"), "16 hexadecimal digits"))
    }

    fn header(&self, h: HeaderIn) -> Result<Header, DecodeError> {
        Ok(Header {
            cycle: h.cycle,
            stamp_ns: h.stamp_ns,
            epoch: self.epoch("header.epoch", &h.epoch)?,
            protocol_version: h.protocol_version,
            reserved: 0,
        })
    }

    fn fault(&self, f: FaultIn) -> Result<FaultRecord, DecodeError> {
        let joint = match f.joint {
            -1 => NO_JOINT,
            j => u8::try_from(j)
                .ok()
                .filter(|&j| j != NO_JOINT)
                .ok_or_else(|| self.field("fault.joint", j.to_string(), "-1 (none) or 0..254"))?,
        };
        Ok(FaultRecord {
            cycle: f.cycle,
            value: f.value.0,
            limit: f.limit.0,
            code: f.code_id,
            joint,
            reserved: [0; 5],
        })
    }
}

fn setpoint(s: SetpointIn) -> JointSetpoint {
    JointSetpoint {
        q: joints(s.q),
        qdot: joints(s.qdot),
        qddot: joints(s.qddot),
    }
}

/// The sample of `channel` that `json` (one message, as [`crate::json`] writes it) encodes.
pub fn decode(channel: Channel, json: &[u8]) -> Result<Decoded, DecodeError> {
    let cx = Ctx {
        schema: channel.schema_name(),
    };
    let bad = |e: serde_json::Error| DecodeError::Json {
        schema: channel.schema_name(),
        reason: e.to_string(),
    };
    Ok(match channel {
        Channel::IoState => {
            let m: JointStateIn = serde_json::from_slice(json).map_err(bad)?;
            Decoded::JointState(JointState {
                header: cx.header(m.header)?,
                q: joints(m.q),
                qdot: joints(m.qdot),
                tau_measured: joints(m.tau_measured),
            })
        }
        Channel::CtrlTorque => {
            let m: TorqueIn = serde_json::from_slice(json).map_err(bad)?;
            Decoded::Torque(TorqueCommand {
                header: cx.header(m.header)?,
                state_epoch: cx.epoch("state_epoch", &m.state_epoch)?,
                tau: joints(m.tau),
            })
        }
        Channel::PlanSetpoints => {
            let m: SetpointsIn = serde_json::from_slice(json).map_err(bad)?;
            let mut chunk = SetpointChunk::empty(cx.header(m.header)?, m.first_cycle);
            if m.points.len() > SETPOINT_CHUNK_LEN || m.points.len() != m.count as usize {
                return Err(cx.field(
                    "points",
                    format!("{} points, count {}", m.points.len(), m.count),
                    "count points, at most 32",
                ));
            }
            for (i, p) in m.points.into_iter().enumerate() {
                if p.cycle != m.first_cycle.saturating_add(i as u64) {
                    return Err(cx.field(
                        "points[].cycle",
                        p.cycle.to_string(),
                        "first_cycle + the point's index",
                    ));
                }
                chunk.points[i] = setpoint(p.setpoint);
            }
            chunk.count = m.count;
            Decoded::Setpoints(Box::new(chunk))
        }
        Channel::CtrlStatus => {
            let m: ControllerStatusIn = serde_json::from_slice(json).map_err(bad)?;
            Decoded::ControllerStatus(ControllerStatus {
                header: cx.header(m.header)?,
                reference: setpoint(m.reference),
                error: joints(m.error),
                sliding: joints(m.sliding),
                b0: m.b0.0,
                b1: m.b1.0,
                wake_latency_ns: m.wake_latency_ns,
                compute_ns: m.compute_ns,
                slack_ns: m.slack_ns,
                deadline_misses: m.deadline_misses,
                planner_epoch: cx.epoch("planner_epoch", &m.planner_epoch)?,
                setpoints_end: m.setpoints_end,
                fault: cx.fault(m.fault)?,
                consecutive_misses: m.consecutive_misses,
                law: m.law_code,
                mode: m.mode_code,
                planner_verdict: m.planner_verdict_code,
                machine_verdict: m.machine_verdict_code,
            })
        }
        Channel::IoStatus => {
            let m: IoStatusIn = serde_json::from_slice(json).map_err(bad)?;
            let applied = match m.applied_torque_cycle {
                -1 => u64::MAX,
                k => u64::try_from(k).map_err(|_| {
                    cx.field(
                        "applied_torque_cycle",
                        k.to_string(),
                        "-1 (none) or a cycle >= 0",
                    )
                })?,
            };
            Decoded::IoStatus(IoStatus {
                header: cx.header(m.header)?,
                bus_period_ns: m.bus_period_ns,
                applied_torque_cycle: applied,
                overruns: m.overruns,
                bus_errors: m.bus_errors,
                wake_latency_ns: m.wake_latency_ns,
                fault: cx.fault(m.fault)?,
                cycles_without_torque: m.cycles_without_torque,
                watchdog: m.watchdog_code,
                backend: m.backend_code,
                clock: m.clock_code,
                drives_enabled: m.drives_enabled,
            })
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::json;
    use delta_protocol::{
        BackendKind, ClockKind, ControllerKind, ControllerMode, Epoch, FaultCode, MachineVerdict,
        PlannerVerdict,
    };

    fn header(k: u64) -> Header {
        Header::new(
            k,
            987_654_321,
            Epoch::from_raw(0x0123_4567_89ab_cdef).unwrap(),
        )
    }

    fn encoded(f: impl FnOnce(&mut Vec<u8>) -> serde_json::Result<()>) -> Vec<u8> {
        let mut out = Vec::new();
        f(&mut out).unwrap();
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
        let got = decode(Channel::IoState, &encoded(|o| json::joint_state(&state, o)));
        assert_eq!(got, Ok(Decoded::JointState(state)));

        let torque = TorqueCommand::new(header(7), 0xfeed, [1.5, -2.5, 0.1 + 0.2]);
        let got = decode(Channel::CtrlTorque, &encoded(|o| json::torque(&torque, o)));
        assert_eq!(got, Ok(Decoded::Torque(torque)));

        let mut chunk = SetpointChunk::empty(header(9), 100);
        for i in 0..5 {
            chunk.points[i].q = [i as f64 * 0.01, -0.2, 0.3];
            chunk.points[i].qdot = [0.5, i as f64, 0.0];
        }
        chunk.count = 5;
        let got = decode(
            Channel::PlanSetpoints,
            &encoded(|o| json::setpoints(&chunk, o)),
        );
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
        let json = encoded(|o| json::controller_status(&c, o));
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
        let got = decode(Channel::IoStatus, &encoded(|o| json::io_status(&io, o)));
        assert_eq!(got, Ok(Decoded::IoStatus(io)), "no torque applied yet: -1");
        io.applied_torque_cycle = 11;
        io.fault = FaultRecord::new(FaultCode::NonFiniteInput, 12, None, f64::NAN, 0.0);
        let Ok(Decoded::IoStatus(back)) =
            decode(Channel::IoStatus, &encoded(|o| json::io_status(&io, o)))
        else {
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
        let text = encoded(|o| json::joint_state(&state, o));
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
        let text = String::from_utf8(encoded(|o| json::setpoints(&chunk, o))).unwrap();
        let e = decode(
            Channel::PlanSetpoints,
            text.replace("\"count\":2", "\"count\":3").as_bytes(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("points = 2 points, count 3"), "{e}");
    }
}
