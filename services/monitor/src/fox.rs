//! The cell's channels, live, over the Foxglove WebSocket protocol (the `foxglove` SDK's server):
//! the same five channels, topics, JSON messages and JSON Schemas as the logger's MCAP files
//! (`delta_logger::json`, `delta_protocol::json`), so a Foxglove layout made for a log file works on the live cell.
//!
//! One more channel, `/delta/<cell>/monitor`, carries the monitor's own snapshot (cell present or
//! absent, its processes, timing statistics) ten times a second, so the app shows "absent" too.
//!
//! A message is encoded only when a client subscribes to its channel. Its log time is the
//! sample's `header.stamp_ns` (CLOCK_MONOTONIC) moved to wall time by the offset measured at
//! start, so the app's clock shows today; the JSON keeps `stamp_ns` as it is.

use crate::model::{Sample, Snapshot};
use delta_logger::json::{Channel, MESSAGE_ENCODING, SCHEMA_ENCODING};
use delta_protocol::CellName;
use delta_protocol::json;
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use std::net::SocketAddr;
use std::sync::Arc;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum BridgeError {
    #[error("Foxglove channel {topic}: {source}")]
    Channel {
        topic: String,
        source: foxglove::FoxgloveError,
    },
    #[error("cannot serve Foxglove WebSocket on {addr}: {source}")]
    Serve {
        addr: SocketAddr,
        source: foxglove::FoxgloveError,
    },
}

/// The running server and its channels.
pub struct Bridge {
    /// Owns the channels and the server's sink (the channels only refer to it).
    _context: Arc<Context>,
    channels: Vec<(Channel, Arc<RawChannel>)>,
    snapshots: Arc<RawChannel>,
    server: Option<foxglove::WebSocketServerHandle>,
    /// CLOCK_REALTIME − CLOCK_MONOTONIC [ns].
    offset_ns: i128,
    buf: Vec<u8>,
    pub addr: SocketAddr,
}

fn realtime_minus_monotonic_ns() -> i128 {
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i128)
        .unwrap_or(0);
    wall - i128::from(delta_rt_support::monotonic_ns())
}

impl Bridge {
    /// Serves the channels of `cell` on `addr` (port 0: any free port, see [`Bridge::addr`]).
    pub fn start(addr: SocketAddr, cell: &CellName) -> Result<Bridge, BridgeError> {
        let ctx = Context::new();
        let mut channels = Vec::new();
        for channel in Channel::ALL {
            let topic = channel.topic(cell);
            let schema = serde_json::to_vec(&channel.schema()).unwrap_or_default();
            let raw = ChannelBuilder::new(topic.clone())
                .context(&ctx)
                .message_encoding(MESSAGE_ENCODING)
                .schema(Schema::new(channel.schema_name(), SCHEMA_ENCODING, schema))
                .add_metadata("type_name", channel.type_name())
                .add_metadata("cycle", channel.cycle_meaning())
                .build_raw()
                .map_err(|source| BridgeError::Channel { topic, source })?;
            channels.push((channel, raw));
        }
        let topic = format!("/delta/{cell}/monitor");
        let schema = serde_json::json!({
            "type": "object",
            "title": "delta.MonitorSnapshot",
            "description": "delta-monitor's picture of the cell: state (running, stale, absent), \
                processes, per-joint values, controller timing statistics [us], planner, I/O",
            "properties": {
                "cell": { "type": "string", "description": "Cell name" },
                "state": { "type": "string", "description": "running, stale or absent" },
            },
        });
        let snapshots = ChannelBuilder::new(topic.clone())
            .context(&ctx)
            .message_encoding(MESSAGE_ENCODING)
            .schema(Schema::new(
                "delta.MonitorSnapshot",
                SCHEMA_ENCODING,
                serde_json::to_vec(&schema).unwrap_or_default(),
            ))
            .build_raw()
            .map_err(|source| BridgeError::Channel { topic, source })?;
        let server = WebSocketServer::new()
            .name(format!("delta-monitor {cell}"))
            .bind(addr.ip().to_string(), addr.port())
            .context(&ctx)
            .start_blocking()
            .map_err(|source| BridgeError::Serve { addr, source })?;
        let addr = SocketAddr::new(addr.ip(), server.port());
        tracing::info!(%addr, "serving Foxglove WebSocket (ws://{addr})");
        Ok(Bridge {
            _context: ctx,
            channels,
            snapshots,
            server: Some(server),
            offset_ns: realtime_minus_monotonic_ns(),
            buf: Vec::with_capacity(4096),
            addr,
        })
    }

    /// Connected clients.
    pub fn clients(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    /// Sends the monitor's snapshot to the clients subscribed to `/delta/<cell>/monitor`.
    pub fn snapshot(&mut self, snap: &Snapshot) {
        if !self.snapshots.has_sinks() {
            return;
        }
        self.buf.clear();
        match serde_json::to_writer(&mut self.buf, snap) {
            Ok(()) => self.snapshots.log(&self.buf),
            Err(e) => tracing::warn!("cannot encode the snapshot: {e}"),
        }
    }

    /// Sends `sample` to the clients subscribed to its channel.
    pub fn forward(&mut self, sample: &Sample) {
        let (channel, stamp) = match sample {
            Sample::State(s) => (Channel::IoState, s.header.stamp_ns),
            Sample::Torque(s) => (Channel::CtrlTorque, s.header.stamp_ns),
            Sample::Setpoints(s) => (Channel::PlanSetpoints, s.header.stamp_ns),
            Sample::Controller(s) => (Channel::CtrlStatus, s.header.stamp_ns),
            Sample::Io(s) => (Channel::IoStatus, s.header.stamp_ns),
            Sample::Item(s) => (Channel::VisionItems, s.header.stamp_ns),
            Sample::Camera(s) => (Channel::VisionStatus, s.header.stamp_ns),
            Sample::Logger(_) => return,
        };
        let Some((_, raw)) = self.channels.iter().find(|(c, _)| *c == channel) else {
            return;
        };
        if !raw.has_sinks() {
            return;
        }
        self.buf.clear();
        let encoded = match sample {
            Sample::State(s) => json::encode(s, &mut self.buf),
            Sample::Torque(s) => json::encode(s, &mut self.buf),
            Sample::Setpoints(s) => json::encode(s.as_ref(), &mut self.buf),
            Sample::Controller(s) => json::encode(s, &mut self.buf),
            Sample::Io(s) => json::encode(s, &mut self.buf),
            Sample::Item(s) => json::encode(s, &mut self.buf),
            Sample::Camera(s) => json::encode(s, &mut self.buf),
            Sample::Logger(_) => return,
        };
        if let Err(e) = encoded {
            tracing::warn!(topic = raw.topic(), "cannot encode a sample: {e}");
            return;
        }
        let log_time = u64::try_from(i128::from(stamp) + self.offset_ns).unwrap_or(stamp);
        raw.log_with_meta(&self.buf, PartialMetadata::with_log_time(log_time));
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        if let Some(server) = self.server.take() {
            // Closes the clients' connections in order; waiting is not needed on exit.
            drop(server.stop());
        }
    }
}
