//! The drain thread's side of the cell: one subscriber per logged service, each drained into
//! the writer's queue with its accounting, and, in flight mode, into the flight recorder's rings
//! (every sample) with only the `[logger.decimation]` of each service to the writer.

use anyhow::{Context, Result, bail};
use delta_config::{LoggerMode, LoggerSection, decimation_due};
use delta_logger::account::{ChannelAccount, drained_cycle};
use delta_logger::flight::FlightRecorder;
use delta_logger::json::Channel;
use delta_logger::sink::Item;
use delta_protocol::registry::{
    CTRL_STATUS, CTRL_TORQUE, IO_STATE, IO_STATUS, PLAN_SETPOINTS, VISION_ITEMS, VISION_STATUS,
};
use delta_protocol::samples::LOGGED_CHANNELS;
use delta_protocol::services::{self, IpcNode, MAX_SUBSCRIBER_BUFFER, PubSubService};
use delta_protocol::{
    CameraStatus, CellName, ControllerStatus, DetectedItem, Header, IoStatus, JointState,
    LoggerStatus, SetpointChunk, TorqueCommand,
};
use delta_service::AtService;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{PortFactory as _, ZeroCopySend, ipc};
use std::sync::mpsc;
use std::time::Instant;

/// What the continuous files keep of a service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Keep {
    /// Every sample (`continuous` mode).
    All,
    /// One in N (`flight` mode, `[logger.decimation]`).
    Every(u32),
    /// Nothing: the service is only in the snapshots.
    Nothing,
}

impl Keep {
    fn of(section: &LoggerSection, channel: Channel) -> Keep {
        match section.mode {
            LoggerMode::Continuous => Keep::All,
            LoggerMode::Flight => match section.decimation.get(channel.leaf()) {
                Some(&n) => Keep::Every(n),
                None => Keep::Nothing,
            },
        }
    }
}

/// A subscriber on every logged service, in the order of [`Channel::ALL`].
pub(crate) struct Subscriptions {
    state: Port<JointState>,
    torque: Port<TorqueCommand>,
    setpoints: Port<SetpointChunk>,
    ctrl_status: Port<ControllerStatus>,
    io_status: Port<IoStatus>,
    items: Port<DetectedItem>,
    cameras: Port<CameraStatus>,
}

impl Subscriptions {
    pub(crate) fn open(
        node: &IpcNode,
        name: &CellName,
        section: &LoggerSection,
    ) -> Result<Subscriptions> {
        let hot = MAX_SUBSCRIBER_BUFFER;
        let setpoints_buffer = services::SETPOINTS_QOS.subscriber_max_buffer_size;
        let keep = |c| Keep::of(section, c);
        Ok(Subscriptions {
            state: Port::open(
                name,
                Channel::IoState,
                IO_STATE.open(node, name)?,
                hot,
                keep(Channel::IoState),
            )?,
            torque: Port::open(
                name,
                Channel::CtrlTorque,
                CTRL_TORQUE.open(node, name)?,
                hot,
                keep(Channel::CtrlTorque),
            )?,
            setpoints: Port::open(
                name,
                Channel::PlanSetpoints,
                PLAN_SETPOINTS.open(node, name)?,
                setpoints_buffer,
                keep(Channel::PlanSetpoints),
            )?,
            ctrl_status: Port::open(
                name,
                Channel::CtrlStatus,
                CTRL_STATUS.open(node, name)?,
                hot,
                keep(Channel::CtrlStatus),
            )?,
            io_status: Port::open(
                name,
                Channel::IoStatus,
                IO_STATUS.open(node, name)?,
                hot,
                keep(Channel::IoStatus),
            )?,
            items: Port::open(
                name,
                Channel::VisionItems,
                VISION_ITEMS.open(node, name)?,
                services::DETECTED_ITEMS_QOS.subscriber_max_buffer_size,
                keep(Channel::VisionItems),
            )?,
            cameras: Port::open(
                name,
                Channel::VisionStatus,
                VISION_STATUS.open(node, name)?,
                services::CAMERA_STATUS_QOS.subscriber_max_buffer_size,
                keep(Channel::VisionStatus),
            )?,
        })
    }

