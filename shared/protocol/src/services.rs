//! Opens the services of a cell with the quality of service the runtime design asks for, in one
//! place: every process opens them through these functions, so the settings cannot drift apart
//! (iceoryx2 refuses to open a service whose overflow behaviour differs, and treats the other
//! limits as minimum requirements). Which services a cell has, and which QoS each one gets, is
//! the [`registry`](crate::registry).
//!
//! Safe overflow is on everywhere: a slow or killed subscriber loses its oldest samples, it never
//! blocks a real-time publisher (with it off, `send()` blocked 2 s on a SIGKILLed subscriber).
//! The hot services have no history because the publisher delivers history to a new subscriber
//! inside its next `send()`, on the real-time path.

use std::fmt::Debug;

use iceoryx2::prelude::{AttributeVerifier, SemanticString as _, Service as _};
use iceoryx2::prelude::{EventId, Node, PortFactory as _, ServiceName, ZeroCopySend, ipc};
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::messaging_pattern::MessagingPattern;
use iceoryx2::service::service_name::ServiceNameError;
use thiserror::Error;

use crate::header::PROTOCOL_VERSION;

/// The node type every delta-rt process uses (inter-process, ports are `!Send`).
pub type IpcNode = Node<ipc::Service>;
/// An opened publish-subscribe service carrying `T`.
pub type PubSubService<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
/// An opened event service.
pub type EventService = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// Quality of service of a publish-subscribe service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PubSubQos {
    /// Checked to hold exactly on an existing service, not just as a minimum.
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    pub history_size: usize,
    /// The largest buffer a subscriber may ask for (each asks for what its role needs).
    pub subscriber_max_buffer_size: usize,
    pub subscriber_max_borrowed_samples: usize,
    pub safe_overflow: bool,
}

/// Subscribers a service admits: controller or I/O, logger, monitor, deltactl, a bridge, and
/// room for killed ones whose slot is not cleaned up yet.
pub const MAX_SUBSCRIBERS: usize = 8;
/// Nodes that may have a service open at once.
pub const MAX_NODES: usize = 16;
/// Buffer a polling subscriber (logger at 100 Hz behind a 4 kHz loop) needs, with margin.
pub const MAX_SUBSCRIBER_BUFFER: usize = 256;

const HOT: PubSubQos = PubSubQos {
    max_publishers: 1,
    max_subscribers: MAX_SUBSCRIBERS,
    max_nodes: MAX_NODES,
    history_size: 0,
    subscriber_max_buffer_size: MAX_SUBSCRIBER_BUFFER,
    subscriber_max_borrowed_samples: 2,
    safe_overflow: true,
};

/// `io/state`: the newest state for a late subscriber. A conveyor planner plans from the belt
/// count of a state, and in lockstep the I/O process publishes state `k + 1` only once torque `k`
/// is in, which waits for the planner: without the newest state on connect, a planner that
/// subscribed after state 0 would wait for ever.
pub const JOINT_STATE_QOS: PubSubQos = PubSubQos {
    history_size: 1,
    ..HOT
};
pub const TORQUE_COMMAND_QOS: PubSubQos = HOT;
pub const SETPOINTS_QOS: PubSubQos = PubSubQos {
    max_publishers: 2,
    subscriber_max_buffer_size: 64,
    ..HOT
};
pub const CONTROLLER_STATUS_QOS: PubSubQos = PubSubQos {
    history_size: 16,
    ..HOT
};
pub const IO_STATUS_QOS: PubSubQos = PubSubQos {
    history_size: 16,
    ..HOT
};
/// Publishers of detected items at once: simulated cameras and the bridge's vision input.
pub const MAX_VISION_PUBLISHERS: usize = 4;
/// `vision/items`: a sighting lost is an item never picked, so a subscriber's buffer holds
/// a burst (a full image of items from every camera) and the publishers keep no history (a late
/// planner starts with the items seen from then on).
pub const DETECTED_ITEMS_QOS: PubSubQos = PubSubQos {
    max_publishers: MAX_VISION_PUBLISHERS,
    ..HOT
};
/// `vision/status`: a camera's progress, with the newest of each publisher for a late joiner.
pub const CAMERA_STATUS_QOS: PubSubQos = PubSubQos {
    max_publishers: MAX_VISION_PUBLISHERS,
    history_size: MAX_VISION_PUBLISHERS,
    ..HOT
};

