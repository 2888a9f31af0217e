//! What starts `delta-ethercat-io` and what it reports: its command line and its `--summary`.

use clap::Parser;
use delta_config::{IoBackend, SyncMode};
use delta_io::{ClockArgs, IoSummary};
use delta_protocol::Role;
use delta_service::{CommandLine, CommonArgs, LatencyUs, ServiceArgs};
use serde::{Deserialize, Serialize};

#[derive(Parser, Debug, Clone, PartialEq)]
#[command(
    name = "delta-ethercat-io",
    version,
    about = "delta-rt EtherCAT I/O process (CiA 402 drives through ethercrab)"
)]
pub struct Args {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Network interface of the EtherCAT segment; overrides [ethercat].interface.
    #[arg(long, value_name = "IF")]
    pub interface: Option<String>,
    #[command(flatten)]
    pub timing: ClockArgs,
}

impl ServiceArgs for Args {
    const ROLE: Role = Role::EthercatIo;
    const BINARY: &'static str = "delta-ethercat-io";

    fn common(&self) -> &CommonArgs {
        &self.common
    }

    fn common_mut(&mut self) -> &mut CommonArgs {
        &mut self.common
    }

    fn push_own(&self, line: &mut CommandLine) {
        line.option("--interface", self.interface.as_ref());
        self.timing.push_to(line);
    }
}

/// `--summary`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub backend: IoBackend,
    pub interface: String,
    #[serde(flatten)]
    pub io: IoSummary,
    pub bus_errors: u64,
    pub drive_faults: u64,
    pub segment_lost: u64,
    pub reinit_attempts: u64,
    pub reinits: u64,
    /// CoE emergencies read from the drives' mailboxes in OP, and the last one.
    pub emergencies: u64,
    pub last_emergency: Option<String>,
    pub mailbox_poll_errors: u64,
    /// Cycles without a measurement (bus error, lost segment).
    pub cycles_without_state: u64,
    pub expected_working_counter: Option<u16>,
    /// Time of the EtherCAT exchange (outputs sent to inputs back) [µs].
    pub exchange_us: LatencyUs,
    pub sync: SyncMode,
    /// With DC: |phase error| of the frame to SYNC0 + shift at the reference clock, from the
    /// cycle after the phase was acquired [µs], and how often it was acquired.
    pub phase_error_us: Option<LatencyUs>,
    pub phase_acquisitions: Option<u64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_config::ClockMode;

    #[test]
    fn the_command_line_parses_back_to_the_same_arguments() {
        let args = Args {
            common: CommonArgs::example("delta-ethercat-io"),
            interface: Some("enp3s0".into()),
            timing: ClockArgs {
                clock: ClockMode::Lockstep,
                rate: Some(4000.0),
                duration: 0.0,
            },
        };
        let mut argv = vec![std::ffi::OsString::from("delta-ethercat-io")];
        argv.extend(args.to_args());
        assert_eq!(Args::try_parse_from(argv).unwrap(), args);
    }

    #[test]
    fn the_summary_reads_back() {
        let latency = LatencyUs {
            p50: 4.0,
            p99: 5.0,
            max: 6.0,
        };
        let summary = Summary {
            backend: IoBackend::Ethercat,
            interface: "enp3s0".into(),
            io: delta_io::IoSummary::example(),
            bus_errors: 1,
            drive_faults: 2,
            segment_lost: 3,
            reinit_attempts: 4,
            reinits: 5,
            emergencies: 6,
            last_emergency: Some("drive at bus position 1".into()),
            mailbox_poll_errors: 7,
            cycles_without_state: 8,
            expected_working_counter: Some(9),
            exchange_us: latency,
            sync: SyncMode::FreeRun,
            phase_error_us: Some(latency),
            phase_acquisitions: Some(10),
        };
        let text = serde_json::to_string(&summary).unwrap();
        assert!(text.contains(r#""sync":"free-run""#), "{text}");
        assert_eq!(serde_json::from_str::<Summary>(&text).unwrap(), summary);
    }
}
