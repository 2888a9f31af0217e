//! The EtherCAT segment as the I/O processes' realtime clock sees it ([`delta_io::Drives`]).

use crate::engine::{Engine, Measured};
use delta_io::{DrivePolicy, Drives, Measurement, TorqueIn};
use delta_protocol::CONVEYORS_MAX;
use delta_rt_support::{Histogram, monotonic_ns};
use futures_lite::future::block_on;
use std::convert::Infallible;

/// The engine driven from the clock thread, with the time of each bus exchange (outputs sent to
/// inputs back). A bus fault is latched by the engine, never an error of the loop.
pub struct BusDrives<'md> {
    pub engine: Engine<'md>,
    pub exchange: Histogram,
}

impl<'md> BusDrives<'md> {
    pub fn new(engine: Engine<'md>) -> Self {
        Self {
            engine,
            exchange: Histogram::new(),
        }
    }
}

impl Drives for BusDrives<'_> {
    type Error = Infallible;

    fn policy(&self) -> &DrivePolicy {
        self.engine.policy()
    }

    fn cycle(
        &mut self,
        k: u64,
        newest: Option<TorqueIn>,
        reset: bool,
    ) -> Result<Option<Measurement>, Infallible> {
        let before = monotonic_ns();
        let measured = block_on(self.engine.cycle(k, newest, reset));
        self.exchange.record(monotonic_ns().saturating_sub(before));
        Ok(match measured {
            // The segment has no conveyor encoder yet: its states carry no belt count, and a
            // setpoint riding a belt faults the controller (`BeltNotMeasured`).
            Measured::State(fb) => Some(Measurement {
                q: fb.q,
                qdot: fb.qdot,
                tau: fb.tau,
                belt_counts: [0; CONVEYORS_MAX],
                belts: 0,
            }),
            Measured::Nothing => None,
        })
    }

    /// With distributed clocks: the phase lock's correction, so the I/O timer keeps its phase to
    /// SYNC0.
    fn take_clock_correction_ns(&mut self) -> i64 {
        self.engine.take_clock_correction_ns()
    }

    /// A drive's emergency read here latches a fault seen from the next cycle on.
    fn after_cycle(&mut self, k: u64) -> Result<(), Infallible> {
        block_on(self.engine.poll_mailbox(k));
        Ok(())
    }
}