/// Loggers that may publish on `log/status` at once.
pub const MAX_LOGGERS: usize = 4;

/// `log/status`: not on any real-time path (only a lockstep clock with `--pace-logger`
/// subscribes); the newest status is all a reader needs.
pub const LOGGER_STATUS_QOS: PubSubQos = PubSubQos {
    max_publishers: MAX_LOGGERS,
    max_subscribers: MAX_SUBSCRIBERS,
    max_nodes: MAX_NODES,
    history_size: 1,
    subscriber_max_buffer_size: 16,
    subscriber_max_borrowed_samples: 2,
    safe_overflow: true,
};

/// `io/state_ready`: state `k` has been published.
pub const STATE_READY: EventId = EventId::new(1);
/// `io/state_ready`: the I/O process closed its notifier (orderly shutdown).
pub const IO_STOPPED: EventId = EventId::new(2);
/// `io/state_ready`: the I/O process was found dead (sent by whichever node cleans it up).
pub const IO_DEAD: EventId = EventId::new(3);

/// Quality of service of an event service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventQos {
    /// Checked to hold exactly on an existing service.
    pub max_notifiers: usize,
    pub max_listeners: usize,
    pub max_nodes: usize,
    pub event_id_max_value: usize,
    pub notifier_dropped_event: EventId,
    pub notifier_dead_event: EventId,
}

pub const STATE_READY_QOS: EventQos = EventQos {
    max_notifiers: 1,
    max_listeners: 4,
    max_nodes: MAX_NODES,
    event_id_max_value: 3,
    notifier_dropped_event: IO_STOPPED,
    notifier_dead_event: IO_DEAD,
};

/// `ctrl/torque_ready`: torque `k` has been published.
pub const TORQUE_READY: EventId = EventId::new(1);
/// `ctrl/torque_ready`: the controller closed its notifier (orderly shutdown).
pub const CTRL_STOPPED: EventId = EventId::new(2);
/// `ctrl/torque_ready`: the controller was found dead.
pub const CTRL_DEAD: EventId = EventId::new(3);

pub const TORQUE_READY_QOS: EventQos = EventQos {
    max_notifiers: 1,
    max_listeners: 4,
    max_nodes: MAX_NODES,
    event_id_max_value: 3,
    notifier_dropped_event: CTRL_STOPPED,
    notifier_dead_event: CTRL_DEAD,
};

/// `plan/setpoints_ready`: a setpoint chunk has been published.
pub const SETPOINTS_READY: EventId = EventId::new(1);
/// `plan/setpoints_ready`: a planner closed its notifier.
pub const PLANNER_STOPPED: EventId = EventId::new(2);
/// `plan/setpoints_ready`: a planner was found dead.
pub const PLANNER_DEAD: EventId = EventId::new(3);

pub const SETPOINTS_READY_QOS: EventQos = EventQos {
    // Predecessor and successor overlap during a hand-over, as on `plan/setpoints`.
    max_notifiers: 2,
    max_listeners: 4,
    max_nodes: MAX_NODES,
    event_id_max_value: 3,
    notifier_dropped_event: PLANNER_STOPPED,
    notifier_dead_event: PLANNER_DEAD,
};

