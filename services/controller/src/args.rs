//! What starts `delta-controller`: its command line, parsed and built back.

use clap::Parser;
use delta_config::{ClockMode, WakeMode};
use delta_control::ControllerKind;
use delta_protocol::Role;
use delta_service::{CommandLine, CommonArgs, ServiceArgs};
use std::path::PathBuf;

#[derive(Parser, Debug, Clone, PartialEq)]
#[command(
    name = "delta-controller",
    version,
    about = "delta-rt controller process"
)]
pub struct Args {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Control law.
    #[arg(long, value_enum, default_value = "abf-ntsmc")]
    pub controller: ControllerKind,
    /// Gain profile from the configuration.
    #[arg(long, default_value = "recommended")]
    pub profile: String,
    /// `lockstep` waits for the setpoint of every cycle instead of holding; no real-time setup.
    #[arg(long, value_enum, default_value = "realtime")]
    pub clock: ClockMode,
    /// Control rate [Hz]; overrides [cell].control_period_s.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Write the torque, the measured position and the reference of every cycle to FILE (CSV) when
    /// the controller ends.
    #[arg(long, value_name = "FILE")]
    pub trace: Option<PathBuf>,
    /// Override [controller].wake: `event` or `spin`.
    #[arg(long, value_enum)]
    pub wake: Option<WakeMode>,
    /// Cycles the torque trace holds (preallocated).
    #[arg(long, default_value_t = DEFAULT_TRACE_CYCLES)]
    pub trace_cycles: usize,
}

/// `--trace-cycles` when none is given.
pub const DEFAULT_TRACE_CYCLES: usize = 200_000;

impl ServiceArgs for Args {
    const ROLE: Role = Role::Controller;
    const BINARY: &'static str = "delta-controller";

    fn common(&self) -> &CommonArgs {
        &self.common
    }

    fn common_mut(&mut self) -> &mut CommonArgs {
        &mut self.common
    }

    /// `--trace-cycles` goes with `--trace` only: without a trace nothing is preallocated.
    fn push_own(&self, line: &mut CommandLine) {
        line.choice("--controller", &self.controller)
            .value("--profile", &self.profile)
            .choice("--clock", &self.clock);
        if let Some(trace) = &self.trace {
            line.value("--trace", trace)
                .value("--trace-cycles", self.trace_cycles.to_string());
        }
        line.option("--rate", self.rate.map(|hz| hz.to_string()))
            .option_choice("--wake", self.wake.as_ref());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_line_parses_back_to_the_same_arguments() {
        let args = Args {
            common: CommonArgs::example("delta-controller"),
            controller: ControllerKind::Fopid,
            profile: "paper".into(),
            clock: ClockMode::Lockstep,
            rate: Some(1500.0),
            trace: Some("runs/x/torque.csv".into()),
            wake: Some(WakeMode::Spin),
            trace_cycles: 1234,
        };
        let mut argv = vec![std::ffi::OsString::from("delta-controller")];
        argv.extend(args.to_args());
        assert_eq!(Args::try_parse_from(argv).unwrap(), args);
    }

    #[test]
    fn the_default_trace_cycles_are_the_constant() {
        let args = Args::try_parse_from(["delta-controller"]).unwrap();
        assert_eq!(args.trace_cycles, DEFAULT_TRACE_CYCLES);
    }
}
