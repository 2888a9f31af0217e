//! The registry of a cell's services: one entry per service, with its leaf name under
//! `delta/<cell>/`, its payload, its quality of service and, for an event service, the event ids
//! it carries. [`CellName`]'s service names, the open functions of [`services`](crate::services)
//! and every process that lists the services (logger, monitor, doctor, plots) take them from
//! here, so a leaf name is spelled once.
//!
//! The typed constants ([`IO_STATE`], [`CTRL_TORQUE`], ...) open their service with the payload
//! type checked by the compiler; [`SERVICES`] lists them all, type-erased, for whatever iterates.

use std::fmt::Debug;
use std::marker::PhantomData;

use iceoryx2::prelude::{EventId, ZeroCopySend};

use crate::samples::{
    CameraStatus, ControllerStatus, DetectedItem, IoStatus, JointState, LoggerStatus,
    SetpointChunk, TorqueCommand,
};
use crate::services::{
    self, CAMERA_STATUS_QOS, CONTROLLER_STATUS_QOS, CTRL_DEAD, CTRL_STOPPED, DETECTED_ITEMS_QOS,
    EventQos, EventService, IO_DEAD, IO_RESET_QOS, IO_STATUS_QOS, IO_STOPPED, IpcNode,
    JOINT_STATE_QOS, LOG_SNAPSHOT_QOS, LOGGER_STATUS_QOS, PLANNER_DEAD, PLANNER_STOPPED, PubSubQos,
    PubSubService, RESET_NOTIFIER_DEAD, RESET_NOTIFIER_STOPPED, RESET_REQUEST, SETPOINTS_QOS,
    SETPOINTS_READY, SETPOINTS_READY_QOS, SNAPSHOT_NOTIFIER_DEAD, SNAPSHOT_NOTIFIER_STOPPED,
    SNAPSHOT_REQUEST, STATE_READY, STATE_READY_QOS, ServiceOpenError, TORQUE_COMMAND_QOS,
    TORQUE_READY, TORQUE_READY_QOS,
};
use delta_names::CellName;

/// A sample that is the payload of a publish-subscribe service.
pub trait Payload: Debug + Copy + ZeroCopySend + 'static {
    /// The sample's short name (`JointState`), as its validation errors say it.
    const NAME: &'static str;
}

impl Payload for JointState {
    const NAME: &'static str = JointState::NAME;
}
impl Payload for TorqueCommand {
    const NAME: &'static str = TorqueCommand::NAME;
}
impl Payload for SetpointChunk {
    const NAME: &'static str = SetpointChunk::NAME;
}
impl Payload for ControllerStatus {
    const NAME: &'static str = ControllerStatus::NAME;
}
impl Payload for IoStatus {
    const NAME: &'static str = IoStatus::NAME;
}
impl Payload for LoggerStatus {
    const NAME: &'static str = LoggerStatus::NAME;
}
impl Payload for DetectedItem {
    const NAME: &'static str = DetectedItem::NAME;
}
impl Payload for CameraStatus {
    const NAME: &'static str = CameraStatus::NAME;
}

/// What a publish-subscribe service carries, without its Rust type.
#[derive(Debug, Clone, Copy)]
pub struct PayloadInfo {
    /// [`Payload::NAME`].
    pub name: &'static str,
    /// `size_of` the payload: what one sample takes in shared memory, before iceoryx2's header.
    pub size: usize,
    type_name: fn() -> &'static str,
}

impl PayloadInfo {
    pub const fn of<T: Payload>() -> PayloadInfo {
        PayloadInfo {
            name: T::NAME,
            size: size_of::<T>(),
            type_name: iceoryx2_type_name::<T>,
        }
    }

    /// The versioned iceoryx2 type name (`delta::JointState/v2`) that a peer's payload must match.
    pub fn type_name(&self) -> &'static str {
        (self.type_name)()
    }
}

