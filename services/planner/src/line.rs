//! A conveyor job in the running cell: the items the cameras report are queued, and each pick is
//! planned on the belt as measured, then published as riding setpoints (docs/CONTROL.md §5.1.1).
//!
//! The planner is `lookahead_cycles` ahead of the controller, so it cannot know the belt at the
//! cycles it plans. It plans chunk `k` from the belt as measured at cycle `k − D`
//! (`D = lookahead_cycles`): the count of that cycle's joint state and the speed over the window
//! before it, forecast forward at constant speed. Each riding setpoint carries the count and speed
//! it assumed, and the controller moves it by what the belt really did in the same cycle. The
//! items offered to the queue before chunk `k` is planned are those latched at or before the
//! count of cycle `k − D`, in the order (latched count, camera, id). So the plan depends on the
//! measured counts and the detections alone; in lockstep, where the processes run as fast as
//! they can, the planner waits for every simulated camera to have looked through cycle `k − D`,
//! and a seed repeats its run.

use crate::stream::{ControllerWatch, Ports};
use anyhow::{Context, Result, bail};
use delta_conveyor::{Belt, Detection, EncoderCount, RefusalKind, SpeedEstimator};
use delta_job::ConveyorJob;
use delta_job::line::{LineEvent, PickScheduler};
use delta_planner::{LineSummary, PickCycles};
use delta_protocol::registry::{IO_STATE, IO_STATUS, VISION_ITEMS, VISION_STATUS};
use delta_protocol::{
    BeltRide, CONVEYORS_MAX, CameraStatus, ClockKind, ControllerStatus, DetectedItem, Epoch,
    Header, IoStatus, JointState, SETPOINT_CHUNK_LEN, SetpointChunk,
};
use delta_robot::DeltaKinematics;
use delta_rt_support::{monotonic_ns, shutdown};
use delta_service::{AtService, Cell};
use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

type Ipc = iceoryx2::prelude::ipc::Service;

/// How often the planner looks for new states, items and statuses.
const POLL: Duration = Duration::from_millis(1);
/// The longest the planner waits for the state or a simulated camera's progress it plans from.
const DATA_TIMEOUT: Duration = Duration::from_secs(10);
/// States kept for the belt estimate (more than any lag a subscriber's buffer allows).
const STATES_KEPT: usize = 1024;

/// The conveyor ports beside the stream's.
pub(crate) struct LinePorts {
    states: iceoryx2::port::subscriber::Subscriber<Ipc, JointState, ()>,
    items: iceoryx2::port::subscriber::Subscriber<Ipc, DetectedItem, ()>,
    cameras: iceoryx2::port::subscriber::Subscriber<Ipc, CameraStatus, ()>,
    io_status: iceoryx2::port::subscriber::Subscriber<Ipc, IoStatus, ()>,
}

impl LinePorts {
    /// Opened before the controller's first status is waited for: the states and items from
    /// then on are in.
    pub(crate) fn open(ports: &Ports, cell: &Cell) -> Result<LinePorts> {
        let node = ports.node();
        let buffer = delta_protocol::services::MAX_SUBSCRIBER_BUFFER;
        Ok(LinePorts {
            states: IO_STATE
                .open(node, &cell.name)?
                .subscriber_builder()
                .buffer_size(buffer)
                .create()
                .at(IO_STATE.leaf)?,
            items: VISION_ITEMS
                .open(node, &cell.name)?
                .subscriber_builder()
                .buffer_size(buffer)
                .create()
                .at(VISION_ITEMS.leaf)?,
            cameras: VISION_STATUS
                .open(node, &cell.name)?
                .subscriber_builder()
                .buffer_size(buffer)
                .create()
                .at(VISION_STATUS.leaf)?,
            io_status: IO_STATUS
                .open(node, &cell.name)?
                .subscriber_builder()
                .buffer_size(16)
                .create()
                .at(IO_STATUS.leaf)?,
        })
    }
}

/// The belt as the planner has measured it: the counts of recent cycles and the speed.
struct BeltLog {
    /// (cycle, counts) of the states received, oldest first.
    states: VecDeque<(u64, [u32; CONVEYORS_MAX], u32)>,
    speed: SpeedEstimator,
    /// The newest cycle fed to `speed`.
    fed_through: Option<u64>,
    conveyor: usize,
    period_s: f64,
}

