//! The I/O cycle policy of `delta-ethercat-io`, apart from IPC and the timer so that it runs
//! in-process against the emulator in tests: torque intake and the torque watchdog (in I/O
//! cycles), the drives' goal, the bus cycle and its checks, the latched fault, the operator's
//! reset, and re-initialisation of a lost segment.
//!
//! Fault policy: any bus error (PDU timeout after the configured retries, working counter,
//! SubDevice out of OP), a drive fault (CiA 402 fault; its error code 0x603F goes into the
//! fault record's `value`) or the torque watchdog latches the first fault and puts the drives
//! in the safe state: zero torque and quick stop, on every cycle the bus still answers. After
//! [`LOST_AFTER_ERRORS`] failed cycles in a row the segment counts as lost: the group is
//! dropped and initialised anew every `reinit_interval_s` (identity check and PDO mapping
//! redone: a re-plugged drive has forgotten both). The fault stays latched, and the drives
//! stay out of operation, until a reset (refused while the segment is lost), and after it until
//! a controller's first fresh torque.
//!
//! With distributed clocks the engine also keeps the cycle at the configured phase to the
//! drives' SYNC0: every cycle's DC time goes into a [`PhaseLock`], whose correction the caller
//! applies to its timer ([`Engine::take_clock_correction_ns`]) and whose phase-error histogram
//! the summary reports ([`Engine::phase_lock`]).
//!
//! A torque is applied only while it is fresh or held within the watchdog time, and only from
//! this process's epoch (checked by the caller); the cycle allocates nothing.

use crate::bus::{BringUpError, CycleError, DriveEmergency, Drives, Feedback};
use crate::cia402::Goal;
use crate::dc::PhaseLock;
use delta_config::{ETHERCAT_DRIVES, EthercatSection, SyncMode};
pub use delta_io::TorqueIn;
use delta_io::{DriveCommand, DrivePolicy};
use delta_protocol::{FaultCode, FaultRecord, IoStatus};
use delta_rt_support::{monotonic_ns, sleep_until};
use ethercrab::MainDevice;
use std::time::{Duration, Instant};

/// Failed bus cycles in a row after which the segment counts as lost.
pub const LOST_AFTER_ERRORS: u32 = 3;
/// Cycles after a reset in which a drive still in fault is given time to take the fault reset
/// (a drive that enters fault is latched at once; one that stays in fault past this is latched
/// again).
pub const FAULT_RESET_GRACE_CYCLES: u32 = 200;

/// Every this many I/O cycles one drive's input mailbox is polled for a CoE emergency (the
/// drives in turn: at 2 kHz each drive's every 15 ms).
pub const MAILBOX_POLL_CYCLES: u64 = 10;

/// The bus's counters for the summary (the drive policy counts torque, watchdog and resets).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    pub bus_error_cycles: u64,
    pub drive_faults: u64,
    pub segment_lost: u64,
    pub reinit_attempts: u64,
    pub reinits: u64,
    /// CoE emergencies read from the drives' mailboxes in OP.
    pub emergencies: u64,
    /// Mailbox polls that failed on the bus (the cycle's own checks report the bus).
    pub mailbox_poll_errors: u64,
}

/// The cycle policy around the drives.
pub struct Engine<'md> {
    md: &'md MainDevice<'md>,
    cfg: EthercatSection,
    drives: Option<Drives<'md>>,
    torque_limit_nm: f64,
    errors_in_row: u32,
    next_reinit: Instant,
    /// Torque intake, watchdog, reset gate and the latched fault, as in delta-sim-io; the engine
    /// adds the bus's own status fields (bus errors, drives enabled) and its faults.
    policy: DrivePolicy,
    pub counters: Counters,
    last_error: Option<CycleError>,
    /// Per joint: the drive was in fault in the last cycle.
    in_fault: [bool; ETHERCAT_DRIVES],
    /// Cycles since the last reset (saturating).
    since_reset: u32,
    last_emergency: Option<DriveEmergency>,
    period_s: f64,
    /// With distributed clocks.
    phase: Option<PhaseLock>,
    /// The last idle cycle: CLOCK_MONOTONIC before it was sent, and its DC time [ns].
    idle_dc_sample: Option<(u64, u64)>,
}

/// What one cycle measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Measured {
    /// The drives answered: the state to publish.
    State(Feedback),
    /// No measurement this cycle (bus error, segment lost, re-initialising).
    Nothing,
}

