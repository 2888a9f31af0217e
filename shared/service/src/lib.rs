//! What every delta-rt process shares: the common command-line options, the cell configuration
//! with its overrides, the iceoryx2 configuration and node, orderly shutdown on SIGINT/SIGTERM,
//! and the JSON summary a process writes when it ends.

pub mod command_line;
pub mod loan_ahead;
pub mod node;
pub mod outputs;
pub mod port;
pub mod steady;
pub mod wire;
pub use command_line::{CommandLine, ServiceArgs};
pub use loan_ahead::LoanAhead;
pub use node::{DeadNodeCleanup, NodeError, RemovedNode, create_node, remove_dead_nodes};
pub use outputs::{EXIT_NOT_WRITTEN, NotWritten, write_summary};
pub use port::{AtService, PortError, PortFailure};
pub use steady::{AllocationWindow, WARM_UP_CYCLES};

use clap::Args;
use delta_config::{CellConfig, ConfigError, RealtimePlacement, RealtimeRequirement};
pub use delta_protocol::Role;
use delta_protocol::services::IpcNode;
use delta_protocol::{CellName, CellNameError, IpcConfigError};
use delta_rt_support::{RealtimeConfig, Requirement};
use iceoryx2::config::Config;
use iceoryx2::prelude::SignalHandlingMode;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::PathBuf;
use thiserror::Error;

/// Options every process takes. `deltactl run` passes the same ones to each process of a cell.
#[derive(Args, Debug, Clone, Default, PartialEq)]
pub struct CommonArgs {
    /// Cell configuration file (default: config/delta-rt.toml of the checkout, or $DELTA_RT_CONFIG).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override [cell].name: the cell whose services to use.
    #[arg(long, value_name = "NAME")]
    pub cell: Option<String>,
    /// Override [ipc].root_path (an absolute directory ending in '/').
    #[arg(long, value_name = "DIR")]
    pub ipc_root: Option<PathBuf>,
    /// Override [ipc].prefix (tests give every run its own).
    #[arg(long, value_name = "PREFIX")]
    pub ipc_prefix: Option<String>,
    /// Write this process's summary as JSON to FILE when it ends.
    #[arg(long, value_name = "FILE")]
    pub summary: Option<PathBuf>,
}

impl CommonArgs {
    /// Options with a value in each, the summary at `runs/x/<binary>.json`: what the services'
    /// command-line round-trip tests start from.
    #[doc(hidden)]
    pub fn example(binary: &str) -> CommonArgs {
        CommonArgs {
            config: Some("/etc/delta-rt/delta-rt.toml".into()),
            cell: Some("east".into()),
            ipc_root: Some("/run/delta-rt/".into()),
            ipc_prefix: Some("t1_".into()),
            summary: Some(format!("runs/x/{binary}.json").into()),
        }
    }
}

impl CommonArgs {
    /// Appends these options to `line` as a process parses them back.
    pub fn push_to(&self, line: &mut CommandLine) {
        line.option("--config", self.config.as_ref())
            .option("--ipc-root", self.ipc_root.as_ref())
            .option("--ipc-prefix", self.ipc_prefix.as_ref())
            .option("--cell", self.cell.as_ref())
            .option("--summary", self.summary.as_ref());
    }
}