#[derive(Debug, Error)]
pub enum ServiceOpenError {
    #[error("invalid service name {service:?}: {source:?}")]
    InvalidName {
        service: String,
        source: ServiceNameError,
    },
    #[error(
        "cannot open or create {service}: {source:?}; a process built from another protocol version or with other QoS may hold it"
    )]
    PubSub {
        service: String,
        source: PublishSubscribeOpenOrCreateError,
    },
    #[error("cannot open or create event {service}: {source:?}")]
    Event {
        service: String,
        source: EventOpenOrCreateError,
    },
    #[error("cannot open {service}: {source:?}")]
    PubSubOpen {
        service: String,
        source: PublishSubscribeOpenError,
    },
    #[error("cannot open event {service}: {source:?}")]
    EventOpen {
        service: String,
        source: EventOpenError,
    },
    #[error(
        "{service} was created by a process of {theirs}, this process is {ours}: every process of a cell must be built from the same delta-rt protocol and iceoryx2 versions; stop the other build's processes (or rebuild this one) and start again"
    )]
    VersionMismatch {
        service: String,
        ours: BuildVersions,
        theirs: BuildVersions,
    },
    #[error(
        "{service} exists with {what} = {found}, the protocol requires exactly {expected}; a stray process created it: stop every process of the cell and let the service be recreated"
    )]
    QosMismatch {
        service: String,
        what: &'static str,
        expected: usize,
        found: usize,
    },
}

/// The iceoryx2 version this build links. The workspace pins iceoryx2 to exactly this version
/// (a unit test compares them), because iceoryx2 refuses peers of another version with an error
/// that names neither.
pub const ICEORYX2_VERSION: &str = "0.9.3";

/// Service attribute carrying the [`PROTOCOL_VERSION`] of the process that created a service.
pub const PROTOCOL_ATTRIBUTE: &str = "delta-rt.protocol";
/// Service attribute carrying the [`ICEORYX2_VERSION`] of the process that created a service.
pub const ICEORYX2_ATTRIBUTE: &str = "delta-rt.iceoryx2";

/// The versions a process was built with, as read back from a service's attributes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BuildVersions {
    /// `None`: the creator set no such attribute (a build older than the attributes).
    pub protocol: Option<String>,
    pub iceoryx2: Option<String>,
}

impl BuildVersions {
    /// The versions of this build.
    pub fn this_build() -> BuildVersions {
        BuildVersions {
            protocol: Some(PROTOCOL_VERSION.to_string()),
            iceoryx2: Some(ICEORYX2_VERSION.to_owned()),
        }
    }
}

impl std::fmt::Display for BuildVersions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let or_unknown = |v: &Option<String>| v.clone().unwrap_or_else(|| "unknown".to_owned());
        write!(
            f,
            "delta-rt protocol {} with iceoryx2 {}",
            or_unknown(&self.protocol),
            or_unknown(&self.iceoryx2)
        )
    }
}

/// What every service of a cell requires on open and defines on create: this build's versions.
pub fn version_attributes() -> AttributeVerifier {
    let attribute = |key: &str, value: &str| {
        (
            AttributeKey::new(key.as_bytes()).expect("attribute keys are short ASCII constants"),
            AttributeValue::new(value.as_bytes())
                .expect("attribute values are short ASCII constants"),
        )
    };
    let (pk, pv) = attribute(PROTOCOL_ATTRIBUTE, &PROTOCOL_VERSION.to_string());
    let (ik, iv) = attribute(ICEORYX2_ATTRIBUTE, ICEORYX2_VERSION);
    AttributeVerifier::new()
        .require(&pk, &pv)
        .and_then(|v| v.require(&ik, &iv))
        .expect("two attributes are within iceoryx2's limit")
}

/// After an open failed: if the service exists with other version attributes, the error that
/// names both builds; `None` when the versions agree (the failure has another cause).
fn version_mismatch(
    node: &IpcNode,
    name: &ServiceName,
    service: &str,
    pattern: MessagingPattern,
) -> Option<ServiceOpenError> {
    let details = ipc::Service::details(name, node.config(), pattern).ok()??;
    let attributes = details.static_details.attributes();
    let read = |key: &str| {
        let key = AttributeKey::new(key.as_bytes()).ok()?;
        attributes.key_value(&key, 0).map(|v| v.to_string())
    };
    let theirs = BuildVersions {
        protocol: read(PROTOCOL_ATTRIBUTE),
        iceoryx2: read(ICEORYX2_ATTRIBUTE),
    };
    let ours = BuildVersions::this_build();
    (theirs != ours).then(|| ServiceOpenError::VersionMismatch {
        service: service.to_owned(),
        ours,
        theirs,
    })
}

