//! What every I/O process does the same way, whichever drives it serves (the simulated plant of
//! `delta-sim-io`, the EtherCAT segment of `delta-ethercat-io`): the drive policy of each cycle
//! (torque intake, the torque watchdog, the operator's reset gate, the latched fault, what the
//! drives get), the realtime clock loop behind the [`Drives`] trait, the ports with the start-up
//! wait for a controller, and the summary's common part.

pub mod args;
pub mod clock;
pub mod policy;
pub mod ports;
pub mod summary;

pub use args::{ClockArgs, DurationError};
pub use clock::{ClockError, ClockRecorder, ClockRun, Drives, Measurement, run_realtime};
pub use policy::{Decision, DriveCommand, DrivePolicy, PolicyCounters, TorqueIn};
pub use ports::IoPortError;
pub use ports::{IoPorts, STARTUP_TIMEOUT};
pub use summary::{ClockFigures, IoSummary};
