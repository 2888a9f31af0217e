//! The realtime clock of an I/O process, one loop whichever drives it serves.
//!
//! In cycle k: wake at the absolute deadline; take the newest torque (computed from state k−1)
//! and the operator's resets; the drives run the policy and exchange with the hardware (or the
//! plant), bringing back state k; publish state k (waking the controller) and the status; then,
//! in the slack, connect observers that attached and let the drives do what must not delay the
//! samples ([`Drives::after_cycle`]). Drives with a clock of their own (EtherCAT distributed
//! clocks) move the deadlines to follow it ([`Drives::take_clock_correction_ns`]). Periods the thread slept through are skipped, not caught up,
//! and counted as overruns.
//!
//! The loop allocates nothing after the warm-up, which [`ClockRecorder`] proves by counting.

use crate::{DrivePolicy, IoPortError, IoPorts, TorqueIn};
use delta_protocol::{CONVEYORS_MAX, Epoch, Header, IoStatus, JOINTS, JointState};
use delta_rt_support::{Histogram, PeriodicTimer, Wake, monotonic_ns, shutdown};
use delta_service::{AllocationWindow, ClockSteadyState, ClockSteadyStateSummary, WARM_UP_CYCLES};
use thiserror::Error;

/// What the drives measured in a cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Joint angles [rad] and velocities [rad/s].
    pub q: [f64; JOINTS],
    pub qdot: [f64; JOINTS],
    /// The torque the drives applied [N·m] (the plant: the one applied in the previous cycle).
    pub tau: [f64; JOINTS],
    /// The conveyors' encoder counts (`[[conveyors]]` order), latched with the joints; the first
    /// `belts` are read.
    pub belt_counts: [u32; CONVEYORS_MAX],
    pub belts: u32,
}

impl Measurement {
    /// State `header` of this measurement, as it goes on the bus.
    pub fn state(&self, header: Header) -> JointState {
        JointState::new(header, self.q, self.qdot, self.tau)
            .with_belt_counts(self.belt_counts, self.belts)
    }
}

/// The drives an I/O process serves (the simulated plant, an EtherCAT segment), as its realtime
/// clock sees them. Each backend owns a [`DrivePolicy`] and adds its own faults to it.
pub trait Drives {
    type Error: std::error::Error + Send + Sync + 'static;

    /// The drive policy, whose status goes out as `io/status` (header and timing are the clock's).
    fn policy(&self) -> &DrivePolicy;

    /// Cycle k: runs the policy on `newest` (the newest valid torque of this epoch) and `reset`,
    /// gives the drives the command, and returns state k, or `None` when the drives measured
    /// nothing this cycle (a bus error, a lost segment).
    fn cycle(
        &mut self,
        k: u64,
        newest: Option<TorqueIn>,
        reset: bool,
    ) -> Result<Option<Measurement>, Self::Error>;

    /// After cycle k's samples are out: the work that must not delay them (the plant's step, a
    /// mailbox poll).
    fn after_cycle(&mut self, k: u64) -> Result<(), Self::Error>;

    /// How far the clock's next deadlines must move to follow the drives' own clock (EtherCAT
    /// distributed clocks) [ns, positive: later], taken once per cycle after [`Drives::cycle`].
    /// Drives that follow the clock's deadlines move it by nothing.
    fn take_clock_correction_ns(&mut self) -> i64 {
        0
    }
}