#[derive(Debug, Error)]
pub enum ServiceError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("--cell: {0}")]
    CellName(#[from] CellNameError),
    #[error("iceoryx2 configuration: {0}")]
    Ipc(#[from] IpcConfigError),
    #[error(transparent)]
    Node(#[from] NodeError),
    #[error("cannot install the SIGINT/SIGTERM handler: {0}")]
    Signals(std::io::Error),
    #[error("--rate {0}: allowed 100 <= rate <= 100000 Hz")]
    Rate(f64),
    #[error("cannot list the cell's iceoryx2 nodes: {0}")]
    NodeList(#[from] iceoryx2::node::NodeListFailure),
}

/// A process's view of its cell: the validated configuration with the command-line overrides
/// applied, the cell name and the iceoryx2 configuration.
pub struct Cell {
    pub config: CellConfig,
    pub config_path: PathBuf,
    pub name: CellName,
    pub ipc: Config,
}

/// Lowest and highest cycle rate a process accepts with `--rate` [Hz].
pub const RATE_RANGE_HZ: (f64, f64) = (100.0, 100_000.0);

impl Cell {
    /// The cycle period: from `--rate HZ` when given (checked against [`RATE_RANGE_HZ`]), else
    /// `[cell].control_period_s`.
    pub fn period_s(&self, rate_hz: Option<f64>) -> Result<f64, ServiceError> {
        let (lo, hi) = RATE_RANGE_HZ;
        match rate_hz {
            None => Ok(self.config.cell.control_period_s),
            Some(hz) if hz.is_finite() && (lo..=hi).contains(&hz) => Ok(1.0 / hz),
            Some(hz) => Err(ServiceError::Rate(hz)),
        }
    }

    /// Loads the configuration, applies the overrides, prepares the iceoryx2 root directory (0700)
    /// and installs the shutdown handler.
    pub fn open(args: &CommonArgs) -> Result<Cell, ServiceError> {
        let config_path = args.config.clone().unwrap_or_else(CellConfig::default_path);
        let mut config = CellConfig::load(&config_path)?;
        if let Some(cell) = &args.cell {
            config.cell.name = cell.clone();
        }
        if let Some(root) = &args.ipc_root {
            config.runtime.ipc.root_path = root.clone();
        }
        if let Some(prefix) = &args.ipc_prefix {
            config.runtime.ipc.prefix = prefix.clone();
        }
        // The overrides go through the same checks as the file.
        config.validate(&config_path)?;
        let name = CellName::new(&config.cell.name)?;
        delta_protocol::ipc_config::prepare_root_dir(&config.runtime.ipc.root_path)?;
        let ipc =
            delta_protocol::ipc_config(&config.runtime.ipc.root_path, &config.runtime.ipc.prefix)?;
        delta_rt_support::shutdown::install().map_err(ServiceError::Signals)?;
        Ok(Cell {
            config,
            config_path,
            name,
            ipc,
        })
    }

    /// This process's iceoryx2 node, with [`Cell::node_config`]. Signals are handled by
    /// [`delta_rt_support::shutdown`], not by iceoryx2, so every loop sees the same flag.
    pub fn node(&self, role: Role) -> Result<IpcNode, ServiceError> {
        let name = self.name.node_name(role);
        Ok(create_node(
            &name,
            &self.node_config(role),
            SignalHandlingMode::Disabled,
        )?)
    }

    /// The nodes of this cell (named `<role>.<cell>`), alive or dead, each with its role. A
    /// node iceoryx2 cannot name (its details are gone) belongs to no cell that could be told;
    /// [`remove_dead_nodes`] removes it when it is dead.
    pub fn nodes(&self) -> Result<Vec<NodeEntry>, ServiceError> {
        Ok(list_nodes(&self.ipc)?
            .into_iter()
            .filter_map(|mut n| {
                n.role = Some(self.name.role_of(&n.name)?.to_string());
                Some(n)
            })
            .collect())
    }

    /// The iceoryx2 configuration of `role`'s node: the cell's, and for a process that
    /// [`Role::runs_the_cycle`] a creation timeout of `[ipc].cycle_creation_timeout_ms`. iceoryx2 reads its
    /// `global.creation_timeout` from the node's configuration wherever it waits for a peer's
    /// half-created resource (a service's static and dynamic config, the port-to-port
    /// connection a publisher opens in `update_connections`); its default of 500 ms would stall
    /// a cycle that long for every subscriber killed while connecting.
    pub fn node_config(&self, role: Role) -> Config {
        let mut ipc = self.ipc.clone();
        if role.runs_the_cycle() {
            ipc.global.creation_timeout = std::time::Duration::from_millis(u64::from(
                self.config.runtime.ipc.cycle_creation_timeout_ms,
            ));
        }
        ipc
    }
}

/// The real-time setup a placement from the configuration asks for. `lockstep` runs skip it:
/// nothing there depends on wall time, and pinning two processes to one core would serialise them.
pub fn realtime_config(placement: &RealtimePlacement, lockstep: bool) -> RealtimeConfig {
    if lockstep {
        return RealtimeConfig::NONE;
    }
    RealtimeConfig {
        core: Some(placement.core),
        fifo_priority: Some(placement.fifo_priority),
        reset_on_fork: true,
        lock_memory: true,
        prefault_stack_bytes: 256 * 1024,
        requirement: match placement.realtime {
            RealtimeRequirement::Required => Requirement::Required,
            RealtimeRequirement::BestEffort => Requirement::BestEffort,
        },
    }
}

/// Logs to stderr, filtered by `DELTA_LOG` (default `info`). iceoryx2's own log is limited to
/// errors (`IOX2_LOG_LEVEL` overrides): its warnings print whole port structures, and formatting
/// them would allocate inside a cycle. Also takes the pipe of the process that started this one
/// ([`outputs::claim`]).
pub fn init_tracing() {
    outputs::claim();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    delta_rt_support::log::init_stderr("info");
}

/// A process's exit status from the result of its `run`: success, or the error with its causes
/// ([`delta_rt_support::log::error_line`]) on stderr after the process's name, and failure
/// ([`EXIT_NOT_WRITTEN`] when the error is only an output that could not be written).
pub fn exit_code<E: AsRef<dyn std::error::Error + Send + Sync + 'static>>(
    process: &str,
    result: Result<(), E>,
) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            let line = delta_rt_support::log::error_line(e.as_ref());
            // A full disk may refuse the log too: that must not stop the exit.
            let _ = writeln!(std::io::stderr(), "{process}: {line}");
            match outputs::is_not_written(e.as_ref()) {
                true => std::process::ExitCode::from(EXIT_NOT_WRITTEN),
                false => std::process::ExitCode::FAILURE,
            }
        }
    }
}

