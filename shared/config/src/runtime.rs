//! `[ipc]`, `[controller]`, `[io]`, `[planner]` and `[logger]`: how the processes of a cell run.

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
    /// How long the iceoryx2 node of a cycle process (controller, sim-io, ethercat-io) waits for
    /// a peer's half-created resource before giving up on it [ms]: a service another process is
    /// creating, a subscriber's connection segment. A peer killed while creating one costs the
    /// cycle at most this long once, as a failed connection. The other processes keep iceoryx2's
    /// own 500 ms.
    pub cycle_creation_timeout_ms: u32,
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum WakeMode {
    /// Sleep on the I/O process's event (a Unix datagram wake-up, tens of µs on a stock kernel).
    Event,
    /// Busy-poll the state subscriber on the pinned core: lowest latency, one core fully used.
    Spin,
}

impl WakeMode {
    /// The name on command lines and in the config (`event`, `spin`).
    pub fn cli_name(self) -> &'static str {
        match self {
            WakeMode::Event => "event",
            WakeMode::Spin => "spin",
        }
    }
}

/// How a cell keeps time: the one enum every command line names the clock with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ClockMode {
    /// Absolute-deadline cycles on CLOCK_MONOTONIC.
    Realtime,
    /// Each cycle steps only once its torque has arrived: reproduces the offline simulation bit
    /// for bit (simulated drives only).
    Lockstep,
}

impl ClockMode {
    /// The name on command lines and in summaries (`realtime`, `lockstep`).
    pub fn cli_name(self) -> &'static str {
        match self {
            ClockMode::Realtime => "realtime",
            ClockMode::Lockstep => "lockstep",
        }
    }
}

/// Which drives a cell's I/O process serves: the one enum every command line names them with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum IoBackend {
    /// `delta-sim-io`: the plant of CONTROL.md §3.2 in place of the drives.
    Sim,
    /// `delta-ethercat-io`: CiA 402 drives on an EtherCAT segment.
    Ethercat,
}

impl IoBackend {
    /// The I/O process's short name in reports and faults (`sim-io`, `ethercat-io`).
    pub fn process_name(self) -> &'static str {
        match self {
            IoBackend::Sim => "sim-io",
            IoBackend::Ethercat => "ethercat-io",
        }
    }
}

/// `[controller]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    #[serde(flatten)]
    pub placement: RealtimePlacement,
    /// `event` or `spin`.
    pub wake: WakeMode,
    /// `spin` only: sleep until this long before the next state is due, then busy-poll [µs];
    /// 0 busy-polls the whole cycle.
    pub spin_lead_us: u32,
    /// Consecutive deadline misses that end in a controlled stop; 0 counts them and never stops.
    pub max_consecutive_misses: u32,
    /// No fresh state for this long: stop commanding and report stale state [s].
    pub stale_state_timeout_s: f64,
    /// Deceleration bringing the reference to rest when the setpoints run out [rad/s²].
    pub hold_deceleration_radps2: f64,
    /// Largest position jump accepted when a new planner's stream starts [rad].
    pub continuity_position_rad: f64,
    /// Largest velocity jump accepted when a new planner's stream starts [rad/s].
    pub continuity_velocity_radps: f64,
    /// Invalid state samples or setpoint chunks in a row that end in a controlled stop.
    pub max_consecutive_bad_samples: u32,
    /// Cycles in a row with a saturated torque command that end in a controlled stop.
    pub max_saturated_cycles: u32,
    /// `[controller.collision]`: the momentum observer's collision stop.
    pub collision: CollisionSection,
}

/// `[controller.collision]`: a generalised-momentum observer on the controller's model, whose
/// residual r estimates the joint torque the model does not explain (a collision, but also
/// friction, an unknown payload, any model error). |r_i| above `threshold_nm[i]` is a controlled
/// stop with `Collision`. Not a safety function.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionSection {
    pub enabled: bool,
    /// K_O: the residual follows the unexplained torque as a first-order lag of this bandwidth
    /// [1/s] (time constant 1/K_O).
    pub observer_gain_per_s: f64,
    /// Per joint: the |r_i| that stops the controller [N·m].
    pub threshold_nm: [f64; 3],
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
    /// Default limits of a pick-and-place job (a job file's `[job.limits]` overrides each).
    #[serde(flatten)]
    pub limits: PlannerLimits,
}

