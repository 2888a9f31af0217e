//! The clock options both I/O processes take on their command lines.

use delta_config::ClockMode;
use thiserror::Error;

/// `--clock`, `--rate`, `--duration`.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct ClockArgs {
    /// `realtime`, or `lockstep` (simulated drives only: a bus cycles on wall time).
    #[arg(long, value_enum, default_value = "realtime")]
    pub clock: ClockMode,
    /// Cycle rate [Hz]; overrides [cell].control_period_s.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Run this long [s], then stop; 0 runs until SIGINT/SIGTERM.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub duration: f64,
}

/// A `--duration` that is not a number of seconds.
#[derive(Debug, Error, PartialEq)]
#[error("--duration {0}: allowed a finite number of seconds >= 0")]
pub struct DurationError(pub f64);

impl ClockArgs {
    /// Appends these options to `line` as the I/O process parses them back.
    pub fn push_to(&self, line: &mut delta_service::CommandLine) {
        line.choice("--clock", &self.clock)
            .value("--duration", self.duration.to_string())
            .option("--rate", self.rate.map(|hz| hz.to_string()));
    }

    /// The cycles `--duration` lasts at `period_s` (0: until SIGINT/SIGTERM).
    pub fn cycles(&self, period_s: f64) -> Result<u64, DurationError> {
        match self.duration.is_finite() && self.duration >= 0.0 {
            true => Ok((self.duration / period_s).round() as u64),
            false => Err(DurationError(self.duration)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(duration: f64) -> ClockArgs {
        ClockArgs {
            clock: ClockMode::Realtime,
            rate: None,
            duration,
        }
    }

    #[derive(clap::Parser, Debug, PartialEq)]
    struct Probe {
        #[command(flatten)]
        clock: ClockArgs,
    }

    #[test]
    fn the_clock_options_parse_back_to_themselves() {
        use clap::Parser;
        let clock = ClockArgs {
            clock: ClockMode::Lockstep,
            rate: Some(1234.5),
            duration: 0.25,
        };
        let mut line = delta_service::CommandLine::new();
        clock.push_to(&mut line);
        let mut argv = vec![std::ffi::OsString::from("probe")];
        argv.extend(line.into_args());
        assert_eq!(Probe::try_parse_from(argv).unwrap(), Probe { clock });
    }

    #[test]
    fn a_duration_is_counted_in_cycles() {
        assert_eq!(args(10.0).cycles(0.0005), Ok(20_000));
        assert_eq!(args(0.0).cycles(0.0005), Ok(0));
    }

    #[test]
    fn a_negative_or_infinite_duration_is_refused_by_name() {
        for d in [-1.0, f64::INFINITY, f64::NAN] {
            let e = args(d).cycles(0.001).unwrap_err();
            assert!(e.to_string().starts_with("--duration "), "{e}");
        }
    }
}
