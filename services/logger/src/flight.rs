//! The flight recorder (`[logger].mode = "flight"`): the last seconds of every service at full
//! rate, kept in memory, and written to a file of its own when the controller or the I/O process
//! reports a fault, or when an operator asks (`deltactl snapshot`).
//!
//! One ring per service, each allocated and filled once at start: `flight_seconds × 1.5` of
//! cycles (the seconds before the trigger and half as many after it) plus one subscriber
//! buffer's worth, so that what the last drain brought past the end still fits. The setpoint
//! chunks get room for two chunks per chunk's worth of cycles plus a full lookahead (a new
//! planner publishes its lookahead at once). The sporadic services (`vision/items`,
//! `vision/status`) get a per-cycle ring each: room for a detection in every cycle of the window.
//! Nothing grows: the oldest sample is overwritten.
//!
//! A trigger is the first status of the controller (`ctrl/status`) or of the I/O
//! (`io/status`, [`IoStatus::latched_fault`]) that carries a fault after one without, or a
//! request. Its cycle is the fault record's cycle (a request: the newest cycle received). The
//! snapshot is taken once the newest per-cycle sample is `post_cycles` past it, or once no new
//! cycle has come for [`STALL_TIMEOUT`] (a cell that stopped), or when the logger stops; it
//! holds every sample whose `header.cycle` is within `trigger - pre_cycles ..= trigger +
//! post_cycles`. Faults that come while a snapshot is pending are in the same snapshot (counted in
//! [`Snapshot::later_faults`]).
//!
//! Cycles are compared as numbers: the cells' processes count the same cycle `k`; a producer that
//! restarted inside the window (a new epoch from cycle 0) leaves its old samples outside it.

use crate::sink::Item;
use delta_protocol::services::{MAX_SUBSCRIBER_BUFFER, SETPOINTS_QOS};
use delta_protocol::{
    BackendKind, CameraStatus, ClockKind, ControllerKind, ControllerMode, ControllerStatus,
    DetectedItem, FaultRecord, Header, IoStatus, JointState, SETPOINT_CHUNK_LEN, SetpointChunk,
    TorqueCommand,
};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// A cell whose cycles stop for this long has stopped: a pending snapshot is written with what
/// came.
pub const STALL_TIMEOUT: Duration = Duration::from_secs(1);

/// A bounded ring, allocated and filled at creation; `push` overwrites the oldest sample.
#[derive(Debug)]
pub struct Ring<T> {
    buf: Vec<T>,
    /// Where the next sample goes.
    next: usize,
    len: usize,
}

impl<T: Copy> Ring<T> {
    /// `capacity` copies of `blank`: the memory is touched now, not when the first fault comes.
    pub fn new(capacity: usize, blank: T) -> Ring<T> {
        Ring {
            buf: vec![blank; capacity.max(1)],
            next: 0,
            len: 0,
        }
    }

    pub fn push(&mut self, v: T) {
        self.buf[self.next] = v;
        self.next = (self.next + 1) % self.buf.len();
        self.len = (self.len + 1).min(self.buf.len());
    }

    /// Oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &T> {
        let start = (self.next + self.buf.len() - self.len) % self.buf.len();
        (0..self.len).map(move |i| &self.buf[(start + i) % self.buf.len()])
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn capacity(&self) -> usize {
        self.buf.len()
    }

    /// Memory the ring holds [bytes].
    pub fn bytes(&self) -> usize {
        self.buf.len() * size_of::<T>()
    }
}

/// How many cycles before and after a trigger, and the rings' sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FlightSizes {
    pub pre_cycles: u64,
    pub post_cycles: u64,
    /// Samples per per-cycle service (and per sporadic one: a detection in every cycle).
    pub per_cycle_capacity: usize,
    /// Setpoint chunks.
    pub chunk_capacity: usize,
}

impl FlightSizes {
    /// `flight_seconds` before a trigger, half as many after, at `control_period_s`; a planner's
    /// lookahead of at most `lookahead_cycles`.
    pub fn new(flight_seconds: f64, control_period_s: f64, lookahead_cycles: u64) -> FlightSizes {
        // Whole periods as they are (0.5 s at 0.5 ms is 1000, whatever the rounding of the
        // division), a fraction of one rounded up.
        let periods = flight_seconds / control_period_s;
        let pre_cycles = match (periods - periods.round()).abs() < 1e-6 {
            true => periods.round(),
            false => periods.ceil(),
        } as u64;
        let post_cycles = pre_cycles.div_ceil(2);
        let window = pre_cycles + post_cycles + 1;
        let chunk = SETPOINT_CHUNK_LEN as u64;
        FlightSizes {
            pre_cycles,
            post_cycles,
            per_cycle_capacity: window as usize + MAX_SUBSCRIBER_BUFFER,
            chunk_capacity: (2 * window.div_ceil(chunk) + lookahead_cycles.div_ceil(chunk))
                as usize
                + SETPOINTS_QOS.subscriber_max_buffer_size,
        }
    }