/// The limits a pick-and-place job is timed within: `[planner]` of the cell configuration holds
/// the defaults, `[job.limits]` of a job file overrides them key by key. The ranges are
/// [`PlannerLimits::RANGES`]; [`PlannerLimits::validate`] checks them for both files.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerLimits {
    /// Highest platform (TCP) speed along the path [m/s].
    pub tcp_speed_mps: f64,
    /// Highest magnitude of the platform acceleration vector, tangential and centripetal [m/s²].
    pub tcp_accel_mps2: f64,
    /// Highest magnitude of the platform jerk vector [m/s³].
    pub tcp_jerk_mps3: f64,
    /// Planned joint torque at most this share of `[cell].torque_limit_nm` (the rest is the
    /// controller's margin for disturbances and model error) [-].
    pub torque_fraction: f64,
}

impl PlannerLimits {
    /// The shipped defaults.
    pub const SHIPPED: PlannerLimits = PlannerLimits {
        tcp_speed_mps: 4.0,
        tcp_accel_mps2: 50.0,
        tcp_jerk_mps3: 2000.0,
        torque_fraction: 0.8,
    };

    /// Each key with its allowed range `lo < value <= hi`.
    pub const RANGES: [(&'static str, f64, f64); 4] = [
        ("tcp_speed_mps", 0.0, 20.0),
        ("tcp_accel_mps2", 0.0, 1000.0),
        ("tcp_jerk_mps3", 0.0, 1.0e6),
        ("torque_fraction", 0.0, 1.0),
    ];

    /// The values in the order of [`PlannerLimits::RANGES`].
    pub fn values(&self) -> [f64; 4] {
        [
            self.tcp_speed_mps,
            self.tcp_accel_mps2,
            self.tcp_jerk_mps3,
            self.torque_fraction,
        ]
    }

    /// Checks every value against its range; `section` is the table the keys are in
    /// (`planner`, `job.limits`) and `file` the file the error names.
    pub fn validate(
        &self,
        section: &str,
        file: &std::path::Path,
    ) -> Result<(), crate::ConfigError> {
        for ((name, lo, hi), value) in Self::RANGES.iter().zip(self.values()) {
            if !(value.is_finite() && value > *lo && value <= *hi) {
                return Err(crate::ConfigError::Invalid {
                    file: file.to_path_buf(),
                    key: format!("{section}.{name}"),
                    value: crate::toml_float(value),
                    allowed: format!(
                        "{} < {name} <= {}",
                        crate::toml_float(*lo),
                        crate::toml_float(*hi)
                    ),
                });
            }
        }
        Ok(())
    }
}

/// How the logger compresses the chunks of its MCAP files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LogCompression {
    /// Zstandard (what Foxglove and PlotJuggler read; JSON shrinks about tenfold).
    Zstd,
    /// Uncompressed chunks.
    None,
}

/// What a local logger keeps (`[logger].mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LoggerMode {
    /// Every sample of every service, at full rate, in the continuous files.
    #[default]
    Continuous,
    /// A flight recorder: the last `flight_seconds` of every service at full rate in memory,
    /// written to a file of its own when the controller or the I/O reports a fault (or on
    /// `deltactl snapshot`), with `flight_seconds / 2` after it; the continuous files keep the
    /// `[logger.decimation]` of each service.
    Flight,
}

impl LoggerMode {
    /// The name in the configuration file.
    pub const fn name(self) -> &'static str {
        match self {
            LoggerMode::Continuous => "continuous",
            LoggerMode::Flight => "flight",
        }
    }
}

/// The shipped `logger.flight_seconds`.
pub const DEFAULT_FLIGHT_SECONDS: f64 = 10.0;

fn default_flight_seconds() -> f64 {
    DEFAULT_FLIGHT_SECONDS
}

/// The shipped `[logger.decimation]`: every per-cycle service at one in 20 (100 Hz at the shipped
/// 2 kHz: the statuses' counters, such as `deadline_misses`, are cumulative, so a trend loses no
/// count), every setpoint chunk (the reference path whole; a chunk is not a sample of a signal),
/// every detection and camera report (a few per second: each is an event, not a sample).
pub fn default_trend_decimation() -> crate::Decimation {
    use delta_protocol::registry;
    crate::decimation::decimation_table(&[
        (registry::IO_STATE.leaf, 20),
        (registry::CTRL_TORQUE.leaf, 20),
        (registry::PLAN_SETPOINTS.leaf, 1),
        (registry::CTRL_STATUS.leaf, 20),
        (registry::IO_STATUS.leaf, 20),
        (registry::VISION_ITEMS.leaf, 1),
        (registry::VISION_STATUS.leaf, 1),
    ])
}

