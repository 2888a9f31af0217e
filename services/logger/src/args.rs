//! What starts `delta-logger` and what it reports: its command line, parsed and built back, and
//! its `--summary` when it logs this machine's cell.

use crate::account::{ChannelAccount, RemoteAccount};
use crate::repair::Outcome;
use clap::Parser;
use delta_protocol::Role;
use delta_service::{CommandLine, CommonArgs, ServiceArgs};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Parser, Debug, Clone, PartialEq)]
#[command(
    name = "delta-logger",
    version,
    about = "delta-rt logger: every service of a cell to MCAP files"
)]
pub struct Args {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Override [logger].directory: where the MCAP files go.
    #[arg(long, value_name = "DIR")]
    pub out_dir: Option<PathBuf>,
    /// Override [logger].rotate_size_mib (0: never).
    #[arg(long, value_name = "MIB")]
    pub rotate_size_mib: Option<u64>,
    /// Override [logger].rotate_interval_s (0: never).
    #[arg(long, value_name = "S")]
    pub rotate_interval: Option<f64>,
    /// Override [logger].chunk_size_kib.
    #[arg(long, value_name = "KIB")]
    pub chunk_size_kib: Option<u64>,
    /// Override [logger].flush_interval_s.
    #[arg(long, value_name = "S")]
    pub flush_interval: Option<f64>,
    /// Override [logger].compression.
    #[arg(long, value_enum)]
    pub compression: Option<CompressionArg>,
    /// Ask a lockstep clock started with `--pace-logger` to stay within 128 cycles of this
    /// logger, so that nothing overflows however slow the logger is.
    #[arg(long)]
    pub pace: bool,
    /// Once subscribed to every service, write the path of the first log file to FILE.
    #[arg(long, value_name = "FILE")]
    pub ready_file: Option<PathBuf>,
    /// Keep logging when the I/O process stops (default: stop once it, the controller and the
    /// planners have gone).
    #[arg(long)]
    pub keep_running: bool,
    /// Record over Zenoh from the bridge (or router) at ENDPOINT (tcp/HOST:PORT) instead of this
    /// machine's shared memory; --cell NAME or --cell '*' chooses the cells.
    #[arg(long, value_name = "ENDPOINT", conflicts_with_all = ["pace", "keep_running"])]
    pub zenoh: Option<delta_fleet::Endpoint>,
    /// With --zenoh: stop once samples have come, no bridge of the chosen cells is up any more
    /// (their liveliness tokens are gone), and no sample has come for S seconds.
    #[arg(long, value_name = "S", requires = "zenoh")]
    pub idle_stop: Option<f64>,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum CompressionArg {
    Zstd,
    None,
}

impl Args {
    /// A logger of the cell `common` names with every option at its default.
    pub fn new(common: CommonArgs) -> Args {
        Args {
            common,
            out_dir: None,
            rotate_size_mib: None,
            rotate_interval: None,
            chunk_size_kib: None,
            flush_interval: None,
            compression: None,
            pace: false,
            ready_file: None,
            keep_running: false,
            zenoh: None,
            idle_stop: None,
        }
    }
}

impl ServiceArgs for Args {
    const ROLE: Role = Role::Logger;
    const BINARY: &'static str = "delta-logger";

    fn common(&self) -> &CommonArgs {
        &self.common
    }

    fn common_mut(&mut self) -> &mut CommonArgs {
        &mut self.common
    }