    /// Memory of the seven rings [bytes].
    pub fn ring_bytes(&self) -> usize {
        self.per_cycle_capacity
            * (size_of::<JointState>()
                + size_of::<TorqueCommand>()
                + size_of::<ControllerStatus>()
                + size_of::<IoStatus>()
                + size_of::<DetectedItem>()
                + size_of::<CameraStatus>())
            + self.chunk_capacity * size_of::<SetpointChunk>()
    }
}

/// What started a snapshot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TriggerSource {
    /// A fault in `ctrl/status`.
    Controller,
    /// A latched fault in `io/status` (a tripped watchdog included).
    Io,
    /// `deltactl snapshot`.
    Request,
}

impl TriggerSource {
    pub const fn name(self) -> &'static str {
        match self {
            TriggerSource::Controller => "controller",
            TriggerSource::Io => "io",
            TriggerSource::Request => "request",
        }
    }
}

/// A trigger: its source, the fault (none for a request) and its cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trigger {
    pub source: TriggerSource,
    pub fault: Option<FaultRecord>,
    pub cycle: u64,
}

#[derive(Debug)]
struct Pending {
    trigger: Trigger,
    later_faults: u32,
}

/// The samples of one snapshot, for the snapshot writer.
#[derive(Debug)]
pub struct Snapshot {
    pub trigger: Trigger,
    /// Faults that came while it was pending.
    pub later_faults: u32,
    /// The window of `header.cycle`s it holds.
    pub from_cycle: u64,
    pub to_cycle: u64,
    /// Ordered by `header.stamp_ns`.
    pub items: Vec<Item>,
}

/// The rings of every logged service and the trigger logic.
#[derive(Debug)]
pub struct FlightRecorder {
    sizes: FlightSizes,
    state: Ring<JointState>,
    torque: Ring<TorqueCommand>,
    setpoints: Ring<SetpointChunk>,
    ctrl: Ring<ControllerStatus>,
    io: Ring<IoStatus>,
    items: Ring<DetectedItem>,
    cameras: Ring<CameraStatus>,
    /// Whether the newest status of each carried a fault (`None`: none seen yet).
    ctrl_faulted: Option<bool>,
    io_faulted: Option<bool>,
    newest_cycle: Option<u64>,
    progressed: Instant,
    pending: Option<Pending>,
}

impl FlightRecorder {
    pub fn new(sizes: FlightSizes) -> FlightRecorder {
        let h = Header::ZERO;
        let n = sizes.per_cycle_capacity;
        FlightRecorder {
            sizes,
            state: Ring::new(n, JointState::new(h, [0.0; 3], [0.0; 3], [0.0; 3])),
            torque: Ring::new(n, TorqueCommand::new(h, 0, [0.0; 3])),
            setpoints: Ring::new(sizes.chunk_capacity, SetpointChunk::empty(h, 0)),
            ctrl: Ring::new(
                n,
                ControllerStatus::new(h, ControllerKind::Pid, ControllerMode::Starting),
            ),
            io: Ring::new(
                n,
                IoStatus::new(h, BackendKind::Simulation, ClockKind::Realtime, 0),
            ),
            items: Ring::new(
                n,
                DetectedItem {
                    header: h,
                    id: 0,
                    along_m: 0.0,
                    across_m: 0.0,
                    height_m: 0.0,
                    yaw_rad: 0.0,
                    latched_count: 0,
                    conveyor: 0,
                    camera: 0,
                    has_yaw: 0,
                    reserved: [0; 7],
                },
            ),
            cameras: Ring::new(
                n,
                CameraStatus {
                    header: h,
                    images: 0,
                    detections: 0,
                    missed: 0,
                    camera: 0,
                    conveyor: 0,
                    simulated: 0,
                    reserved: [0; 3],
                },
            ),
            ctrl_faulted: None,
            io_faulted: None,
            newest_cycle: None,
            progressed: Instant::now(),
            pending: None,
        }
    }

    pub fn sizes(&self) -> FlightSizes {
        self.sizes
    }

