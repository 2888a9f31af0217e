//! What the monitor knows about a cell: the newest valid sample of every service, a short
//! history of the per-joint signals for the sparklines, and the controller's cycle timing over
//! a window of recent cycles. Pure data, no IPC: [`Model::snapshot`] turns it into the
//! [`Snapshot`] that the terminal UI draws and `--json` prints.

use delta_protocol::registry;
use delta_protocol::{
    CameraStatus, ControllerStatus, DetectedItem, FaultRecord, IoStatus, JointState, LoggerStatus,
    MachineVerdict, SetpointChunk, TorqueCommand,
};
use delta_service::NodeEntry;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

/// Controller cycles the timing statistics are taken over (~2 s at 2 kHz).
pub const TIMING_WINDOW: usize = 4096;
/// A service whose newest sample is older than this is stale.
pub const STALE_AFTER: Duration = Duration::from_secs(1);

/// One sample received from the cell.
#[derive(Debug, Clone)]
pub enum Sample {
    State(JointState),
    Torque(TorqueCommand),
    Setpoints(Box<SetpointChunk>),
    Controller(ControllerStatus),
    Io(IoStatus),
    Logger(LoggerStatus),
    Item(DetectedItem),
    Camera(CameraStatus),
}

impl Sample {
    /// The service leaf under `delta/<cell>/`.
    pub fn leaf(&self) -> &'static str {
        match self {
            Sample::State(_) => registry::IO_STATE.leaf,
            Sample::Torque(_) => registry::CTRL_TORQUE.leaf,
            Sample::Setpoints(_) => registry::PLAN_SETPOINTS.leaf,
            Sample::Controller(_) => registry::CTRL_STATUS.leaf,
            Sample::Io(_) => registry::IO_STATUS.leaf,
            Sample::Logger(_) => registry::LOG_STATUS.leaf,
            Sample::Item(_) => registry::VISION_ITEMS.leaf,
            Sample::Camera(_) => registry::VISION_STATUS.leaf,
        }
    }

    fn valid(&self) -> bool {
        match self {
            Sample::State(s) => s.validate().is_ok(),
            Sample::Torque(s) => s.validate().is_ok(),
            Sample::Setpoints(s) => s.validate().is_ok(),
            Sample::Controller(s) => s.validate().is_ok(),
            Sample::Io(s) => s.validate().is_ok(),
            Sample::Logger(s) => s.validate().is_ok(),
            Sample::Item(s) => s.validate().is_ok(),
            Sample::Camera(s) => s.validate().is_ok(),
        }
    }
}

/// Whether the cell is there.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CellState {
    /// Its processes are alive and its status samples are fresh.
    Running,
    /// Its processes are alive but no status sample for [`STALE_AFTER`] (a paused lockstep
    /// clock, a stopped controller, still attaching).
    Stale,
    /// None of its processes is alive: the monitor waits for the cell to come back.
    Absent,
}

impl CellState {
    pub fn text(self) -> &'static str {
        match self {
            CellState::Running => "running",
            CellState::Stale => "stale",
            CellState::Absent => "cell absent",
        }
    }
}

#[derive(Debug, Default)]
struct Counts {
    received: u64,
    invalid: u64,
    last: Option<Instant>,
}

/// Newest samples, histories and timing window.
#[derive(Debug)]
pub struct Model {
    history: usize,
    state: Option<JointState>,
    torque: Option<TorqueCommand>,
    setpoints: Option<SetpointChunk>,
    controller: Option<ControllerStatus>,
    io: Option<IoStatus>,
    loggers: BTreeMap<u64, LoggerStatus>,
    /// Per logger: when its count of flight-recorder snapshots last went up.
    snapshot_seen: BTreeMap<u64, Instant>,
    counts: BTreeMap<&'static str, Counts>,
    /// Per joint: error and torque, one point per [`Model::tick`].
    error_history: [VecDeque<f64>; 3],
    torque_history: [VecDeque<f64>; 3],
    /// Controller timing (wake, compute, slack) of the newest cycles.
    timing: VecDeque<(u64, u64, i64)>,
}