/// Latency figures of one histogram in µs, as the summaries print them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LatencyUs {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl From<delta_rt_support::Summary> for LatencyUs {
    fn from(s: delta_rt_support::Summary) -> Self {
        let us = |ns: u64| ns as f64 / 1000.0;
        LatencyUs {
            p50: us(s.p50),
            p99: us(s.p99),
            max: us(s.max),
        }
    }
}

/// The steady-state wake-up of an I/O process's clock thread (sim-io, ethercat-io): the
/// histogram of the cycles after the warm-up and the CLOCK_MONOTONIC span they cover. Recording
/// is allocation-free; [`ClockSteadyState::finish`] makes the summary's `steady_state_histograms`,
/// which a measurement beside the cell cuts its own samples to (`delta-rt-bench interleave`).
pub struct ClockSteadyState {
    warm_up_cycles: u64,
    from_ns: Option<u64>,
    wake: delta_rt_support::Histogram,
}

/// [`ClockSteadyState`] as the summaries write it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClockSteadyStateSummary {
    /// Clock cycles before the first one recorded.
    pub warm_up_cycles: u64,
    /// When the recording began and when it ended [ns, CLOCK_MONOTONIC]; both 0 when the clock
    /// never got past the warm-up.
    pub from_ns: u64,
    pub until_ns: u64,
    pub wake_latency: delta_rt_support::HistogramRecord,
}

impl ClockSteadyState {
    pub const fn new(warm_up_cycles: u64) -> Self {
        Self {
            warm_up_cycles,
            from_ns: None,
            wake: delta_rt_support::Histogram::new(),
        }
    }

    /// The warm-up is over: wake-ups recorded from now on count.
    pub fn start(&mut self) {
        self.from_ns = Some(delta_rt_support::monotonic_ns());
    }

    /// Records a wake-up once [`ClockSteadyState::start`] was called.
    pub fn record(&mut self, wake_latency_ns: u64) {
        if self.from_ns.is_some() {
            self.wake.record(wake_latency_ns);
        }
    }

    /// Ends the span now.
    pub fn finish(&self) -> ClockSteadyStateSummary {
        ClockSteadyStateSummary {
            warm_up_cycles: self.warm_up_cycles,
            from_ns: self.from_ns.unwrap_or(0),
            until_ns: self.from_ns.map_or(0, |_| delta_rt_support::monotonic_ns()),
            wake_latency: self.wake.to_record(),
        }
    }
}

/// Loans a sample, writes `value` and sends it: the one way every process publishes (no heap
/// allocation with the pinned iceoryx2).
///
/// iceoryx2 connects to subscribers that appeared since the last call inside `send()`. With
/// [`count_failed_connections`] as the publisher's degradation handler, a connection that fails
/// there (a subscriber killed while it was being created) is counted and the sample goes to
/// every other subscriber in the same call: a broken observer never costs the cell a torque or a
/// state.
pub fn publish<T: std::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend>(
    publisher: &iceoryx2::port::publisher::Publisher<iceoryx2::prelude::ipc::Service, T, ()>,
    value: &T,
) -> Result<(), PortFailure> {
    let sample = publisher.loan_uninit()?;
    sample.write_payload(*value).send()?;
    Ok(())
}

