//! This planner's stream and the ports it goes out on: how it begins (fresh, continuing the
//! running stream, taking it over with a transition, or moving from a held reference), then
//! kept `lookahead_cycles` ahead of the controller.

use crate::plan::{Plan, Transfer, TransferBounds, plan_transfer, reference_of};
use anyhow::{Context, Result, bail};
use delta_protocol::registry::{CTRL_STATUS, PLAN_SETPOINTS, PLAN_SETPOINTS_READY};
use delta_protocol::services::SETPOINTS_READY;
use delta_protocol::{
    ControllerMode, ControllerStatus, Epoch, Header, SETPOINT_CHUNK_LEN, SetpointChunk,
};
use delta_robot::DeltaKinematics;
use delta_rt_support::{monotonic_ns, shutdown};
use delta_service::{AtService, Cell, publish};
use delta_trajectory::{CartesianReference, MotionLimits};
use std::time::{Duration, Instant};

/// Cycles between the status a planner plans from and its first setpoint.
const LEAD_CYCLES: u64 = 40;
/// How long a planner waits for a controller before giving up.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(60);
/// A planner whose controller has published nothing for this long ends by itself.
const CELL_GONE: Duration = Duration::from_secs(5);
/// How long a successor waits to see its predecessor's stream.
const HANDOVER_TIMEOUT: Duration = Duration::from_secs(5);
/// How long a planner keeps planning its take-over from newer chunks of the running stream.
const TAKE_OVER_BUDGET: Duration = Duration::from_secs(5);
/// How often the planner tops up its look-ahead.
const TOP_UP_INTERVAL: Duration = Duration::from_millis(1);

/// What moves are planned with: the kinematics, the motion limits, and the bounds a transfer
/// must keep.
pub(crate) struct Planning<'a> {
    pub(crate) kin: DeltaKinematics,
    pub(crate) limits: MotionLimits,
    pub(crate) bounds: TransferBounds<'a>,
    pub(crate) period_s: f64,
}

type Ipc = iceoryx2::prelude::ipc::Service;

/// The planner's ports on the cell's services.
pub(crate) struct Ports<'c> {
    cell: &'c Cell,
    setpoints: iceoryx2::port::publisher::Publisher<Ipc, SetpointChunk, ()>,
    ready: iceoryx2::port::notifier::Notifier<Ipc>,
    status: iceoryx2::port::subscriber::Subscriber<Ipc, ControllerStatus, ()>,
    /// Declared last: dropped after the ports.
    node: delta_protocol::services::IpcNode,
}

