//! What the controller reports when it ends (`--summary FILE`).

use delta_config::ClockMode;
use delta_rt_support::HistogramRecord;
use delta_service::LatencyUs;
use serde::{Deserialize, Serialize};

/// The controller's summary: the cycle's counters and timings ([`crate::ControllerCycle::summary`])
/// and what the process knows about its run ([`RunFacts`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The law's display name.
    pub controller: String,
    pub profile: String,
    pub clock: ClockMode,
    pub cycles: u64,
    pub rms_error_rad: [f64; 3],
    pub max_error_rad: [f64; 3],
    pub rms_torque_nm: [f64; 3],
    pub deadline_misses: u64,
    pub hold_cycles: u64,
    pub rejected_states: u64,
    pub rejected_chunks: u64,
    /// New planner streams refused because they did not start where the reference was.
    pub refused_streams: u64,
    /// Planner hand-overs (a successor continuing the stream).
    pub handovers: u64,
    /// Times the law was frozen because the I/O process latched a fault, and the cycles it
    /// stayed frozen (no torque, no step).
    pub freezes: u64,
    pub frozen_cycles: u64,
    pub wake_latency_us: LatencyUs,
    /// From the state taken up to the torque's send returned.
    pub compute_us: LatencyUs,
    /// Of `compute_us`, from the torque computed to its send returned: the iceoryx2 delivery to
    /// every subscriber of `ctrl/torque`.
    pub publish_us: LatencyUs,
    /// From the I/O process publishing state k to this process publishing torque k.
    pub state_to_torque_us: LatencyUs,
    pub slack_min_us: f64,
    /// Heap allocations on the cycle thread after the warm-up, and over how many cycles.
    pub steady_state_allocations: u64,
    pub counted_cycles: u64,
    /// Connections to new subscribers that failed (the sample went to the others).
    pub connection_failures: u64,
    /// The longest `connect_new_subscribers` call (bounded by `[ipc].cycle_creation_timeout_ms`
    /// per broken subscriber) [µs].
    pub longest_connection_update_us: f64,
    /// States never computed (overwritten while the controller was late, or rejected); part of
    /// `deadline_misses`.
    pub skipped_cycles: u64,
    pub realtime_degraded: bool,
    pub debug_build: bool,
    /// `deltactl doctor`'s verdict on this machine at start (fast checks, no latency probe).
    pub machine_verdict: delta_doctor::Verdict,
    /// Names of the machine checks that were not ok.
    pub machine_issues: Vec<String>,
    /// The controlled stop's record, or why the process ended early.
    pub fault: Option<String>,
    /// The momentum observer's largest |r_i| per joint over the run [N·m], the margin to
    /// `[controller.collision].threshold_nm` (`null`: the observer is disabled).
    #[serde(default)]
    pub collision_peak_nm: Option<[f64; 3]>,
    /// The three latency distributions of the cycles after the warm-up, bucket by bucket, so
    /// that short runs can be pooled afterwards (`delta-rt-bench --interleave`).
    pub steady_state_histograms: SteadyStateHistograms,
}

/// Latency histograms recorded only once the warm-up is over (the allocation count's window).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SteadyStateHistograms {
    /// Computed cycles before the first one recorded here.
    pub warm_up_cycles: u64,
    pub wake_latency: HistogramRecord,
    pub compute: HistogramRecord,
    pub publish: HistogramRecord,
    pub state_to_torque: HistogramRecord,
}

/// What the summary needs from the process rather than from the cycle.
#[derive(Debug, Clone)]
pub struct RunFacts {
    /// The law's display name.
    pub controller: &'static str,
    pub profile: String,
    /// Heap allocations on the cycle thread in the steady state, and the cycles counted.
    pub steady_state_allocations: u64,
    pub counted_cycles: u64,
    pub connection_failures: u64,
    pub longest_connection_update_us: f64,
    pub realtime_degraded: bool,
    pub debug_build: bool,
    pub machine_verdict: delta_doctor::Verdict,
    pub machine_issues: Vec<String>,
    /// Why the process ended without a controlled stop (the I/O process died, lockstep timed
    /// out), if it did.
    pub stop_reason: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_reads_back() {
        let mut h = delta_rt_support::Histogram::new();
        h.record(12_345);
        h.record(678);
        let record = h.to_record();
        let latency = LatencyUs {
            p50: 1.5,
            p99: 7.25,
            max: 12.345,
        };
        let summary = Summary {
            controller: "ABF-NTSMC".into(),
            profile: "recommended".into(),
            clock: ClockMode::Lockstep,
            cycles: 20_000,
            rms_error_rad: [1e-4, 2e-4, 3e-4],
            max_error_rad: [1e-3, 2e-3, 3e-3],
            rms_torque_nm: [1.0, 2.0, 3.0],
            deadline_misses: 1,
            hold_cycles: 2,
            rejected_states: 3,
            rejected_chunks: 4,
            refused_streams: 5,
            handovers: 6,
            freezes: 7,
            frozen_cycles: 8,
            wake_latency_us: latency,
            compute_us: latency,
            publish_us: latency,
            state_to_torque_us: latency,
            slack_min_us: 100.5,
            steady_state_allocations: 0,
            counted_cycles: 19_000,
            connection_failures: 9,
            longest_connection_update_us: 47.5,
            skipped_cycles: 10,
            realtime_degraded: true,
            debug_build: false,
            machine_verdict: delta_doctor::Verdict::Degraded,
            machine_issues: vec!["cpu governor".into()],
            fault: Some("watchdog".into()),
            collision_peak_nm: Some([0.5, 1.25, 2.0]),
            steady_state_histograms: SteadyStateHistograms {
                warm_up_cycles: 1000,
                wake_latency: record.clone(),
                compute: record.clone(),
                publish: record.clone(),
                state_to_torque: record,
            },
        };
        let text = serde_json::to_string(&summary).unwrap();
        assert!(text.contains(r#""clock":"lockstep""#), "{text}");
        assert_eq!(serde_json::from_str::<Summary>(&text).unwrap(), summary);
    }
}
