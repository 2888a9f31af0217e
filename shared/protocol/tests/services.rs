//! The service module opens every service of a cell, and the limits the design depends on hold.

mod common;

use common::IpcSandbox;
use delta_protocol::registry::{
    CTRL_STATUS, CTRL_TORQUE, CTRL_TORQUE_READY, IO_RESET, IO_STATE, IO_STATE_READY, IO_STATUS,
    LOG_SNAPSHOT, LOG_STATUS, PLAN_SETPOINTS, PLAN_SETPOINTS_READY, VISION_ITEMS, VISION_STATUS,
};
use delta_protocol::services::{self, ServiceOpenError, TORQUE_COMMAND_QOS};
use delta_protocol::{CellName, JointState, PROTOCOL_VERSION, TorqueCommand};
use iceoryx2::node::NodeState;
use iceoryx2::prelude::{
    AttributeSpecifier, CallbackProgression, Node, PortFactory as _, SemanticString as _,
    ServiceName, SignalHandlingMode, ZeroCopySend, ipc,
};
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;

fn node(sandbox: &IpcSandbox, name: &str) -> services::IpcNode {
    delta_service::node::create_node(name, &sandbox.config, SignalHandlingMode::Disabled)
        .expect("node")
}

#[test]
fn opens_every_service_twice() {
    let sandbox = IpcSandbox::new("op");
    let cell = CellName::new("c1").unwrap();
    let a = node(&sandbox, "a");
    let b = node(&sandbox, "b");
    // Handles kept alive, so the second round opens what the first created.
    let mut open = Vec::new();
    for n in [&a, &b] {
        open.push((
            IO_STATE.open(n, &cell).unwrap(),
            CTRL_TORQUE.open(n, &cell).unwrap(),
            PLAN_SETPOINTS.open(n, &cell).unwrap(),
            CTRL_STATUS.open(n, &cell).unwrap(),
            IO_STATUS.open(n, &cell).unwrap(),
            IO_STATE_READY.open(n, &cell).unwrap(),
        ));
    }
    assert_eq!(open[0].0.unique_service_id(), open[1].0.unique_service_id());
    assert_eq!(open[0].5.unique_service_id(), open[1].5.unique_service_id());
    let mut alive = 0;
    Node::<ipc::Service>::list(&sandbox.config, |state| {
        if let NodeState::Alive(_) = state {
            alive += 1;
        }
        CallbackProgression::Continue
    })
    .unwrap();
    assert_eq!(alive, 2, "both nodes are listed under the sandbox's config");
}

#[test]
fn torque_admits_exactly_one_publisher() {
    let sandbox = IpcSandbox::new("tq");
    let cell = CellName::new("c1").unwrap();
    let a = node(&sandbox, "controller");
    let b = node(&sandbox, "stray");
    let torque_a = CTRL_TORQUE.open(&a, &cell).unwrap();
    let torque_b = CTRL_TORQUE.open(&b, &cell).unwrap();
    let _first = torque_a
        .publisher_builder()
        .create()
        .expect("first publisher");
    assert!(
        torque_b.publisher_builder().create().is_err(),
        "a second torque publisher was admitted"
    );
    // Subscribers are many: I/O, logger, monitor.
    let _io = torque_b.subscriber_builder().create().unwrap();
    let _logger = torque_a.subscriber_builder().create().unwrap();
}

#[test]
fn refuses_a_torque_service_created_with_more_publishers() {
    let sandbox = IpcSandbox::new("qm");
    let cell = CellName::new("c1").unwrap();
    let stray = node(&sandbox, "stray");
    let name = ServiceName::new(&CTRL_TORQUE.name(&cell)).unwrap();
    let _raw = stray
        .service_builder(&name)
        .publish_subscribe::<TorqueCommand>()
        .max_publishers(3)
        .max_subscribers(TORQUE_COMMAND_QOS.max_subscribers)
        .max_nodes(TORQUE_COMMAND_QOS.max_nodes)
        .history_size(TORQUE_COMMAND_QOS.history_size)
        .subscriber_max_buffer_size(TORQUE_COMMAND_QOS.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(TORQUE_COMMAND_QOS.subscriber_max_borrowed_samples)
        .enable_safe_overflow(TORQUE_COMMAND_QOS.safe_overflow)
        .open_or_create_with_attributes(&services::version_attributes())
        .unwrap();
    let controller = node(&sandbox, "controller");
    match CTRL_TORQUE.open(&controller, &cell) {
        Err(ServiceOpenError::QosMismatch {
            what: "max_publishers",
            expected: 1,
            found: 3,
            ..
        }) => {}
        other => panic!("expected a QoS mismatch, got {other:?}"),
    }
}

#[test]
fn refuses_the_wrong_payload_type() {
    let sandbox = IpcSandbox::new("ty");
    let cell = CellName::new("c1").unwrap();
    let n = node(&sandbox, "n");
    // Keep the service open: dropping the last handle removes it.
    let _state = IO_STATE.open(&n, &cell).unwrap();
    let err = services::open_pub_sub::<TorqueCommand>(
        &n,
        &IO_STATE.name(&cell),
        &services::JOINT_STATE_QOS,
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            ServiceOpenError::PubSub {
                source: PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::IncompatibleTypes
                ),
                ..
            }
        ),
        "{err:?}"
    );
    // The right type still opens.
    services::open_pub_sub::<JointState>(&n, &IO_STATE.name(&cell), &services::JOINT_STATE_QOS)
        .unwrap();
}

