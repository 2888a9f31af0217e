//! The Zenoh side of a delta-rt cell, in one place: the key expressions, the sample encoding and
//! its version, the endpoints, and how a session is opened from `[bridge]` and a command line.
//!
//! `delta-bridge` publishes a cell with these; the remote observers (`delta-logger --zenoh`,
//! `delta-monitor --zenoh`, `deltactl status --zenoh`) read it with them. The real-time binaries
//! never link this crate (nor `zenoh`).
//!
//! # Keys
//!
//! | key | what |
//! | --- | --- |
//! | `delta/<cell>/<service>` | one sample of a publish-subscribe service (`delta/cell0/io/state`), the same name as the iceoryx2 service |
//! | `delta/<cell>/alive` | the bridge's liveliness token: present while the bridge of the cell runs |
//! | `delta/<cell>/job` | the job queryable: a query carries a job file (TOML), the reply says accepted or refused and why |
//! | `delta/<cell>/schema/<service>` | a queryable answering the JSON Schema of the service's messages |
//! | `delta/<cell>/vision/detections` | a real vision system's detections, one JSON object per put, that the bridge's vision input (`[bridge].vision_input`) forwards onto `vision/items` |
//!
//! # Encoding (version [`ENCODING_VERSION`])
//!
//! A sample's payload is the JSON the logger writes into its MCAP files (`delta_protocol::json`),
//! byte for byte, so a remote log and a local one hold the same messages. Its Zenoh encoding is
//! `application/json` with the schema `delta.<Sample>;v=<ENCODING_VERSION>`
//! (`application/json;delta.JointState;v=1`). The attachment is the bridge's sequence number of
//! the sample on that key, 8 bytes little-endian, counting from 0 for each bridge run: a gap in it
//! is a sample lost between the bridge and the reader (in the bridge's queue or on the way). A
//! field added to a message keeps the version (readers ignore fields they do not know, and read a
//! message without the new field as the field's documented default: `machine_verdict_code` of a
//! controller status, added within version 1, is then 0, the check not run); renaming, removing or
//! changing the meaning of a field bumps it, and a reader refuses samples of another version.
//! The schema queryables always answer the schema of the bridge's own build.

mod keys;
mod session;
pub mod watch;

pub use delta_config::{BridgeMode, Endpoint};
pub use keys::{
    CellSelector, VISION_DETECTIONS, alive_key, alive_selector, job_key, parse_alive_key,
    parse_sample_key, sample_key, sample_selector, schema_key, vision_detections_key,
};
pub use session::{SessionOptions, open_observer, open_session};
pub use zenoh;

use thiserror::Error;

/// The version of the sample encoding; see the crate documentation.
pub const ENCODING_VERSION: u32 = 1;

/// The Zenoh encoding of a sample whose MCAP schema is `schema_name` (`delta.JointState`).
pub fn sample_encoding(schema_name: &str) -> zenoh::bytes::Encoding {
    zenoh::bytes::Encoding::APPLICATION_JSON
        .with_schema(format!("{schema_name};v={ENCODING_VERSION}"))
}

/// Checks that a received sample is of `schema_name` in this build's encoding version.
pub fn check_encoding(
    encoding: &zenoh::bytes::Encoding,
    schema_name: &str,
) -> Result<(), FleetError> {
    let want = sample_encoding(schema_name);
    match *encoding == want {
        true => Ok(()),
        false => Err(FleetError::Encoding {
            got: encoding.to_string(),
            want: want.to_string(),
        }),
    }
}

/// The attachment of a sample: its sequence number on its key.
pub fn sequence_attachment(seq: u64) -> [u8; 8] {
    seq.to_le_bytes()
}

/// The sequence number of a received sample; `None` if the attachment is missing or malformed.
pub fn sequence_of(sample: &zenoh::sample::Sample) -> Option<u64> {
    let bytes = sample.attachment()?.to_bytes();
    let raw: [u8; 8] = bytes.as_ref().try_into().ok()?;
    Some(u64::from_le_bytes(raw))
}

/// What the job queryable answers, as JSON: `{"accepted": true, "detail": "..."}` or
/// `{"accepted": false, "reason": "..."}`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JobReply {
    pub accepted: bool,
    /// Why a job was refused (empty when accepted).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
    /// What was done with an accepted job (the hand-over's message).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub detail: String,
}

impl JobReply {
    pub fn accepted(detail: impl Into<String>) -> JobReply {
        JobReply {
            accepted: true,
            reason: String::new(),
            detail: detail.into(),
        }
    }

    pub fn refused(reason: impl Into<String>) -> JobReply {
        JobReply {
            accepted: false,
            reason: reason.into(),
            detail: String::new(),
        }
    }
}

/// What can go wrong on the Zenoh side.
#[derive(Debug, Error)]
pub enum FleetError {
    /// An endpoint given on a command line or in `[bridge]` does not follow the rule.
    #[error("{field} = {value:?} is not an endpoint: {rule}")]
    Endpoint {
        field: String,
        value: String,
        rule: &'static str,
    },
    /// A `--cell` value that is neither a cell name nor `*`.
    #[error("--cell {value:?}: {reason}")]
    CellSelector { value: String, reason: String },
    /// Zenoh refused the configuration or could not open the session.
    #[error("cannot open the Zenoh session ({what}): {source}")]
    Session {
        what: String,
        #[source]
        source: zenoh::Error,
    },
    /// A sample of another encoding or version.
    #[error("sample encoding {got:?}, this build reads {want:?}")]
    Encoding { got: String, want: String },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_encoding_names_the_schema_and_the_version() {
        let e = sample_encoding("delta.JointState");
        assert_eq!(e.to_string(), "application/json;delta.JointState;v=1");
        assert!(check_encoding(&e, "delta.JointState").is_ok());
        let err = check_encoding(&e, "delta.IoStatus").unwrap_err();
        assert!(err.to_string().contains("delta.IoStatus;v=1"), "{err}");
        let older = zenoh::bytes::Encoding::APPLICATION_JSON.with_schema("delta.JointState;v=0");
        assert!(check_encoding(&older, "delta.JointState").is_err());
    }

    #[test]
    fn job_replies_are_plain_json() {
        let r = serde_json::to_string(&JobReply::refused("no planner")).unwrap();
        assert_eq!(r, r#"{"accepted":false,"reason":"no planner"}"#);
        let back: JobReply = serde_json::from_str(r#"{"accepted":true,"detail":"x"}"#).unwrap();
        assert_eq!(back, JobReply::accepted("x"));
    }
}