impl<'md> Engine<'md> {
    /// Brings the segment up (a mismatch with `[ethercat]` is an error here, at start).
    pub async fn start(
        md: &'md MainDevice<'md>,
        cfg: &EthercatSection,
        period_s: f64,
        watchdog_s: f64,
        torque_limit_nm: f64,
        status: IoStatus,
    ) -> Result<Engine<'md>, BringUpError> {
        let drives = Drives::bring_up(md, cfg, period_s).await?;
        drives.check_torque_limit(torque_limit_nm)?;
        let phase = (cfg.sync == SyncMode::Dc).then(|| {
            PhaseLock::new(
                (period_s * 1e9).round() as u64,
                (cfg.sync0_shift_us * 1e3).round() as u64,
            )
        });
        Ok(Self {
            md,
            cfg: cfg.clone(),
            drives: Some(drives),
            torque_limit_nm,
            errors_in_row: 0,
            next_reinit: Instant::now(),
            policy: DrivePolicy::new(status, period_s, watchdog_s),
            counters: Counters::default(),
            last_error: None,
            in_fault: [false; ETHERCAT_DRIVES],
            since_reset: u32::MAX,
            last_emergency: None,
            period_s,
            phase,
            idle_dc_sample: None,
        })
    }

    /// The phase of the cycle to the drives' SYNC0 (with `sync = "dc"`).
    pub fn phase_lock(&self) -> Option<&PhaseLock> {
        self.phase.as_ref()
    }

    /// How far to move the I/O timer's next deadline and all later ones [ns] (negative:
    /// earlier), from the cycles since the last call; 0 without distributed clocks.
    pub fn take_clock_correction_ns(&mut self) -> i64 {
        self.phase.as_mut().map_or(0, PhaseLock::take_correction_ns)
    }

    /// The fault latched, if any.
    pub fn fault(&self) -> FaultRecord {
        self.policy.fault()
    }

    /// The drive policy: its status (with the bus's fields), counters and last fault.
    pub fn policy(&self) -> &DrivePolicy {
        &self.policy
    }

    /// The status this cycle leaves for `io/status` (header and timing are the caller's).
    pub fn status(&self) -> &IoStatus {
        self.policy.status()
    }

    pub fn is_lost(&self) -> bool {
        self.drives.is_none()
    }

    /// The working counter a cycle must return (`None` while the segment is lost).
    pub fn expected_working_counter(&self) -> Option<u16> {
        self.drives.as_ref().map(Drives::expected_working_counter)
    }

    /// The last CoE emergency a drive sent in OP.
    pub fn last_emergency(&self) -> Option<DriveEmergency> {
        self.last_emergency
    }

    /// The last bus error.
    pub fn last_error(&self) -> Option<CycleError> {
        self.last_error
    }

    /// The drives' goal without torque: switched on and ready while nothing is latched (so the
    /// first fresh torque enables them in one cycle), quick stop while a fault is.
    fn resting_goal(&self) -> Goal {
        match self.policy.status().latched_fault() {
            Some(_) => Goal::QuickStop,
            None => Goal::Ready,
        }
    }

    /// A cycle while no controller is there yet: the drives are kept out of operation (switched
    /// on) and the bus alive (a real ESC's watchdog would drop to SAFE-OP without cycles). With
    /// distributed clocks it first sleeps to the next SYNC0 + shift, reckoned from the last idle
    /// cycle's DC time, so that the drives see the frame where they expect it.
    pub async fn idle(&mut self) -> Result<(), CycleError> {
        let goal = self.resting_goal();
        let Some(d) = self.drives.as_mut() else {
            return Ok(());
        };
        if let (Some(lock), Some((sent_ns, dc_ns))) = (&self.phase, self.idle_dc_sample) {
            let now = monotonic_ns();
            let dc_now = dc_ns + now.saturating_sub(sent_ns);
            sleep_until(now + lock.wait_to_next_slot_ns(dc_now));
        }
        let sent_ns = monotonic_ns();
        let fb = d.cycle(None, goal).await?;
        self.idle_dc_sample = fb.dc_time_ns.map(|dc| (sent_ns, dc));
        Ok(())
    }

    /// Leaves the drives in the safe state (zero torque, quick stop), for the end of a run.
    pub async fn stop(&mut self) -> Result<(), CycleError> {
        match self.drives.as_mut() {
            Some(d) => d.cycle(None, Goal::QuickStop).await.map(|_| ()),
            None => Ok(()),
        }
    }

    /// One I/O cycle k. `newest`: the newest valid torque received since the last cycle (of
    /// this process's epoch), if any; `reset`: an operator's reset request arrived.
    pub async fn cycle(&mut self, k: u64, newest: Option<TorqueIn>, reset: bool) -> Measured {
        let decision = self.policy.cycle(k, newest, reset, self.drives.is_some());
        if decision.reset {
            self.since_reset = 0;
        }
        let Some(drives) = self.drives.as_mut() else {
            self.try_reinit(k).await;
            return Measured::Nothing;
        };
        let result = match decision.command {
            DriveCommand::Torque(held) => {
                // Saturate at the cell's limit (the drives' own), as the plant of delta-sim-io
                // does.
                let limit = self.torque_limit_nm;
                let tau = held.map(|t| t.clamp(-limit, limit));
                drives.cycle(Some(&tau), Goal::Enable).await
            }
            DriveCommand::Ready => drives.cycle(None, Goal::Ready).await,
            DriveCommand::SafeState => drives.cycle(None, Goal::QuickStop).await,
        };
        match result {
            Ok(fb) => {
                if let (Some(lock), Some(dc)) = (self.phase.as_mut(), fb.dc_time_ns) {
                    lock.update(dc);
                }
                self.errors_in_row = 0;
                self.policy.status_mut().drives_enabled = fb.enabled;
                self.since_reset = self.since_reset.saturating_add(1);
                let mut new_fault = None;
                for j in 0..ETHERCAT_DRIVES {
                    let faulted = fb.states[j].is_some_and(crate::cia402::State::is_fault);
                    let entered = faulted && !self.in_fault[j];
                    let stuck = faulted && self.since_reset > FAULT_RESET_GRACE_CYCLES;
                    if (entered || stuck) && new_fault.is_none() {
                        new_fault = Some((j, fb.error_codes[j]));
                    }
                    self.in_fault[j] = faulted;
                }
                if let Some((joint, code)) = new_fault
                    && !self.policy.fault().is_fault()
                {
                    self.counters.drive_faults += 1;
                    tracing::error!(
                        joint,
                        code = format_args!("{code:#06x}"),
                        cycle = k,
                        "drive fault: safe state"
                    );
                    self.policy.latch(FaultRecord::new(
                        FaultCode::DriveFault,
                        k,
                        Some(joint as u8),
                        f64::from(code),
                        0.0,
                    ));
                }
                Measured::State(fb)
            }
            Err(e) => {
                self.policy.status_mut().bus_errors += 1;
                self.policy.status_mut().drives_enabled = 0;
                self.counters.bus_error_cycles += 1;
                self.errors_in_row += 1;
                if !self.policy.fault().is_fault() {
                    tracing::error!(cycle = k, "bus error: {e}; safe state");
                }
                self.last_error = Some(e);
                self.policy.latch(FaultRecord::new(
                    FaultCode::BusError,
                    k,
                    None,
                    e.value(),
                    0.0,
                ));
                if self.errors_in_row >= LOST_AFTER_ERRORS {
                    tracing::error!(
                        cycle = k,
                        "segment lost; re-initialising every {:.2} s",
                        self.cfg.reinit_interval_s
                    );
                    self.drives = None;
                    self.counters.segment_lost += 1;
                    self.next_reinit =
                        Instant::now() + Duration::from_secs_f64(self.cfg.reinit_interval_s);
                }
                Measured::Nothing
            }
        }
    }

    /// After cycle k's state is out: every [`MAILBOX_POLL_CYCLES`] cycles one drive's mailbox is
    /// read. An emergency (error code other than 0, "error reset / no error") latches a
    /// `DriveFault` with the code and the drive's joint: the safe state from the next cycle on.
    pub async fn poll_mailbox(&mut self, k: u64) {
        if !k.is_multiple_of(MAILBOX_POLL_CYCLES) {
            return;
        }
        let Some(drives) = self.drives.as_mut() else {
            return;
        };
        match drives.poll_emergency().await {
            Ok(None) => {}
            Ok(Some(e)) => {
                self.counters.emergencies += 1;
                self.last_emergency = Some(e);
                let code = e.emergency.code;
                tracing::error!(
                    position = e.position,
                    joint = e.joint,
                    code = format_args!("{code:#06x}"),
                    register = format_args!("{:#04x}", e.emergency.register),
                    cycle = k,
                    "CoE emergency"
                );
                if code != 0 && !self.policy.fault().is_fault() {
                    self.counters.drive_faults += 1;
                    self.policy.latch(FaultRecord::new(
                        FaultCode::DriveFault,
                        k,
                        Some(e.joint as u8),
                        f64::from(code),
                        0.0,
                    ));
                }
            }
            Err(e) => {
                self.counters.mailbox_poll_errors += 1;
                tracing::debug!(cycle = k, "mailbox poll: {e}");
            }
        }
    }

    async fn try_reinit(&mut self, k: u64) {
        if Instant::now() < self.next_reinit {
            return;
        }
        self.counters.reinit_attempts += 1;
        let brought_up = match Drives::bring_up(self.md, &self.cfg, self.period_s).await {
            Ok(d) => d.check_torque_limit(self.torque_limit_nm).map(|()| d),
            Err(e) => Err(e),
        };
        match brought_up {
            Ok(d) => {
                // SYNC0 starts anew: its phase is acquired again.
                if let Some(lock) = self.phase.as_mut() {
                    lock.reacquire();
                }
                tracing::warn!(
                    cycle = k,
                    "segment re-initialised (mapping redone); fault stays latched until reset"
                );
                self.drives = Some(d);
                self.errors_in_row = 0;
                self.counters.reinits += 1;
            }
            Err(e) => {
                tracing::debug!("re-initialisation failed: {e}");
                self.next_reinit =
                    Instant::now() + Duration::from_secs_f64(self.cfg.reinit_interval_s);
            }
        }
    }
}
