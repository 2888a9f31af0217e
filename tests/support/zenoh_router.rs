//! A Zenoh router for the fleet tests: Zenoh's own router (a `zenoh` session in router mode, the
//! routing `zenohd` runs, without its plugins), listening on the endpoints given, multicast
//! scouting off like every session of the project.
//!
//!     zenoh-router --listen tcp/HOST:PORT [--listen ...] --ready-file FILE
//!
//! Writes "ready" to FILE once listening; stops on SIGINT or SIGTERM.

use delta_fleet::zenoh::{self, Wait};
use std::time::Duration;

fn main() -> Result<(), String> {
    let mut listen = Vec::new();
    let mut ready = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let value = args
            .next()
            .ok_or_else(|| format!("{a}: a value is missing"))?;
        match a.as_str() {
            "--listen" => listen.push(value),
            "--ready-file" => ready = Some(value),
            _ => {
                return Err(format!(
                    "{a}: unknown; --listen ENDPOINT, --ready-file FILE"
                ));
            }
        }
    }
    if listen.is_empty() {
        return Err("--listen ENDPOINT: at least one".into());
    }
    delta_rt_support::shutdown::install().map_err(|e| format!("signal handler: {e}"))?;
    let mut config = zenoh::Config::default();
    let endpoints = serde_json::to_string(&listen).map_err(|e| e.to_string())?;
    for (key, value) in [
        ("mode", "\"router\""),
        ("listen/endpoints", endpoints.as_str()),
        ("scouting/multicast/enabled", "false"),
    ] {
        config
            .insert_json5(key, value)
            .map_err(|e| format!("{key} = {value}: {e}"))?;
    }
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| format!("router on {listen:?}: {e}"))?;
    eprintln!("zenoh-router {} listening on {listen:?}", session.zid());
    if let Some(ready) = ready {
        let tmp = format!("{ready}.tmp");
        std::fs::write(&tmp, "ready\n")
            .and_then(|()| std::fs::rename(&tmp, &ready))
            .map_err(|e| format!("--ready-file {ready}: {e}"))?;
    }
    while !delta_rt_support::shutdown::requested() {
        std::thread::sleep(Duration::from_millis(50));
    }
    session.close().wait().map_err(|e| e.to_string())
}
