//! The wire's codes for the configuration's choices: the protocol and the parameter crate do not
//! know each other, the processes (through this crate) know both.

use delta_config::{ClockMode, IoBackend};
use delta_protocol::{BackendKind, ClockKind};

/// The code of a clock mode on the wire (`IoStatus::clock`).
pub fn clock_kind(mode: ClockMode) -> ClockKind {
    match mode {
        ClockMode::Realtime => ClockKind::Realtime,
        ClockMode::Lockstep => ClockKind::Lockstep,
    }
}

/// The code of an I/O backend on the wire (`IoStatus::backend`).
pub fn backend_kind(io: IoBackend) -> BackendKind {
    match io {
        IoBackend::Sim => BackendKind::Simulation,
        IoBackend::Ethercat => BackendKind::EtherCat,
    }
}
