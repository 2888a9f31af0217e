//! The ports every I/O process opens, the start-up wait for a controller, and the intake of a
//! cycle's torque and reset requests.

use crate::TorqueIn;
use delta_protocol::registry::{
    CTRL_STATUS, CTRL_TORQUE, IO_RESET, IO_STATE, IO_STATE_READY, IO_STATUS,
};
use delta_protocol::services::{IpcNode, RESET_REQUEST, STATE_READY, ServiceOpenError};
use delta_protocol::{CellName, Epoch, Header, IoStatus, JointState, TorqueCommand};
use delta_rt_support::shutdown;
use delta_service::{AtService, LoanAhead, PortError, connect_new_subscribers, publish};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use std::time::{Duration, Instant};
use thiserror::Error;

/// How long an I/O process waits for a controller before its first cycle.
pub const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);

/// A port of the I/O process that failed, with iceoryx2's reason.
#[derive(Debug, Error)]
pub enum IoPortError {
    #[error(transparent)]
    Open(#[from] ServiceOpenError),
    #[error(
        "cannot publish on {service}: {source}; another I/O process of cell '{cell}' owns the clock"
    )]
    ClockOwned {
        service: String,
        cell: String,
        source: PublisherCreateError,
    },
    #[error(transparent)]
    Port(#[from] PortError),
    #[error("no controller of cell '{cell}' announced itself within {timeout:?}")]
    NoController { cell: String, timeout: Duration },
}

/// The state and status an I/O process publishes, the torque it takes, the announcement it waits
/// for and the operator's resets it honours.
pub struct IoPorts {
    /// Its next sample is loaned in the slack ([`IoPorts::prepare_next_cycle`]).
    state: LoanAhead<JointState>,
    state_ready: Notifier<ipc::Service>,
    torque: Subscriber<ipc::Service, TorqueCommand, ()>,
    controller_status: Subscriber<ipc::Service, delta_protocol::ControllerStatus, ()>,
    status: Publisher<ipc::Service, IoStatus, ()>,
    resets: Listener<ipc::Service>,
}

impl IoPorts {
    /// Opens the ports; the state publisher is exclusive, so a second I/O process of the cell is
    /// refused here.
    pub fn open(node: &IpcNode, cell: &CellName) -> Result<IoPorts, IoPortError> {
        let state = IO_STATE
            .open(node, cell)?
            .publisher_builder()
            .set_degradation_handler(delta_service::count_failed_connections)
            .create()
            .map_err(|e| IoPortError::ClockOwned {
                service: IO_STATE.name(cell),
                cell: cell.to_string(),
                source: e,
            })?;
        let state_ready = IO_STATE_READY
            .open(node, cell)?
            .notifier_builder()
            .default_event_id(STATE_READY)
            .create()
            .at(IO_STATE_READY.leaf)?;
        let torque = CTRL_TORQUE
            .open(node, cell)?
            .subscriber_builder()
            .buffer_size(4)
            .create()
            .at(CTRL_TORQUE.leaf)?;
        let controller_status = CTRL_STATUS
            .open(node, cell)?
            .subscriber_builder()
            .buffer_size(16)
            .create()
            .at(CTRL_STATUS.leaf)?;
        let status = IO_STATUS
            .open(node, cell)?
            .publisher_builder()
            .set_degradation_handler(delta_service::count_failed_connections)
            .create()
            .at(IO_STATUS.leaf)?;
        let resets = IO_RESET
            .open(node, cell)?
            .listener_builder()
            .create()
            .at(IO_RESET.leaf)?;
        Ok(IoPorts {
            state: LoanAhead::new(
                state,
                JointState::new(Header::ZERO, [0.0; 3], [0.0; 3], [0.0; 3]),
            ),
            state_ready,
            torque,
            controller_status,
            status,
            resets,
        })
    }

    /// Waits until a controller has announced itself (its first status), calling `idle` every
    /// millisecond meanwhile (a bus that must keep cycling). False when shutdown was requested.
    pub fn wait_for_controller(
        &self,
        cell: &CellName,
        mut idle: impl FnMut(),
    ) -> Result<bool, IoPortError> {
        let waited = Instant::now();
        loop {
            let announced = self
                .controller_status
                .receive()
                .at(CTRL_STATUS.leaf)?
                .is_some();
            if announced {
                return Ok(true);
            }
            if shutdown::requested() {
                return Ok(false);
            }
            if waited.elapsed() > STARTUP_TIMEOUT {
                return Err(IoPortError::NoController {
                    cell: cell.to_string(),
                    timeout: STARTUP_TIMEOUT,
                });
            }
            idle();
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// The newest valid torque of this process's `epoch` received since the last call; every
    /// other sample (invalid, or answering another I/O process's states) counts in `rejected`.
    pub fn newest_torque(
        &self,
        epoch: Epoch,
        rejected: &mut u64,
    ) -> Result<Option<TorqueIn>, IoPortError> {
        let mut newest: Option<TorqueIn> = None;
        while let Some(s) = self.torque.receive().at(CTRL_TORQUE.leaf)? {
            let t: TorqueCommand = *s.payload();
            if t.validate().is_err() || t.state_epoch != epoch.raw() {
                *rejected += 1;
                continue;
            }
            if newest.is_none_or(|n| t.header.cycle > n.cycle) {
                newest = Some(TorqueIn {
                    cycle: t.header.cycle,
                    tau: t.tau,
                });
            }
        }
        Ok(newest)
    }

    /// The torque subscriber, for a lockstep clock that waits for the torque of its cycle.
    pub fn torque_subscriber(&self) -> &Subscriber<ipc::Service, TorqueCommand, ()> {
        &self.torque
    }

    /// Whether the operator asked for a reset since the last call.
    pub fn reset_requested(&self) -> Result<bool, IoPortError> {
        let mut requested = false;
        while let Some(id) = self.resets.try_wait_one().at(IO_RESET.leaf)? {
            requested |= id == RESET_REQUEST;
        }
        Ok(requested)
    }

    /// Publishes the state of a cycle and wakes the controller.
    pub fn publish_state(&mut self, state: &JointState) -> Result<(), IoPortError> {
        self.state.publish(state).at(IO_STATE.leaf)?;
        self.state_ready.notify().at(IO_STATE_READY.leaf)?;
        Ok(())
    }

    pub fn publish_status(&self, status: &IoStatus) -> Result<(), IoPortError> {
        Ok(publish(&self.status, status).at(IO_STATUS.leaf)?)
    }

    /// The slack after the cycle's sends: loans the next state sample, so that between the
    /// state's stamp and its arrival at the controller there is only the payload write and the
    /// send, and connects subscribers that attached during the cycle (a logger, a monitor) here
    /// rather than in the next cycle's state send on which the controller waits.
    pub fn prepare_next_cycle(&mut self) -> Result<(), IoPortError> {
        self.state.loan_next().at(IO_STATE.leaf)?;
        self.connect_new_subscribers();
        Ok(())
    }

    /// Connects the subscribers that joined since the last cycle; each receives the newest
    /// state (`io/state` keeps one of history). A lockstep clock waiting for a torque does it
    /// while it waits, so a process that joins then (a conveyor planner, a camera) gets the state
    /// the clock is waiting on.
    pub fn connect_new_subscribers(&self) {
        connect_new_subscribers(self.state.publisher());
        connect_new_subscribers(&self.status);
    }
}