    /// Memory of the rings [bytes].
    pub fn ring_bytes(&self) -> usize {
        self.state.bytes()
            + self.torque.bytes()
            + self.setpoints.bytes()
            + self.ctrl.bytes()
            + self.io.bytes()
            + self.items.bytes()
            + self.cameras.bytes()
    }

    fn cycle_seen(&mut self, cycle: u64, now: Instant) {
        if self.newest_cycle.is_none_or(|c| cycle > c) {
            self.newest_cycle = Some(cycle);
            self.progressed = now;
        }
    }

    pub fn state(&mut self, s: &JointState, now: Instant) {
        self.state.push(*s);
        self.cycle_seen(s.header.cycle, now);
    }

    pub fn torque(&mut self, t: &TorqueCommand, now: Instant) {
        self.torque.push(*t);
        self.cycle_seen(t.header.cycle, now);
    }

    pub fn setpoints(&mut self, c: &SetpointChunk) {
        self.setpoints.push(*c);
    }

    /// A detection: kept, but its cycle (the latched one) is no progress of the cell.
    pub fn vision_item(&mut self, d: &DetectedItem) {
        self.items.push(*d);
    }

    pub fn camera_status(&mut self, c: &CameraStatus) {
        self.cameras.push(*c);
    }

    pub fn ctrl_status(&mut self, s: &ControllerStatus, now: Instant) {
        self.ctrl.push(*s);
        self.cycle_seen(s.header.cycle, now);
        let faulted = s.fault.is_fault();
        if faulted && self.ctrl_faulted == Some(false) {
            self.trigger(Trigger {
                source: TriggerSource::Controller,
                fault: Some(s.fault),
                cycle: s.fault.cycle,
            });
        }
        self.ctrl_faulted = Some(faulted);
    }

    pub fn io_status(&mut self, s: &IoStatus, now: Instant) {
        self.io.push(*s);
        self.cycle_seen(s.header.cycle, now);
        let fault = s.latched_fault();
        if let Some(f) = fault
            && self.io_faulted == Some(false)
        {
            self.trigger(Trigger {
                source: TriggerSource::Io,
                fault: Some(f),
                cycle: f.cycle,
            });
        }
        self.io_faulted = Some(fault.is_some());
    }

    /// An operator's request: the newest cycle received is the trigger's.
    pub fn request(&mut self) {
        self.trigger(Trigger {
            source: TriggerSource::Request,
            fault: None,
            cycle: self.newest_cycle.unwrap_or(0),
        });
    }

    fn trigger(&mut self, trigger: Trigger) {
        match self.pending.as_mut() {
            Some(p) => p.later_faults += u32::from(trigger.fault.is_some()),
            None => {
                tracing::warn!(
                    source = trigger.source.name(),
                    cycle = trigger.cycle,
                    fault = ?trigger.fault.map(|f| f.to_string()),
                    "flight recorder triggered: the snapshot is written {} cycles later",
                    self.sizes.post_cycles
                );
                self.pending = Some(Pending {
                    trigger,
                    later_faults: 0,
                });
            }
        }
    }

    /// Whether a snapshot is waiting for its cycles after the trigger.
    pub fn pending(&self) -> bool {
        self.pending.is_some()
    }

    /// The snapshot, if one is due: its cycles after the trigger have come, the cell has
    /// stopped, or `closing` (the logger is stopping).
    pub fn take_due(&mut self, now: Instant, closing: bool) -> Option<Snapshot> {
        let p = self.pending.as_ref()?;
        let to_cycle = p.trigger.cycle.saturating_add(self.sizes.post_cycles);
        let complete = self.newest_cycle.is_some_and(|c| c >= to_cycle);
        let stalled = now.duration_since(self.progressed) >= STALL_TIMEOUT;
        if !(complete || stalled || closing) {
            return None;
        }
        let p = self.pending.take()?;
        let from_cycle = p.trigger.cycle.saturating_sub(self.sizes.pre_cycles);
        let within = |h: &Header| (from_cycle..=to_cycle).contains(&h.cycle);
        let mut items = Vec::with_capacity(
            self.state.len()
                + self.torque.len()
                + self.setpoints.len()
                + self.ctrl.len()
                + self.io.len()
                + self.items.len()
                + self.cameras.len(),
        );
        items.extend(
            self.state
                .iter()
                .filter(|s| within(&s.header))
                .map(|s| Item::State(*s)),
        );
        items.extend(
            self.torque
                .iter()
                .filter(|s| within(&s.header))
                .map(|s| Item::Torque(*s)),
        );
        items.extend(
            self.setpoints
                .iter()
                .filter(|s| within(&s.header))
                .map(|s| Item::Setpoints(Box::new(*s))),
        );
        items.extend(
            self.ctrl
                .iter()
                .filter(|s| within(&s.header))
                .map(|s| Item::CtrlStatus(*s)),
        );
        items.extend(
            self.io
                .iter()
                .filter(|s| within(&s.header))
                .map(|s| Item::IoStatus(*s)),
        );
        items.extend(
            self.items
                .iter()
                .filter(|s| within(&s.header))
                .map(|s| Item::VisionItem(*s)),
        );
        items.extend(
            self.cameras
                .iter()
                .filter(|s| within(&s.header))
                .map(|s| Item::CameraStatus(*s)),
        );
        items.sort_by_key(Item::stamp_ns);
        Some(Snapshot {
            trigger: p.trigger,
            later_faults: p.later_faults,
            from_cycle,
            to_cycle,
            items,
        })
    }
}