/// p50/p99/max of a window [µs].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub last: f64,
    pub p50: f64,
    pub p99: f64,
    pub min: f64,
    pub max: f64,
}

impl Stats {
    fn of(mut values: Vec<f64>, last: f64) -> Option<Stats> {
        if values.is_empty() {
            return None;
        }
        values.sort_by(f64::total_cmp);
        let at = |p: f64| values[((values.len() - 1) as f64 * p).round() as usize];
        Some(Stats {
            last,
            p50: at(0.5),
            p99: at(0.99),
            min: values[0],
            max: values[values.len() - 1],
        })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointView {
    pub joint: usize,
    /// Measured angle [rad] (`io/state`).
    pub q: Option<f64>,
    /// Reference [rad] (`ctrl/status`).
    pub q_d: Option<f64>,
    /// Tracking error q_d − q [rad] (`ctrl/status`).
    pub error: Option<f64>,
    /// Commanded torque [N m] (`ctrl/torque`).
    pub torque: Option<f64>,
    /// Sliding variable (`ctrl/status`).
    pub sliding: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerView {
    pub cycle: u64,
    pub epoch: String,
    pub law: String,
    pub mode: String,
    pub deadline_misses: u64,
    pub consecutive_misses: u32,
    pub b0: f64,
    pub b1: f64,
    /// Over the newest cycles received (at most [`TIMING_WINDOW`]) [µs].
    pub wake_latency_us: Option<Stats>,
    pub compute_us: Option<Stats>,
    pub slack_us: Option<Stats>,
    pub timing_cycles: usize,
    pub machine: String,
    pub fault: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerView {
    pub verdict: String,
    /// Epoch of the planner whose setpoints the controller buffers (0: none).
    pub epoch: String,
    /// First cycle not covered by buffered setpoints.
    pub setpoints_end: u64,
    /// Cycles of setpoints the controller holds ahead of its newest cycle.
    pub lead_cycles: i64,
    /// The newest chunk seen on `plan/setpoints`: its producer and cycles.
    pub last_chunk: Option<ChunkView>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChunkView {
    pub epoch: String,
    pub first_cycle: u64,
    pub count: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IoView {
    pub cycle: u64,
    pub epoch: String,
    pub clock: String,
    pub backend: String,
    pub bus_period_us: f64,
    pub watchdog: String,
    pub overruns: u64,
    pub bus_errors: u64,
    pub cycles_without_torque: u32,
    pub drives_enabled: u8,
    pub fault: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoggerView {
    pub epoch: String,
    pub state: String,
    pub pace: bool,
    pub files: u32,
    pub bytes_written: u64,
    /// Cycles the logger may have lost, all services.
    pub gaps: u64,
    /// Flight-recorder snapshots it has written (`[logger].mode = "flight"`).
    #[serde(default)]
    pub snapshots: u16,
    /// Since the monitor saw the newest one written [ms] (`None`: none while it watched).
    #[serde(default)]
    pub snapshot_age_ms: Option<u64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelView {
    pub received: u64,
    pub invalid: u64,
    /// Since the newest sample [ms] (`None`: nothing yet).
    pub age_ms: Option<u64>,
}

/// One picture of the cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    pub cell: String,
    pub state: CellState,
    /// Services the monitor is subscribed to.
    pub attached: Vec<String>,
    /// The cell's iceoryx2 nodes (not this monitor's).
    pub processes: Vec<NodeEntry>,
    pub joints: Vec<JointView>,
    pub controller: Option<ControllerView>,
    pub planner: Option<PlannerView>,
    pub io: Option<IoView>,
    pub loggers: Vec<LoggerView>,
    pub channels: BTreeMap<String, ChannelView>,
    /// Why a service could not be opened, if one could not.
    pub errors: Vec<String>,
}

/// The fault as one line, `None` for no fault.
pub fn fault_text(f: &FaultRecord) -> Option<String> {
    f.is_fault().then(|| f.to_string())
}

fn name<T: std::fmt::Debug, E>(r: Result<T, E>) -> String {
    r.map_or_else(|_| "unknown".to_string(), |v| format!("{v:?}"))
}

fn epoch(raw: u64) -> String {
    format!("{raw:016x}")
}

fn push(h: &mut VecDeque<f64>, v: f64, cap: usize) {
    if h.len() == cap {
        h.pop_front();
    }
    h.push_back(v);
}

impl Model {
    /// `history`: points per sparkline.
    pub fn new(history: usize) -> Model {
        Model {
            history: history.max(1),
            state: None,
            torque: None,
            setpoints: None,
            controller: None,
            io: None,
            loggers: BTreeMap::new(),
            snapshot_seen: BTreeMap::new(),
            counts: BTreeMap::new(),
            error_history: Default::default(),
            torque_history: Default::default(),
            timing: VecDeque::with_capacity(TIMING_WINDOW),
        }
    }

    /// Takes one received sample; one that fails `validate()` is counted and dropped.
    pub fn ingest(&mut self, sample: &Sample, now: Instant) {
        let counts = self.counts.entry(sample.leaf()).or_default();
        counts.received += 1;
        if !sample.valid() {
            counts.invalid += 1;
            return;
        }
        counts.last = Some(now);
        match sample {
            Sample::State(s) => self.state = Some(*s),
            Sample::Torque(t) => self.torque = Some(*t),
            Sample::Setpoints(c) => self.setpoints = Some(**c),
            Sample::Controller(s) => {
                if self
                    .controller
                    .is_some_and(|c| c.header.epoch != s.header.epoch)
                {
                    // A new controller: its timing is its own.
                    self.timing.clear();
                }
                self.controller = Some(*s);
                if self.timing.len() == TIMING_WINDOW {
                    self.timing.pop_front();
                }
                // Starting/Holding announcements before the first state carry no timing.
                if s.compute_ns > 0 || s.wake_latency_ns > 0 {
                    self.timing
                        .push_back((s.wake_latency_ns, s.compute_ns, s.slack_ns));
                }
            }
            Sample::Io(s) => self.io = Some(*s),
            Sample::Logger(s) => {
                let before = self.loggers.insert(s.header.epoch, *s);
                if before.is_some_and(|b| b.snapshots != s.snapshots) {
                    tracing::warn!(
                        logger = %epoch(s.header.epoch),
                        snapshot = s.snapshots,
                        "the logger wrote a flight-recorder snapshot (its summary and log name \
                         the file and the fault)"
                    );
                    self.snapshot_seen.insert(s.header.epoch, now);
                }
            }
            // Counted per service above (received, invalid, when last); nothing more is kept.
            Sample::Item(_) | Sample::Camera(_) => {}
        }
    }

    /// Appends the newest per-joint values to the sparkline histories.
    pub fn tick(&mut self) {
        let cap = self.history;
        if let Some(c) = &self.controller {
            for j in 0..3 {
                push(&mut self.error_history[j], c.error[j], cap);
            }
        }
        if let Some(t) = &self.torque {
            for j in 0..3 {
                push(&mut self.torque_history[j], t.tau[j], cap);
            }
        }
    }

    /// Error (rad) and torque (N m) histories of joint `j`, oldest first.
    pub fn histories(&self, j: usize) -> (&VecDeque<f64>, &VecDeque<f64>) {
        (&self.error_history[j], &self.torque_history[j])
    }

    /// Forgets the loggers (they are per cell run); the other newest samples stay for display.
    pub fn cell_gone(&mut self) {
        self.loggers.clear();
        self.snapshot_seen.clear();
    }

    fn fresh(&self, leaf: &str, now: Instant) -> bool {
        self.counts
            .get(leaf)
            .and_then(|c| c.last)
            .is_some_and(|t| now.saturating_duration_since(t) < STALE_AFTER)
    }

    /// The picture of the cell at `now`.
    pub fn snapshot(
        &self,
        cell: &str,
        alive: bool,
        processes: Vec<NodeEntry>,
        attached: Vec<String>,
        errors: Vec<String>,
        now: Instant,
    ) -> Snapshot {
        let state = if !alive {
            CellState::Absent
        } else if self.fresh(registry::CTRL_STATUS.leaf, now)
            || self.fresh(registry::IO_STATUS.leaf, now)
        {
            CellState::Running
        } else {
            CellState::Stale
        };
        let joints = (0..3)
            .map(|j| JointView {
                joint: j + 1,
                q: self.state.map(|s| s.q[j]),
                q_d: self.controller.map(|c| c.reference.q[j]),
                error: self.controller.map(|c| c.error[j]),
                torque: self.torque.map(|t| t.tau[j]),
                sliding: self.controller.map(|c| c.sliding[j]),
            })
            .collect();
        let us = |ns: f64| ns / 1e3;
        let controller = self.controller.map(|c| {
            let wake: Vec<f64> = self.timing.iter().map(|t| us(t.0 as f64)).collect();
            let compute: Vec<f64> = self.timing.iter().map(|t| us(t.1 as f64)).collect();
            let slack: Vec<f64> = self.timing.iter().map(|t| us(t.2 as f64)).collect();
            ControllerView {
                cycle: c.header.cycle,
                epoch: epoch(c.header.epoch),
                law: name(c.law()),
                mode: name(c.mode()),
                deadline_misses: c.deadline_misses,
                consecutive_misses: c.consecutive_misses,
                b0: c.b0,
                b1: c.b1,
                wake_latency_us: Stats::of(wake, us(c.wake_latency_ns as f64)),
                compute_us: Stats::of(compute, us(c.compute_ns as f64)),
                slack_us: Stats::of(slack, us(c.slack_ns as f64)),
                timing_cycles: self.timing.len(),
                machine: c
                    .machine_verdict()
                    .map_or("unknown", MachineVerdict::text)
                    .to_string(),
                fault: fault_text(&c.fault),
            }
        });
        let planner = self.controller.map(|c| PlannerView {
            verdict: name(c.planner_verdict()),
            epoch: epoch(c.planner_epoch),
            setpoints_end: c.setpoints_end,
            lead_cycles: i64::try_from(c.setpoints_end).unwrap_or(i64::MAX)
                - i64::try_from(c.header.cycle).unwrap_or(i64::MAX),
            last_chunk: self.setpoints.map(|s| ChunkView {
                epoch: epoch(s.header.epoch),
                first_cycle: s.first_cycle,
                count: s.count,
            }),
        });
        let io = self.io.map(|s| IoView {
            cycle: s.header.cycle,
            epoch: epoch(s.header.epoch),
            clock: name(s.clock()),
            backend: name(s.backend()),
            bus_period_us: us(s.bus_period_ns as f64),
            watchdog: name(s.watchdog()),
            overruns: s.overruns,
            bus_errors: s.bus_errors,
            cycles_without_torque: s.cycles_without_torque,
            drives_enabled: s.drives_enabled,
            fault: fault_text(&s.fault),
        });
        let loggers = self
            .loggers
            .values()
            .map(|l| LoggerView {
                epoch: epoch(l.header.epoch),
                state: name(l.logger_state()),
                pace: l.paces(),
                files: l.files,
                bytes_written: l.bytes_written,
                gaps: l.channels.iter().map(|c| c.gaps).sum(),
                snapshots: l.snapshots,
                snapshot_age_ms: self
                    .snapshot_seen
                    .get(&l.header.epoch)
                    .map(|t| now.saturating_duration_since(*t).as_millis() as u64),
            })
            .collect();
        let channels = self
            .counts
            .iter()
            .map(|(leaf, c)| {
                (
                    (*leaf).to_string(),
                    ChannelView {
                        received: c.received,
                        invalid: c.invalid,
                        age_ms: c
                            .last
                            .map(|t| now.saturating_duration_since(t).as_millis() as u64),
                    },
                )
            })
            .collect();
        Snapshot {
            cell: cell.to_string(),
            state,
            attached,
            processes,
            joints,
            controller,
            planner,
            io,
            loggers,
            channels,
            errors,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_protocol::{
        BackendKind, ClockKind, ControllerKind, ControllerMode, Epoch, FaultCode, Header,
        PlannerVerdict,
    };

    fn header(k: u64, epoch: u64) -> Header {
        Header::new(k, 1, Epoch::from_raw(epoch).unwrap())
    }

    #[test]
    fn a_snapshot_shows_the_newest_valid_samples() {
        let mut m = Model::new(4);
        let now = Instant::now();
        let empty = m.snapshot("c", true, vec![], vec![], vec![], now);
        assert_eq!(empty.state, CellState::Stale);
        assert!(empty.controller.is_none());
        for k in 1..=10u64 {
            let mut c = ControllerStatus::new(
                header(k, 7),
                ControllerKind::AbfNtsmc,
                ControllerMode::Tracking,
            );
            c.error = [0.1 * k as f64, 0.0, 0.0];
            c.wake_latency_ns = 1000 * k;
            c.compute_ns = 2000;
            c.slack_ns = -5;
            c.setpoints_end = k + 32;
            c.planner_verdict = PlannerVerdict::Accepted as u8;
            c.planner_epoch = 9;
            m.ingest(&Sample::Controller(c), now);
            m.tick();
        }
        let mut bad = TorqueCommand::new(header(3, 7), 1, [f64::NAN, 0.0, 0.0]);
        m.ingest(&Sample::Torque(bad), now);
        bad.tau = [1.0, 2.0, 3.0];
        m.ingest(&Sample::Torque(bad), now);
        let mut io = IoStatus::new(
            header(10, 5),
            BackendKind::Simulation,
            ClockKind::Lockstep,
            500_000,
        );
        io.fault = FaultRecord::new(FaultCode::TorqueTimeout, 9, None, 0.6, 0.5);
        m.ingest(&Sample::Io(io), now);
        let s = m.snapshot("c", true, vec![], vec![], vec![], now);
        assert_eq!(s.state, CellState::Running);
        let c = s.controller.unwrap();
        assert_eq!(
            (c.cycle, c.mode.as_str(), c.law.as_str()),
            (10, "Tracking", "AbfNtsmc")
        );
        let wake = c.wake_latency_us.unwrap();
        assert_eq!((wake.last, wake.min, wake.max), (10.0, 1.0, 10.0));
        assert_eq!(c.slack_us.unwrap().max, -0.005);
        let p = s.planner.unwrap();
        assert_eq!((p.verdict.as_str(), p.lead_cycles), ("Accepted", 32));
        assert_eq!(s.joints[0].torque, Some(1.0), "the NaN torque was dropped");
        assert_eq!(s.channels[registry::CTRL_TORQUE.leaf].invalid, 1);
        assert!(
            s.io.unwrap()
                .fault
                .unwrap()
                .starts_with("TorqueTimeout at cycle 9: value 0.6, limit 0.5")
        );
        let (errors, _) = m.histories(0);
        assert_eq!(errors.len(), 4, "history capped");
        assert!((errors[3] - 1.0).abs() < 1e-12);
        // Gone: absent whatever the samples say; stale after a second without status.
        assert_eq!(
            m.snapshot("c", false, vec![], vec![], vec![], now).state,
            CellState::Absent
        );
        let later = now + STALE_AFTER + Duration::from_millis(1);
        assert_eq!(
            m.snapshot("c", true, vec![], vec![], vec![], later).state,
            CellState::Stale
        );
    }

    #[test]
    fn a_new_controller_starts_its_own_timing() {
        let mut m = Model::new(4);
        let now = Instant::now();
        for (k, epoch) in [(1, 7), (2, 7), (1, 8)] {
            let mut c = ControllerStatus::new(
                header(k, epoch),
                ControllerKind::Pid,
                ControllerMode::Tracking,
            );
            c.compute_ns = 1000 * epoch;
            m.ingest(&Sample::Controller(c), now);
        }
        let c = m
            .snapshot("c", true, vec![], vec![], vec![], now)
            .controller
            .unwrap();
        assert_eq!(c.timing_cycles, 1);
        assert_eq!(c.compute_us.unwrap().max, 8.0);
    }
}