/// The degradation handler of every publisher of a cycle process
/// (`publisher_builder().set_degradation_handler(count_failed_connections)`): a connection to a
/// new subscriber that could not be made is counted ([`connection_failures`]) and otherwise
/// ignored, so `send()` and `update_connections()` go on with the other subscribers; iceoryx2
/// tries that subscriber again when the subscriber list next changes. iceoryx2's default handler
/// only logs a warning, which the project's error-only iceoryx2 log drops. A corrupted
/// connection keeps that default.
pub fn count_failed_connections(
    cause: iceoryx2::port::DegradationCause,
    _info: &iceoryx2::port::DegradationInfo,
) -> iceoryx2::port::DegradationAction {
    match cause {
        iceoryx2::port::DegradationCause::FailedToEstablishConnection => {
            CONNECTION_FAILURES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            iceoryx2::port::DegradationAction::Ignore
        }
        iceoryx2::port::DegradationCause::ConnectionCorrupted => {
            iceoryx2::port::DegradationAction::Warn
        }
    }
}

static CONNECTION_FAILURES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Connections to new subscribers that failed in this process ([`count_failed_connections`]).
pub fn connection_failures() -> u64 {
    CONNECTION_FAILURES.load(std::sync::atomic::Ordering::Relaxed)
}

/// Connects `publisher` to subscribers that attached since its last send, now rather than in its
/// next `send()`. iceoryx2 connects lazily, and one connection took 47–125 µs with up to 53
/// allocations here: a cycle process calls this in its slack, after the cycle's sends, so a live
/// attach lands there instead of between a state and its torque. Costs one shared-memory counter
/// comparison when nothing changed.
///
/// A subscriber killed while connecting leaves its connection segment half-created; opening it
/// gives up after the node's creation timeout (`[ipc].cycle_creation_timeout_ms` for a cycle
/// process) and the publisher's [`count_failed_connections`] counts it. The longest call is kept
/// ([`longest_connection_update_us`]).
pub fn connect_new_subscribers<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
    publisher: &iceoryx2::port::publisher::Publisher<iceoryx2::prelude::ipc::Service, T, ()>,
) {
    use iceoryx2::port::update_connections::UpdateConnections;
    let start_ns = delta_rt_support::monotonic_ns();
    // A failed connection is the degradation handler's to count; with it (or iceoryx2's
    // default) `update_connections` reports no error.
    let _ = publisher.update_connections();
    let took_ns = delta_rt_support::monotonic_ns().saturating_sub(start_ns);
    LONGEST_CONNECTION_UPDATE_NS.fetch_max(took_ns, std::sync::atomic::Ordering::Relaxed);
}

static LONGEST_CONNECTION_UPDATE_NS: std::sync::atomic::AtomicU64 =
    std::sync::atomic::AtomicU64::new(0);

/// The longest [`connect_new_subscribers`] call of this process so far [µs].
pub fn longest_connection_update_us() -> f64 {
    LONGEST_CONNECTION_UPDATE_NS.load(std::sync::atomic::Ordering::Relaxed) as f64 / 1000.0
}

/// Waits up to `timeout` for the next event on `listener`, without allocating.
///
/// iceoryx2 0.9.3's own `Listener::timed_wait_one` formats an error-context string on every call
/// (one heap allocation per wait, measured by the controller's allocation count), so the wait is
/// done here: `ppoll` on the listener's socket with nanosecond timeout, then a non-blocking
/// `try_wait_one`.
pub fn wait_event(
    listener: &iceoryx2::port::listener::Listener<iceoryx2::prelude::ipc::Service>,
    timeout: std::time::Duration,
) -> Result<Option<iceoryx2::prelude::EventId>, PortFailure> {
    use iceoryx2::prelude::FileDescriptorBased;
    let take = || listener.try_wait_one().map_err(PortFailure::from);
    if let Some(id) = take()? {
        return Ok(Some(id));
    }
    // SAFETY: the descriptor is only read for the duration of this call, while `listener` (its
    // owner) is borrowed, so it stays open; it is never stored or closed here.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
    };
    // SAFETY: `pfd` and `ts` are valid for the call; one descriptor is passed; a null signal
    // mask keeps the thread's mask.
    let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    if rc < 0 {
        let err = std::io::Error::last_os_error();
        if err.kind() == std::io::ErrorKind::Interrupted {
            return Ok(None);
        }
        return Err(PortFailure::Poll(err.raw_os_error().unwrap_or(0)));
    }
    if rc == 0 {
        return Ok(None);
    }
    take()
}

