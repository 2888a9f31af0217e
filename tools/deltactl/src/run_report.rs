//! What `deltactl run --json` prints, as a type that programs reading the report (rt-bench, the
//! tests) deserialize instead of looking fields up by name.

use delta_service::LatencyUs;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// `deltactl run --json`. Printed for every run that started, whichever process died: what a
/// process that ended early could not report is `null`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunReport {
    pub controller: String,
    pub profile: String,
    pub scenario: String,
    /// The trajectory run (`null` for a job).
    pub trajectory: Option<String>,
    pub clock: String,
    pub cycles: Option<u64>,
    pub rms_error_rad: Option<[f64; 3]>,
    pub max_error_rad: Option<[f64; 3]>,
    pub rms_torque_nm: Option<[f64; 3]>,
    pub deadline_misses: Option<u64>,
    pub late_torque_cycles: Option<u64>,
    /// The I/O watchdog tripped (zero torque, brakes in): the rest of the run did not track.
    pub watchdog_tripped: bool,
    pub faults: Vec<String>,
    pub wake_latency_us: Option<LatencyUs>,
    pub compute_us: Option<LatencyUs>,
    /// Of `compute_us`, the torque's send (the delivery to every subscriber).
    pub publish_us: Option<LatencyUs>,
    pub steady_state_allocations: Allocations,
    /// The cell process whose death or failure ended the run (`null`: none did).
    pub failed_process: Option<String>,
    /// How every process of the cell ended.
    pub processes: Vec<ProcessEnd>,
    /// Planners that died and were started again while the controller held the robot.
    pub planner_restarts: u32,
    /// Observers (the logger) that died; the run went on without them.
    pub observer_failures: Vec<ProcessEnd>,
    /// Outputs a process could not write (a full disk): what, where, why. The figures they held
    /// reached the report all the same when the process sent them (its summary).
    pub not_written: Vec<NotWrittenReport>,
    pub out_dir: PathBuf,
    /// The logger's MCAP files (none with `--no-log`) and the cycles it may have lost.
    pub log_files: Vec<PathBuf>,
    pub log_gaps: Option<u64>,
    /// With `--job`: what the run's own job did until a swap replaced it, measured from the
    /// controller's trace (`null` without the trace, when the controller died); `jobs[0]`.
    pub job: Option<JobRunReport>,
    /// Every job the run executed, in order: its own, then each job a swap started, each measured
    /// on its own part of the trace (from its motion's start to the next take-over).
    pub jobs: Vec<JobRunReport>,
    /// With a conveyor `--job`: the items and how the robot rode with the belt (`null`
    /// otherwise).
    pub conveyor: Option<ConveyorRunReport>,
    /// The swaps the run saw (`deltactl swap-planner`, the bridge's jobs), in order.
    pub swaps: Vec<SwapReport>,
    /// What dead processes (of an earlier run, killed) had left in the cell's iceoryx2 world,
    /// removed before this run started.
    pub removed_dead_nodes: Vec<delta_service::RemovedNode>,
}

/// Heap allocations after the warm-up, as the controller's and the I/O process's summaries
/// report them (`null`: that process wrote no summary).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Allocations {
    pub controller: Option<u64>,
    pub sim_io: Option<u64>,
}

/// The `job` object of `deltactl run --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobRunReport {
    pub name: String,
    /// Arrivals back at the first station.
    pub cycles_completed: u64,
    /// Mean time between two arrivals at the same station [s] (`null`: no station was reached
    /// twice).
    pub cycle_time_s: Option<f64>,
    /// The stations, in the job's order.
    pub stations: Vec<String>,
    /// Per station: the largest distance between the measured platform and the station at an
    /// arrival [mm] (`null`: never reached).
    pub station_error_mm: Vec<Option<f64>>,
    /// Per station: how many arrivals the trace shows.
    pub arrivals: Vec<u64>,
}

/// A planner swapped in while the run went on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SwapReport {
    /// The first cycle the successor published: the controller followed it from there.
    pub cycle: u64,
    /// The successor's motion (`job:<name>` or a trajectory).
    pub to: String,
    /// How it started (`take-over`, `continue`).
    pub start: String,
    /// Its transition from the running stream into its motion [s] (0: none).
    pub transition_s: f64,
    /// The largest torque step of one joint from the cycle before the take-over to the
    /// motion's start [N·m].
    pub max_torque_step_nm: f64,
}

/// How one process ended.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProcessEnd {
    pub process: String,
    /// "exit code N", "signal N (NAME)", or "still running" (killed at the end of the grace).
    pub ended: String,
}

/// An output a process could not write.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NotWrittenReport {
    pub process: String,
    /// "the summary", "the torque trace".
    pub what: String,
    pub path: PathBuf,
    pub error: String,
}

/// The `conveyor` object of `deltactl run --json`: the account of the items (from the planner's
/// summary, through the last cycle it planned) and the tracking on the belt (from the controller's
/// trace: the measured platform against the reference the controller moved with the belt's
/// measured count, over every cycle the TCP rode with the belt, descent, grip and lift).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConveyorRunReport {
    pub items_seen: u64,
    /// Bad detections refused by the queue; never seen as items.
    pub items_refused: u64,
    pub items_picked: u64,
    pub items_passed: u64,
    /// Queued, or being picked, when the run ended: `items_seen = picked + passed + pending`.
    pub items_pending: u64,
    pub picks_per_min: f64,
    /// The largest and the RMS distance from the TCP to its place on the item while riding [mm]
    /// (`null`: no ride in the trace).
    pub ride_error_mm_max: Option<f64>,
    pub ride_error_mm_rms: Option<f64>,
    /// The largest of that distance while the gripper is on the item [mm].
    pub grip_error_mm_max: Option<f64>,
}
