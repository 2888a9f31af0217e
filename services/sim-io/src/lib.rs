//! What starts the simulated I/O process and what it reports: its command line ([`Args`]) and
//! its `--summary` ([`Summary`]), shared with whoever starts one or reads its summary.

use clap::Parser;
use delta_io::{ClockArgs, IoSummary};
use delta_protocol::Role;
use delta_service::{CommandLine, CommonArgs, ServiceArgs};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Parser, Debug, Clone, PartialEq)]
#[command(
    name = "delta-sim-io",
    version,
    about = "delta-rt simulated I/O process (the plant)"
)]
pub struct Args {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Plant scenario from the configuration.
    #[arg(long, default_value = "paper")]
    pub scenario: String,
    /// Trajectory whose start pose the robot is placed at.
    #[arg(long, default_value = "door")]
    pub trajectory: String,
    /// A pick-and-place job file instead: the robot is placed on its first station.
    #[arg(long, value_name = "FILE")]
    pub job: Option<PathBuf>,
    #[command(flatten)]
    pub timing: ClockArgs,
    /// Lockstep only: wait for a logger started with `delta-logger --pace`, and never run more
    /// than 128 cycles ahead of the slowest such logger (lossless logging at any speed).
    #[arg(long)]
    pub pace_logger: bool,
    /// Draws the simulated belts' speed variation (`[conveyors.sim]`): the same seed, the same
    /// belts.
    #[arg(long, default_value_t = DEFAULT_BELT_SEED)]
    pub belt_seed: u64,
}

/// `--belt-seed` unless told otherwise.
pub const DEFAULT_BELT_SEED: u64 = delta_config::DEFAULT_BELT_SEED;

impl ServiceArgs for Args {
    const ROLE: Role = Role::SimIo;
    const BINARY: &'static str = "delta-sim-io";

    fn common(&self) -> &CommonArgs {
        &self.common
    }

    fn common_mut(&mut self) -> &mut CommonArgs {
        &mut self.common
    }

    /// `--trajectory` is left out with `--job`, which replaces it.
    fn push_own(&self, line: &mut CommandLine) {
        line.value("--scenario", &self.scenario);
        match &self.job {
            Some(job) => line.value("--job", job),
            None => line.value("--trajectory", &self.trajectory),
        };
        self.timing.push_to(line);
        line.flag("--pace-logger", self.pace_logger);
        // The default is left out: a unit or a run that never set it reads as before.
        if self.belt_seed != DEFAULT_BELT_SEED {
            line.value("--belt-seed", self.belt_seed.to_string());
        }
    }
}

/// `--summary`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    #[serde(flatten)]
    pub io: IoSummary,
    /// `--pace-logger`: cycles that waited for a logger, the total wait, loggers given up on.
    pub logger_waits: u64,
    pub logger_wait_s: f64,
    pub loggers_dropped: u64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_config::ClockMode;

    #[test]
    fn the_command_line_parses_back_to_the_same_arguments() {
        let trajectory = Args {
            common: CommonArgs::example("delta-sim-io"),
            scenario: "nominal".into(),
            trajectory: "square".into(),
            job: None,
            timing: ClockArgs {
                clock: ClockMode::Lockstep,
                rate: Some(1500.0),
                duration: 0.0,
            },
            pace_logger: true,
            belt_seed: 7,
        };
        let job = Args {
            job: Some("config/jobs/four heights.toml".into()),
            trajectory: "door".into(),
            ..trajectory.clone()
        };
        for args in [trajectory, job] {
            let mut argv = vec![std::ffi::OsString::from("delta-sim-io")];
            argv.extend(args.to_args());
            assert_eq!(Args::try_parse_from(argv).unwrap(), args);
        }
    }

    #[test]
    fn the_summary_reads_back() {
        let summary = Summary {
            io: delta_io::IoSummary::example(),
            logger_waits: 1,
            logger_wait_s: 0.5,
            loggers_dropped: 2,
        };
        let text = serde_json::to_string(&summary).unwrap();
        assert!(text.contains(r#""clock":"realtime""#), "{text}");
        assert_eq!(serde_json::from_str::<Summary>(&text).unwrap(), summary);
    }
}