    /// Takes everything buffered on every service, accounted in `accounts`, into the flight
    /// recorder if there is one and, as far as the continuous files keep it, into `tx`; puts the
    /// accounting into `status`; returns how many samples were sent.
    pub(crate) fn drain(
        &mut self,
        accounts: &mut [ChannelAccount; LOGGED_CHANNELS],
        tx: &mpsc::SyncSender<Item>,
        status: &mut LoggerStatus,
        mut flight: Option<&mut FlightRecorder>,
    ) -> Result<u64> {
        let [
            a_state,
            a_torque,
            a_setpoints,
            a_ctrl,
            a_io,
            a_items,
            a_cameras,
        ] = &mut *accounts;
        let now = Instant::now();
        let mut sent = 0;
        sent += self.state.drain(
            a_state,
            |s: &JointState| per_cycle(&s.header, s.validate().is_ok()),
            Item::State,
            tx,
            |s| {
                if let Some(f) = flight.as_deref_mut() {
                    f.state(s, now);
                }
            },
        )?;
        sent += self.torque.drain(
            a_torque,
            |t: &TorqueCommand| per_cycle(&t.header, t.validate().is_ok()),
            Item::Torque,
            tx,
            |t| {
                if let Some(f) = flight.as_deref_mut() {
                    f.torque(t, now);
                }
            },
        )?;
        sent += self.setpoints.drain(
            a_setpoints,
            |c: &SetpointChunk| {
                (
                    c.header.epoch,
                    c.first_cycle,
                    c.end_cycle(),
                    c.validate().is_ok(),
                )
            },
            |c| Item::Setpoints(Box::new(c)),
            tx,
            |c| {
                if let Some(f) = flight.as_deref_mut() {
                    f.setpoints(c);
                }
            },
        )?;
        sent += self.ctrl_status.drain(
            a_ctrl,
            |s: &ControllerStatus| per_cycle(&s.header, s.validate().is_ok()),
            Item::CtrlStatus,
            tx,
            |s| {
                if let Some(f) = flight.as_deref_mut() {
                    f.ctrl_status(s, now);
                }
            },
        )?;
        sent += self.io_status.drain(
            a_io,
            |s: &IoStatus| per_cycle(&s.header, s.validate().is_ok()),
            Item::IoStatus,
            tx,
            |s| {
                if let Some(f) = flight.as_deref_mut() {
                    f.io_status(s, now);
                }
            },
        )?;
        sent += self.items.drain(
            a_items,
            |d: &DetectedItem| per_cycle(&d.header, d.validate().is_ok()),
            Item::VisionItem,
            tx,
            |d| {
                if let Some(f) = flight.as_deref_mut() {
                    f.vision_item(d);
                }
            },
        )?;
        sent += self.cameras.drain(
            a_cameras,
            |c: &CameraStatus| per_cycle(&c.header, c.validate().is_ok()),
            Item::CameraStatus,
            tx,
            |c| {
                if let Some(f) = flight.as_deref_mut() {
                    f.camera_status(c);
                }
            },
        )?;
        // The per-cycle services only: a lockstep clock never waits for a camera.
        let per_cycle = Channel::ALL
            .iter()
            .zip(accounts.iter())
            .filter(|(c, _)| c.per_cycle())
            .map(|(_, a)| a);
        status.drained_cycle = drained_cycle(per_cycle).unwrap_or(u64::MAX);
        for (channel, account) in status.channels.iter_mut().zip(accounts.iter()) {
            *channel = account.status();
        }
        Ok(sent)
    }

    /// Publishers of `io/state`: the I/O process is there.
    pub(crate) fn io_publishers(&self) -> usize {
        self.state.publishers()
    }

    /// Publishers of `ctrl/torque`: the controller is there.
    pub(crate) fn controller_publishers(&self) -> usize {
        self.torque.publishers()
    }

    /// Publishers of `plan/setpoints`: planners are there (two during a hand-over).
    pub(crate) fn planner_publishers(&self) -> usize {
        self.setpoints.publishers()
    }
}

/// One subscribed service and its accounting.
struct Port<T: std::fmt::Debug + ZeroCopySend + 'static> {
    channel: Channel,
    service: PubSubService<T>,
    sub: Subscriber<ipc::Service, T, ()>,
    capacity: usize,
    keep: Keep,
    /// Samples received, for the decimation of the setpoint chunks.
    received: u64,
}

impl<T: std::fmt::Debug + Copy + ZeroCopySend + 'static> Port<T> {
    fn open(
        cell: &CellName,
        channel: Channel,
        service: PubSubService<T>,
        buffer: usize,
        keep: Keep,
    ) -> Result<Port<T>> {
        let sub = service
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .with_context(|| {
                format!(
                    "cannot subscribe to {} (a service admits {} subscribers)",
                    channel.service(cell),
                    services::MAX_SUBSCRIBERS
                )
            })?;
        let capacity = sub.buffer_size();
        Ok(Port {
            channel,
            service,
            sub,
            capacity,
            keep,
            received: 0,
        })
    }

    /// Takes everything buffered; `cycles` gives a sample's epoch, cycle range and validity;
    /// `record` sees every sample, the writer gets those the continuous files keep.
    fn drain(
        &mut self,
        account: &mut ChannelAccount,
        cycles: impl Fn(&T) -> (u64, u64, u64, bool),
        item: impl Fn(T) -> Item,
        tx: &mpsc::SyncSender<Item>,
        mut record: impl FnMut(&T),
    ) -> Result<u64> {
        let mut n = 0;
        while let Some(sample) = self.sub.receive().at(self.channel.leaf())? {
            let value = *sample.payload();
            drop(sample);
            let (epoch, first, end, valid) = cycles(&value);
            match self.channel.sporadic() {
                true => account.record_sporadic(epoch, first, valid),
                false => account.record(epoch, first, end, valid),
            }
            record(&value);
            let kept = match self.keep {
                Keep::All => true,
                Keep::Every(d) => decimation_due(self.channel.per_cycle(), first, self.received, d),
                Keep::Nothing => false,
            };
            self.received += 1;
            if !kept {
                continue;
            }
            match tx.try_send(item(value)) {
                Ok(()) => {}
                Err(mpsc::TrySendError::Full(_)) => account.lost_to_backlog(end - first),
                Err(mpsc::TrySendError::Disconnected(_)) => bail!("the writer thread has stopped"),
            }
            n += 1;
        }
        account.finish_drain(self.capacity);
        Ok(n)
    }

    fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }
}

fn per_cycle(h: &Header, valid: bool) -> (u64, u64, u64, bool) {
    (h.epoch, h.cycle, h.cycle.saturating_add(1), valid)
}
