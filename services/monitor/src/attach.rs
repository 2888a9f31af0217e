//! The monitor's side of the cell's shared memory: subscribers only.
//!
//! - It opens services, it never creates one (the registry's `open_existing`): while the cell
//!   is absent the monitor leaves no trace in its iceoryx2 world, and a service it opens has been
//!   created by a process of the cell with the protocol's QoS and this build's versions. It
//!   checks the exact `max_publishers` like every process does.
//! - It has no publisher and no notifier on any service, so the exact publisher counts the
//!   real-time processes rely on (one I/O process, one controller) are never touched.
//! - Its subscribers use safe overflow like every port of the cell: a monitor that stalls loses
//!   its oldest samples and never blocks a publisher.
//! - [`Ports::detach`] drops every port; a service the cell has left goes away with it.

use crate::model::Sample;
use delta_protocol::registry::{
    CTRL_STATUS, CTRL_TORQUE, IO_STATE, IO_STATUS, LOG_STATUS, PLAN_SETPOINTS, Payload, PubSub,
};
use delta_protocol::services::{IpcNode, MAX_SUBSCRIBER_BUFFER, PubSubService, ServiceOpenError};
use delta_protocol::{
    CellName, ControllerStatus, IoStatus, JointState, LoggerStatus, SetpointChunk, TorqueCommand,
};
use delta_service::{AtService, PortError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{ZeroCopySend, ipc};
use thiserror::Error;

/// Why a service could not be subscribed to (the monitor retries later).
#[derive(Debug, Error)]
pub enum AttachError {
    /// Opened through [`PubSub::open_existing`]: the protocol's QoS, exact publisher count and
    /// version attributes, as every process of the cell opens it.
    #[error(transparent)]
    Open(#[from] ServiceOpenError),
    #[error(transparent)]
    Port(#[from] PortError),
}

/// One subscribed service.
struct Port<T: std::fmt::Debug + ZeroCopySend + 'static> {
    service: String,
    leaf: &'static str,
    // Keeps the service open while the subscriber lives.
    _factory: PubSubService<T>,
    sub: Subscriber<ipc::Service, T, ()>,
}

/// Opens `spec` of `cell` if it exists (`Ok(None)` if not) and subscribes with `buffer` samples.
fn open<T: Payload>(
    node: &IpcNode,
    cell: &CellName,
    spec: &PubSub<T>,
    buffer: usize,
) -> Result<Option<Port<T>>, AttachError> {
    let Some(factory) = spec.open_existing(node, cell)? else {
        return Ok(None);
    };
    let service = spec.name(cell);
    let sub = factory
        .subscriber_builder()
        .buffer_size(buffer.min(spec.qos.subscriber_max_buffer_size))
        .create()
        .at(spec.leaf)?;
    tracing::debug!(service, "subscribed");
    Ok(Some(Port {
        service,
        leaf: spec.leaf,
        _factory: factory,
        sub,
    }))
}

impl<T: std::fmt::Debug + Copy + ZeroCopySend + 'static> Port<T> {
    /// Takes everything buffered.
    fn drain(
        &self,
        wrap: impl Fn(T) -> Sample,
        out: &mut impl FnMut(Sample),
    ) -> Result<(), AttachError> {
        loop {
            let received = self.sub.receive().at(self.leaf)?;
            let Some(sample) = received else {
                return Ok(());
            };
            let value = *sample.payload();
            drop(sample);
            out(wrap(value));
        }
    }
}

/// The monitor's subscribers on the six services of a cell; each is opened once it exists.
#[derive(Default)]
pub struct Ports {
    state: Option<Port<JointState>>,
    torque: Option<Port<TorqueCommand>>,
    setpoints: Option<Port<SetpointChunk>>,
    controller: Option<Port<ControllerStatus>>,
    io: Option<Port<IoStatus>>,
    logger: Option<Port<LoggerStatus>>,
}

fn try_open<T: Payload>(
    slot: &mut Option<Port<T>>,
    node: &IpcNode,
    cell: &CellName,
    spec: &PubSub<T>,
    buffer: usize,
    errors: &mut Vec<AttachError>,
) {
    if slot.is_none() {
        match open(node, cell, spec, buffer) {
            Ok(p) => *slot = p,
            Err(e) => errors.push(e),
        }
    }
}

impl Ports {
    /// Subscribes to every service of `cell` that exists and is not subscribed yet; returns what
    /// failed (the rest is attached all the same).
    pub fn attach(&mut self, node: &IpcNode, cell: &CellName) -> Vec<AttachError> {
        let hot = MAX_SUBSCRIBER_BUFFER;
        let mut errors = Vec::new();
        let e = &mut errors;
        try_open(&mut self.state, node, cell, &IO_STATE, hot, e);
        try_open(&mut self.torque, node, cell, &CTRL_TORQUE, hot, e);
        let sp = PLAN_SETPOINTS.qos.subscriber_max_buffer_size;
        try_open(&mut self.setpoints, node, cell, &PLAN_SETPOINTS, sp, e);
        try_open(&mut self.controller, node, cell, &CTRL_STATUS, hot, e);
        try_open(&mut self.io, node, cell, &IO_STATUS, hot, e);
        let lg = LOG_STATUS.qos.subscriber_max_buffer_size;
        try_open(&mut self.logger, node, cell, &LOG_STATUS, lg, e);
        errors
    }

    /// Whether every service is subscribed (`log/status` exists only while a logger runs).
    pub fn complete(&self) -> bool {
        self.cell_complete() && self.logger.is_some()
    }

    /// Whether the five services of the cell proper are subscribed.
    pub fn cell_complete(&self) -> bool {
        self.state.is_some()
            && self.torque.is_some()
            && self.setpoints.is_some()
            && self.controller.is_some()
            && self.io.is_some()
    }

    /// The services subscribed to.
    pub fn attached(&self) -> Vec<String> {
        [
            self.state.as_ref().map(|p| &p.service),
            self.torque.as_ref().map(|p| &p.service),
            self.setpoints.as_ref().map(|p| &p.service),
            self.controller.as_ref().map(|p| &p.service),
            self.io.as_ref().map(|p| &p.service),
            self.logger.as_ref().map(|p| &p.service),
        ]
        .into_iter()
        .flatten()
        .cloned()
        .collect()
    }

    /// Drops every subscriber (and with it the monitor's hold on the services).
    pub fn detach(&mut self) {
        *self = Ports::default();
    }

    /// Hands everything buffered on every subscribed service to `out`.
    pub fn drain(&mut self, out: &mut impl FnMut(Sample)) -> Result<(), AttachError> {
        if let Some(p) = &self.state {
            p.drain(Sample::State, out)?;
        }
        if let Some(p) = &self.torque {
            p.drain(Sample::Torque, out)?;
        }
        if let Some(p) = &self.setpoints {
            p.drain(|c| Sample::Setpoints(Box::new(c)), out)?;
        }
        if let Some(p) = &self.controller {
            p.drain(Sample::Controller, out)?;
        }
        if let Some(p) = &self.io {
            p.drain(Sample::Io, out)?;
        }
        if let Some(p) = &self.logger {
            p.drain(Sample::Logger, out)?;
        }
        Ok(())
    }
}