/// Whether an iceoryx2 node's process is there, as `Node::list` tells it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeLiveness {
    Alive,
    /// Killed without cleaning up: its resources are still in the iceoryx2 world.
    Dead,
    /// Its details cannot be read (another user's node).
    Inaccessible,
    /// Half created or half removed.
    Undefined,
}

impl NodeLiveness {
    /// The name in JSON and on the screen.
    pub fn name(self) -> &'static str {
        match self {
            NodeLiveness::Alive => "alive",
            NodeLiveness::Dead => "dead",
            NodeLiveness::Inaccessible => "inaccessible",
            NodeLiveness::Undefined => "undefined",
        }
    }
}

impl std::fmt::Display for NodeLiveness {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One iceoryx2 node of the cell's iceoryx2 world, as `Node::list` sees it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct NodeEntry {
    /// Node name, `<role>.<cell>` for delta-rt processes.
    pub name: String,
    /// The process's role in the cell (`controller`, `planner`, ...), from [`Cell::nodes`];
    /// `None` from [`list_nodes`], which knows no cell.
    pub role: Option<String>,
    pub pid: i32,
    pub state: NodeLiveness,
}

/// Lists the nodes of the iceoryx2 world `ipc` (root path + prefix).
pub fn list_nodes(ipc: &Config) -> Result<Vec<NodeEntry>, ServiceError> {
    use iceoryx2::node::{NodeState, NodeView};
    use iceoryx2::prelude::{CallbackProgression, Node, ipc::Service};
    let mut out = Vec::new();
    let entry = |view: &dyn NodeView, state| NodeEntry {
        name: view
            .details()
            .as_ref()
            .map(|d| d.name().to_string())
            .unwrap_or_default(),
        role: None,
        pid: view.id().pid().value(),
        state,
    };
    Node::<Service>::list(ipc, |node| {
        match &node {
            NodeState::Alive(v) => out.push(entry(v, NodeLiveness::Alive)),
            NodeState::Dead(v) => out.push(entry(v, NodeLiveness::Dead)),
            NodeState::Inaccessible(id) => out.push(NodeEntry {
                name: String::new(),
                role: None,
                pid: id.pid().value(),
                state: NodeLiveness::Inaccessible,
            }),
            NodeState::Undefined(id) => out.push(NodeEntry {
                name: String::new(),
                role: None,
                pid: id.pid().value(),
                state: NodeLiveness::Undefined,
            }),
        }
        CallbackProgression::Continue
    })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn only_cycle_processes_get_the_short_creation_timeout() {
        let config_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/delta-rt.toml");
        let mut config = CellConfig::load(&config_path).unwrap();
        config.runtime.ipc.cycle_creation_timeout_ms = 7;
        let cell = Cell {
            ipc: delta_protocol::ipc_config(&config.runtime.ipc.root_path, "svc_test_").unwrap(),
            config,
            config_path,
            name: CellName::new("cell0").unwrap(),
        };
        let timeout = |role| cell.node_config(role).global.creation_timeout;
        for role in [Role::Controller, Role::SimIo, Role::EthercatIo] {
            assert_eq!(
                timeout(role),
                std::time::Duration::from_millis(7),
                "{role:?}"
            );
        }
        let iceoryx2_default = Config::default().global.creation_timeout;
        for role in [Role::Planner, Role::Logger, Role::Monitor, Role::Status] {
            assert_eq!(timeout(role), iceoryx2_default, "{role:?}");
        }
        assert_eq!(
            cell.node_config(Role::Controller).global.prefix,
            cell.ipc.global.prefix
        );
    }

    #[test]
    fn the_clock_steady_state_counts_only_after_its_start() {
        let mut steady = ClockSteadyState::new(1000);
        steady.record(5_000);
        let before = steady.finish();
        assert_eq!(
            (before.from_ns, before.until_ns, before.wake_latency.count),
            (0, 0, 0)
        );
        steady.start();
        steady.record(7_000);
        steady.record(9_000);
        let s = steady.finish();
        assert!(s.from_ns > 0 && s.until_ns >= s.from_ns, "{s:?}");
        let h = delta_rt_support::Histogram::from_record(&s.wake_latency).unwrap();
        assert_eq!((h.count(), h.min(), h.max()), (2, Some(7_000), Some(9_000)));
        assert_eq!(s.warm_up_cycles, 1000);
    }
}