/// Why a clock loop stopped early.
#[derive(Debug, Error)]
pub enum ClockError<E: std::error::Error + 'static> {
    #[error(transparent)]
    Ports(#[from] IoPortError),
    #[error("the drives: {0}")]
    Drives(#[source] E),
}

/// What a clock loop measured, for the summary.
pub struct ClockRun {
    pub cycles: u64,
    pub overruns: u64,
    /// Torque samples refused: invalid, or answering another I/O process's states.
    pub rejected_torques: u64,
    /// Cycles in which the drives measured nothing.
    pub cycles_without_state: u64,
    pub wake: Histogram,
    /// `AllocationWindow::close`: allocations after the warm-up and the cycles counted.
    pub allocations: (u64, u64),
    pub steady_state: ClockSteadyStateSummary,
}

/// The counts every clock loop keeps (the realtime one here, the simulation's lockstep one):
/// cycles, wake latencies after the warm-up, allocations after it, refused torques.
pub struct ClockRecorder {
    cycles: u64,
    rejected_torques: u64,
    cycles_without_state: u64,
    wake: Histogram,
    steady: ClockSteadyState,
    allocations: AllocationWindow,
    last_wake_ns: u64,
}

impl Default for ClockRecorder {
    fn default() -> Self {
        Self::new()
    }
}

impl ClockRecorder {
    pub fn new() -> Self {
        Self {
            cycles: 0,
            rejected_torques: 0,
            cycles_without_state: 0,
            wake: Histogram::new(),
            steady: ClockSteadyState::new(WARM_UP_CYCLES),
            allocations: AllocationWindow::new(),
            last_wake_ns: 0,
        }
    }

    /// The cycle under way (the number of cycles done).
    pub fn cycle(&self) -> u64 {
        self.cycles
    }

    /// Whether the loop should run another cycle: `total` cycles (0: until shutdown) not done
    /// yet and no shutdown requested.
    pub fn go_on(&self, total: u64) -> bool {
        (total == 0 || self.cycles < total) && !shutdown::requested()
    }

    pub fn woke(&mut self, wake: &Wake) {
        self.wake.record(wake.latency_ns);
        self.steady.record(wake.latency_ns);
        self.last_wake_ns = wake.latency_ns;
    }

    /// The counter of refused torque samples, for [`IoPorts::newest_torque`].
    pub fn rejected_torques(&mut self) -> &mut u64 {
        &mut self.rejected_torques
    }

    pub fn no_state(&mut self) {
        self.cycles_without_state += 1;
    }

    /// Publishes the cycle's status: the policy's, stamped with the cycle, the overruns so far
    /// and this cycle's wake latency.
    pub fn publish_status(
        &self,
        ports: &IoPorts,
        epoch: Epoch,
        status: &IoStatus,
        overruns: u64,
    ) -> Result<(), IoPortError> {
        let mut status = *status;
        status.header = Header::new(self.cycles, monotonic_ns(), epoch);
        status.overruns = overruns;
        status.wake_latency_ns = self.last_wake_ns;
        ports.publish_status(&status)
    }

    /// Ends the cycle; the allocation window and the steady-state histograms open after the
    /// warm-up.
    pub fn cycle_done(&mut self) {
        self.cycles += 1;
        if self.allocations.after_cycle(self.cycles) {
            self.steady.start();
        }
    }

    pub fn finish(mut self, overruns: u64) -> ClockRun {
        ClockRun {
            cycles: self.cycles,
            overruns,
            rejected_torques: self.rejected_torques,
            cycles_without_state: self.cycles_without_state,
            allocations: self.allocations.close(self.cycles),
            steady_state: self.steady.finish(),
            wake: self.wake,
        }
    }
}

/// Runs the realtime clock for `total_cycles` (0: until SIGINT/SIGTERM) on `drives`.
pub fn run_realtime<D: Drives>(
    ports: &mut IoPorts,
    drives: &mut D,
    epoch: Epoch,
    timer: &mut PeriodicTimer,
    total_cycles: u64,
) -> Result<ClockRun, ClockError<D::Error>> {
    let mut clock = ClockRecorder::new();
    while clock.go_on(total_cycles) {
        let k = clock.cycle();
        clock.woke(&timer.wait());
        let newest = ports.newest_torque(epoch, clock.rejected_torques())?;
        let reset = ports.reset_requested()?;
        match drives.cycle(k, newest, reset).map_err(ClockError::Drives)? {
            Some(m) => ports.publish_state(&m.state(Header::new(k, monotonic_ns(), epoch)))?,
            None => clock.no_state(),
        }
        timer.shift(drives.take_clock_correction_ns());
        clock.publish_status(ports, epoch, drives.policy().status(), timer.overruns())?;
        ports.prepare_next_cycle()?;
        drives.after_cycle(k).map_err(ClockError::Drives)?;
        clock.cycle_done();
    }
    Ok(clock.finish(timer.overruns()))
}