/// `io/reset`: an operator (`deltactl reset`) asks the I/O process to clear its latched fault.
pub const RESET_REQUEST: EventId = EventId::new(1);
/// `io/reset`: an operator tool closed its notifier.
pub const RESET_NOTIFIER_STOPPED: EventId = EventId::new(2);
/// `io/reset`: an operator tool was found dead.
pub const RESET_NOTIFIER_DEAD: EventId = EventId::new(3);

pub const IO_RESET_QOS: EventQos = EventQos {
    // Any operator tool may ask; the I/O process alone listens.
    max_notifiers: 4,
    max_listeners: 2,
    max_nodes: MAX_NODES,
    event_id_max_value: 3,
    notifier_dropped_event: RESET_NOTIFIER_STOPPED,
    notifier_dead_event: RESET_NOTIFIER_DEAD,
};

/// `log/snapshot`: an operator (`deltactl snapshot`) asks every flight-mode logger of the cell
/// to write its flight recorder to a file, as on a fault.
pub const SNAPSHOT_REQUEST: EventId = EventId::new(1);
/// `log/snapshot`: an operator tool closed its notifier.
pub const SNAPSHOT_NOTIFIER_STOPPED: EventId = EventId::new(2);
/// `log/snapshot`: an operator tool was found dead.
pub const SNAPSHOT_NOTIFIER_DEAD: EventId = EventId::new(3);

pub const LOG_SNAPSHOT_QOS: EventQos = EventQos {
    // Any operator tool may ask; every logger of the cell listens.
    max_notifiers: 4,
    max_listeners: MAX_LOGGERS,
    max_nodes: MAX_NODES,
    event_id_max_value: 3,
    notifier_dropped_event: SNAPSHOT_NOTIFIER_STOPPED,
    notifier_dead_event: SNAPSHOT_NOTIFIER_DEAD,
};

/// The builder of an event service with `qos`.
fn event_builder(
    node: &IpcNode,
    name: &ServiceName,
    qos: &EventQos,
) -> iceoryx2::service::builder::event::Builder<ipc::Service> {
    node.service_builder(name)
        .event()
        .max_notifiers(qos.max_notifiers)
        .max_listeners(qos.max_listeners)
        .max_nodes(qos.max_nodes)
        .event_id_max_value(qos.event_id_max_value)
        .disable_notifier_created_event()
        .notifier_dropped_event(qos.notifier_dropped_event)
        .notifier_dead_event(qos.notifier_dead_event)
        .disable_deadline()
}