/// One snapshot as the logger's summary lists it: which file holds which fault.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SnapshotRecord {
    /// Counting from 1, as `LoggerStatus::snapshots` does.
    pub number: u32,
    /// The file written (`null` when writing it failed: see `error`).
    pub file: Option<std::path::PathBuf>,
    pub source: TriggerSource,
    /// The fault, as `FaultRecord` displays it (`null` for a request).
    pub fault: Option<String>,
    /// The trigger's cycle and the window of cycles the file holds.
    pub cycle: u64,
    pub from_cycle: u64,
    pub to_cycle: u64,
    /// Faults that came while the snapshot was pending (in the same file).
    pub later_faults: u32,
    pub messages: u64,
    pub bytes: u64,
    /// When it was written [ms since the Unix epoch].
    pub written_unix_ms: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Writes one snapshot into a file of its own, with the channels, schemas and metadata of the
/// continuous files (`continuous`'s options) and the trigger in its `delta-rt` metadata record:
/// `<continuous base name>-flight-<NNN>-000.mcap`. Never rotated, never deleted by retention (the
/// continuous files' limits); the disk-full guard applies.
pub fn write_snapshot(
    continuous: &crate::sink::SinkOptions,
    number: u32,
    snapshot: &Snapshot,
) -> SnapshotRecord {
    let t = &snapshot.trigger;
    let mut opts = continuous.clone();
    opts.base_name = format!("{}-flight-{number:03}", continuous.base_name);
    opts.rotate_size_bytes = None;
    opts.rotate_interval = None;
    opts.max_total_bytes = None;
    opts.max_age = None;
    let fault = t.fault.map(|f| f.to_string());
    opts.metadata.extend([
        ("flight_snapshot".to_string(), number.to_string()),
        ("flight_trigger".to_string(), t.source.name().to_string()),
        (
            "flight_fault".to_string(),
            fault.clone().unwrap_or_default(),
        ),
        ("flight_trigger_cycle".to_string(), t.cycle.to_string()),
        (
            "flight_cycles".to_string(),
            format!("{}..={}", snapshot.from_cycle, snapshot.to_cycle),
        ),
    ]);
    let counters = std::sync::Arc::new(crate::sink::Counters::default());
    let written = crate::sink::Sink::new(opts, counters, Box::new(std::collections::BTreeMap::new))
        .and_then(|mut sink| {
            for item in &snapshot.items {
                sink.write(item)?;
            }
            sink.finish()
        });
    let written_unix_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64);
    let mut record = SnapshotRecord {
        number,
        file: None,
        source: t.source,
        fault,
        cycle: t.cycle,
        from_cycle: snapshot.from_cycle,
        to_cycle: snapshot.to_cycle,
        later_faults: snapshot.later_faults,
        messages: 0,
        bytes: 0,
        written_unix_ms,
        error: None,
    };
    match written {
        Ok(w) if w.disk_full.is_empty() => {
            record.file = w.files.first().cloned();
            record.messages = w.messages;
            record.bytes = w.bytes_written;
        }
        Ok(w) => {
            record.file = w.files.first().cloned();
            record.messages = w.messages;
            record.bytes = w.bytes_written;
            record.error = w.disk_full.first().map(|d| d.cause.clone());
        }
        Err(e) => record.error = Some(e.to_string()),
    }
    record
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_protocol::{Epoch, FaultCode};

    fn header(k: u64) -> Header {
        Header::new(k, 1_000 + k, Epoch::from_raw(7).unwrap())
    }

    fn ctrl(k: u64, fault: bool) -> ControllerStatus {
        let mut s = ControllerStatus::new(header(k), ControllerKind::Pid, ControllerMode::Tracking);
        if fault {
            s.fault = FaultRecord::new(FaultCode::PositionLimit, k, Some(1), 1.4, 1.3);
            s.mode = ControllerMode::Stopped as u8;
        }
        s
    }

    #[test]
    fn a_ring_keeps_the_newest_in_order() {
        let mut r = Ring::new(4, 0u64);
        assert!(r.is_empty());
        for k in 0..10 {
            r.push(k);
        }
        assert_eq!(r.iter().copied().collect::<Vec<_>>(), [6, 7, 8, 9]);
        assert_eq!(r.capacity(), 4);
        assert_eq!(r.bytes(), 32);
    }

    #[test]
    fn sizes_follow_the_seconds_and_the_period() {
        let s = FlightSizes::new(1.0, 0.0005, 200);
        assert_eq!(s.pre_cycles, 2000);
        assert_eq!(s.post_cycles, 1000);
        assert_eq!(s.per_cycle_capacity, 3001 + MAX_SUBSCRIBER_BUFFER);
        assert!(s.chunk_capacity >= 2 * 3001 / 32);
        assert_eq!(FlightRecorder::new(s).ring_bytes(), s.ring_bytes());
    }

    #[test]
    fn a_controller_fault_takes_the_cycles_around_it() {
        let sizes = FlightSizes::new(0.01, 0.001, 32);
        assert_eq!((sizes.pre_cycles, sizes.post_cycles), (10, 5));
        let mut f = FlightRecorder::new(sizes);
        let t0 = Instant::now();
        for k in 0..100 {
            let faulted = k >= 50;
            f.state(
                &JointState::new(header(k), [0.0; 3], [0.0; 3], [0.0; 3]),
                t0,
            );
            f.ctrl_status(&ctrl(k, faulted), t0);
            if k < 55 {
                assert!(f.take_due(t0, false).is_none(), "due at {k}");
            }
            if k == 55 {
                let s = f.take_due(t0, false).expect("due 5 cycles after the fault");
                assert_eq!(s.trigger.source, TriggerSource::Controller);
                assert_eq!(s.trigger.cycle, 50);
                assert_eq!((s.from_cycle, s.to_cycle), (40, 55));
                let states: Vec<u64> = s
                    .items
                    .iter()
                    .filter_map(|i| match i {
                        Item::State(s) => Some(s.header.cycle),
                        _ => None,
                    })
                    .collect();
                assert_eq!(states, (40..=55).collect::<Vec<_>>());
                assert_eq!(s.items.len(), 32);
            }
        }
        // The fault stays latched: no second trigger without a clear in between.
        assert!(!f.pending());
    }

    #[test]
    fn a_fault_already_latched_when_the_logger_came_is_no_trigger_a_request_is() {
        let mut f = FlightRecorder::new(FlightSizes::new(0.01, 0.001, 32));
        let t0 = Instant::now();
        f.ctrl_status(&ctrl(3, true), t0);
        assert!(!f.pending());
        f.request();
        assert!(f.pending());
        let later = t0 + STALL_TIMEOUT;
        let s = f.take_due(later, false).expect("stalled cell");
        assert_eq!(s.trigger.source, TriggerSource::Request);
        assert_eq!(s.trigger.cycle, 3);
        assert_eq!(s.items.len(), 1);
    }

    #[test]
    fn detections_in_the_window_are_in_the_snapshot_and_no_progress() {
        let sizes = FlightSizes::new(0.01, 0.001, 32);
        let mut f = FlightRecorder::new(sizes);
        let t0 = Instant::now();
        let item = |k: u64| DetectedItem {
            header: header(k),
            id: k,
            along_m: 0.1,
            across_m: 0.0,
            height_m: 0.02,
            yaw_rad: 0.0,
            latched_count: k as u32,
            conveyor: 0,
            camera: 0,
            has_yaw: 0,
            reserved: [0; 7],
        };
        for k in 0..20 {
            f.ctrl_status(&ctrl(k, k >= 15), t0);
        }
        // Latched long before the window, and inside it.
        f.vision_item(&item(2));
        f.vision_item(&item(12));
        // A detection latched at a later cycle does not make the snapshot due.
        f.vision_item(&item(500));
        assert!(f.take_due(t0, false).is_none(), "cycle 20 not yet seen");
        f.ctrl_status(&ctrl(20, true), t0);
        let s = f.take_due(t0, false).expect("due at 20");
        let ids: Vec<u64> = s
            .items
            .iter()
            .filter_map(|i| match i {
                Item::VisionItem(d) => Some(d.id),
                _ => None,
            })
            .collect();
        assert_eq!(ids, [12]);
    }
}
