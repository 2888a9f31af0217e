//! Typed errors of the ports: what failed at which service.
//!
//! iceoryx2's port errors are small `Copy` enums, kept as they are: building a [`PortError`]
//! allocates nothing, so a cycle may return one. A binary adds its own context with `anyhow`.

use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::update_connections::ConnectionFailure;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2_cal::event::ListenerWaitError;
use thiserror::Error;

/// What a port failed to do, with iceoryx2's reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum PortFailure {
    #[error("creating its publisher failed: {0}")]
    CreatePublisher(#[from] PublisherCreateError),
    #[error("creating its subscriber failed: {0}")]
    CreateSubscriber(#[from] SubscriberCreateError),
    #[error("creating its notifier failed: {0}")]
    CreateNotifier(#[from] NotifierCreateError),
    #[error("creating its listener failed: {0}")]
    CreateListener(#[from] ListenerCreateError),
    #[error("loaning a sample failed: {0}")]
    Loan(#[from] LoanError),
    #[error("sending failed: {0}")]
    Send(#[from] SendError),
    #[error("connecting to its peers failed: {0}")]
    Connect(#[from] ConnectionFailure),
    #[error("receiving failed: {0}")]
    Receive(#[from] ReceiveError),
    #[error("notifying failed: {0}")]
    Notify(#[from] NotifierNotifyError),
    #[error("waiting for an event failed: {0}")]
    Wait(#[from] ListenerWaitError),
    /// `ppoll` on the listener's socket failed with this `errno`.
    #[error("polling its listener failed: {}", std::io::Error::from_raw_os_error(*.0))]
    Poll(i32),
}

/// A port of `service` (the registry's leaf name, e.g. `io/state`) that failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("{service}: {failure}")]
pub struct PortError {
    pub service: &'static str,
    pub failure: PortFailure,
}

/// Names the service of a port's result: `subscriber.receive().at(IO_STATE.leaf)?`.
pub trait AtService<T> {
    fn at(self, service: &'static str) -> Result<T, PortError>;
}

impl<T, E: Into<PortFailure>> AtService<T> for Result<T, E> {
    fn at(self, service: &'static str) -> Result<T, PortError> {
        self.map_err(|e| PortError {
            service,
            failure: e.into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_error_names_its_service_and_what_failed() {
        let result: Result<(), ReceiveError> = Err(ReceiveError::ExceedsMaxBorrows);
        let err = result.at("io/state").unwrap_err();
        assert_eq!(
            err.failure,
            PortFailure::Receive(ReceiveError::ExceedsMaxBorrows)
        );
        let text = err.to_string();
        assert!(text.starts_with("io/state: receiving failed: "), "{text}");
        assert!(text.contains("ExceedsMaxBorrows"), "{text}");
    }

    #[test]
    fn a_failed_poll_says_the_operating_system_reason() {
        let text = PortError {
            service: "ctrl/torque_ready",
            failure: PortFailure::Poll(libc::EBADF),
        }
        .to_string();
        assert!(text.contains("Bad file descriptor"), "{text}");
    }
}