impl<'c> Ports<'c> {
    pub(crate) fn open(cell: &'c Cell) -> Result<Ports<'c>> {
        let node = cell.node(delta_service::Role::Planner)?;
        let setpoints = PLAN_SETPOINTS
            .open(&node, &cell.name)?
            .publisher_builder()
            .create()
            .with_context(|| {
                format!(
                    "cannot publish on {}. It admits two planners, the running one and its \
                     successor during a hand-over (`deltactl swap-planner`); two are running in \
                     cell '{}' (see `deltactl status`)",
                    PLAN_SETPOINTS.name(&cell.name),
                    cell.name
                )
            })?;
        let ready = PLAN_SETPOINTS_READY
            .open(&node, &cell.name)?
            .notifier_builder()
            .default_event_id(SETPOINTS_READY)
            .create()
            .at(PLAN_SETPOINTS_READY.leaf)?;
        let status = CTRL_STATUS
            .open(&node, &cell.name)?
            .subscriber_builder()
            .buffer_size(256)
            .create()
            .at(CTRL_STATUS.leaf)?;
        Ok(Ports {
            cell,
            setpoints,
            ready,
            status,
            node,
        })
    }

    /// The first controller status, waited for up to `STARTUP_TIMEOUT`; `None`: shut down
    /// meanwhile.
    pub(crate) fn first_status(&self) -> Result<Option<ControllerStatus>> {
        let waited = Instant::now();
        loop {
            let mut newest = None;
            while let Some(s) = self.status.receive().at(CTRL_STATUS.leaf)? {
                newest = Some(*s.payload());
            }
            if newest.is_some() {
                return Ok(newest);
            }
            if waited.elapsed() > STARTUP_TIMEOUT {
                bail!(
                    "no controller of cell '{}' published a status within {STARTUP_TIMEOUT:?}",
                    self.cell.name
                );
            }
            if shutdown::requested() {
                return Ok(None);
            }
            std::thread::sleep(TOP_UP_INTERVAL);
        }
    }

    /// The node the ports are on, for more ports.
    pub(crate) fn node(&self) -> &delta_protocol::services::IpcNode {
        &self.node
    }

    /// `status` replaced by the newest the controller published since, if any.
    pub(crate) fn refresh(&self, status: &mut ControllerStatus) -> Result<()> {
        while let Some(s) = self.status.receive().at(CTRL_STATUS.leaf)? {
            *status = *s.payload();
        }
        Ok(())
    }

    pub(crate) fn publish(&self, chunk: &SetpointChunk) -> Result<()> {
        publish(&self.setpoints, chunk).at(PLAN_SETPOINTS.leaf)?;
        Ok(())
    }

    /// Wakes a lockstep controller waiting for setpoints.
    pub(crate) fn notify(&self) -> Result<()> {
        self.ready.notify().at(PLAN_SETPOINTS_READY.leaf)?;
        Ok(())
    }

    /// The newest chunk of the running stream (the predecessor's), waited for up to
    /// `HANDOVER_TIMEOUT`.
    pub(crate) fn newest_chunk(&self) -> Result<SetpointChunk> {
        let chunk_sub = PLAN_SETPOINTS
            .open(&self.node, &self.cell.name)?
            .subscriber_builder()
            .buffer_size(16)
            .create()
            .at(PLAN_SETPOINTS.leaf)?;
        let waited = Instant::now();
        loop {
            let mut last = None;
            while let Some(c) = chunk_sub.receive().at(PLAN_SETPOINTS.leaf)? {
                last = Some(*c.payload());
            }
            if let Some(c) = last {
                return Ok(c);
            }
            if waited.elapsed() > HANDOVER_TIMEOUT || shutdown::requested() {
                bail!(
                    "no running planner published setpoints within {HANDOVER_TIMEOUT:?}; start a \
                     planner without --continue or --take-over"
                );
            }
            std::thread::sleep(TOP_UP_INTERVAL);
        }
    }

    /// The newest chunk of the running stream that starts after cycle `after`.
    fn newer_chunk(&self, after: u64) -> Result<SetpointChunk> {
        loop {
            let c = self.newest_chunk()?;
            if c.first_cycle > after {
                return Ok(c);
            }
            std::thread::sleep(TOP_UP_INTERVAL);
        }
    }
}

/// This planner's stream: its plan, its epoch and the next cycle to publish.
pub(crate) struct Stream {
    pub(crate) plan: Plan,
    pub(crate) epoch: Epoch,
    pub(crate) next: u64,
}

impl Stream {
    /// A fresh cell: the I/O process placed the robot at the motion's start.
    pub(crate) fn fresh(motion: Box<dyn CartesianReference>, status: &ControllerStatus) -> Stream {
        Stream {
            plan: Plan {
                origin: status.header.cycle,
                transfer: None,
                motion,
            },
            epoch: Epoch::generate(),
            next: status.header.cycle,
        }
    }

    /// `--continue`: the running stream's time base, from the end of the predecessor's newest
    /// chunk `seen`.
    pub(crate) fn continuing(motion: Box<dyn CartesianReference>, seen: &SetpointChunk) -> Stream {
        tracing::info!(
            origin = seen.header.cycle,
            from = seen.end_cycle(),
            "continuing the running stream"
        );
        Stream {
            plan: Plan {
                origin: seen.header.cycle,
                transfer: None,
                motion,
            },
            epoch: Epoch::generate(),
            next: seen.end_cycle(),
        }
    }

