//! The part of an I/O process's summary that every backend reports the same way.

use crate::{ClockRun, DrivePolicy};
use delta_config::ClockMode;
use delta_service::{ClockSteadyStateSummary, LatencyUs};
use serde::{Deserialize, Serialize};

/// Flattened into each I/O process's summary (`#[serde(flatten)]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IoSummary {
    pub clock: ClockMode,
    pub cycles: u64,
    /// Timer periods the clock thread slept through (skipped, not stepped).
    pub overruns: u64,
    pub late_torque_cycles: u64,
    /// Torque samples refused: invalid, or answering another I/O process's states.
    pub rejected_torques: u64,
    pub watchdog_tripped: bool,
    pub watchdog_trips: u64,
    /// The operator's resets that cleared a latch, and those refused (the drives did not answer).
    pub resets: u64,
    pub resets_refused: u64,
    pub wake_latency_us: LatencyUs,
    pub steady_state_allocations: u64,
    pub counted_cycles: u64,
    /// Connections to new subscribers that failed (the sample went to the others).
    pub connection_failures: u64,
    /// The longest `connect_new_subscribers` call (bounded by `[ipc].cycle_creation_timeout_ms`
    /// per broken subscriber) [µs].
    pub longest_connection_update_us: f64,
    pub realtime_degraded: bool,
    pub debug_build: bool,
    /// The fault latched last in the run, also one a reset cleared since (or why the clock
    /// stopped).
    pub fault: Option<String>,
    /// Whether an operator's reset cleared that fault (the cell ran on after it).
    pub fault_cleared: bool,
    /// The clock thread's wake latency after the warm-up, bucket by bucket, so that short runs
    /// can be pooled afterwards (`delta-rt-bench interleave`).
    pub steady_state_histograms: ClockSteadyStateSummary,
}

impl IoSummary {
    /// A summary with a value in every field: what the I/O backends' round-trip tests encode.
    #[doc(hidden)]
    pub fn example() -> IoSummary {
        let mut h = delta_rt_support::Histogram::new();
        h.record(4_321);
        IoSummary {
            clock: delta_config::ClockMode::Realtime,
            cycles: 1,
            overruns: 2,
            late_torque_cycles: 3,
            rejected_torques: 4,
            watchdog_tripped: true,
            watchdog_trips: 5,
            resets: 6,
            resets_refused: 7,
            wake_latency_us: delta_service::LatencyUs {
                p50: 1.0,
                p99: 2.0,
                max: 3.0,
            },
            steady_state_allocations: 8,
            counted_cycles: 9,
            connection_failures: 10,
            longest_connection_update_us: 11.5,
            realtime_degraded: true,
            debug_build: true,
            fault: Some("watchdog".into()),
            fault_cleared: true,
            steady_state_histograms: delta_service::ClockSteadyStateSummary {
                warm_up_cycles: 12,
                from_ns: 13,
                until_ns: 14,
                wake_latency: h.to_record(),
            },
        }
    }
}

/// The clock loop's figures and how the process ran, for [`IoSummary::new`].
pub struct ClockFigures<'a> {
    pub clock: ClockMode,
    pub run: &'a ClockRun,
    pub realtime_degraded: bool,
    pub debug_build: bool,
}

impl IoSummary {
    /// `fault`: the text of the policy's last fault as the backend words it (EtherCAT adds the
    /// drive's error code), or None to use its `Display`.
    pub fn new(figures: ClockFigures<'_>, policy: &DrivePolicy, fault: Option<String>) -> Self {
        let run = figures.run;
        let c = policy.counters();
        let last = policy.last_fault();
        IoSummary {
            clock: figures.clock,
            cycles: run.cycles,
            overruns: run.overruns,
            late_torque_cycles: c.late_torque_cycles,
            rejected_torques: run.rejected_torques,
            watchdog_tripped: c.watchdog_trips > 0,
            watchdog_trips: c.watchdog_trips,
            resets: c.resets,
            resets_refused: c.resets_refused,
            wake_latency_us: run.wake.summary().into(),
            steady_state_allocations: run.allocations.0,
            counted_cycles: run.allocations.1,
            connection_failures: delta_service::connection_failures(),
            longest_connection_update_us: delta_service::longest_connection_update_us(),
            realtime_degraded: figures.realtime_degraded,
            debug_build: figures.debug_build,
            fault: fault.or_else(|| last.is_fault().then(|| last.to_string())),
            fault_cleared: policy.fault_cleared(),
            steady_state_histograms: run.steady_state.clone(),
        }
    }
}
