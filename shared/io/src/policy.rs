//! The drive policy of one I/O cycle, apart from IPC and the drives themselves.
//!
//! - Torque intake: never back to an older command than the one applied; a torque is fresh when
//!   computed from the previous cycle's state. The last torque is held while fresh torque is late.
//! - Watchdog (in I/O cycles, not wall time, so only a controller that falls behind trips it):
//!   `Disarmed` until the first fresh torque, `Armed` while torque keeps coming, `Tripped` after
//!   `watchdog_s` worth of cycles without fresh torque, which latches `TorqueTimeout`.
//! - A latched fault (the watchdog's, or one the backend reports: a drive fault, a bus error)
//!   puts the drives in the safe state until the operator's reset. The reset clears the latch
//!   into `Disarmed` whenever the drives answer: they stay braked and out of operation until a
//!   controller's first fresh torque, so the arms never hang on zero torque (a controller frozen
//!   while the fault was latched resumes once it sees it cleared).
//!
//! The cycle allocates nothing.

use delta_protocol::{FaultCode, FaultRecord, IoStatus, JOINTS, WatchdogState};

/// The newest valid torque command of this process's epoch received for a cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueIn {
    /// Header cycle of the command (the state it answers).
    pub cycle: u64,
    pub tau: [f64; JOINTS],
}

/// What the drives get in a cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DriveCommand {
    /// In operation with this torque (fresh, or held within the watchdog time).
    Torque([f64; JOINTS]),
    /// No fault latched, but no controller commanding yet (`Disarmed`): brakes in, drives
    /// switched on, one fresh torque from operation.
    Ready,
    /// A fault is latched: zero torque, quick stop, brakes in.
    SafeState,
}

/// What [`DrivePolicy::cycle`] decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    pub command: DriveCommand,
    /// The operator's reset cleared the latch in this cycle.
    pub reset: bool,
}

/// The policy's counts for the summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PolicyCounters {
    /// Cycles (after the first) without fresh torque.
    pub late_torque_cycles: u64,
    pub watchdog_trips: u64,
    /// Resets that cleared a latch, and resets refused because the drives did not answer.
    pub resets: u64,
    pub resets_refused: u64,
}

/// Torque intake, watchdog, reset gate and the latched fault of one I/O process.
#[derive(Debug, Clone)]
pub struct DrivePolicy {
    period_s: f64,
    watchdog_s: f64,
    held: [f64; JOINTS],
    status: IoStatus,
    counters: PolicyCounters,
    last_fault: FaultRecord,
}

impl DrivePolicy {
    /// `status`: the process's status template (header, backend, clock, period); the policy owns
    /// its applied torque cycle, watchdog, fault and cycles without torque from now on.
    pub fn new(status: IoStatus, period_s: f64, watchdog_s: f64) -> Self {
        Self {
            period_s,
            watchdog_s,
            held: [0.0; JOINTS],
            status,
            counters: PolicyCounters::default(),
            last_fault: FaultRecord::NONE,
        }
    }

    /// The status as the policy leaves it; the process fills in header, timing and its own fields.
    pub fn status(&self) -> &IoStatus {
        &self.status
    }

    /// The status fields the backend owns (bus errors, drives enabled, overruns, wake latency).
    pub fn status_mut(&mut self) -> &mut IoStatus {
        &mut self.status
    }

    pub fn counters(&self) -> PolicyCounters {
        self.counters
    }

    /// The fault latched now, if any.
    pub fn fault(&self) -> FaultRecord {
        self.status.fault
    }

    /// The fault latched last in the run, also one a reset has cleared since.
    pub fn last_fault(&self) -> FaultRecord {
        self.last_fault
    }

    /// Whether the last fault of the run was cleared by a reset.
    pub fn fault_cleared(&self) -> bool {
        self.last_fault.is_fault() && !self.status.fault.is_fault()
    }

    fn watchdog(&self) -> WatchdogState {
        WatchdogState::from_code(self.status.watchdog).unwrap_or(WatchdogState::Tripped)
    }

    /// Latches `record` unless a fault is latched already (the first one is kept): the drives
    /// are in the safe state from this cycle's command on.
    pub fn latch(&mut self, record: FaultRecord) {
        if !self.status.fault.is_fault() {
            self.status.fault = record;
            self.last_fault = record;
        }
        self.held = [0.0; JOINTS];
    }

    /// The lockstep clock applied the torque of cycle `k` (no watchdog there).
    pub fn applied_in_lockstep(&mut self, k: u64) {
        self.status.applied_torque_cycle = k;
    }

