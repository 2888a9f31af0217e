//! `[ipc]`, `[controller]`, `[io]` and `[planner]`: how the processes of a cell run.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// `[ipc]`: where iceoryx2 keeps its files. Never iceoryx2's defaults: the root path holds the
/// sockets and static service files and must be a private directory of the service user.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IpcSection {
    /// iceoryx2 root path (a 0700 directory of the cell's user, created if missing).
    pub root_path: PathBuf,
    /// Prefix of every shared-memory segment and file of the cell.
    pub prefix: String,
}

/// Whether the real-time setup (pinning, SCHED_FIFO, locked memory) must succeed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RealtimeRequirement {
    /// Refuse to start when a step is not permitted.
    Required,
    /// Warn loudly and run without the step.
    BestEffort,
}

/// Real-time placement of one process's cycle thread.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimePlacement {
    /// CPU core the cycle thread is pinned to.
    pub core: usize,
    /// SCHED_FIFO priority, 1..=99.
    pub fifo_priority: i32,
    /// `required` or `best-effort`.
    pub realtime: RealtimeRequirement,
}

/// How the controller learns that fresh state is there.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WakeMode {
    /// Sleep on the I/O process's event (a Unix datagram wake-up, tens of µs on a stock kernel).
    Event,
    /// Busy-poll the state subscriber on the pinned core: lowest latency, one core fully used.
    Spin,
}

/// `[controller]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    #[serde(flatten)]
    pub placement: RealtimePlacement,
    /// `event` or `spin`.
    pub wake: WakeMode,
    /// Consecutive deadline misses that end in a controlled stop; 0 counts them and never stops.
    pub max_consecutive_misses: u32,
    /// No fresh state for this long: stop commanding and report stale state [s].
    pub stale_state_timeout_s: f64,
}

/// `[io]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IoSection {
    #[serde(flatten)]
    pub placement: RealtimePlacement,
    /// No fresh torque for this long: zero torque and a latched fault [s].
    pub watchdog_s: f64,
    /// Lockstep clock: how long to wait for the torque of a cycle before failing [s].
    pub lockstep_timeout_s: f64,
}

/// `[planner]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerSection {
    /// How many cycles ahead of the current one setpoints are published.
    pub lookahead_cycles: u64,
}

/// Everything that says how the cell's processes run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RuntimeSections {
    pub ipc: IpcSection,
    pub controller: ControllerSection,
    pub io: IoSection,
    pub planner: PlannerSection,
}

impl RuntimeSections {
    /// The shipped defaults.
    pub fn shipped() -> Self {
        Self {
            ipc: IpcSection {
                root_path: PathBuf::from("/tmp/delta-rt/"),
                prefix: "delta_".into(),
            },
            controller: ControllerSection {
                placement: RealtimePlacement {
                    core: 1,
                    fifo_priority: 80,
                    realtime: RealtimeRequirement::BestEffort,
                },
                wake: WakeMode::Event,
                max_consecutive_misses: 0,
                stale_state_timeout_s: 0.05,
            },
            io: IoSection {
                placement: RealtimePlacement {
                    core: 0,
                    fifo_priority: 85,
                    realtime: RealtimeRequirement::BestEffort,
                },
                watchdog_s: 0.05,
                lockstep_timeout_s: 5.0,
            },
            planner: PlannerSection {
                lookahead_cycles: 200,
            },
        }
    }
}