impl BeltLog {
    fn push(&mut self, s: &JointState) {
        if self.states.len() == STATES_KEPT {
            self.states.pop_front();
        }
        self.states
            .push_back((s.header.cycle, s.belt_counts, s.belts));
    }

    fn newest_cycle(&self) -> Option<u64> {
        self.states.back().map(|s| s.0)
    }

    /// The job belt's count at cycle `r` (the newest state at or before it) and its speed over
    /// the window before it.
    fn at(&mut self, r: u64) -> Result<(EncoderCount, f64, [EncoderCount; CONVEYORS_MAX])> {
        let mut found = None;
        for &(cycle, counts, belts) in &self.states {
            if cycle > r {
                break;
            }
            if self.fed_through.is_none_or(|f| cycle > f) {
                if (self.conveyor as u32) < belts {
                    self.speed.push(
                        cycle as f64 * self.period_s,
                        EncoderCount(counts[self.conveyor]),
                    );
                }
                self.fed_through = Some(cycle);
            }
            found = Some((counts, belts));
        }
        let Some((counts, belts)) = found else {
            bail!("no joint state at or before cycle {r} is kept");
        };
        if (self.conveyor as u32) >= belts {
            bail!(
                "the job picks from conveyor {}, but the I/O process's states carry {belts} belt \
                 counts (is it reading that conveyor's encoder?)",
                self.conveyor
            );
        }
        Ok((
            EncoderCount(counts[self.conveyor]),
            self.speed.speed_mps(),
            counts.map(EncoderCount),
        ))
    }
}

/// A conveyor job's stream.
pub(crate) struct LineStream {
    scheduler: PickScheduler,
    job: ConveyorJob,
    belt: Belt,
    log: BeltLog,
    /// Detections received and not yet offered, keyed for a deterministic order: the latched
    /// count (counts since the belt's count at the origin), the camera, the id.
    pending: BTreeMap<(i64, u16, u64), DetectedItem>,
    /// The job belt's count at the origin.
    base: Option<EncoderCount>,
    /// How far each simulated camera has looked.
    cameras_through: BTreeMap<u16, u64>,
    /// The simulated cameras over the job's belt (`[[cameras]]` indices).
    simulated_cameras: Vec<u16>,
    lockstep: Option<bool>,
    pub(crate) origin: u64,
    pub(crate) next: u64,
    pub(crate) epoch: Epoch,
    belt_lag: u64,
    period_s: f64,
    conveyors: usize,
    picks: Vec<PickCycles>,
    passed: Vec<(u64, u64)>,
}

impl LineStream {
    pub(crate) fn fresh(
        job: &ConveyorJob,
        cell: &Cell,
        status: &ControllerStatus,
        period_s: f64,
    ) -> Result<LineStream> {
        let cfg = &cell.config;
        let scheduler = PickScheduler::new(job, cfg)?;
        let section = &cfg.conveyors[job.conveyor];
        let belt = section
            .belt()
            .map_err(|e| anyhow::anyhow!("[[conveyors]] {}: {}", section.name, e))?;
        let simulated_cameras = cfg
            .cameras
            .iter()
            .enumerate()
            .filter(|(_, c)| c.conveyor == section.name && c.sim.is_some())
            .map(|(i, _)| i as u16)
            .collect();
        Ok(LineStream {
            scheduler,
            job: job.clone(),
            belt,
            log: BeltLog {
                states: VecDeque::with_capacity(STATES_KEPT),
                speed: SpeedEstimator::new(section.counts_per_m),
                fed_through: None,
                conveyor: job.conveyor,
                period_s,
            },
            pending: BTreeMap::new(),
            base: None,
            cameras_through: BTreeMap::new(),
            simulated_cameras,
            lockstep: None,
            origin: status.header.cycle,
            next: status.header.cycle,
            epoch: Epoch::generate(),
            belt_lag: cfg.runtime.planner.lookahead_cycles,
            period_s,
            conveyors: cfg.conveyors.len(),
            picks: Vec::new(),
            passed: Vec::new(),
        })
    }