/// The builder of a publish-subscribe service carrying `T` with `qos`.
fn pub_sub_builder<T: Debug + ZeroCopySend + 'static>(
    node: &IpcNode,
    name: &ServiceName,
    qos: &PubSubQos,
) -> iceoryx2::service::builder::publish_subscribe::Builder<T, (), ipc::Service> {
    node.service_builder(name)
        .publish_subscribe::<T>()
        .max_publishers(qos.max_publishers)
        .max_subscribers(qos.max_subscribers)
        .max_nodes(qos.max_nodes)
        .history_size(qos.history_size)
        .subscriber_max_buffer_size(qos.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(qos.subscriber_max_borrowed_samples)
        .enable_safe_overflow(qos.safe_overflow)
}

/// The limit that iceoryx2 checks only as a minimum but the protocol requires exactly.
fn check_exact(
    service: &str,
    what: &'static str,
    expected: usize,
    found: usize,
) -> Result<(), ServiceOpenError> {
    if found == expected {
        return Ok(());
    }
    Err(ServiceOpenError::QosMismatch {
        service: service.to_owned(),
        what,
        expected,
        found,
    })
}

/// Opens (or creates) an event service with `qos`, and checks that an existing one admits exactly
/// `qos.max_notifiers`.
pub fn open_event(
    node: &IpcNode,
    service: &str,
    qos: &EventQos,
) -> Result<EventService, ServiceOpenError> {
    let name = service_name(service)?;
    let factory = while_in_creation(
        || event_builder(node, &name, qos).open_or_create_with_attributes(&version_attributes()),
        |e| {
            use iceoryx2::service::builder::event::{
                EventCreateError as C, EventOpenError as O, EventOpenOrCreateError as E,
            };
            matches!(
                e,
                E::SystemInFlux
                    | E::EventOpenError(O::HangsInCreation | O::IsMarkedForDestruction)
                    | E::EventCreateError(C::HangsInCreation | C::IsBeingCreatedByAnotherInstance)
            )
        },
    )
    .map_err(|source| {
        version_mismatch(node, &name, service, MessagingPattern::Event).unwrap_or(
            ServiceOpenError::Event {
                service: service.to_owned(),
                source,
            },
        )
    })?;
    let found = factory.static_config().max_notifiers();
    check_exact(service, "max_notifiers", qos.max_notifiers, found)?;
    tracing::debug!(service, "event service open");
    Ok(factory)
}

/// Opens (or creates) a publish-subscribe service with `qos`, and checks that an existing one
/// admits exactly `qos.max_publishers`.
pub fn open_pub_sub<T: Debug + ZeroCopySend + 'static>(
    node: &IpcNode,
    service: &str,
    qos: &PubSubQos,
) -> Result<PubSubService<T>, ServiceOpenError> {
    let name = service_name(service)?;
    let factory = while_in_creation(
        || {
            pub_sub_builder::<T>(node, &name, qos)
                .open_or_create_with_attributes(&version_attributes())
        },
        |e| {
            use iceoryx2::service::builder::publish_subscribe::{
                PublishSubscribeCreateError as C, PublishSubscribeOpenError as O,
                PublishSubscribeOpenOrCreateError as E,
            };
            matches!(
                e,
                E::SystemInFlux
                    | E::PublishSubscribeOpenError(O::HangsInCreation | O::IsMarkedForDestruction)
                    | E::PublishSubscribeCreateError(
                        C::HangsInCreation | C::IsBeingCreatedByAnotherInstance
                    )
            )
        },
    )
    .map_err(|source| {
        version_mismatch(node, &name, service, MessagingPattern::PublishSubscribe).unwrap_or(
            ServiceOpenError::PubSub {
                service: service.to_owned(),
                source,
            },
        )
    })?;
    let found = factory.static_config().max_publishers();
    check_exact(service, "max_publishers", qos.max_publishers, found)?;
    tracing::debug!(service, "publish-subscribe service open");
    Ok(factory)
}

/// Opens a publish-subscribe service that a process of the cell created, for an observer that
/// must leave no trace while the cell is absent: `Ok(None)` if it does not exist, never creates
/// it. The same QoS, exact publisher count and version attributes as [`open_pub_sub`]. It does
/// not wait out a creation under way: an observer attaches again on its own schedule.
pub fn open_existing_pub_sub<T: Debug + ZeroCopySend + 'static>(
    node: &IpcNode,
    service: &str,
    qos: &PubSubQos,
) -> Result<Option<PubSubService<T>>, ServiceOpenError> {
    let name = service_name(service)?;
    let factory = match pub_sub_builder::<T>(node, &name, qos)
        .open_with_attributes(&version_attributes())
    {
        Ok(f) => f,
        Err(PublishSubscribeOpenError::DoesNotExist) => return Ok(None),
        Err(source) => {
            return Err(
                version_mismatch(node, &name, service, MessagingPattern::PublishSubscribe)
                    .unwrap_or(ServiceOpenError::PubSubOpen {
                        service: service.to_owned(),
                        source,
                    }),
            );
        }
    };
    let found = factory.static_config().max_publishers();
    check_exact(service, "max_publishers", qos.max_publishers, found)?;
    tracing::debug!(service, "existing publish-subscribe service open");
    Ok(Some(factory))
}

