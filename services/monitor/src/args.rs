//! What starts `delta-monitor`: its command line, parsed and built back.

use clap::Parser;
use delta_service::{CommandLine, CommonArgs, Role, ServiceArgs};

/// Where `--foxglove` without a value serves (the Foxglove app's default).
pub const FOXGLOVE_DEFAULT: &str = "127.0.0.1:8765";
/// `--interval`, `--wait` and `--history` when not given.
pub const DEFAULT_INTERVAL_S: f64 = 1.0;
pub const DEFAULT_WAIT_S: f64 = 2.0;
pub const DEFAULT_HISTORY: usize = 200;

#[derive(Parser, Debug, Clone, PartialEq)]
#[command(
    name = "delta-monitor",
    version,
    about = "delta-rt live monitor: terminal UI, JSON snapshots, Foxglove WebSocket"
)]
pub struct Args {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Print one snapshot and exit (JSON with --json, else text).
    #[arg(long)]
    pub once: bool,
    /// JSON snapshots on stdout instead of the terminal UI: one per --interval, one per line.
    #[arg(long)]
    pub json: bool,
    /// Seconds between two --json snapshots (0.05 to 3600).
    #[arg(long, value_name = "S", default_value_t = DEFAULT_INTERVAL_S)]
    pub interval: f64,
    /// With --once: seconds to wait for the cell's controller and I/O status (0.1 to 60).
    #[arg(long, value_name = "S", default_value_t = DEFAULT_WAIT_S)]
    pub wait: f64,
    /// Points per sparkline, one per 100 ms (10 to 10000).
    #[arg(long, value_name = "N", default_value_t = DEFAULT_HISTORY)]
    pub history: usize,
    /// Also serve the cell's channels over the Foxglove WebSocket protocol on ADDR
    /// (default 127.0.0.1:8765; port 0: any free port, printed at start).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = FOXGLOVE_DEFAULT)]
    pub foxglove: Option<String>,
    /// Watch over Zenoh through the bridge (or router) at ENDPOINT (tcp/HOST:PORT) instead of
    /// this machine's shared memory: --cell NAME, or every cell seen (the terminal UI shows one
    /// at a time, Tab switches).
    #[arg(long, value_name = "ENDPOINT")]
    pub zenoh: Option<delta_fleet::Endpoint>,
}

impl Args {
    /// A monitor of the cell `common` names with every option at its default.
    pub fn new(common: CommonArgs) -> Args {
        Args {
            common,
            once: false,
            json: false,
            interval: DEFAULT_INTERVAL_S,
            wait: DEFAULT_WAIT_S,
            history: DEFAULT_HISTORY,
            foxglove: None,
            zenoh: None,
        }
    }
}

impl ServiceArgs for Args {
    const ROLE: Role = Role::Monitor;
    const BINARY: &'static str = "delta-monitor";

    fn common(&self) -> &CommonArgs {
        &self.common
    }

    fn common_mut(&mut self) -> &mut CommonArgs {
        &mut self.common
    }

    /// `--interval`, `--wait` and `--history` are left out at their defaults.
    fn push_own(&self, line: &mut CommandLine) {
        let unless = |value: f64, default: f64| (value != default).then(|| value.to_string());
        line.flag("--once", self.once)
            .flag("--json", self.json)
            .option("--interval", unless(self.interval, DEFAULT_INTERVAL_S))
            .option("--wait", unless(self.wait, DEFAULT_WAIT_S))
            .option(
                "--history",
                (self.history != DEFAULT_HISTORY).then(|| self.history.to_string()),
            )
            .option("--foxglove", self.foxglove.as_ref())
            .option("--zenoh", self.zenoh.as_ref().map(|e| e.as_str()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parsed(args: &Args) -> Args {
        let mut argv = vec![std::ffi::OsString::from("delta-monitor")];
        argv.extend(args.to_args());
        Args::try_parse_from(argv).unwrap()
    }

    #[test]
    fn the_command_line_parses_back_to_the_same_arguments() {
        let args = Args {
            common: CommonArgs::example("delta-monitor"),
            once: true,
            json: true,
            interval: 0.2,
            wait: 5.5,
            history: 50,
            foxglove: Some("127.0.0.1:0".into()),
            zenoh: Some("tcp/127.0.0.1:7447".parse().unwrap()),
        };
        assert_eq!(parsed(&args), args);
        let defaults = Args::new(CommonArgs::default());
        assert!(defaults.to_args().is_empty());
        assert_eq!(parsed(&defaults), defaults);
    }
}
