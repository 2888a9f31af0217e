//! The clock options both I/O processes take on their command lines.

use delta_config::ClockMode;
use thiserror::Error;

/// `--clock`, `--rate`, `--duration`.
#[derive(clap::Args, Debug, Clone)]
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
