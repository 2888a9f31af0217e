//! `deltactl run`'s arguments, parsed and built back into its command line, for the programs that
//! start a cell through it (rt-bench).

use clap::Parser;
use delta_config::{ClockMode, IoBackend, WakeMode};
use delta_law::ControllerKind;
use delta_service::CommandLine;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

/// `deltactl run`: one run of the cell.
#[derive(Parser, Debug, Clone, PartialEq)]
#[command(name = "run")]
pub struct RunArgs {
    #[arg(long, value_enum, default_value = "abf-ntsmc")]
    pub controller: ControllerKind,
    #[arg(long, default_value = "recommended")]
    pub profile: String,
    #[arg(long, default_value = "paper")]
    pub scenario: String,
    #[arg(long, default_value = "door")]
    pub trajectory: String,
    /// Run a pick-and-place job file (README, "Jobs") instead of a trajectory; the report gains
    /// `job`.
    #[arg(long, value_name = "FILE")]
    pub job: Option<PathBuf>,
    /// `realtime`: absolute-deadline cycles; `lockstep`: deterministic, as fast as the processes go.
    #[arg(long, value_enum, default_value = "realtime")]
    pub clock: ClockMode,
    /// Cycle rate [Hz] (default: 1 / [cell].control_period_s).
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub rate: Option<f64>,
    /// Run time [s].
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub duration: f64,
    /// One JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Directory for the processes' logs, summaries and the torque trace (default: runs/run-<time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// iceoryx2 root path override (tests give every run its own).
    #[arg(long, value_name = "DIR")]
    pub ipc_root: Option<PathBuf>,
    /// iceoryx2 prefix override.
    #[arg(long, value_name = "PREFIX")]
    pub ipc_prefix: Option<String>,
    /// Cell name override.
    #[arg(long, value_name = "NAME")]
    pub cell: Option<String>,
    /// Controller wake-up, passed on as its `--wake`: `event` or `spin` (default: [controller].wake).
    #[arg(long, value_enum)]
    pub wake: Option<WakeMode>,
    /// Do not start the logger (by default `delta-logger` writes MCAP files into the run directory).
    #[arg(long)]
    pub no_log: bool,
    /// Also start `delta-bridge` (the cell over Zenoh as `[bridge]` says) before the cell, and
    /// stop it after; in lockstep the clock waits for it too. Jobs it is handed go to
    /// `<out>/jobs`.
    #[arg(long)]
    pub bridge: bool,
    /// The I/O process: `sim` (delta-sim-io, the plant) or `ethercat` (delta-ethercat-io, CiA 402
    /// drives on the EtherCAT segment of [ethercat]; realtime clock only).
    #[arg(long, value_enum, default_value = "sim")]
    pub io: IoBackend,
    /// `--io ethercat`: the segment's network interface (overrides [ethercat].interface).
    #[arg(long, value_name = "IF")]
    pub interface: Option<String>,
    /// Draws the simulated belts' speed variation and the simulated cameras' products: the same
    /// seed, the same run (with `--clock lockstep`).
    #[arg(long, default_value_t = delta_camera_sim::DEFAULT_SEED)]
    pub seed: u64,
}

impl Default for RunArgs {
    /// Every option at its default: what `deltactl run` alone does.
    fn default() -> Self {
        RunArgs::parse_from(["run"])
    }
}

impl RunArgs {
    /// `deltactl [--config FILE] run ...`: the arguments after the binary's name.
    pub fn command_line(&self, config: Option<&Path>) -> Vec<OsString> {
        let mut line = CommandLine::new();
        line.option("--config", config)
            .word("run")
            .choice("--controller", &self.controller)
            .value("--profile", &self.profile)
            .value("--scenario", &self.scenario)
            .value("--trajectory", &self.trajectory)
            .option("--job", self.job.as_ref())
            .choice("--clock", &self.clock)
            .option("--rate", self.rate.map(|r| r.to_string()))
            .value("--duration", self.duration.to_string())
            .flag("--json", self.json)
            .option("--out", self.out.as_ref())
            .option("--ipc-root", self.ipc_root.as_ref())
            .option("--ipc-prefix", self.ipc_prefix.as_ref())
            .option("--cell", self.cell.as_ref())
            .option_choice("--wake", self.wake.as_ref())
            .flag("--no-log", self.no_log)
            .flag("--bridge", self.bridge)
            .choice("--io", &self.io)
            .option("--interface", self.interface.as_ref())
            .value("--seed", self.seed.to_string());
        line.into_args()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_line_parses_back_to_the_same_arguments() {
        let args = RunArgs {
            controller: ControllerKind::Instsmc,
            profile: "tuned".into(),
            scenario: "payload".into(),
            trajectory: "circle".into(),
            job: Some("config/jobs/adept.toml".into()),
            clock: ClockMode::Lockstep,
            rate: Some(500.0),
            duration: 2.5,
            json: true,
            out: Some("runs/x".into()),
            ipc_root: Some("/tmp/ipc".into()),
            ipc_prefix: Some("t1_".into()),
            cell: Some("cell7".into()),
            wake: Some(WakeMode::Spin),
            no_log: true,
            bridge: true,
            io: IoBackend::Ethercat,
            interface: Some("eth1".into()),
            seed: 9,
        };
        let line = args.command_line(Some(Path::new("config/delta-rt.toml")));
        assert_eq!(line[..3], ["--config", "config/delta-rt.toml", "run"]);
        let parsed = RunArgs::try_parse_from(&line[2..]).unwrap();
        assert_eq!(parsed, args);
        assert_eq!(
            RunArgs::try_parse_from(RunArgs::default().command_line(None)).unwrap(),
            RunArgs::default()
        );
    }
}