    fn cycle_of(&self, t_s: f64) -> u64 {
        self.origin + (t_s / self.period_s).round() as u64
    }

    /// Takes in what arrived: states, detections, camera progress, the I/O's clock.
    fn receive(&mut self, lp: &LinePorts) -> Result<()> {
        while let Some(s) = lp.states.receive().at(IO_STATE.leaf)? {
            let state = *s.payload();
            state.validate().context("a joint state")?;
            self.log.push(&state);
        }
        while let Some(s) = lp.items.receive().at(VISION_ITEMS.leaf)? {
            let item = *s.payload();
            match item.validate() {
                Ok(()) => {
                    let base = *self.base.get_or_insert(EncoderCount(item.latched_count));
                    let latched = EncoderCount(item.latched_count).since(base);
                    self.pending.insert((latched, item.camera, item.id), item);
                }
                Err(e) => tracing::warn!("a detected item refused: {e}"),
            }
        }
        while let Some(s) = lp.cameras.receive().at(VISION_STATUS.leaf)? {
            let c = *s.payload();
            if c.validate().is_ok() && c.simulated == 1 {
                let through = self.cameras_through.entry(c.camera).or_insert(0);
                *through = (*through).max(c.header.cycle);
            }
        }
        while let Some(s) = lp.io_status.receive().at(IO_STATUS.leaf)? {
            if let Ok(clock) = s.payload().clock() {
                self.lockstep = Some(clock == ClockKind::Lockstep);
            }
        }
        Ok(())
    }

    /// Whether everything chunk `k` is planned from has arrived: the state of cycle `k − D`
    /// and, in lockstep, every simulated camera's look through it.
    fn ready(&self, r: u64) -> bool {
        let Some(newest) = self.log.newest_cycle() else {
            return false;
        };
        if newest < r {
            return false;
        }
        // Until the I/O's first status says which clock runs, as in lockstep: a lockstep I/O
        // publishes its first status only after the first torque, a realtime one within a cycle.
        match self.lockstep {
            Some(false) => true,
            None | Some(true) => self
                .simulated_cameras
                .iter()
                .all(|c| self.cameras_through.get(c).is_some_and(|&t| t >= r)),
        }
    }

    /// Plans and returns the chunk from cycle `self.next`.
    fn chunk(&mut self, kin: &DeltaKinematics) -> Result<SetpointChunk> {
        let k = self.next;
        let r = k.saturating_sub(self.belt_lag).max(self.origin);
        let (count_r, speed, counts) = self.log.at(r)?;
        let offer_counts = &counts[..self.conveyors.min(CONVEYORS_MAX)];
        // The detections latched by cycle r (at or before its count), in a fixed order.
        let base = *self.base.get_or_insert(count_r);
        let through = count_r.since(base);
        let due: Vec<_> = self
            .pending
            .range(..=(through, u16::MAX, u64::MAX))
            .map(|(key, _)| *key)
            .collect();
        for key in due {
            let item = self.pending.remove(&key).expect("a key just listed");
            let d = detection_of(&item);
            if let Err(refusal) = self.scheduler.offer(&d, offer_counts) {
                tracing::warn!("{refusal}");
            }
        }
        let cpm = self.belt.counts_per_m();
        let mut chunk =
            SetpointChunk::empty(Header::new(self.origin, monotonic_ns(), self.epoch), k);
        for i in 0..SETPOINT_CHUNK_LEN {
            let j = k + i as u64;
            let t = (j - self.origin) as f64 * self.period_s;
            let ahead_m = speed * (j - r) as f64 * self.period_s;
            let count = count_r.advanced((ahead_m * cpm).round() as i64);
            let mut events = Vec::new();
            self.scheduler.step(t, count, speed, |e| events.push(e));
            for e in events {
                self.record(e);
            }
            let sample = self.scheduler.sample(t);
            let reference = delta_trajectory::joint_reference(kin, &sample.tcp)
                .with_context(|| format!("setpoint of cycle {j} ({:?})", sample.phase))?;
            chunk.points[i] = crate::plan::setpoint_of(&reference);
            chunk.rides[i] = match sample.belt_weight != 0.0 || sample.belt_weight_rate != 0.0 {
                true => BeltRide {
                    weight: sample.belt_weight,
                    weight_rate: sample.belt_weight_rate,
                    speed_mps: sample.forecast_speed_mps,
                    count: sample.forecast_count.0,
                    conveyor: self.job.conveyor as u32,
                },
                false => BeltRide::NONE,
            };
        }
        chunk.count = SETPOINT_CHUNK_LEN as u32;
        chunk
            .validate()
            .with_context(|| format!("setpoints from cycle {k}"))?;
        Ok(chunk)
    }