/// `[logger]`: where and how `delta-logger` writes the cell's MCAP files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoggerSection {
    /// Directory of the MCAP files (a relative path is taken from the working directory).
    pub directory: PathBuf,
    /// Start a new file when the current one reaches this size [MiB]; 0: never.
    pub rotate_size_mib: u64,
    /// Start a new file after this long [s]; 0: never.
    pub rotate_interval_s: f64,
    /// Close a chunk (compress, write, index) at this much uncompressed data [KiB].
    pub chunk_size_kib: u64,
    /// Close a chunk at least this often [s]: a SIGKILL loses at most this much.
    pub flush_interval_s: f64,
    /// `zstd` or `none`.
    pub compression: LogCompression,
    /// How often the logger drains its subscribers [s].
    pub poll_interval_s: f64,
    /// Retention: the logger deletes its own oldest closed files so that they and the open one
    /// stay within this many MiB; 0: unbounded. Needs `rotate_size_mib`.
    #[serde(default)]
    pub max_total_mib: u64,
    /// Retention: the logger deletes its own files closed longer ago than this [h]; 0: kept
    /// forever. Needs `rotate_interval_s`.
    #[serde(default)]
    pub max_age_h: f64,
    /// The disk-full guard: before the free space of the log directory's filesystem would drop
    /// below this [MiB], the logger closes its file and stops writing until there is room again;
    /// 0: off.
    #[serde(default = "default_min_free_mib")]
    pub min_free_mib: u64,
    /// `continuous` (everything at full rate) or `flight` (a flight recorder plus a decimated
    /// continuous log).
    #[serde(default)]
    pub mode: LoggerMode,
    /// In `flight` mode: the seconds before a fault the snapshot holds at full rate [s]; it
    /// holds half as many after it.
    #[serde(default = "default_flight_seconds")]
    pub flight_seconds: f64,
    /// `[logger.decimation]`, in `flight` mode: what the continuous files keep of each service
    /// (the `[bridge.publish]` rule); a service not listed is only in the snapshots.
    #[serde(default = "default_trend_decimation")]
    pub decimation: crate::Decimation,
}

/// The shipped `logger.min_free_mib`: room left for the rest of the machine (journal, the other
/// processes' summaries and traces) when the log fills the disk.
pub const DEFAULT_MIN_FREE_MIB: u64 = 256;

fn default_min_free_mib() -> u64 {
    DEFAULT_MIN_FREE_MIB
}

/// Everything that says how the cell's processes run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RuntimeSections {
    pub ipc: IpcSection,
    pub controller: ControllerSection,
    pub io: IoSection,
    pub planner: PlannerSection,
    pub logger: LoggerSection,
}

impl RuntimeSections {
    /// The shipped defaults.
    pub fn shipped() -> Self {
        Self {
            ipc: IpcSection {
                root_path: PathBuf::from("/tmp/delta-rt/"),
                prefix: "delta_".into(),
                cycle_creation_timeout_ms: 5,
            },
            controller: ControllerSection {
                placement: RealtimePlacement {
                    core: 1,
                    fifo_priority: 80,
                    realtime: RealtimeRequirement::BestEffort,
                },
                wake: WakeMode::Event,
                spin_lead_us: 200,
                max_consecutive_misses: 0,
                stale_state_timeout_s: 0.05,
                hold_deceleration_radps2: 20.0,
                continuity_position_rad: 1e-3,
                continuity_velocity_radps: 1e-2,
                max_consecutive_bad_samples: 3,
                max_saturated_cycles: 100,
                collision: CollisionSection {
                    enabled: false,
                    observer_gain_per_s: 200.0,
                    threshold_nm: [5.0; 3],
                },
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
                limits: PlannerLimits::SHIPPED,
            },
            logger: LoggerSection {
                directory: PathBuf::from("runs/logs"),
                rotate_size_mib: 0,
                rotate_interval_s: 0.0,
                chunk_size_kib: 1024,
                flush_interval_s: 1.0,
                compression: LogCompression::Zstd,
                poll_interval_s: 0.001,
                max_total_mib: 0,
                max_age_h: 0.0,
                min_free_mib: DEFAULT_MIN_FREE_MIB,
                mode: LoggerMode::Continuous,
                flight_seconds: DEFAULT_FLIGHT_SECONDS,
                decimation: default_trend_decimation(),
            },
        }
    }
}