fn iceoryx2_type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` is unsafe because implementors promise a matching layout across
    // processes (the samples' layout test pins it); calling it only reads a static string.
    unsafe { T::type_name() }
}

/// One event id an event service carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NamedEvent {
    pub name: &'static str,
    pub id: EventId,
}

/// A publish-subscribe service of a cell carrying `T`.
#[derive(Debug)]
pub struct PubSub<T> {
    /// The service's name under `delta/<cell>/`.
    pub leaf: &'static str,
    pub qos: PubSubQos,
    payload: PhantomData<fn() -> T>,
}

impl<T: Payload> PubSub<T> {
    const fn new(leaf: &'static str, qos: PubSubQos) -> PubSub<T> {
        PubSub {
            leaf,
            qos,
            payload: PhantomData,
        }
    }

    /// `delta/<cell>/<leaf>`.
    pub fn name(&self, cell: &CellName) -> String {
        cell.service(self.leaf)
    }

    /// Opens (or creates) the service with the protocol's QoS and this build's versions.
    pub fn open(
        &self,
        node: &IpcNode,
        cell: &CellName,
    ) -> Result<PubSubService<T>, ServiceOpenError> {
        services::open_pub_sub(node, &self.name(cell), &self.qos)
    }

    /// Opens the service if a process of the cell created it (`Ok(None)` if it does not exist);
    /// never creates it. For observers.
    pub fn open_existing(
        &self,
        node: &IpcNode,
        cell: &CellName,
    ) -> Result<Option<PubSubService<T>>, ServiceOpenError> {
        services::open_existing_pub_sub(node, &self.name(cell), &self.qos)
    }

    pub const fn payload(&self) -> PayloadInfo {
        PayloadInfo::of::<T>()
    }

    /// The type-erased entry of [`SERVICES`].
    pub const fn entry(&self) -> ServiceEntry {
        ServiceEntry {
            leaf: self.leaf,
            kind: ServiceKind::PubSub {
                payload: self.payload(),
                qos: self.qos,
            },
        }
    }
}

/// An event service of a cell.
#[derive(Debug)]
pub struct Event {
    /// The service's name under `delta/<cell>/`.
    pub leaf: &'static str,
    pub qos: EventQos,
    /// Every event id a listener may receive, the notifiers' dropped and dead events included.
    pub events: &'static [NamedEvent],
}

impl Event {
    /// `delta/<cell>/<leaf>`.
    pub fn name(&self, cell: &CellName) -> String {
        cell.service(self.leaf)
    }

    /// Opens (or creates) the service with the protocol's QoS and this build's versions.
    pub fn open(&self, node: &IpcNode, cell: &CellName) -> Result<EventService, ServiceOpenError> {
        services::open_event(node, &self.name(cell), &self.qos)
    }

    /// Opens the service if a process of the cell created it (`Ok(None)` if it does not exist);
    /// never creates it. For observers.
    pub fn open_existing(
        &self,
        node: &IpcNode,
        cell: &CellName,
    ) -> Result<Option<EventService>, ServiceOpenError> {
        services::open_existing_event(node, &self.name(cell), &self.qos)
    }

    /// The type-erased entry of [`SERVICES`].
    pub const fn entry(&self) -> ServiceEntry {
        ServiceEntry {
            leaf: self.leaf,
            kind: ServiceKind::Event {
                qos: self.qos,
                events: self.events,
            },
        }
    }
}

/// One service of [`SERVICES`].
#[derive(Debug, Clone, Copy)]
pub struct ServiceEntry {
    /// The service's name under `delta/<cell>/`.
    pub leaf: &'static str,
    pub kind: ServiceKind,
}

#[derive(Debug, Clone, Copy)]
pub enum ServiceKind {
    PubSub {
        payload: PayloadInfo,
        qos: PubSubQos,
    },
    Event {
        qos: EventQos,
        events: &'static [NamedEvent],
    },
}

impl ServiceEntry {
    /// `delta/<cell>/<leaf>`.
    pub fn name(&self, cell: &CellName) -> String {
        cell.service(self.leaf)
    }

    pub const fn is_event(&self) -> bool {
        matches!(self.kind, ServiceKind::Event { .. })
    }

    /// The payload of a publish-subscribe service; `None` for an event service.
    pub const fn payload(&self) -> Option<PayloadInfo> {
        match self.kind {
            ServiceKind::PubSub { payload, .. } => Some(payload),
            ServiceKind::Event { .. } => None,
        }
    }
}

/// `io/state`: [`JointState`], I/O → controller; exactly one publisher, one I/O process owns the
/// clock.
pub const IO_STATE: PubSub<JointState> = PubSub::new("io/state", JOINT_STATE_QOS);
/// `ctrl/torque`: [`TorqueCommand`], controller → I/O; exactly one publisher, a second controller
/// or a stray process is refused.
pub const CTRL_TORQUE: PubSub<TorqueCommand> = PubSub::new("ctrl/torque", TORQUE_COMMAND_QOS);
/// `plan/setpoints`: [`SetpointChunk`], planner → controller; predecessor and successor planner
/// overlap in a hand-over.
pub const PLAN_SETPOINTS: PubSub<SetpointChunk> = PubSub::new("plan/setpoints", SETPOINTS_QOS);
/// `ctrl/status`: [`ControllerStatus`], with a short history for late joiners.
pub const CTRL_STATUS: PubSub<ControllerStatus> = PubSub::new("ctrl/status", CONTROLLER_STATUS_QOS);
/// `io/status`: [`IoStatus`], with a short history for late joiners.
pub const IO_STATUS: PubSub<IoStatus> = PubSub::new("io/status", IO_STATUS_QOS);
/// `log/status`: [`LoggerStatus`], each logger's report.
pub const LOG_STATUS: PubSub<LoggerStatus> = PubSub::new("log/status", LOGGER_STATUS_QOS);
/// `vision/items`: [`DetectedItem`], cameras (delta-camera-sim, delta-bridge's vision input) →
/// planner.
pub const VISION_ITEMS: PubSub<DetectedItem> = PubSub::new("vision/items", DETECTED_ITEMS_QOS);
/// `vision/status`: [`CameraStatus`], each camera's progress.
pub const VISION_STATUS: PubSub<CameraStatus> = PubSub::new("vision/status", CAMERA_STATUS_QOS);

/// `io/state_ready`: the I/O process wakes the controller when state `k` is published.
pub const IO_STATE_READY: Event = Event {
    leaf: "io/state_ready",
    qos: STATE_READY_QOS,
    events: &[
        NamedEvent {
            name: "state_ready",
            id: STATE_READY,
        },
        NamedEvent {
            name: "io_stopped",
            id: IO_STOPPED,
        },
        NamedEvent {
            name: "io_dead",
            id: IO_DEAD,
        },
    ],
};
/// `ctrl/torque_ready`: the controller wakes a lockstep I/O process when torque `k` is
/// published.
pub const CTRL_TORQUE_READY: Event = Event {
    leaf: "ctrl/torque_ready",
    qos: TORQUE_READY_QOS,
    events: &[
        NamedEvent {
            name: "torque_ready",
            id: TORQUE_READY,
        },
        NamedEvent {
            name: "ctrl_stopped",
            id: CTRL_STOPPED,
        },
        NamedEvent {
            name: "ctrl_dead",
            id: CTRL_DEAD,
        },
    ],
};
/// `plan/setpoints_ready`: a planner wakes the controller when a chunk is published.
pub const PLAN_SETPOINTS_READY: Event = Event {
    leaf: "plan/setpoints_ready",
    qos: SETPOINTS_READY_QOS,
    events: &[
        NamedEvent {
            name: "setpoints_ready",
            id: SETPOINTS_READY,
        },
        NamedEvent {
            name: "planner_stopped",
            id: PLANNER_STOPPED,
        },
        NamedEvent {
            name: "planner_dead",
            id: PLANNER_DEAD,
        },
    ],
};
/// `io/reset`: an operator asks the I/O process to clear its latched fault.
pub const IO_RESET: Event = Event {
    leaf: "io/reset",
    qos: IO_RESET_QOS,
    events: &[
        NamedEvent {
            name: "reset_request",
            id: RESET_REQUEST,
        },
        NamedEvent {
            name: "reset_notifier_stopped",
            id: RESET_NOTIFIER_STOPPED,
        },
        NamedEvent {
            name: "reset_notifier_dead",
            id: RESET_NOTIFIER_DEAD,
        },
    ],
};

/// `log/snapshot`: an operator asks the cell's flight-mode loggers for a snapshot of their flight
/// recorder; each says it has written one in `LoggerStatus::snapshots`.
pub const LOG_SNAPSHOT: Event = Event {
    leaf: "log/snapshot",
    qos: LOG_SNAPSHOT_QOS,
    events: &[
        NamedEvent {
            name: "snapshot_request",
            id: SNAPSHOT_REQUEST,
        },
        NamedEvent {
            name: "snapshot_notifier_stopped",
            id: SNAPSHOT_NOTIFIER_STOPPED,
        },
        NamedEvent {
            name: "snapshot_notifier_dead",
            id: SNAPSHOT_NOTIFIER_DEAD,
        },
    ],
};

/// Every service of a cell: the publish-subscribe services, then the event services.
pub static SERVICES: [ServiceEntry; 13] = [
    IO_STATE.entry(),
    CTRL_TORQUE.entry(),
    PLAN_SETPOINTS.entry(),
    CTRL_STATUS.entry(),
    IO_STATUS.entry(),
    LOG_STATUS.entry(),
    VISION_ITEMS.entry(),
    VISION_STATUS.entry(),
    IO_STATE_READY.entry(),
    CTRL_TORQUE_READY.entry(),
    PLAN_SETPOINTS_READY.entry(),
    IO_RESET.entry(),
    LOG_SNAPSHOT.entry(),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leaf_names_are_unique_and_valid_below_a_cell() {
        let cell = CellName::new("cell0").unwrap();
        for (i, s) in SERVICES.iter().enumerate() {
            assert!(
                SERVICES[..i].iter().all(|o| o.leaf != s.leaf),
                "{} twice",
                s.leaf
            );
            let name = s.name(&cell);
            assert_eq!(name, format!("delta/cell0/{}", s.leaf));
            iceoryx2::prelude::ServiceName::new(&name).expect("a valid iceoryx2 service name");
        }
    }

    #[test]
    fn an_event_service_lists_every_id_a_listener_can_get() {
        for s in &SERVICES {
            let ServiceKind::Event { qos, events } = s.kind else {
                continue;
            };
            for e in events {
                assert!(
                    e.id.as_value() <= qos.event_id_max_value,
                    "{}: {} = {:?}",
                    s.leaf,
                    e.name,
                    e.id
                );
                let same = events.iter().filter(|o| o.id == e.id || o.name == e.name);
                assert_eq!(same.count(), 1, "{}: {} not unique", s.leaf, e.name);
            }
            for carried in [qos.notifier_dropped_event, qos.notifier_dead_event] {
                assert!(
                    events.iter().any(|e| e.id == carried),
                    "{}: the notifiers' event {carried:?} is not listed",
                    s.leaf
                );
            }
        }
    }

    #[test]
    fn the_payloads_are_the_samples() {
        let info = IO_STATE.payload();
        assert_eq!(info.name, "JointState");
        assert_eq!(info.size, size_of::<JointState>());
        assert_eq!(info.type_name(), "delta::JointState/v2");
        let names: Vec<_> = SERVICES
            .iter()
            .filter_map(|s| s.payload().map(|p| p.name))
            .collect();
        assert_eq!(
            names,
            [
                "JointState",
                "TorqueCommand",
                "SetpointChunk",
                "ControllerStatus",
                "IoStatus",
                "LoggerStatus",
                "DetectedItem",
                "CameraStatus"
            ]
        );
        assert_eq!(SERVICES.iter().filter(|s| s.is_event()).count(), 5);
    }
}
