//! One bridged service: its iceoryx2 subscriber (the logger's way: safe overflow, drained until
//! empty, accounted with `delta_logger::account`), its decimation and its Zenoh publisher.

use anyhow::{Result, anyhow};
use delta_fleet::zenoh;
use delta_logger::account::ChannelAccount;
use delta_logger::json::{self, Channel};
use delta_protocol::services::{self, IpcNode, MAX_SUBSCRIBER_BUFFER, PubSubService};
use delta_protocol::{
    CellName, ControllerStatus, IoStatus, JointState, SetpointChunk, TorqueCommand,
};
use delta_service::AtService;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{ZeroCopySend, ipc};
use serde::Serialize;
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
        json::joint_state(self, out)
    }
}
impl Bridgeable for TorqueCommand {
    fn cycles(&self) -> (u64, u64, u64, bool) {
        per_cycle(&self.header, self.validate().is_ok())
    }
    fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        json::torque(self, out)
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
        json::setpoints(self, out)
    }
}
impl Bridgeable for ControllerStatus {
    fn cycles(&self) -> (u64, u64, u64, bool) {
        per_cycle(&self.header, self.validate().is_ok())
    }
    fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        json::controller_status(self, out)
    }
}
impl Bridgeable for IoStatus {
    fn cycles(&self) -> (u64, u64, u64, bool) {
        per_cycle(&self.header, self.validate().is_ok())
    }
    fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        json::io_status(self, out)
    }
}

fn per_cycle(h: &delta_protocol::Header, valid: bool) -> (u64, u64, u64, bool) {
    (h.epoch, h.cycle, h.cycle.saturating_add(1), valid)
}

/// What the summary says of one service.
#[derive(Debug, Clone, Serialize)]
pub struct PortSummary {
    pub decimation: u32,
    /// Samples put on the network.
    pub published: u64,
    /// Samples that failed to encode or to send (each is also logged once).
    pub send_errors: u64,
    /// What arrived from the cell (received, missing cycles, gaps: possibly lost).
    pub account: ChannelAccount,
}

struct Port<T: Bridgeable> {
    channel: Channel,
    _service: PubSubService<T>,
    sub: Subscriber<ipc::Service, T, ()>,
    capacity: usize,
    // Undeclared before its publisher (fields drop in order).
    _matching: zenoh::matching::MatchingListener<()>,
    publisher: zenoh::pubsub::Publisher<'static>,
    decimation: u32,
    /// Samples received, for the decimation of the setpoint chunks.
    chunks: u64,
    seq: u64,
    send_errors: u64,
    account: ChannelAccount,
    scratch: Vec<u8>,
}

impl<T: Bridgeable> Port<T> {
    fn drain(&mut self) -> Result<()> {
        while let Some(sample) = self.sub.receive().at(self.channel.leaf())? {
            let value = *sample.payload();
            drop(sample);
            let (epoch, first, end, valid) = value.cycles();
            self.account.record(epoch, first, end, valid);
            let due = match self.channel.per_cycle() {
                true => first.is_multiple_of(u64::from(self.decimation)),
                false => self.chunks.is_multiple_of(u64::from(self.decimation)),
            };
            self.chunks += 1;
            if due {
                self.put(&value);
            }
        }
        self.account.finish_drain(self.capacity);
        Ok(())
    }

    fn put(&mut self, value: &T) {
        self.scratch.clear();
        let sent = value
            .encode(&mut self.scratch)
            .map_err(|e| e.to_string())
            .and_then(|()| {
                self.publisher
                    .put(self.scratch.clone())
                    .attachment(delta_fleet::sequence_attachment(self.seq).to_vec())
                    .wait()
                    .map_err(|e| e.to_string())
            });
        match sent {
            Ok(()) => self.seq += 1,
            Err(e) => {
                if self.send_errors == 0 {
                    tracing::warn!(key = %self.publisher.key_expr(), "cannot publish: {e}");
                }
                self.send_errors += 1;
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
    fn summary(&self) -> PortSummary {
        PortSummary {
            decimation: self.decimation,
            published: self.seq,
            send_errors: self.send_errors,
            account: self.account.clone(),
        }
    }
}

fn subscribe<T: Bridgeable>(
    cell: &CellName,
    session: &zenoh::Session,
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
    // Block, not drop: a slow link holds the bridge's drain (whose own buffer then overflows,
    // counted), never a sample already taken from the cell.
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
        _matching: matching,
        publisher,
        decimation,
        chunks: 0,
        seq: 0,
        send_errors: 0,
        account: ChannelAccount::default(),
        scratch: Vec::with_capacity(4096),
    }))
}

/// Subscribes to `channel` of `cell` (opening or creating the service, like the logger, so that
/// a bridge started before the cell has its first cycle) and declares its publisher.
pub fn open(
    node: &IpcNode,
    cell: &CellName,
    session: &zenoh::Session,
    channel: Channel,
    decimation: u32,
) -> Result<Box<dyn Bridged>> {
    let hot = MAX_SUBSCRIBER_BUFFER;
    match channel {
        Channel::IoState => subscribe(
            cell,
            session,
            channel,
            delta_protocol::registry::IO_STATE.open(node, cell)?,
            hot,
            decimation,
        ),
        Channel::CtrlTorque => subscribe(
            cell,
            session,
            channel,
            delta_protocol::registry::CTRL_TORQUE.open(node, cell)?,
            hot,
            decimation,
        ),
        Channel::PlanSetpoints => subscribe(
            cell,
            session,
            channel,
            delta_protocol::registry::PLAN_SETPOINTS.open(node, cell)?,
            services::SETPOINTS_QOS.subscriber_max_buffer_size,
            decimation,
        ),
        Channel::CtrlStatus => subscribe(
            cell,
            session,
            channel,
            delta_protocol::registry::CTRL_STATUS.open(node, cell)?,
            hot,
            decimation,
        ),
        Channel::IoStatus => subscribe(
            cell,
            session,
            channel,
            delta_protocol::registry::IO_STATUS.open(node, cell)?,
            hot,
            decimation,
        ),
    }
}