/// Opens an event service that a process of the cell created: `Ok(None)` if it does not exist,
/// never creates it. The counterpart of [`open_existing_pub_sub`].
pub fn open_existing_event(
    node: &IpcNode,
    service: &str,
    qos: &EventQos,
) -> Result<Option<EventService>, ServiceOpenError> {
    let name = service_name(service)?;
    let factory = match event_builder(node, &name, qos).open_with_attributes(&version_attributes())
    {
        Ok(f) => f,
        Err(EventOpenError::DoesNotExist) => return Ok(None),
        Err(source) => {
            return Err(
                version_mismatch(node, &name, service, MessagingPattern::Event).unwrap_or(
                    ServiceOpenError::EventOpen {
                        service: service.to_owned(),
                        source,
                    },
                ),
            );
        }
    };
    let found = factory.static_config().max_notifiers();
    check_exact(service, "max_notifiers", qos.max_notifiers, found)?;
    tracing::debug!(service, "existing event service open");
    Ok(Some(factory))
}

/// How long a process that creates its node or opens its services at start-up keeps trying while
/// another process is still creating one of their resources. A cycle process's node waits only
/// `[ipc].cycle_creation_timeout_ms` for a half-created resource (so that a broken peer never
/// stalls a cycle), which a creator descheduled for a few milliseconds would otherwise turn into
/// a failed start.
pub const OPEN_IN_CREATION_BUDGET: std::time::Duration = std::time::Duration::from_secs(2);

/// Calls `open` again, for up to [`OPEN_IN_CREATION_BUDGET`], while it fails with an error
/// `in_creation` says is another process's creation still under way.
pub fn while_in_creation<T, E>(
    mut open: impl FnMut() -> Result<T, E>,
    in_creation: impl Fn(&E) -> bool,
) -> Result<T, E> {
    let start = std::time::Instant::now();
    loop {
        match open() {
            Err(e) if in_creation(&e) && start.elapsed() < OPEN_IN_CREATION_BUDGET => {
                std::thread::sleep(std::time::Duration::from_millis(2));
            }
            other => return other,
        }
    }
}

fn service_name(service: &str) -> Result<ServiceName, ServiceOpenError> {
    ServiceName::new(service).map_err(|source| ServiceOpenError::InvalidName {
        service: service.to_owned(),
        source,
    })
}

#[cfg(test)]
mod in_creation_tests {
    use super::*;

    #[test]
    fn another_creation_under_way_is_waited_out_and_any_other_error_returned_at_once() {
        let mut calls = 0;
        let r: Result<u32, &str> = while_in_creation(
            || {
                calls += 1;
                if calls < 3 { Err("in creation") } else { Ok(7) }
            },
            |e| *e == "in creation",
        );
        assert_eq!((r, calls), (Ok(7), 3));
        let mut calls = 0;
        let r: Result<u32, &str> = while_in_creation(
            || {
                calls += 1;
                Err("broken")
            },
            |e| *e == "in creation",
        );
        assert_eq!((r, calls), (Err("broken"), 1));
    }

    #[test]
    fn a_creation_that_never_ends_fails_after_the_budget() {
        let start = std::time::Instant::now();
        let r: Result<(), &str> = while_in_creation(|| Err("in creation"), |_| true);
        assert_eq!(r, Err("in creation"));
        assert!(start.elapsed() >= OPEN_IN_CREATION_BUDGET);
    }
}

#[cfg(test)]
mod version_tests {
    use super::*;

    #[test]
    fn the_iceoryx2_version_constant_is_the_workspace_pin() {
        let manifest =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../Cargo.toml"))
                .expect("workspace manifest");
        let pin = manifest
            .lines()
            .find(|l| l.starts_with("iceoryx2 = "))
            .expect("the workspace pins iceoryx2");
        assert!(
            pin.contains(&format!("\"={ICEORYX2_VERSION}\"")),
            "ICEORYX2_VERSION = {ICEORYX2_VERSION} but the workspace pins: {pin}"
        );
    }

    #[test]
    fn build_versions_name_both_parts() {
        let ours = BuildVersions::this_build().to_string();
        assert_eq!(
            ours,
            format!("delta-rt protocol {PROTOCOL_VERSION} with iceoryx2 {ICEORYX2_VERSION}")
        );
        let unknown = BuildVersions {
            protocol: None,
            iceoryx2: Some("0.10.0".into()),
        };
        assert_eq!(
            unknown.to_string(),
            "delta-rt protocol unknown with iceoryx2 0.10.0"
        );
    }
}