#[test]
fn sandbox_cleanup_leaves_nothing() {
    let sandbox = IpcSandbox::new("cl");
    let prefix = sandbox.prefix.clone();
    let root = sandbox.config.global.root_path().to_string();
    {
        let n = node(&sandbox, "n");
        let s = IO_STATE.open(&n, &CellName::new("c1").unwrap()).unwrap();
        let p = s.publisher_builder().create().unwrap();
        p.send_copy(JointState::new(
            delta_protocol::Header::new(0, 0, delta_protocol::Epoch::generate()),
            [0.0; 3],
            [0.0; 3],
            [0.0; 3],
        ))
        .unwrap();
        assert!(
            shm_entries(&prefix) > 0,
            "iceoryx2 segments carry the sandbox prefix"
        );
        assert!(
            std::fs::read_dir(&root).unwrap().count() > 0,
            "static files live under the root"
        );
    }
    drop(sandbox);
    assert_eq!(shm_entries(&prefix), 0);
    assert!(!std::path::Path::new(&root).exists());
}

fn shm_entries(prefix: &str) -> usize {
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
        .count()
}

/// A service as a build of another protocol or iceoryx2 version would create it.
fn other_build_attributes(protocol: &str, iceoryx2: &str) -> AttributeSpecifier {
    let attr = |k: &str| AttributeKey::new(k.as_bytes()).unwrap();
    let val = |v: &str| AttributeValue::new(v.as_bytes()).unwrap();
    AttributeSpecifier::new()
        .define(&attr(services::PROTOCOL_ATTRIBUTE), &val(protocol))
        .unwrap()
        .define(&attr(services::ICEORYX2_ATTRIBUTE), &val(iceoryx2))
        .unwrap()
}

#[test]
fn a_service_of_another_build_is_refused_naming_both_versions() {
    let sandbox = IpcSandbox::new("ver");
    let cell = CellName::new("c1").unwrap();
    let other = node(&sandbox, "other");
    let name = ServiceName::new(&IO_STATE.name(&cell)).unwrap();
    let q = services::JOINT_STATE_QOS;
    let _theirs = other
        .service_builder(&name)
        .publish_subscribe::<JointState>()
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .history_size(q.history_size)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
        .enable_safe_overflow(q.safe_overflow)
        .create_with_attributes(&other_build_attributes(
            &PROTOCOL_VERSION.to_string(),
            "0.10.0",
        ))
        .unwrap();
    let ours = node(&sandbox, "ours");
    let err = IO_STATE.open(&ours, &cell).unwrap_err();
    let text = err.to_string();
    assert!(
        matches!(err, ServiceOpenError::VersionMismatch { .. }),
        "{err:?}"
    );
    for part in [
        &IO_STATE.name(&cell),
        &format!("delta-rt protocol {PROTOCOL_VERSION} with iceoryx2 0.10.0"),
        &format!(
            "delta-rt protocol {PROTOCOL_VERSION} with iceoryx2 {}",
            delta_protocol::ICEORYX2_VERSION
        ),
    ] {
        assert!(text.contains(part), "{part:?} missing from: {text}");
    }
}

/// The payload of a future protocol: another type name, another layout.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("delta::JointState/v3")]
#[repr(C)]
struct JointStateV3 {
    header: delta_protocol::Header,
    q: [f64; 3],
    qdot: [f64; 3],
    tau_measured: [f64; 3],
    motor_temperature: [f64; 3],
}

#[test]
fn a_service_of_a_newer_protocol_is_refused_naming_both_versions() {
    let sandbox = IpcSandbox::new("ver2");
    let cell = CellName::new("c1").unwrap();
    let other = node(&sandbox, "other");
    let name = ServiceName::new(&IO_STATE.name(&cell)).unwrap();
    let _theirs = other
        .service_builder(&name)
        .publish_subscribe::<JointStateV3>()
        .create_with_attributes(&other_build_attributes(
            &(PROTOCOL_VERSION + 1).to_string(),
            delta_protocol::ICEORYX2_VERSION,
        ))
        .unwrap();
    let ours = node(&sandbox, "ours");
    let err = IO_STATE.open(&ours, &cell).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains(&format!(
            "created by a process of delta-rt protocol {} with",
            PROTOCOL_VERSION + 1
        )),
        "{text}"
    );
    assert!(
        text.contains(&format!(
            "this process is delta-rt protocol {PROTOCOL_VERSION} with"
        )),
        "{text}"
    );
}