    /// `--take-over`: a transition from the running stream into the motion, published as one
    /// chunk and taken once the controller's status names this planner's epoch.
    ///
    /// Not every state of the running stream can be left for the new motion: braking from full
    /// speed can carry the robot out of the workspace, and a fast lockstep controller can pass
    /// the takeover cycle before the first chunk is in. Either way the take-over is planned again
    /// from a newer chunk, until `TAKE_OVER_BUDGET` (longer than a job's round trip, which rests
    /// on every station).
    pub(crate) fn taking_over(
        motion: Box<dyn CartesianReference>,
        ports: &Ports,
        planning: &Planning,
        status: &mut ControllerStatus,
    ) -> Result<Stream> {
        let mut stream = Stream {
            plan: Plan {
                origin: 0,
                transfer: None,
                motion,
            },
            epoch: Epoch::generate(),
            next: 0,
        };
        let mut seen = ports.newest_chunk()?;
        let began = Instant::now();
        let mut attempts = 0;
        loop {
            attempts += 1;
            let give_up = began.elapsed() > TAKE_OVER_BUDGET || shutdown::requested();
            stream.next = match prepare_take_over(&mut stream.plan, &seen, planning) {
                Ok(next) => next,
                Err(e) if give_up => {
                    return Err(e.context(format!(
                        "--take-over: no transition from the running stream within \
                         {TAKE_OVER_BUDGET:?} ({attempts} attempts)"
                    )));
                }
                Err(e) => {
                    tracing::debug!("take-over at cycle {} refused: {e:#}", seen.first_cycle);
                    seen = ports.newer_chunk(seen.first_cycle)?;
                    continue;
                }
            };
            // The first chunk alone, then wait for the controller's word.
            ports.publish(&stream.chunk(planning)?)?;
            ports.notify()?;
            if stream.taken(ports, status)? {
                stream.next += SETPOINT_CHUNK_LEN as u64;
                return Ok(stream);
            }
            if give_up {
                bail!(
                    "--take-over: the controller did not take the transition in {attempts} \
                     attempts (it is at cycle {}, mode code {})",
                    status.header.cycle,
                    status.mode
                );
            }
            stream.epoch = Epoch::generate();
            seen = ports.newer_chunk(seen.first_cycle)?;
        }
    }

