//! `[bridge]`: how `delta-bridge` takes the cell onto a Zenoh network: its mode and endpoints,
//! which services it publishes at which decimation, and whether it accepts jobs.
//!
//! The section is optional (a cell that is only watched locally needs none); `delta-bridge`
//! refuses to start without it. The endpoint rule ([`Endpoint`]) is the one the bridge's and the
//! remote observers' command lines apply too.

use crate::decimation::{self, DECIMATION_MAX, Decimation};
use crate::error::ConfigError;
use delta_protocol::registry;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Largest decimation of a published service (one sample in this many cycles or chunks).
pub const BRIDGE_DECIMATION_MAX: u32 = DECIMATION_MAX;
/// Most endpoints in `listen` or `connect`.
pub const BRIDGE_ENDPOINTS_MAX: usize = 16;

/// A Zenoh endpoint as this build can use one: `tcp/HOST:PORT`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Endpoint(String);

impl Endpoint {
    /// What an endpoint may be, for error messages.
    pub const RULE: &'static str = "tcp/HOST:PORT in Zenoh's endpoint syntax (HOST an IPv4 \
                                    address, a bracketed IPv6 address or a host name; PORT \
                                    1..65535; only the tcp transport is built in)";

    /// The endpoint if it follows [`Endpoint::RULE`]; otherwise the rule, to name in an error.
    pub fn new(text: &str) -> Result<Endpoint, &'static str> {
        let bad = Err(Self::RULE);
        let Some(address) = text.strip_prefix("tcp/") else {
            return bad;
        };
        let Some((host, port)) = address.rsplit_once(':') else {
            return bad;
        };
        let port_ok = !port.is_empty()
            && port.len() <= 5
            && port.chars().all(|c| c.is_ascii_digit())
            && port.parse::<u32>().is_ok_and(|p| (1..=65535).contains(&p));
        let host_ok = match host.strip_prefix('[') {
            Some(v6) => v6
                .strip_suffix(']')
                .is_some_and(|a| a.parse::<std::net::Ipv6Addr>().is_ok()),
            None => {
                !host.is_empty()
                    && host.len() <= 253
                    && host.split('.').all(|label| {
                        !label.is_empty()
                            && label.len() <= 63
                            && !label.starts_with('-')
                            && !label.ends_with('-')
                            && label.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
                    })
            }
        };
        match port_ok && host_ok {
            true => Ok(Endpoint(text.to_owned())),
            false => bad,
        }
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for Endpoint {
    type Err = String;
    /// For command lines: the error is the rule with the value.
    fn from_str(s: &str) -> Result<Endpoint, String> {
        Endpoint::new(s).map_err(|rule| format!("{s:?} is not an endpoint: {rule}"))
    }
}

/// The Zenoh role of the bridge's session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum BridgeMode {
    /// Talks to other peers and routers directly; listens for observers.
    Peer,
    /// Connects to a router (the plant's `zenohd`) and talks through it only.
    Client,
}

impl BridgeMode {
    /// Zenoh's name of the mode (`peer`, `client`).
    pub fn zenoh_name(self) -> &'static str {
        match self {
            BridgeMode::Peer => "peer",
            BridgeMode::Client => "client",
        }
    }
}

/// `[bridge]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeSection {
    /// `peer` or `client`.
    pub mode: BridgeMode,
    /// Endpoints the bridge listens on (`--listen` replaces them).
    pub listen: Vec<String>,
    /// Endpoints the bridge connects to (`--connect` replaces them).
    pub connect: Vec<String>,
    /// Whether `delta/<cell>/job` hands a job to the planner; `false` refuses every job.
    pub accept_jobs: bool,
    /// How often the bridge drains its subscribers [s] (the `[logger]` rule).
    pub poll_interval_s: f64,
    /// Whether the bridge takes a real vision system's detections, JSON on
    /// `delta/<cell>/vision/detections`, onto `vision/items` (delta-bridge's `vision` module has
    /// the schema). Needs a `[[conveyors]]` entry. Off when absent.
    #[serde(default)]
    pub vision_input: bool,
    /// `[bridge.publish]`: service leaf → decimation (every Nth cycle; every Nth chunk for the
    /// setpoints, every Nth sample of the sporadic `vision/*`; [`crate::decimation_due`]). A
    /// service not listed is not published.
    pub publish: Decimation,
}

impl BridgeSection {
    /// The shipped defaults: the status services at full rate, state and torque at one in ten.
    pub fn shipped() -> BridgeSection {
        BridgeSection {
            mode: BridgeMode::Peer,
            listen: vec!["tcp/0.0.0.0:7447".into()],
            connect: vec![],
            accept_jobs: false,
            poll_interval_s: 0.001,
            vision_input: false,
            publish: decimation::decimation_table(&[
                (registry::IO_STATE.leaf, 10),
                (registry::CTRL_TORQUE.leaf, 10),
                (registry::PLAN_SETPOINTS.leaf, 1),
                (registry::CTRL_STATUS.leaf, 1),
                (registry::IO_STATUS.leaf, 1),
                (registry::VISION_ITEMS.leaf, 1),
                (registry::VISION_STATUS.leaf, 1),
            ]),
        }
    }

