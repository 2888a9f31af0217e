//! What starts a bridge and what it reports: its command line ([`Args`]), parsed and built back,
//! shared with whoever starts one (`deltactl run`, `deltactl install`), and its summary
//! ([`Summary`]), read back by whoever started it; and the vision input's schema and checks
//! ([`vision`]).

pub mod vision;

use clap::Parser;
use delta_fleet::Endpoint;
use delta_logger::account::ChannelAccount;
use delta_service::{CommandLine, CommonArgs, Role, ServiceArgs};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// `--jobs-dir` when none is given.
pub const DEFAULT_JOBS_DIR: &str = "runs/jobs";

#[derive(Parser, Debug, Clone, PartialEq)]
#[command(
    name = "delta-bridge",
    version,
    about = "delta-rt bridge: a cell's services, liveliness and jobs over Zenoh"
)]
pub struct Args {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Listen on this Zenoh endpoint (tcp/HOST:PORT); repeatable; replaces [bridge].listen.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<Endpoint>,
    /// Connect to this Zenoh endpoint (a router, another peer); repeatable; replaces
    /// [bridge].connect.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<Endpoint>,
    /// Ask a lockstep clock started with `--pace-logger` to stay within 128 cycles of this
    /// bridge, so that nothing overflows however slow the network is.
    #[arg(long)]
    pub pace: bool,
    /// Where jobs received over the network and their planners' logs are kept.
    #[arg(long, value_name = "DIR", default_value = DEFAULT_JOBS_DIR)]
    pub jobs_dir: PathBuf,
    /// Once subscribed and on the network, write "ready" to FILE.
    #[arg(long, value_name = "FILE")]
    pub ready_file: Option<PathBuf>,
    /// Start the Zenoh session from this Zenoh configuration file (JSON5, Zenoh's format), e.g.
    /// for its access control (docs/DEPLOY.md); mode and endpoints still come from [bridge] and
    /// the options above.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

impl Args {
    /// A bridge of the cell `common` names keeping its jobs in `jobs_dir`, every other option at
    /// its default.
    pub fn new(common: CommonArgs, jobs_dir: PathBuf) -> Args {
        Args {
            common,
            listen: Vec::new(),
            connect: Vec::new(),
            pace: false,
            jobs_dir,
            ready_file: None,
            zenoh_config: None,
        }
    }
}

impl ServiceArgs for Args {
    const ROLE: Role = Role::Bridge;
    const BINARY: &'static str = "delta-bridge";

    fn common(&self) -> &CommonArgs {
        &self.common
    }

    fn common_mut(&mut self) -> &mut CommonArgs {
        &mut self.common
    }

    fn push_own(&self, line: &mut CommandLine) {
        line.each("--listen", self.listen.iter().map(Endpoint::as_str))
            .each("--connect", self.connect.iter().map(Endpoint::as_str))
            .option("--ready-file", self.ready_file.as_ref())
            .value("--jobs-dir", &self.jobs_dir)
            .flag("--pace", self.pace)
            .option("--zenoh-config", self.zenoh_config.as_ref());
    }
}

/// `--summary`: what the bridge took from the cell and put on the network.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    pub cell: String,
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// Per Zenoh key (`delta/<cell>/<service>`).
    pub services: BTreeMap<String, PortSummary>,
    /// Cycles possibly lost between the cell and the bridge, all services.
    pub gaps: u64,
    /// Samples dropped because the network did not take them fast enough, all services.
    pub dropped: u64,
    /// Whether everything queued was put on the network before the session closed.
    pub flushed: bool,
    /// Drains of the cell's services.
    pub rounds: u64,
    pub jobs: JobCounts,
    /// Detections of the vision input (`[bridge].vision_input`) published on `vision/items`.
    #[serde(default)]
    pub vision_forwarded: u64,
    /// Detections of the vision input refused, by reason ([`vision::Refusal::name`]; every
    /// reason is listed, 0 included, when the input is on).
    #[serde(default)]
    pub vision_refused: BTreeMap<String, u64>,
    /// Detections that arrived faster than the bridge drains them and were dropped, or that
    /// could not be published (a full shared-memory pool): counted, never silent.
    #[serde(default)]
    pub vision_dropped: u64,
    /// The signal that stopped the bridge.
    pub stopped_by: String,
}

/// What the summary says of one service.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PortSummary {
    pub decimation: u32,
    /// Samples put on the network.
    pub published: u64,
    /// Samples due for the network but dropped because the outbox was full (the network did not
    /// take them fast enough); the cell was not slowed.
    pub dropped: u64,
    /// Samples that failed to encode or to send (each is also logged once).
    pub send_errors: u64,
    /// What arrived from the cell (received, missing cycles, gaps: possibly lost).
    pub account: ChannelAccount,
}

/// The jobs handed to the cell over `delta/<cell>/job`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct JobCounts {
    pub accepted: u64,
    pub refused: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_line_parses_back_to_the_same_arguments() {
        let endpoint = |s: &str| s.parse::<Endpoint>().unwrap();
        let args = Args {
            common: CommonArgs::example("delta-bridge"),
            listen: vec![endpoint("tcp/0.0.0.0:7447"), endpoint("tcp/127.0.0.1:7448")],
            connect: vec![endpoint("tcp/10.0.0.1:7447")],
            pace: true,
            jobs_dir: "/var/lib/delta-rt/jobs".into(),
            ready_file: Some("runs/x/delta-bridge.ready".into()),
            zenoh_config: Some("config/zenoh-acl-no-jobs.json5".into()),
        };
        let mut argv = vec![std::ffi::OsString::from("delta-bridge")];
        argv.extend(args.to_args());
        assert_eq!(Args::try_parse_from(argv).unwrap(), args);
    }
}
