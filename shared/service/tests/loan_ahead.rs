//! A sample loaned ahead is invisible until it is published, and every publish delivers exactly
//! its value, in order, whether a sample was loaned ahead or not.

#[path = "../../protocol/tests/common/mod.rs"]
mod common;

use common::IpcSandbox;
use delta_protocol::registry::CTRL_TORQUE;
use delta_protocol::{CellName, Epoch, Header, TorqueCommand};
use delta_service::LoanAhead;
use iceoryx2::prelude::SignalHandlingMode;

fn torque(k: u64, nm: f64) -> TorqueCommand {
    let epoch = Epoch::from_raw(3).unwrap();
    TorqueCommand::new(Header::new(k, 1_000 + k, epoch), 5, [nm, -nm, 2.0 * nm])
}

#[test]
fn a_sample_loaned_ahead_carries_only_what_is_published() {
    let sandbox = IpcSandbox::new("la");
    let node =
        delta_service::node::create_node("la", &sandbox.config, SignalHandlingMode::Disabled)
            .expect("node");
    let cell = CellName::new("c1").unwrap();
    let service = CTRL_TORQUE.open(&node, &cell).unwrap();
    let subscriber = service.subscriber_builder().create().unwrap();
    let placeholder = torque(0, f64::NAN);
    let mut torque_out = LoanAhead::new(service.publisher_builder().create().unwrap(), placeholder);
    let received = || {
        let mut got = Vec::new();
        while let Some(s) = subscriber.receive().unwrap() {
            got.push(*s.payload());
        }
        got
    };

    // Without a loan ahead, the publish loans for itself.
    assert!(!torque_out.is_loaned());
    torque_out.publish(&torque(1, 1.0)).unwrap();
    assert_eq!(received(), [torque(1, 1.0)]);

    // Loaned ahead: nothing reaches the subscriber until the publish, and a second loan_next keeps
    // the one sample.
    torque_out.loan_next().unwrap();
    torque_out.loan_next().unwrap();
    assert!(torque_out.is_loaned());
    assert_eq!(received(), []);
    torque_out.publish(&torque(2, 2.5)).unwrap();
    assert!(!torque_out.is_loaned());
    assert_eq!(received(), [torque(2, 2.5)]);
    for k in 3..40 {
        torque_out.loan_next().unwrap();
        assert_eq!(received(), [], "cycle {k}: only the publish sends");
        torque_out.publish(&torque(k, k as f64)).unwrap();
        assert_eq!(
            received(),
            [torque(k, k as f64)],
            "the placeholder never goes out"
        );
    }
}