    /// The leaf names `[bridge.publish]` accepts ([`crate::decimated_services`]).
    pub fn publishable() -> impl Iterator<Item = &'static str> {
        decimation::decimated_services()
    }
}

fn invalid(file: &Path, key: String, value: String, allowed: String) -> ConfigError {
    ConfigError::Invalid {
        file: file.to_path_buf(),
        key,
        value,
        allowed,
    }
}

/// Checks the endpoints of one list; `key` is `bridge.listen` or `bridge.connect`.
pub fn validate_endpoints(file: &Path, key: &str, list: &[String]) -> Result<(), ConfigError> {
    if list.len() > BRIDGE_ENDPOINTS_MAX {
        return Err(invalid(
            file,
            key.into(),
            format!("{} endpoints", list.len()),
            format!("at most {BRIDGE_ENDPOINTS_MAX} endpoints"),
        ));
    }
    for (i, e) in list.iter().enumerate() {
        Endpoint::new(e)
            .map_err(|rule| invalid(file, format!("{key}[{i}]"), format!("{e:?}"), rule.into()))?;
    }
    Ok(())
}

/// `conveyors`: the cell's `[[conveyors]]` entries (a detection names one).
pub(crate) fn validate(
    s: &BridgeSection,
    control_period_s: f64,
    conveyors: usize,
    file: &Path,
) -> Result<(), ConfigError> {
    if s.vision_input && conveyors == 0 {
        return Err(invalid(
            file,
            "bridge.vision_input".into(),
            "true".into(),
            "false, or true with at least one [[conveyors]] entry (a detection is on a conveyor)"
                .into(),
        ));
    }
    validate_endpoints(file, "bridge.listen", &s.listen)?;
    validate_endpoints(file, "bridge.connect", &s.connect)?;
    if s.mode == BridgeMode::Client && s.connect.is_empty() {
        return Err(invalid(
            file,
            "bridge.connect".into(),
            "[]".into(),
            "at least one endpoint when mode = \"client\" (a client talks through a router)".into(),
        ));
    }
    crate::validate::poll_interval(
        file,
        "bridge.poll_interval_s",
        s.poll_interval_s,
        control_period_s,
    )?;
    decimation::validate_decimation(file, "bridge.publish", &s.publish)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_follow_zenoh_syntax_for_tcp() {
        for good in [
            "tcp/10.0.0.1:7447",
            "tcp/0.0.0.0:7447",
            "tcp/[::1]:7447",
            "tcp/cell-3.plant.example:1",
            "tcp/localhost:65535",
        ] {
            assert!(Endpoint::new(good).is_ok(), "{good}");
        }
        for bad in [
            "",
            "10.0.0.1:7447",
            "udp/10.0.0.1:7447",
            "tcp/10.0.0.1",
            "tcp/10.0.0.1:0",
            "tcp/10.0.0.1:65536",
            "tcp/10.0.0.1:74x7",
            "tcp/:7447",
            "tcp/[::1:7447",
            "tcp/[zz]:7447",
            "tcp/bad_host:7447",
            "tcp/10.0.0.1:7447?iface=eth0",
        ] {
            assert_eq!(Endpoint::new(bad), Err(Endpoint::RULE), "{bad}");
        }
        let e: Result<Endpoint, String> = "udp/1.2.3.4:5".parse();
        assert!(e.unwrap_err().contains("\"udp/1.2.3.4:5\""));
    }

    #[test]
    fn publishable_services_are_the_logged_ones() {
        let leaves: Vec<_> = BridgeSection::publishable().collect();
        assert_eq!(
            leaves,
            [
                "io/state",
                "ctrl/torque",
                "plan/setpoints",
                "ctrl/status",
                "io/status",
                "vision/items",
                "vision/status"
            ]
        );
        for leaf in BridgeSection::shipped().publish.keys() {
            assert!(leaves.contains(&leaf.as_str()));
        }
    }

    #[test]
    fn the_vision_input_needs_a_conveyor() {
        let mut s = BridgeSection::shipped();
        let file = Path::new("cell.toml");
        validate(&s, 0.0005, 0, file).expect("off: no conveyor needed");
        s.vision_input = true;
        validate(&s, 0.0005, 1, file).expect("on, with a conveyor");
        let e = validate(&s, 0.0005, 0, file).unwrap_err().to_string();
        assert!(
            e.contains("bridge.vision_input") && e.contains("[[conveyors]]"),
            "{e}"
        );
    }
}
