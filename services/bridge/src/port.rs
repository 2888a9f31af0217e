//! One bridged service: its iceoryx2 subscriber (the logger's way: safe overflow, drained until
//! empty, accounted with `delta_logger::account`), its decimation, and its lane of the outbox
//! (`outbox`: the Zenoh publisher's thread, which alone may wait for the network).

use crate::outbox::{Lane, OutboxBuilder};
use anyhow::{Result, anyhow};
use delta_bridge::PortSummary;
use delta_fleet::zenoh;
use delta_logger::account::ChannelAccount;
use delta_logger::json::Channel;
use delta_protocol::json;
use delta_protocol::services::{self, IpcNode, MAX_SUBSCRIBER_BUFFER, PubSubService};
use delta_protocol::{
    CameraStatus, CellName, ControllerStatus, DetectedItem, IoStatus, JointState, SetpointChunk,
    TorqueCommand,
};
use delta_service::AtService;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{ZeroCopySend, ipc};
use zenoh::Wait;
use zenoh::qos::CongestionControl;

/// A sample the bridge publishes: its place in the cycle sequence and its JSON (the logger's).
trait Bridgeable: std::fmt::Debug + Copy + ZeroCopySend + 'static {
    /// Producer epoch, first cycle, end cycle, valid.
    fn cycles(&self) -> (u64, u64, u64, bool);
    fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()>;
}

impl Bridgeable for JointState {
    fn cycles(&self) -> (u64, u64, u64, bool) {
        per_cycle(&self.header, self.validate().is_ok())
    }
    fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        json::encode(self, out)
    }
}
impl Bridgeable for TorqueCommand {
    fn cycles(&self) -> (u64, u64, u64, bool) {
        per_cycle(&self.header, self.validate().is_ok())
    }
    fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        json::encode(self, out)
    }
}
impl Bridgeable for SetpointChunk {
    fn cycles(&self) -> (u64, u64, u64, bool) {
        (
            self.header.epoch,
            self.first_cycle,
            self.end_cycle(),
            self.validate().is_ok(),
        )
    }
    fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        json::encode(self, out)
    }
}
impl Bridgeable for ControllerStatus {
    fn cycles(&self) -> (u64, u64, u64, bool) {
        per_cycle(&self.header, self.validate().is_ok())
    }
    fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        json::encode(self, out)
    }
}
impl Bridgeable for IoStatus {
    fn cycles(&self) -> (u64, u64, u64, bool) {
        per_cycle(&self.header, self.validate().is_ok())
    }
    fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        json::encode(self, out)
    }
}

impl Bridgeable for DetectedItem {
    fn cycles(&self) -> (u64, u64, u64, bool) {
        per_cycle(&self.header, self.validate().is_ok())
    }
    fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        json::encode(self, out)
    }
}
impl Bridgeable for CameraStatus {
    fn cycles(&self) -> (u64, u64, u64, bool) {
        per_cycle(&self.header, self.validate().is_ok())
    }
    fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        json::encode(self, out)
    }
}

fn per_cycle(h: &delta_protocol::Header, valid: bool) -> (u64, u64, u64, bool) {
    (h.epoch, h.cycle, h.cycle.saturating_add(1), valid)
}

struct Port<T: Bridgeable> {
    channel: Channel,
    _service: PubSubService<T>,
    sub: Subscriber<ipc::Service, T, ()>,
    capacity: usize,
    /// Undeclared before its publisher, which the outbox's sender drops once it ends.
    matching: Option<zenoh::matching::MatchingListener<()>>,
    lane: Lane,
    decimation: u32,
    /// Samples received, for the decimation of the services that are not per cycle.
    chunks: u64,
    encode_errors: u64,
    account: ChannelAccount,
}

impl<T: Bridgeable> Port<T> {
    fn drain(&mut self) -> Result<()> {
        while let Some(sample) = self.sub.receive().at(self.channel.leaf())? {
            let value = *sample.payload();
            drop(sample);
            let (epoch, first, end, valid) = value.cycles();
            match self.channel.sporadic() {
                true => self.account.record_sporadic(epoch, first, valid),
                false => self.account.record(epoch, first, end, valid),
            }
            let due = delta_config::decimation_due(
                self.channel.per_cycle(),
                first,
                self.chunks,
                self.decimation,
            );
            self.chunks += 1;
            if due {
                self.put(&value);
            }
        }
        self.account.finish_drain(self.capacity);
        Ok(())
    }

    fn put(&mut self, value: &T) {
        let mut payload = Vec::with_capacity(1024);
        match value.encode(&mut payload) {
            Ok(()) => {
                let through = self.account.last_cycle.unwrap_or(u64::MAX);
                self.lane.offer(payload, through);
            }
            Err(e) => {
                if self.encode_errors == 0 {
                    tracing::warn!(service = self.channel.leaf(), "cannot encode: {e}");
                }
                self.encode_errors += 1;
            }
        }
    }
}

/// A bridged service of any payload.
pub trait Bridged {
    fn drain(&mut self) -> Result<()>;
    fn channel(&self) -> Channel;
    fn leaf(&self) -> &'static str {
        self.channel().leaf()
    }
    fn account(&self) -> &ChannelAccount;
    /// The newest cycle through which this service is on the network (pacing).
    fn pace_cycle(&self) -> Option<u64>;
    /// Queues nothing more (the bridge is stopping).
    fn close(&mut self);
    fn summary(&self) -> PortSummary;
}