    fn push_own(&self, line: &mut CommandLine) {
        line.option("--out-dir", self.out_dir.as_ref())
            .option("--ready-file", self.ready_file.as_ref())
            .flag("--pace", self.pace)
            .flag("--keep-running", self.keep_running)
            .option(
                "--rotate-size-mib",
                self.rotate_size_mib.map(|v| v.to_string()),
            )
            .option(
                "--rotate-interval",
                self.rotate_interval.map(|v| v.to_string()),
            )
            .option(
                "--chunk-size-kib",
                self.chunk_size_kib.map(|v| v.to_string()),
            )
            .option(
                "--flush-interval",
                self.flush_interval.map(|v| v.to_string()),
            )
            .option_choice("--compression", self.compression.as_ref())
            .option("--zenoh", self.zenoh.as_ref().map(|e| e.as_str()))
            .option("--idle-stop", self.idle_stop.map(|v| v.to_string()));
    }
}

/// What a remote logger (`--zenoh`) reports when it ends (`--summary`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RemoteSummary {
    /// `zenoh <endpoint>`.
    pub source: String,
    pub files: Vec<PathBuf>,
    pub messages: u64,
    pub bytes_written: u64,
    /// Per `delta/<cell>/<service>`.
    pub channels: BTreeMap<String, RemoteAccount>,
    /// Samples lost between the bridges and this logger, all services.
    pub lost: u64,
    /// Samples dropped because the writer's queue was full.
    pub dropped: u64,
    /// Samples refused: another encoding version, a key that is no service, JSON without a header.
    pub bad_encoding: u64,
    pub bad_key: u64,
    pub bad_json: u64,
    pub stopped_by: String,
    /// As a local logger's summary says them ([`Summary`]), all cells.
    #[serde(default)]
    pub messages_not_written: u64,
    #[serde(default)]
    pub deleted: Vec<crate::retention::Deletion>,
    #[serde(default)]
    pub disk_full: Vec<crate::sink::DiskFull>,
}

/// What the logger of this machine's cell reports when it ends (`--summary`; with `--zenoh` the
/// summary is the remote recording's own).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    pub files: Vec<PathBuf>,
    pub messages: u64,
    pub bytes_written: u64,
    /// Per service: received, missing cycles, gaps (possibly lost), ...
    pub channels: BTreeMap<String, ChannelAccount>,
    /// Cycles possibly lost, all services: zero means nothing was lost.
    pub gaps: u64,
    /// Cycles missing for any reason (producer skips included), all services.
    pub missing_cycles: u64,
    /// Drain rounds, and the longest time between two drain starts [ms].
    pub rounds: u64,
    pub max_round_interval_ms: f64,
    /// Most samples waiting for the writer at once.
    pub max_queued: u64,
    pub pace: bool,
    pub stopped_by: String,
    pub debug_build: bool,
    /// Files of the directory that a killed logger had left unfinished, and what the repair
    /// started with the logger did with each (finalised files are not listed).
    pub repairs: Vec<RepairLine>,
    /// Messages received while the disk was full: in no file.
    #[serde(default)]
    pub messages_not_written: u64,
    /// The files retention deleted (`[logger].max_total_mib`, `max_age_h`), oldest first.
    #[serde(default)]
    pub deleted: Vec<crate::retention::Deletion>,
    /// Each stop of the writing for a full disk: the file, why, both sizes, where it resumed.
    #[serde(default)]
    pub disk_full: Vec<crate::sink::DiskFull>,
    /// `[logger].mode`: `continuous`, or `flight` (the continuous files are decimated).
    #[serde(default)]
    pub mode: delta_config::LoggerMode,
    /// In flight mode: the memory of the flight recorder's rings, allocated at start [bytes].
    #[serde(default)]
    pub flight_ring_bytes: u64,
    /// In flight mode: each snapshot, which file holds it and which fault (or request) it holds.
    #[serde(default)]
    pub snapshots: Vec<crate::flight::SnapshotRecord>,
}