    /// Cycle k: `newest` the newest valid torque of this epoch received since the last cycle,
    /// `reset` whether the operator asked for one, `drives_answer` whether the backend could
    /// take it now (a lost EtherCAT segment cannot).
    pub fn cycle(
        &mut self,
        k: u64,
        newest: Option<TorqueIn>,
        reset: bool,
        drives_answer: bool,
    ) -> Decision {
        let mut fresh = false;
        if let Some(t) = newest {
            let newer = self.status.applied_torque_cycle == u64::MAX
                || t.cycle > self.status.applied_torque_cycle;
            if newer && t.cycle < k {
                self.held = t.tau;
                self.status.applied_torque_cycle = t.cycle;
                fresh = t.cycle + 1 == k;
            }
        }
        if fresh {
            self.status.cycles_without_torque = 0;
            if self.watchdog() == WatchdogState::Disarmed {
                self.status.watchdog = WatchdogState::Armed as u8;
            }
        } else if k > 0 {
            self.counters.late_torque_cycles += 1;
            self.status.cycles_without_torque = self.status.cycles_without_torque.saturating_add(1);
        }
        let stale_s = f64::from(self.status.cycles_without_torque) * self.period_s;
        if self.watchdog() == WatchdogState::Armed && stale_s > self.watchdog_s {
            self.status.watchdog = WatchdogState::Tripped as u8;
            self.counters.watchdog_trips += 1;
            self.latch(FaultRecord::new(
                FaultCode::TorqueTimeout,
                k,
                None,
                stale_s,
                self.watchdog_s,
            ));
        }
        let mut cleared = false;
        if reset {
            let latched = self.status.latched_fault().is_some();
            if latched && drives_answer {
                self.status.fault = FaultRecord::NONE;
                self.status.watchdog = WatchdogState::Disarmed as u8;
                self.status.cycles_without_torque = 0;
                self.held = [0.0; JOINTS];
                self.counters.resets += 1;
                cleared = true;
                tracing::warn!(
                    cycle = k,
                    "reset: fault cleared, drives in operation with fresh torque"
                );
            } else if latched {
                self.counters.resets_refused += 1;
                tracing::warn!(cycle = k, "reset refused: the drives do not answer");
            }
        }
        let command = match (self.status.latched_fault(), self.watchdog()) {
            (Some(_), _) => DriveCommand::SafeState,
            (None, WatchdogState::Armed) => DriveCommand::Torque(self.held),
            (None, _) => DriveCommand::Ready,
        };
        Decision {
            command,
            reset: cleared,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_protocol::{BackendKind, ClockKind, Epoch, Header};

    const TS: f64 = 0.0005;

    fn policy() -> DrivePolicy {
        let status = IoStatus::new(
            Header::new(0, 1, Epoch::from_raw(5).unwrap()),
            BackendKind::Simulation,
            ClockKind::Realtime,
            500_000,
        );
        // 0.01 s: 20 cycles.
        DrivePolicy::new(status, TS, 0.01)
    }

    fn torque(cycle: u64) -> Option<TorqueIn> {
        Some(TorqueIn {
            cycle,
            tau: [1.0, 2.0, 3.0],
        })
    }

    #[test]
    fn drives_wait_braked_for_the_first_fresh_torque_then_run_on_it() {
        let mut p = policy();
        for k in 0..5 {
            assert_eq!(p.cycle(k, None, false, true).command, DriveCommand::Ready);
        }
        assert_eq!(
            p.cycle(6, torque(5), false, true).command,
            DriveCommand::Torque([1.0, 2.0, 3.0])
        );
        assert_eq!(p.status().watchdog, WatchdogState::Armed as u8);
        // A late torque is applied but does not count as fresh; an older one is never taken.
        let d = p.cycle(8, torque(4), false, true);
        assert_eq!(p.status().applied_torque_cycle, 5);
        assert_eq!(d.command, DriveCommand::Torque([1.0, 2.0, 3.0]));
        assert_eq!(p.status().cycles_without_torque, 1);
    }

    #[test]
    fn the_watchdog_trips_after_its_time_in_cycles_and_latches_until_a_reset() {
        let mut p = policy();
        p.cycle(1, torque(0), false, true);
        let mut k = 2;
        for _ in 0..20 {
            assert!(matches!(
                p.cycle(k, None, false, true).command,
                DriveCommand::Torque(_)
            ));
            k += 1;
        }
        assert_eq!(
            p.cycle(k, None, false, true).command,
            DriveCommand::SafeState
        );
        assert_eq!(p.fault().fault_code(), Some(FaultCode::TorqueTimeout));
        assert_eq!(p.counters().watchdog_trips, 1);
        // Fresh torque alone does not release a latch.
        k += 1;
        assert_eq!(
            p.cycle(k, torque(k - 1), false, true).command,
            DriveCommand::SafeState
        );
        // The reset clears it into Disarmed; the next fresh torque runs the drives.
        k += 1;
        let d = p.cycle(k, None, true, true);
        assert!(d.reset);
        assert_eq!(d.command, DriveCommand::Ready);
        assert_eq!(p.status().watchdog, WatchdogState::Disarmed as u8);
        assert!(p.fault_cleared());
        assert_eq!(p.last_fault().fault_code(), Some(FaultCode::TorqueTimeout));
        for _ in 0..100 {
            k += 1;
            assert_eq!(p.cycle(k, None, false, true).command, DriveCommand::Ready);
        }
        k += 1;
        assert!(matches!(
            p.cycle(k, torque(k - 1), false, true).command,
            DriveCommand::Torque(_)
        ));
        assert_eq!(p.counters().resets, 1);
    }

    #[test]
    fn a_backend_fault_is_latched_first_come_and_a_reset_is_refused_while_the_drives_do_not_answer()
    {
        let mut p = policy();
        p.cycle(1, torque(0), false, true);
        p.latch(FaultRecord::new(FaultCode::BusError, 1, None, 4.0, 0.0));
        p.latch(FaultRecord::new(
            FaultCode::DriveFault,
            2,
            Some(1),
            7.0,
            0.0,
        ));
        assert_eq!(p.fault().fault_code(), Some(FaultCode::BusError));
        let d = p.cycle(2, torque(1), true, false);
        assert!(!d.reset);
        assert_eq!(d.command, DriveCommand::SafeState);
        assert_eq!(p.counters().resets_refused, 1);
        let d = p.cycle(3, torque(2), true, true);
        assert!(d.reset);
        assert!(!p.fault().is_fault());
    }

    #[test]
    fn a_reset_without_a_latch_changes_nothing() {
        let mut p = policy();
        p.cycle(1, torque(0), false, true);
        let d = p.cycle(2, torque(1), true, true);
        assert!(!d.reset);
        assert_eq!(p.counters(), PolicyCounters::default());
        assert!(matches!(d.command, DriveCommand::Torque(_)));
    }
}