impl<T: Bridgeable> Bridged for Port<T> {
    fn drain(&mut self) -> Result<()> {
        Port::drain(self)
    }
    fn channel(&self) -> Channel {
        self.channel
    }
    fn account(&self) -> &ChannelAccount {
        &self.account
    }
    fn pace_cycle(&self) -> Option<u64> {
        self.lane.progress().pace_cycle(self.account.last_cycle)
    }
    fn close(&mut self) {
        if let Some(m) = self.matching.take()
            && let Err(e) = m.undeclare().wait()
        {
            tracing::warn!(service = self.channel.leaf(), "matching listener: {e}");
        }
        self.lane.close();
    }
    fn summary(&self) -> PortSummary {
        let progress = self.lane.progress();
        PortSummary {
            decimation: self.decimation,
            published: progress.sent() - progress.send_errors(),
            dropped: self.lane.dropped(),
            send_errors: self.encode_errors + progress.send_errors(),
            account: self.account.clone(),
        }
    }
}

fn subscribe<T: Bridgeable>(
    cell: &CellName,
    session: &zenoh::Session,
    outbox: &mut OutboxBuilder,
    channel: Channel,
    service: PubSubService<T>,
    buffer: usize,
    decimation: u32,
) -> Result<Box<dyn Bridged>> {
    let sub = service
        .subscriber_builder()
        .buffer_size(buffer)
        .create()
        .map_err(|e| {
            anyhow!(
                "cannot subscribe to {}: {e:?} (a service admits {} subscribers)",
                channel.service(cell),
                services::MAX_SUBSCRIBERS
            )
        })?;
    let capacity = sub.buffer_size();
    let key = delta_fleet::sample_key(cell, channel.leaf());
    // Block, not drop: a reader that keeps up gets every sample. Only the outbox's sender
    // thread waits; the drain drops what a full outbox refuses, counted.
    let publisher = session
        .declare_publisher(key.clone())
        .encoding(delta_fleet::sample_encoding(&channel.schema_name()))
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow!("Zenoh publisher {key}: {e}"))?;
    let shown = key.clone();
    let matching = publisher
        .matching_listener()
        .callback(move |s| tracing::info!("{shown}: remote subscribers matching: {}", s.matching()))
        .wait()
        .map_err(|e| anyhow!("Zenoh matching listener {key}: {e}"))?;
    // The JSON Schema, for readers in any language.
    let schema_key = delta_fleet::schema_key(cell, channel.leaf());
    let schema = serde_json::to_string(&channel.schema())?;
    // Each reply is keyed by its own service's schema key, not the query's (a wildcard query,
    // `delta/<cell>/schema/**`, would otherwise get every schema under one key, consolidated
    // into one reply).
    let own_key = schema_key.clone();
    session
        .declare_queryable(schema_key.clone())
        .callback(move |q| {
            if let Err(e) = q
                .reply(own_key.clone(), schema.clone())
                .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                .wait()
            {
                tracing::warn!("schema reply: {e}");
            }
        })
        .background()
        .wait()
        .map_err(|e| anyhow!("Zenoh queryable {schema_key}: {e}"))?;
    Ok(Box::new(Port {
        channel,
        _service: service,
        sub,
        capacity,
        matching: Some(matching),
        lane: outbox.lane(Box::new(publisher)),
        decimation,
        chunks: 0,
        encode_errors: 0,
        account: ChannelAccount::default(),
    }))
}

/// Subscribes to `channel` of `cell` (opening or creating the service, like the logger, so that
/// a bridge started before the cell has its first cycle) and declares its publisher.
pub fn open(
    node: &IpcNode,
    cell: &CellName,
    session: &zenoh::Session,
    outbox: &mut OutboxBuilder,
    channel: Channel,
    decimation: u32,
) -> Result<Box<dyn Bridged>> {
    let hot = MAX_SUBSCRIBER_BUFFER;
    match channel {
        Channel::IoState => subscribe(
            cell,
            session,
            outbox,
            channel,
            delta_protocol::registry::IO_STATE.open(node, cell)?,
            hot,
            decimation,
        ),
        Channel::CtrlTorque => subscribe(
            cell,
            session,
            outbox,
            channel,
            delta_protocol::registry::CTRL_TORQUE.open(node, cell)?,
            hot,
            decimation,
        ),
        Channel::PlanSetpoints => subscribe(
            cell,
            session,
            outbox,
            channel,
            delta_protocol::registry::PLAN_SETPOINTS.open(node, cell)?,
            services::SETPOINTS_QOS.subscriber_max_buffer_size,
            decimation,
        ),
        Channel::CtrlStatus => subscribe(
            cell,
            session,
            outbox,
            channel,
            delta_protocol::registry::CTRL_STATUS.open(node, cell)?,
            hot,
            decimation,
        ),
        Channel::IoStatus => subscribe(
            cell,
            session,
            outbox,
            channel,
            delta_protocol::registry::IO_STATUS.open(node, cell)?,
            hot,
            decimation,
        ),
        Channel::VisionItems => subscribe(
            cell,
            session,
            outbox,
            channel,
            delta_protocol::registry::VISION_ITEMS.open(node, cell)?,
            services::DETECTED_ITEMS_QOS.subscriber_max_buffer_size,
            decimation,
        ),
        Channel::VisionStatus => subscribe(
            cell,
            session,
            outbox,
            channel,
            delta_protocol::registry::VISION_STATUS.open(node, cell)?,
            services::CAMERA_STATUS_QOS.subscriber_max_buffer_size,
            decimation,
        ),
    }
}