/// One file the repair at start found unfinished, or could not read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RepairLine {
    pub file: PathBuf,
    #[serde(flatten)]
    pub outcome: Option<Outcome>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::repair::Repaired;

    fn parsed(args: &Args) -> Args {
        let mut argv = vec![std::ffi::OsString::from("delta-logger")];
        argv.extend(args.to_args());
        Args::try_parse_from(argv).unwrap()
    }

    #[test]
    fn the_command_line_parses_back_to_the_same_arguments() {
        let local = Args {
            common: CommonArgs::example("delta-logger"),
            out_dir: Some("/var/log/delta-rt".into()),
            rotate_size_mib: Some(64),
            rotate_interval: Some(30.5),
            chunk_size_kib: Some(512),
            flush_interval: Some(0.25),
            compression: Some(CompressionArg::None),
            pace: true,
            ready_file: Some("runs/x/delta-logger.ready".into()),
            keep_running: true,
            zenoh: None,
            idle_stop: None,
        };
        let remote = Args {
            pace: false,
            keep_running: false,
            compression: Some(CompressionArg::Zstd),
            zenoh: Some("tcp/127.0.0.1:7447".parse().unwrap()),
            idle_stop: Some(2.5),
            ..local.clone()
        };
        for args in [local, remote] {
            assert_eq!(parsed(&args), args);
        }
    }

    #[test]
    fn the_summary_reads_back() {
        let mut account = ChannelAccount::default();
        account.received = 12;
        account.first_cycle = Some(0);
        account.last_cycle = Some(11);
        let summary = Summary {
            files: vec!["runs/x/cell-0.mcap".into()],
            messages: 12,
            bytes_written: 3456,
            channels: BTreeMap::from([("io/state".to_string(), account)]),
            gaps: 1,
            missing_cycles: 2,
            rounds: 3,
            max_round_interval_ms: 1.5,
            max_queued: 4,
            pace: true,
            stopped_by: "the cell stopped".into(),
            debug_build: false,
            repairs: vec![
                RepairLine {
                    file: "runs/x/old.mcap".into(),
                    outcome: Some(Outcome::Repaired(Repaired {
                        messages_kept: 1,
                        chunks_kept: 1,
                        bytes_kept: 100,
                        bytes_dropped: 7,
                        messages_dropped: 0,
                        dropped: None,
                        original_bytes: 107,
                        repaired_bytes: 120,
                    })),
                    error: None,
                },
                RepairLine {
                    file: "runs/x/bad.mcap".into(),
                    outcome: None,
                    error: Some("cannot read".into()),
                },
            ],
            messages_not_written: 5,
            deleted: vec![crate::retention::Deletion {
                file: "runs/x/cell-000.mcap".into(),
                bytes: 1 << 20,
                reason: "max_total_mib".into(),
                closed_unix_ms: 1,
                deleted_unix_ms: 2,
            }],
            disk_full: vec![crate::sink::DiskFull {
                file: "runs/x/cell-001.mcap".into(),
                cause: "min_free_mib".into(),
                free_bytes: 3,
                min_free_bytes: 4,
                stopped_unix_ms: 5,
                resumed_in: Some("runs/x/cell-002.mcap".into()),
            }],
            mode: delta_config::LoggerMode::Flight,
            flight_ring_bytes: 1 << 20,
            snapshots: vec![crate::flight::SnapshotRecord {
                number: 1,
                file: Some("runs/x/cell-flight-001-000.mcap".into()),
                source: crate::flight::TriggerSource::Controller,
                fault: Some("PositionLimit at cycle 51 on joint 2: value 1.35, limit 1.3".into()),
                cycle: 51,
                from_cycle: 0,
                to_cycle: 76,
                later_faults: 0,
                messages: 300,
                bytes: 4096,
                written_unix_ms: 6,
                error: None,
            }],
        };
        let text = serde_json::to_string(&summary).unwrap();
        let back: Summary = serde_json::from_str(&text).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), text);
        assert_eq!(back.repairs, summary.repairs);
        assert_eq!(back.deleted, summary.deleted);
        assert_eq!(back.disk_full, summary.disk_full);
        assert_eq!(back.snapshots, summary.snapshots);
        assert_eq!(back.mode, summary.mode);
    }
}
