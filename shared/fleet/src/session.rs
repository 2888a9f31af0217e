//! Opening a Zenoh session: the bridge's from `[bridge]` and its command line, an observer's
//! from the one endpoint it is given.
//!
//! Discovery is explicit: multicast scouting is off (a plant network is not scanned, and tests
//! send nothing but to their own addresses); endpoints say who talks to whom.
//!
//! The bridge may start from a Zenoh configuration file (`delta-bridge --zenoh-config FILE`,
//! Zenoh's own JSON5 format): everything Zenoh offers there, access control above all, applies;
//! the mode, the endpoints and scouting are then set over it from `[bridge]` and the command
//! line, so one place says those.

use crate::FleetError;
use delta_config::{BridgeMode, BridgeSection, Endpoint};
use std::path::PathBuf;

/// What the bridge's session is opened with.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionOptions {
    pub mode: BridgeMode,
    pub listen: Vec<Endpoint>,
    pub connect: Vec<Endpoint>,
    /// A Zenoh configuration file the session starts from (access control, transport options).
    pub config_file: Option<PathBuf>,
}

impl SessionOptions {
    /// `[bridge]`, with `--listen` and `--connect` replacing the file's lists when given.
    pub fn from_config(
        section: &BridgeSection,
        listen: &[Endpoint],
        connect: &[Endpoint],
    ) -> Result<SessionOptions, FleetError> {
        let from_file = |field: &str, list: &[String]| {
            list.iter()
                .enumerate()
                .map(|(i, e)| {
                    Endpoint::new(e).map_err(|rule| FleetError::Endpoint {
                        field: format!("bridge.{field}[{i}]"),
                        value: e.clone(),
                        rule,
                    })
                })
                .collect::<Result<Vec<_>, _>>()
        };
        let listen = match listen.is_empty() {
            true => from_file("listen", &section.listen)?,
            false => listen.to_vec(),
        };
        let connect = match connect.is_empty() {
            true => from_file("connect", &section.connect)?,
            false => connect.to_vec(),
        };
        if section.mode == BridgeMode::Client && connect.is_empty() {
            return Err(FleetError::Endpoint {
                field: "bridge.connect".into(),
                value: String::new(),
                rule: "at least one endpoint in client mode (a client talks through a router)",
            });
        }
        Ok(SessionOptions {
            mode: section.mode,
            listen,
            connect,
            config_file: None,
        })
    }

    /// The Zenoh configuration.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, FleetError> {
        let mut c = match &self.config_file {
            None => zenoh::Config::default(),
            Some(path) => zenoh::Config::from_file(path).map_err(|source| FleetError::Session {
                what: format!("Zenoh configuration file {}", path.display()),
                source,
            })?,
        };
        let list = |l: &[Endpoint]| {
            serde_json::to_string(&l.iter().map(Endpoint::as_str).collect::<Vec<_>>())
                .unwrap_or_default()
        };
        let settings = [
            ("mode", format!("{:?}", self.mode.zenoh_name())),
            ("listen/endpoints", list(&self.listen)),
            ("connect/endpoints", list(&self.connect)),
            ("scouting/multicast/enabled", "false".into()),
        ];
        for (key, value) in settings {
            c.insert_json5(key, &value)
                .map_err(|source| FleetError::Session {
                    what: format!("{key} = {value}"),
                    source,
                })?;
        }
        Ok(c)
    }
}

/// Opens the bridge's session.
pub fn open_session(options: &SessionOptions) -> Result<zenoh::Session, FleetError> {
    use zenoh::Wait;
    let config = options.zenoh_config()?;
    zenoh::open(config)
        .wait()
        .map_err(|source| FleetError::Session {
            what: format!(
                "{} mode, listening on [{}], connecting to [{}]",
                options.mode.zenoh_name(),
                join(&options.listen),
                join(&options.connect)
            ),
            source,
        })
}

/// Opens a remote observer's session: a client of the bridge or router at `endpoint`, which
/// fails at once when nothing answers there.
pub fn open_observer(endpoint: &Endpoint) -> Result<zenoh::Session, FleetError> {
    open_session(&SessionOptions {
        mode: BridgeMode::Client,
        listen: Vec::new(),
        connect: vec![endpoint.clone()],
        config_file: None,
    })
}

fn join(list: &[Endpoint]) -> String {
    list.iter()
        .map(Endpoint::as_str)
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_line_replaces_the_files_endpoints() {
        let section = BridgeSection::shipped();
        let cli: Endpoint = "tcp/127.0.0.1:17447".parse().unwrap();
        let o = SessionOptions::from_config(&section, &[], &[]).unwrap();
        assert_eq!(o.listen[0].as_str(), "tcp/0.0.0.0:7447");
        let o = SessionOptions::from_config(&section, std::slice::from_ref(&cli), &[]).unwrap();
        assert_eq!(o.listen, [cli]);
        o.zenoh_config().unwrap();
        let mut bad = section.clone();
        bad.listen = vec!["udp/1.2.3.4:5".into()];
        let e = SessionOptions::from_config(&bad, &[], &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bridge.listen[0]") && e.contains("udp/1.2.3.4:5"),
            "{e}"
        );
        let mut client = section;
        client.mode = BridgeMode::Client;
        let e = SessionOptions::from_config(&client, &[], &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("bridge.connect"), "{e}");
    }

    #[test]
    fn a_zenoh_file_is_the_base_and_the_bridge_sets_its_own_over_it() {
        let dir = std::env::temp_dir().join(format!("delta-fleet-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("zenoh.json5");
        std::fs::write(
            &file,
            r#"{ mode: "router", listen: { endpoints: ["tcp/127.0.0.1:1"] },
                 access_control: { enabled: true, default_permission: "allow",
                   rules: [{ id: "no-jobs", messages: ["query"], flows: ["ingress"],
                             permission: "deny", key_exprs: ["delta/*/job"] }],
                   subjects: [{ id: "all" }],
                   policies: [{ rules: ["no-jobs"], subjects: ["all"] }] } }"#,
        )
        .unwrap();
        let mut o = SessionOptions::from_config(&BridgeSection::shipped(), &[], &[]).unwrap();
        o.config_file = Some(file.clone());
        let c = o.zenoh_config().unwrap();
        assert_eq!(
            c.get_json("mode").unwrap(),
            "\"peer\"",
            "[bridge].mode wins"
        );
        assert!(
            c.get_json("listen/endpoints")
                .unwrap()
                .contains("0.0.0.0:7447")
        );
        assert_eq!(c.get_json("access_control/enabled").unwrap(), "true");
        std::fs::write(&file, "{ nonsense: ").unwrap();
        let e = o.zenoh_config().unwrap_err().to_string();
        assert!(e.contains(&file.display().to_string()), "{e}");
        o.config_file = Some(dir.join("missing.json5"));
        assert!(o.zenoh_config().is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_observer_fails_at_once_when_nothing_listens() {
        // A port of the loopback range nothing listens on: refused at once.
        let nowhere: Endpoint = "tcp/127.0.0.1:9".parse().unwrap();
        let t = std::time::Instant::now();
        let Err(e) = open_observer(&nowhere) else {
            panic!("no bridge there");
        };
        assert!(e.to_string().contains("tcp/127.0.0.1:9"), "{e}");
        assert!(t.elapsed() < std::time::Duration::from_secs(30));
    }
}