#[test]
fn every_service_of_the_registry_opens_under_its_name() {
    use delta_protocol::registry::SERVICES;
    let sandbox = IpcSandbox::new("reg");
    let cell = CellName::new("c1").unwrap();
    let n = node(&sandbox, "n");
    let mut opened = vec![
        IO_STATE.open(&n, &cell).unwrap().name().to_string(),
        CTRL_TORQUE.open(&n, &cell).unwrap().name().to_string(),
        PLAN_SETPOINTS.open(&n, &cell).unwrap().name().to_string(),
        CTRL_STATUS.open(&n, &cell).unwrap().name().to_string(),
        IO_STATUS.open(&n, &cell).unwrap().name().to_string(),
        LOG_STATUS.open(&n, &cell).unwrap().name().to_string(),
        VISION_ITEMS.open(&n, &cell).unwrap().name().to_string(),
        VISION_STATUS.open(&n, &cell).unwrap().name().to_string(),
        IO_STATE_READY.open(&n, &cell).unwrap().name().to_string(),
        CTRL_TORQUE_READY
            .open(&n, &cell)
            .unwrap()
            .name()
            .to_string(),
        PLAN_SETPOINTS_READY
            .open(&n, &cell)
            .unwrap()
            .name()
            .to_string(),
        IO_RESET.open(&n, &cell).unwrap().name().to_string(),
        LOG_SNAPSHOT.open(&n, &cell).unwrap().name().to_string(),
    ];
    let mut listed: Vec<String> = SERVICES.iter().map(|s| s.name(&cell)).collect();
    opened.sort();
    listed.sort();
    assert_eq!(opened, listed);
}

#[test]
fn an_observer_opens_what_the_cell_created_and_never_creates() {
    let sandbox = IpcSandbox::new("obs");
    let cell = CellName::new("c1").unwrap();
    let observer = node(&sandbox, "monitor");
    assert!(
        CTRL_STATUS
            .open_existing(&observer, &cell)
            .unwrap()
            .is_none()
    );
    assert!(IO_RESET.open_existing(&observer, &cell).unwrap().is_none());
    // Still absent: the failed opens created nothing.
    assert!(
        CTRL_STATUS
            .open_existing(&observer, &cell)
            .unwrap()
            .is_none()
    );

    let controller = node(&sandbox, "controller");
    let created = CTRL_STATUS.open(&controller, &cell).unwrap();
    let _reset = IO_RESET.open(&controller, &cell).unwrap();
    let seen = CTRL_STATUS
        .open_existing(&observer, &cell)
        .unwrap()
        .expect("the controller created it");
    assert_eq!(seen.unique_service_id(), created.unique_service_id());
    assert!(IO_RESET.open_existing(&observer, &cell).unwrap().is_some());
}

#[test]
fn an_observer_refuses_a_service_of_another_build_naming_both_versions() {
    use delta_protocol::registry::IO_STATE;
    let sandbox = IpcSandbox::new("obsv");
    let cell = CellName::new("c1").unwrap();
    let other = node(&sandbox, "other");
    let q = IO_STATE.qos;
    let _theirs = other
        .service_builder(&ServiceName::new(&IO_STATE.name(&cell)).unwrap())
        .publish_subscribe::<JointState>()
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .history_size(q.history_size)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
        .enable_safe_overflow(q.safe_overflow)
        .create_with_attributes(&other_build_attributes("1", "0.10.0"))
        .unwrap();
    let observer = node(&sandbox, "monitor");
    let err = IO_STATE.open_existing(&observer, &cell).unwrap_err();
    assert!(
        matches!(err, ServiceOpenError::VersionMismatch { .. }),
        "{err:?}"
    );
    assert!(
        err.to_string()
            .contains("delta-rt protocol 1 with iceoryx2 0.10.0"),
        "{err}"
    );
}

#[test]
fn an_observer_refuses_a_torque_service_created_with_more_publishers() {
    use delta_protocol::registry::CTRL_TORQUE;
    let sandbox = IpcSandbox::new("obsq");
    let cell = CellName::new("c1").unwrap();
    let stray = node(&sandbox, "stray");
    let q = CTRL_TORQUE.qos;
    let _raw = stray
        .service_builder(&ServiceName::new(&CTRL_TORQUE.name(&cell)).unwrap())
        .publish_subscribe::<TorqueCommand>()
        .max_publishers(3)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .history_size(q.history_size)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
        .enable_safe_overflow(q.safe_overflow)
        .open_or_create_with_attributes(&services::version_attributes())
        .unwrap();
    let observer = node(&sandbox, "monitor");
    match CTRL_TORQUE.open_existing(&observer, &cell) {
        Err(ServiceOpenError::QosMismatch {
            what: "max_publishers",
            expected: 1,
            found: 3,
            ..
        }) => {}
        other => panic!("expected a QoS mismatch, got {other:?}"),
    }
}