    fn record(&mut self, e: LineEvent) {
        match e {
            LineEvent::Planned { item, .. } => {
                if let Some(p) = self.scheduler.current() {
                    let (grip_from, grip_to) = p.grip_s();
                    let pick = PickCycles {
                        item,
                        arrive_cycle: self.cycle_of(p.arrive_s()),
                        grip_from_cycle: self.cycle_of(grip_from),
                        grip_to_cycle: self.cycle_of(grip_to),
                        ride_end_cycle: self.cycle_of(p.ride_end_s()),
                    };
                    tracing::debug!(?pick, "pick planned");
                    self.picks.push(pick);
                }
            }
            LineEvent::Picked { .. } => {}
            LineEvent::Passed { item, at_s } => {
                let cycle = self.cycle_of(at_s);
                self.passed.push((item, cycle));
            }
        }
    }

    /// Publishes the stream as far ahead as the data allow, until shutdown or until the
    /// controller has published nothing for `CELL_GONE`.
    pub(crate) fn keep_ahead(
        &mut self,
        ports: &Ports,
        lp: &LinePorts,
        kin: &DeltaKinematics,
        mut status: ControllerStatus,
        lookahead: u64,
    ) -> Result<()> {
        let mut watch = ControllerWatch::new(&status);
        let mut waiting_since: Option<Instant> = None;
        while !shutdown::requested() {
            let Some(current) = watch.poll(ports, &mut status)? else {
                break;
            };
            self.receive(lp)?;
            let mut published = false;
            while self.next < current + lookahead {
                let r = self.next.saturating_sub(self.belt_lag).max(self.origin);
                if !self.ready(r) {
                    let since = *waiting_since.get_or_insert_with(Instant::now);
                    if since.elapsed() > DATA_TIMEOUT {
                        bail!(
                            "planning cycle {} needs the belt and the simulated cameras through \
                             cycle {r}: newest state {:?}, cameras {:?} (of {:?}), clock {}",
                            self.next,
                            self.log.newest_cycle(),
                            self.cameras_through,
                            self.simulated_cameras,
                            match self.lockstep {
                                Some(true) => "lockstep",
                                Some(false) => "realtime",
                                None => "not yet reported",
                            }
                        );
                    }
                    break;
                }
                waiting_since = None;
                let chunk = self.chunk(kin)?;
                ports.publish(&chunk)?;
                self.next += SETPOINT_CHUNK_LEN as u64;
                published = true;
            }
            if published {
                ports.notify()?;
            }
            std::thread::sleep(POLL);
        }
        Ok(())
    }

    pub(crate) fn summary(&self) -> LineSummary {
        let buffer = self.scheduler.queue();
        LineSummary {
            conveyor: self.job.conveyor_name.clone(),
            belt_lag_cycles: self.belt_lag,
            account: self.scheduler.account(),
            duplicates: self.scheduler.duplicates(),
            refused: RefusalKind::ALL
                .iter()
                .map(|k| (k.name().to_string(), buffer.refused(*k)))
                .filter(|(_, n)| *n > 0)
                .collect(),
            slowed_picks: self.scheduler.slowed(),
            picks: self.picks.clone(),
            passed: self.passed.clone(),
            planned_through_cycle: self.next.saturating_sub(1),
        }
    }
}

fn detection_of(item: &DetectedItem) -> Detection {
    Detection {
        id: item.id,
        conveyor: item.conveyor,
        camera: item.camera,
        at_latch: delta_conveyor::BeltPoint {
            along_m: item.along_m,
            across_m: item.across_m,
            height_m: item.height_m,
        },
        yaw_rad: item.yaw(),
        latched: EncoderCount(item.latched_count),
    }
}