    /// Whether the controller took this stream's first chunk before it reached the chunk's
    /// cycle, or within `HANDOVER_TIMEOUT`.
    fn taken(&self, ports: &Ports, status: &mut ControllerStatus) -> Result<bool> {
        let waited = Instant::now();
        loop {
            ports.refresh(status)?;
            if status.planner_epoch == self.epoch.raw() {
                return Ok(true);
            }
            if status.header.cycle >= self.next || waited.elapsed() > HANDOVER_TIMEOUT {
                return Ok(false);
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// A holding cell (its planner died): once the controller has brought its reference to
    /// rest, a move from there to the motion's start (`no_transfer`: the motion at once).
    pub(crate) fn from_hold(
        motion: Box<dyn CartesianReference>,
        ports: &Ports,
        planning: &Planning,
        status: &mut ControllerStatus,
        no_transfer: bool,
    ) -> Result<Stream> {
        let waited = Instant::now();
        while status.mode != ControllerMode::Holding as u8 {
            if waited.elapsed() > HANDOVER_TIMEOUT || shutdown::requested() {
                bail!(
                    "the controller is not holding (mode code {}): another planner is running; \
                     use --continue or --take-over (deltactl swap-planner) to take over",
                    status.mode
                );
            }
            std::thread::sleep(TOP_UP_INTERVAL);
            ports.refresh(status)?;
        }
        let begin = status.header.cycle + LEAD_CYCLES;
        let plan = if no_transfer {
            Plan {
                origin: begin,
                transfer: None,
                motion,
            }
        } else {
            let period_s = planning.period_s;
            let held =
                delta_trajectory::cartesian_state(&planning.kin, &reference_of(&status.reference))
                    .context("the held reference")?;
            let transition = plan_transfer(
                &held,
                motion.sample(0.0).p,
                &planning.limits,
                &planning.bounds,
                period_s,
            )
            .context("planning the transfer from the held reference")?;
            let transfer = Transfer {
                start: begin,
                transition,
            };
            tracing::info!(from = ?status.reference.q, cycles = transfer.cycles(period_s), "planning a transfer move from the held reference");
            Plan {
                origin: begin + transfer.cycles(period_s),
                transfer: Some(transfer),
                motion,
            }
        };
        Ok(Stream {
            plan,
            epoch: Epoch::generate(),
            next: begin,
        })
    }

    /// The first cycle this planner publishes.
    pub(crate) fn first_cycle(&self) -> u64 {
        self.plan
            .transfer
            .as_ref()
            .map_or(self.next, |t| t.start.min(self.next))
    }

    /// The chunk of the 32 setpoints from cycle `next`.
    fn chunk(&self, planning: &Planning) -> Result<SetpointChunk> {
        chunk_of(
            &self.plan,
            &planning.kin,
            self.next,
            self.epoch,
            planning.period_s,
        )
    }

    /// Publishes the stream `lookahead` cycles ahead of the controller, until shutdown or until
    /// the controller has published nothing for `CELL_GONE`.
    pub(crate) fn keep_ahead(
        &mut self,
        ports: &Ports,
        planning: &Planning,
        mut status: ControllerStatus,
        lookahead: u64,
    ) -> Result<()> {
        let mut watch = ControllerWatch::new(&status);
        while !shutdown::requested() {
            let Some(current) = watch.poll(ports, &mut status)? else {
                break;
            };
            let mut published = false;
            while self.next < current + lookahead {
                ports.publish(&self.chunk(planning)?)?;
                self.next += SETPOINT_CHUNK_LEN as u64;
                published = true;
            }
            if published {
                ports.notify()?;
            }
            std::thread::sleep(TOP_UP_INTERVAL);
        }
        Ok(())
    }
}

/// The controller as a publishing planner watches it: the newest cycle it has reached, and
/// whether it still publishes.
pub(crate) struct ControllerWatch {
    current: u64,
    last_stamp: u64,
    last_progress: Instant,
}

impl ControllerWatch {
    pub(crate) fn new(status: &ControllerStatus) -> ControllerWatch {
        ControllerWatch {
            current: status.header.cycle,
            last_stamp: status.header.stamp_ns,
            last_progress: Instant::now(),
        }
    }

    /// `status` refreshed; the newest cycle the controller has reached, or `None` once it has
    /// published nothing for `CELL_GONE` (the cell stopped).
    pub(crate) fn poll(
        &mut self,
        ports: &Ports,
        status: &mut ControllerStatus,
    ) -> Result<Option<u64>> {
        ports.refresh(status)?;
        if status.header.cycle > self.current || status.header.stamp_ns != self.last_stamp {
            self.last_stamp = status.header.stamp_ns;
            self.last_progress = Instant::now();
        } else if self.last_progress.elapsed() > CELL_GONE {
            tracing::info!("no controller status for {CELL_GONE:?}: the cell stopped");
            return Ok(None);
        }
        self.current = self.current.max(status.header.cycle);
        Ok(Some(self.current))
    }
}

/// The chunk of the 32 setpoints from cycle `first`; the header's cycle carries the plan's origin
/// (t = 0 of the motion).
fn chunk_of(
    plan: &Plan,
    kin: &DeltaKinematics,
    first: u64,
    epoch: Epoch,
    period_s: f64,
) -> Result<SetpointChunk> {
    let mut chunk = SetpointChunk::empty(Header::new(plan.origin, monotonic_ns(), epoch), first);
    for (i, point) in chunk.points.iter_mut().enumerate() {
        *point = plan.setpoint(kin, first + i as u64, period_s)?;
    }
    chunk.count = SETPOINT_CHUNK_LEN as u32;
    chunk
        .validate()
        .with_context(|| format!("setpoints from cycle {first}"))?;
    Ok(chunk)
}

/// Plans the take-over of the running stream at the first cycle of its newest chunk `seen`
/// (still about `lookahead_cycles` ahead of the controller): a transition from the predecessor's
/// very state there into the motion, so that the controller sees one continuous stream. Returns
/// the takeover cycle.
fn prepare_take_over(plan: &mut Plan, seen: &SetpointChunk, planning: &Planning) -> Result<u64> {
    let period_s = planning.period_s;
    let takeover = seen.first_cycle;
    let from = delta_trajectory::cartesian_state(&planning.kin, &reference_of(&seen.points[0]))
        .context("the running stream's state at the takeover cycle")?;
    let to = plan.motion.sample(0.0).p;
    let transition = plan_transfer(&from, to, &planning.limits, &planning.bounds, period_s)
        .context("planning the transition into the new motion")?;
    let transfer = Transfer {
        start: takeover,
        transition,
    };
    tracing::info!(
        takeover,
        cycles = transfer.cycles(period_s),
        "taking the running stream over"
    );
    plan.origin = takeover + transfer.cycles(period_s);
    plan.transfer = Some(transfer);
    Ok(takeover)
}
