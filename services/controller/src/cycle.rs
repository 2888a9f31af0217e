//! The controller's cycle without the IPC: what it does with the states, setpoint chunks and I/O
//! statuses it receives, the torque it publishes, the status of every cycle, and the whole fault
//! policy (limits, saturation, bad samples, misses, stale state, the freeze while the I/O process
//! holds a latched fault). The process's loop only moves samples between the ports and this type:
//!
//! 1. [`ControllerCycle::receive_state`] for every state received, then
//!    [`ControllerCycle::take_state`] with the wake-up time;
//! 2. only if [`ControllerCycle::lacks_setpoint`]: [`ControllerCycle::receive_chunk`] for every
//!    setpoint chunk (a lockstep loop waits while [`ControllerCycle::awaits_setpoint`]);
//! 3. [`ControllerCycle::compute_torque`]: the torque to publish at once, or the status of a cycle
//!    that commands none;
//! 4. after the publish, [`ControllerCycle::finish_cycle`]: the slack work, and the status;
//! 5. in the slack, [`ControllerCycle::receive_chunk`] for every setpoint chunk and
//!    [`ControllerCycle::receive_io_status`] for every I/O status (in effect
//!    [`IO_STATUS_LAG`] cycles after its own).
//!
//! Without a state for [`ControllerCycle::state_timeout`], [`ControllerCycle::state_timed_out`].
//! A healthy cycle allocates, locks and formats nothing; only the transitions into a stop, a
//! freeze or a resume and a refused stream log.

use crate::collision::CollisionMonitor;
use crate::summary::{RunFacts, SteadyStateHistograms, Summary};
use crate::trace::{Trace, TraceRow};
use crate::{
    BeltCounts, ChunkVerdict, ControllerCore, Offer, ReferenceSource, RideError, StepError,
    StepOutput, checked_model,
};
use delta_config::{CellConfig, ClockMode, CollisionSection};
use delta_protocol::{
    ControllerKind, ControllerMode, ControllerStatus, Epoch, FaultCode, FaultRecord, Header,
    IoStatus, JointSetpoint, JointState, PlannerVerdict, SetpointChunk, TorqueCommand,
};
use delta_robot::{JointReference, ModelTerms, PlantState, WorkspaceLimits};
use delta_rt_support::{CycleStats, Histogram};
use std::fmt::Display;
use std::time::Duration;

/// The limits and timeouts of the controller's fault policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultPolicy {
    /// Joint, rate and singularity limits checked on every measured state (CONTROL.md §2.6).
    pub workspace: WorkspaceLimits,
    /// No fresh state for this long stops the controller (`StaleState`).
    pub stale_state_timeout: Duration,
    /// A running lockstep clock may pause this long between two states.
    pub lockstep_timeout: Duration,
    /// Invalid states, or invalid setpoint chunks, in a row that stop the controller.
    pub max_consecutive_bad_samples: u32,
    /// Cycles in a row with a saturated torque command that stop the controller.
    pub max_saturated_cycles: u32,
    /// Deadline misses in a row that stop the controller; 0 counts them and never stops.
    pub max_consecutive_misses: u32,
    /// The momentum observer's collision stop (`enabled` false: no observer).
    pub collision: CollisionSection,
}

impl FaultPolicy {
    /// `[robot].limits`, `[controller]` and `[io].lockstep_timeout_s` of the cell.
    pub fn from_config(cfg: &CellConfig) -> Self {
        let c = &cfg.runtime.controller;
        Self {
            workspace: cfg.robot.limits,
            stale_state_timeout: Duration::from_secs_f64(c.stale_state_timeout_s),
            lockstep_timeout: Duration::from_secs_f64(cfg.runtime.io.lockstep_timeout_s),
            max_consecutive_bad_samples: c.max_consecutive_bad_samples,
            max_saturated_cycles: c.max_saturated_cycles,
            max_consecutive_misses: c.max_consecutive_misses,
            collision: c.collision,
        }
    }
}

/// What the cycle is, besides its law and policy.
#[derive(Debug, Clone, Copy)]
pub struct CycleSetup {
    /// The law's code in the status.
    pub law: ControllerKind,
    /// This controller's epoch, in the header of everything it publishes.
    pub epoch: Epoch,
    /// `ControllerStatus::machine_verdict`: the machine check at start.
    pub machine_verdict: u8,
    /// Under the lockstep clock nothing is timed: no deadline misses, every setpoint awaited.
    pub lockstep: bool,
    /// The cycle period: the torque of state k is due one period after the state's stamp [ns].
    pub period_ns: u64,
    /// Rows of the per-cycle trace (`None`: no trace).
    pub trace_cycles: Option<usize>,
    /// The clock that stamps the headers ([`delta_rt_support::monotonic_ns`] in the process).
    pub clock: fn() -> u64,
}

/// The cycle's counters, as the summary reports them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CycleCounts {
    /// Cycles whose torque was published.
    pub cycles: u64,
    /// Of those, cycles on a reference that did not come from a planner.
    pub hold_cycles: u64,
    pub rejected_states: u64,
    pub rejected_chunks: u64,
    /// New planner streams refused because they did not start where the reference was.
    pub refused_streams: u64,
    /// Planner hand-overs (a successor continuing the stream).
    pub handovers: u64,
    /// Freezes entered, and the cycles spent frozen.
    pub freezes: u64,
    pub frozen_cycles: u64,
    /// States never computed (overwritten while the controller was late, or rejected).
    pub skipped_cycles: u64,
}

/// What [`ControllerCycle::take_state`] found.
#[derive(Debug, PartialEq)]
pub enum Intake<'a> {
    /// No state arrived, or the newest one was invalid: nothing to compute in this wake-up.
    Nothing,
    /// Invalid states in a row stopped the controller: publish this status, nothing else.
    Stopped(&'a ControllerStatus),
    /// The state of a cycle to compute, taken up; its header.
    State(Header),
}

/// When the torque of a cycle was computed and when its send returned (both
/// [`CycleSetup::clock`]); between the two, the delivery to every subscriber of `ctrl/torque`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sent {
    pub computed_ns: u64,
    pub sent_ns: u64,
}

/// What [`ControllerCycle::compute_torque`] decided.
#[derive(Debug, PartialEq)]
pub enum Torque<'a> {
    /// Publish this torque now, then call [`ControllerCycle::finish_cycle`].
    Publish(TorqueCommand),
    /// No torque in this cycle (stopped, or frozen: see the mode): publish this status; the
    /// cycle is over.
    Withheld(&'a ControllerStatus),
}

/// Cycles from an I/O status to the controller cycle it decides: the status of I/O cycle j
/// freezes (or resumes) the law from cycle j + 2 on. Status j − 1 is published before state j in
/// both clocks (realtime: right after state j − 1; lockstep: after torque j − 1), so it has been
/// received in the slack of cycle j − 1 whatever the scheduling: the freeze is the same cycle in
/// every run, and no I/O status is read between a state and its torque. The I/O process holds the
/// drives from its own cycle j on; the lag only delays the law's freeze.
pub const IO_STATUS_LAG: u64 = 2;

/// I/O statuses received and not yet in effect (at most [`IoStatuses::PENDING`], oldest first),
/// and the latched fault in effect.
#[derive(Debug, Clone, Copy)]
struct IoStatuses {
    pending: [(u64, Option<FaultRecord>); IoStatuses::PENDING],
    len: usize,
    in_effect: Option<FaultRecord>,
}

impl IoStatuses {
    /// More than the statuses of a cycle and its lag; a late controller that finds more takes
    /// the oldest into effect early (the newer ones follow in order).
    const PENDING: usize = 4;

    fn new() -> Self {
        Self {
            pending: [(0, None); Self::PENDING],
            len: 0,
            in_effect: None,
        }
    }

    fn push(&mut self, cycle: u64, latched: Option<FaultRecord>) {
        if self.len == Self::PENDING {
            self.in_effect = self.pending[0].1;
            self.pending.copy_within(1.., 0);
            self.len -= 1;
        }
        self.pending[self.len] = (cycle, latched);
        self.len += 1;
    }

    /// The latched fault that decides cycle `k`.
    fn latched_at(&mut self, k: u64) -> Option<FaultRecord> {
        let due = self.pending[..self.len]
            .iter()
            .take_while(|(cycle, _)| cycle + IO_STATUS_LAG <= k)
            .count();
        if due > 0 {
            self.in_effect = self.pending[due - 1].1;
            self.pending.copy_within(due..self.len, 0);
            self.len -= due;
        }
        self.in_effect
    }

    /// A new I/O epoch: its cycles count from anew, the old epoch's pending statuses are dropped;
    /// the fault in effect stays until a status of the new epoch says otherwise.
    fn new_epoch(&mut self) {
        self.len = 0;
    }
}

/// The state taken up for the cycle being computed.
#[derive(Debug, Clone, Copy)]
struct InHand {
    state: JointState,
    measured: PlantState,
    wake_ns: u64,
    /// States skipped before this one (their torque never came).
    skipped: u64,
}

/// The torque-published step whose slack work is due.
#[derive(Debug, Clone, Copy)]
struct Published {
    hand: InHand,
    out: StepOutput,
}

/// Latency histograms of the cycles after the warm-up.
struct Steady {
    wake_latency: Histogram,
    compute: Histogram,
    publish: Histogram,
    state_to_torque: Histogram,
}

/// The controller's cycle: the law and its reference bookkeeping ([`ControllerCore`]), the fault
/// policy, the counters, the miss accounting, the freeze and the status being built.
pub struct ControllerCycle {
    core: ControllerCore,
    policy: FaultPolicy,
    setup: CycleSetup,
    status: ControllerStatus,
    /// The controlled stop, once entered (latched: no torque from then on).
    fault: FaultRecord,
    verdict: PlannerVerdict,
    planner_epoch: u64,
    /// The I/O process's latched faults, by the cycle of its status.
    io: IoStatuses,
    counts: CycleCounts,
    bad_states_in_a_row: u32,
    bad_chunks_in_a_row: u32,
    saturated_in_a_row: u32,
    consecutive_misses: u32,
    last_cycle: Option<u64>,
    /// The I/O epoch of the newest state taken up.
    io_epoch: Option<u64>,
    /// The model at the state in hand, evaluated once for the limit check and the law.
    terms: ModelTerms,
    /// Since the last [`ControllerCycle::take_state`]: whether any state arrived, and the newest
    /// if it was valid.
    received: bool,
    newest: Option<JointState>,
    in_hand: Option<InHand>,
    published: Option<Published>,
    timing: CycleStats,
    state_to_torque: Histogram,
    /// [`Sent`]: computed to sent.
    publish: Histogram,
    steady: Steady,
    trace: Option<Trace>,
    /// The momentum observer (`None`: `[controller.collision]` disabled).
    collision: Option<CollisionMonitor>,
    /// A residual past its threshold, not yet a stop: it becomes one [`IO_STATUS_LAG`] cycles
    /// after its own unless the I/O process's status of the same cycles freezes the law first.
    /// Drives that brake (a latched fault, a tripped watchdog) stop the arms with a torque the
    /// model does not know, which the observer sees at once and the I/O status says only that
    /// much later: that is the I/O's fault, not a collision.
    pending_collision: Option<FaultRecord>,
}

impl ControllerCycle {
    /// A cycle that has computed nothing yet; its status (mode `Starting`) is the announcement.
    pub fn new(core: ControllerCore, policy: FaultPolicy, setup: CycleSetup) -> Self {
        let mut status = ControllerStatus::new(
            Header::new(0, (setup.clock)(), setup.epoch),
            setup.law,
            ControllerMode::Starting,
        );
        status.machine_verdict = setup.machine_verdict;
        Self {
            core,
            policy,
            setup,
            status,
            fault: FaultRecord::NONE,
            verdict: PlannerVerdict::NoPlanner,
            planner_epoch: 0,
            io: IoStatuses::new(),
            counts: CycleCounts::default(),
            bad_states_in_a_row: 0,
            bad_chunks_in_a_row: 0,
            saturated_in_a_row: 0,
            consecutive_misses: 0,
            last_cycle: None,
            io_epoch: None,
            terms: ModelTerms::unevaluated(),
            received: false,
            newest: None,
            in_hand: None,
            published: None,
            timing: CycleStats::new(),
            state_to_torque: Histogram::new(),
            publish: Histogram::new(),
            steady: Steady {
                wake_latency: Histogram::new(),
                compute: Histogram::new(),
                publish: Histogram::new(),
                state_to_torque: Histogram::new(),
            },
            trace: setup.trace_cycles.map(Trace::with_capacity),
            collision: CollisionMonitor::from_config(
                &policy.collision,
                setup.period_ns as f64 * 1e-9,
            ),
            pending_collision: None,
        }
    }

    /// The status as last built.
    pub fn status(&self) -> &ControllerStatus {
        &self.status
    }

    pub fn policy(&self) -> &FaultPolicy {
        &self.policy
    }

    pub fn counts(&self) -> CycleCounts {
        self.counts
    }

    /// The controlled stop's record, once one was entered.
    pub fn fault(&self) -> Option<FaultRecord> {
        self.fault.is_fault().then_some(self.fault)
    }

    pub fn core(&self) -> &ControllerCore {
        &self.core
    }

    pub fn trace(&self) -> Option<&Trace> {
        self.trace.as_ref()
    }

    /// How long to wait for the next state. A running lockstep clock may pause (waiting for a
    /// pacing logger): wall time between its cycles means nothing, so only its own timeout
    /// counts there; before the first cycle the short wait paces the re-announcements.
    pub fn state_timeout(&self) -> Duration {
        match self.setup.lockstep && self.counts.cycles > 0 {
            true => self.policy.lockstep_timeout,
            false => self.policy.stale_state_timeout,
        }
    }

    /// No state came within [`ControllerCycle::state_timeout`]. Before the first cycle: the
    /// announcement again (status history reaches a subscriber that attached since only with the
    /// next send). Later: a controlled stop for stale state. The status to publish, if any.
    pub fn state_timed_out(&mut self) -> Option<&ControllerStatus> {
        if self.counts.cycles == 0 {
            self.status.header = Header::new(0, (self.setup.clock)(), self.setup.epoch);
            return Some(&self.status);
        }
        let timeout = self.state_timeout().as_secs_f64();
        let fault = FaultRecord::new(
            FaultCode::StaleState,
            self.status.header.cycle,
            None,
            timeout,
            timeout,
        );
        self.stop(fault, "no fresh joint state within the timeout")
            .then_some(&self.status)
    }

    /// One state as received. Every state is validated and counted, also one a newer state
    /// supersedes, so that a run of bad samples counts in full, not only where the controller
    /// happened to look.
    pub fn receive_state(&mut self, sample: JointState) {
        self.received = true;
        if sample.validate().is_err() {
            self.counts.rejected_states += 1;
            self.bad_states_in_a_row += 1;
            self.newest = None;
        } else {
            self.bad_states_in_a_row = 0;
            self.newest = Some(sample);
        }
    }

    /// Takes up the newest of the states received since the last call, woken at `wake_ns`: the
    /// state of the cycle to compute, unless it was invalid. States this controller never
    /// computed (overwritten while it was late, or rejected) got no torque: each one is a miss.
    pub fn take_state(&mut self, wake_ns: u64) -> Intake<'_> {
        self.in_hand = None;
        if !std::mem::take(&mut self.received) {
            return Intake::Nothing;
        }
        let max_bad = self.policy.max_consecutive_bad_samples;
        if self.bad_states_in_a_row >= max_bad {
            let fault = FaultRecord::new(
                FaultCode::InvalidSample,
                self.status.header.cycle,
                None,
                f64::NAN,
                f64::from(max_bad),
            );
            if self.stop(fault, "invalid joint state samples in a row") {
                return Intake::Stopped(&self.status);
            }
        }
        let Some(state) = self.newest.take() else {
            return Intake::Nothing;
        };
        let k = state.header.cycle;
        let skipped = match self.last_cycle {
            Some(prev) if k > prev + 1 && !self.fault.is_fault() => k - prev - 1,
            _ => 0,
        };
        self.counts.skipped_cycles += skipped;
        self.last_cycle = Some(k);
        if self.io_epoch != Some(state.header.epoch) {
            self.io_epoch = Some(state.header.epoch);
            self.io.new_epoch();
        }
        self.in_hand = Some(InHand {
            state,
            measured: PlantState {
                q: state.q.into(),
                qdot: state.qdot.into(),
            },
            wake_ns,
            skipped,
        });
        Intake::State(state.header)
    }

    /// The cycle of the state in hand (else of the last status).
    fn current_cycle(&self) -> u64 {
        self.in_hand
            .map_or(self.status.header.cycle, |h| h.state.header.cycle)
    }

    /// One setpoint chunk as received: validated, then offered to the reference bookkeeping;
    /// the verdict on it goes into the status.
    pub fn receive_chunk(&mut self, chunk: &SetpointChunk) {
        if chunk.validate().is_err() {
            self.counts.rejected_chunks += 1;
            self.verdict = PlannerVerdict::RejectedInvalid;
            self.bad_chunks_in_a_row += 1;
            let max_bad = self.policy.max_consecutive_bad_samples;
            if self.bad_chunks_in_a_row >= max_bad {
                let fault = FaultRecord::new(
                    FaultCode::InvalidSample,
                    self.current_cycle(),
                    None,
                    f64::NAN,
                    f64::from(max_bad),
                );
                self.stop(fault, "invalid setpoint chunks in a row");
            }
            return;
        }
        self.bad_chunks_in_a_row = 0;
        match self.core.offer(chunk) {
            Offer::Accepted { handover } => {
                self.verdict = PlannerVerdict::Accepted;
                self.planner_epoch = chunk.header.epoch;
                self.counts.handovers += u64::from(handover);
            }
            Offer::Ignored => {}
            Offer::Discontinuous(_) => {
                self.counts.rejected_chunks += 1;
                self.verdict = PlannerVerdict::RejectedDiscontinuous;
            }
            Offer::Rejected(ChunkVerdict::Gap { .. }) => {
                self.counts.rejected_chunks += 1;
                self.verdict = PlannerVerdict::RejectedGap;
            }
            Offer::Rejected(_) => {
                self.counts.rejected_chunks += 1;
                self.verdict = PlannerVerdict::RejectedLate;
            }
        }
    }

    /// Whether the ring holds no setpoint for the state in hand. The loop receives the chunks
    /// in the slack, after the cycle's sends; only a state this finds uncovered makes it receive
    /// them before the torque (and a lockstep loop wait, [`ControllerCycle::awaits_setpoint`]).
    pub fn lacks_setpoint(&self) -> bool {
        self.in_hand
            .is_some_and(|h| self.core.ring().get(h.state.header.cycle).is_none())
    }

    /// Whether a lockstep cycle still waits for the setpoint of the state in hand.
    pub fn awaits_setpoint(&self) -> bool {
        self.setup.lockstep && self.lacks_setpoint()
    }

    /// One I/O status as received, in the slack (the loop receives them after its torque):
    /// whether the I/O process holds the drives in a latched fault. The status of I/O cycle j
    /// decides from the controller's cycle j + [`IO_STATUS_LAG`] on. Statuses of another I/O
    /// epoch than the newest state's, or that fail validation, are ignored.
    pub fn receive_io_status(&mut self, status: &IoStatus) {
        if self.io_epoch == Some(status.header.epoch) && status.validate().is_ok() {
            self.io.push(status.header.cycle, status.latched_fault());
        }
    }

    /// Everything between the state in hand and its torque: the limit check on the model
    /// evaluated once, the reference, the law's torque, the saturation check. Stopped, frozen,
    /// or a stop entered here: no torque, the status to publish instead.
    pub fn compute_torque(&mut self) -> Torque<'_> {
        let Some(hand) = self.in_hand.take() else {
            return Torque::Withheld(&self.status);
        };
        if self.fault.is_fault() {
            // Stopped: no torque any more; the I/O watchdog drives the robot to its safe state.
            return Torque::Withheld(&self.status);
        }
        let k = hand.state.header.cycle;
        let measured = hand.measured;
        if let Some(why) = self.io.latched_at(k) {
            self.frozen(k, &measured, why);
            return Torque::Withheld(&self.status);
        }
        if let Some(fault) = self
            .pending_collision
            .filter(|f| k >= f.cycle + IO_STATUS_LAG)
        {
            self.stop(
                fault,
                "collision: the momentum observer's residual passed its threshold",
            );
            return Torque::Withheld(&self.status);
        }
        // Limits are a controlled stop with the reason published, never a silent clamp.
        let needs = self.core.model_needs();
        let limits = &self.policy.workspace;
        if let Err(fault) = checked_model(
            self.core.model(),
            limits,
            &measured,
            k,
            needs,
            &mut self.terms,
        ) {
            self.stop(fault, "a joint or singularity limit was breached");
            return Torque::Withheld(&self.status);
        }
        let terms = &self.terms;
        if self.core.is_frozen() {
            // Reset: on from the measured pose at rest, the law commanding its holding torque.
            self.core.resume(k, &measured, &terms.gravity);
            self.status.fault = FaultRecord::NONE;
            tracing::warn!(
                cycle = k,
                "the I/O process reset its fault: resumed at rest on the measured pose"
            );
        }
        let belts = BeltCounts::of(&hand.state);
        let out = match self.core.compute_torque(k, &measured, terms, &belts) {
            Ok(out) => out,
            Err(e) => {
                let fault = step_fault(&e, k);
                self.stop(fault, format_args!("the control step failed: {e}"));
                return Torque::Withheld(&self.status);
            }
        };
        self.saturated_in_a_row = match out.saturated {
            true => self.saturated_in_a_row + 1,
            false => 0,
        };
        if self.saturated_in_a_row >= self.policy.max_saturated_cycles {
            let peak = out.tau.iter().fold(0.0, |m: f64, t| m.max(t.abs()));
            let limit = self.core.torque_limit_nm();
            let fault = FaultRecord::new(FaultCode::TorqueLimit, k, None, peak, limit);
            self.stop(fault, "the torque command stayed at the torque limit");
            return Torque::Withheld(&self.status);
        }
        self.published = Some(Published { hand, out });
        Torque::Publish(TorqueCommand::new(
            Header::new(k, (self.setup.clock)(), self.setup.epoch),
            hand.state.header.epoch,
            out.tau.into(),
        ))
    }

    /// While the I/O process holds the drives in a latched fault (brakes in, quick stop) the law
    /// is frozen and no torque goes out, so nothing winds up against braked joints; the
    /// operator's reset ends it. The status carries the I/O's record and the measured pose at
    /// rest as the reference.
    fn frozen(&mut self, k: u64, measured: &PlantState, why: FaultRecord) {
        if !self.core.is_frozen() {
            self.core.freeze();
            // No torque reaches the braked joints: the observer's integral would not describe
            // them; it starts again with the first cycle after the reset.
            if let Some(c) = self.collision.as_mut() {
                c.reset();
            }
            self.pending_collision = None;
            self.counts.freezes += 1;
            tracing::warn!(cycle = k, code = ?why.fault_code(), "the I/O process latched a fault: law frozen, no torque until a reset");
        }
        self.counts.frozen_cycles += 1;
        self.consecutive_misses = 0;
        let s = &mut self.status;
        s.header = Header::new(k, (self.setup.clock)(), self.setup.epoch);
        s.mode = ControllerMode::Frozen as u8;
        s.fault = why;
        s.reference = setpoint_of(&ControllerCore::rest_at(measured));
        s.error = [0.0; 3];
        s.planner_verdict = self.verdict as u8;
    }

    /// The slack of the cycle whose torque was `sent`: the law's post_update (adaptation, the GL
    /// push with the tails of cycle k + 1), the statistics, the miss accounting and the status
    /// of the cycle, which it returns. `steady_state`: the warm-up is over (the latencies also go
    /// into the steady-state histograms).
    pub fn finish_cycle(&mut self, sent: Sent, steady_state: bool) -> &ControllerStatus {
        let Some(Published { hand, out }) = self.published.take() else {
            return &self.status;
        };
        let done_ns = sent.sent_ns;
        let publish = sent.sent_ns.saturating_sub(sent.computed_ns);
        self.publish.record(publish);
        let k = hand.state.header.cycle;
        let stamp_ns = hand.state.header.stamp_ns;
        let state_to_torque_ns = done_ns.saturating_sub(stamp_ns);
        self.state_to_torque.record(state_to_torque_ns);
        let diagnostics = self.core.finish_step();

        // The torque must reach the I/O process before its next cycle.
        let wake_latency = hand.wake_ns.saturating_sub(stamp_ns);
        let compute = done_ns.saturating_sub(hand.wake_ns);
        let slack = (stamp_ns + self.setup.period_ns) as i64 - done_ns as i64;
        // The run of misses this cycle ends or extends: the states skipped before it (their
        // torque never came), and this one if late.
        let mut miss_run = 0;
        if self.setup.lockstep {
            self.timing.record(wake_latency, compute, 0);
        } else {
            self.timing.record(wake_latency, compute, slack);
            self.timing.misses += hand.skipped;
            self.consecutive_misses = self
                .consecutive_misses
                .saturating_add(u32::try_from(hand.skipped).unwrap_or(u32::MAX))
                .saturating_add(u32::from(slack < 0));
            miss_run = self.consecutive_misses;
            if slack >= 0 {
                self.consecutive_misses = 0;
            }
        }
        if steady_state {
            self.steady.wake_latency.record(wake_latency);
            self.steady.compute.record(compute);
            self.steady.publish.record(publish);
            self.steady.state_to_torque.record(state_to_torque_ns);
        }
        if out.source != ReferenceSource::Planner {
            self.counts.hold_cycles += 1;
        }
        if let Some(t) = self.trace.as_mut() {
            t.record(TraceRow {
                cycle: k,
                tau: out.tau.into(),
                q: hand.measured.q.into(),
                q_ref: out.reference.q.into(),
                qdot_ref: out.reference.qdot.into(),
            });
        }
        self.counts.cycles += 1;
        if let Some(c) = self.collision.as_mut() {
            let found = c.update(
                self.core.model(),
                k,
                &self.terms.jacobian,
                &hand.measured.qdot,
                &self.terms.gravity,
                &hand.state.tau_measured.into(),
            );
            if self.pending_collision.is_none() {
                self.pending_collision = found;
            }
        }

        if let Some(d) = self.core.refused().filter(|d| d.cycle == k) {
            // A new stream did not start where the reference is: refused in this very cycle's
            // status, the robot keeps coming to rest. Logged once, with the jump.
            self.verdict = PlannerVerdict::RejectedDiscontinuous;
            self.counts.refused_streams += 1;
            tracing::warn!(
                cycle = k,
                joint = d.joint,
                jump = d.jump,
                tolerance = d.tolerance,
                velocity = d.is_velocity,
                "planner stream refused: it does not start where the reference is"
            );
        }
        let s = &mut self.status;
        s.header = Header::new(k, done_ns, self.setup.epoch);
        s.reference = setpoint_of(&out.reference);
        s.error = (hand.measured.q - out.reference.q).into();
        s.sliding = diagnostics.sliding.into();
        s.b0 = diagnostics.b0;
        s.b1 = diagnostics.b1;
        s.wake_latency_ns = wake_latency;
        s.compute_ns = compute;
        s.slack_ns = slack;
        s.deadline_misses = self.timing.misses;
        s.consecutive_misses = self.consecutive_misses;
        s.planner_epoch = self.planner_epoch;
        s.setpoints_end = self.core.ring().end();
        s.planner_verdict = self.verdict as u8;
        s.mode = match out.source {
            ReferenceSource::Planner => ControllerMode::Tracking,
            ReferenceSource::RunningOut => ControllerMode::RunningOut,
            ReferenceSource::Hold => ControllerMode::Holding,
        } as u8;
        let max_misses = self.policy.max_consecutive_misses;
        if max_misses > 0 && miss_run >= max_misses {
            let fault = FaultRecord::new(
                FaultCode::DeadlineMiss,
                k,
                None,
                f64::from(miss_run),
                f64::from(max_misses),
            );
            self.stop(fault, "deadline misses in a row");
        }
        &self.status
    }

    /// The largest |r_i| of the momentum observer per joint so far [N·m] (`None`: no observer).
    pub fn collision_peak_nm(&self) -> Option<[f64; 3]> {
        self.collision.as_ref().map(CollisionMonitor::peak_nm)
    }

    /// The one way into a controlled stop: no torque from now on (the I/O watchdog then brings
    /// the drives to their safe state), the record in the status, logged once. The first stop
    /// holds; whether this call entered it.
    fn stop(&mut self, fault: FaultRecord, why: impl Display) -> bool {
        if self.fault.is_fault() {
            return false;
        }
        self.fault = fault;
        self.status.fault = fault;
        self.status.mode = ControllerMode::Stopped as u8;
        tracing::error!(
            cycle = fault.cycle,
            code = ?fault.fault_code(),
            joint = fault.joint,
            value = fault.value,
            limit = fault.limit,
            "controlled stop: {why}"
        );
        true
    }

    /// The summary: this cycle's counters, tracking and timing figures, with the process's
    /// `run` facts.
    pub fn summary(&self, run: RunFacts) -> Summary {
        let timing = self.timing.summary();
        let tracking = self.core.stats();
        let c = self.counts;
        Summary {
            controller: run.controller.to_string(),
            profile: run.profile,
            clock: if self.setup.lockstep {
                ClockMode::Lockstep
            } else {
                ClockMode::Realtime
            },
            cycles: c.cycles,
            rms_error_rad: tracking.rms_error_rad(),
            max_error_rad: tracking.max_error_rad(),
            rms_torque_nm: tracking.rms_torque_nm(),
            deadline_misses: timing.misses,
            hold_cycles: c.hold_cycles,
            rejected_states: c.rejected_states,
            rejected_chunks: c.rejected_chunks,
            refused_streams: c.refused_streams,
            handovers: c.handovers,
            freezes: c.freezes,
            frozen_cycles: c.frozen_cycles,
            wake_latency_us: timing.wake_latency.into(),
            compute_us: timing.compute.into(),
            publish_us: self.publish.summary().into(),
            state_to_torque_us: self.state_to_torque.summary().into(),
            slack_min_us: timing.min_slack_ns as f64 / 1000.0,
            steady_state_allocations: run.steady_state_allocations,
            counted_cycles: run.counted_cycles,
            connection_failures: run.connection_failures,
            longest_connection_update_us: run.longest_connection_update_us,
            skipped_cycles: c.skipped_cycles,
            realtime_degraded: run.realtime_degraded,
            debug_build: run.debug_build,
            machine_verdict: run.machine_verdict,
            machine_issues: run.machine_issues,
            fault: self.fault().map(|f| f.to_string()).or(run.stop_reason),
            collision_peak_nm: self.collision_peak_nm(),
            steady_state_histograms: SteadyStateHistograms {
                warm_up_cycles: delta_service::WARM_UP_CYCLES,
                wake_latency: self.steady.wake_latency.to_record(),
                compute: self.steady.compute.to_record(),
                publish: self.steady.publish.to_record(),
                state_to_torque: self.steady.state_to_torque.to_record(),
            },
        }
    }
}

fn setpoint_of(r: &JointReference) -> JointSetpoint {
    JointSetpoint {
        q: r.q.into(),
        qdot: r.qdot.into(),
        qddot: r.qddot.into(),
    }
}

/// The fault record of a step that produced no torque.
fn step_fault(e: &StepError, k: u64) -> FaultRecord {
    match *e {
        StepError::Control(_) => {
            FaultRecord::new(FaultCode::NonFiniteInput, k, None, f64::NAN, 0.0)
        }
        StepError::Ride(RideError::NotMeasured { conveyor, belts }) => FaultRecord::new(
            FaultCode::BeltNotMeasured,
            k,
            None,
            f64::from(conveyor),
            f64::from(belts),
        ),
        StepError::Ride(RideError::UnknownConveyor {
            conveyor,
            configured,
        }) => FaultRecord::new(
            FaultCode::BeltNotMeasured,
            k,
            None,
            f64::from(conveyor),
            f64::from(configured),
        ),
        StepError::Ride(RideError::OutOfReach { shift_m, .. }) => {
            FaultRecord::new(FaultCode::PositionLimit, k, None, shift_m, 0.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::HandoverLimits;
    use delta_control::{Controller, ControllerKind, GainProfile};
    use delta_protocol::{BackendKind, ClockKind, WatchdogState};
    use delta_robot::{DeltaModel, Geometry, MassParams};

    const TS: f64 = 0.0005;
    const PERIOD_NS: u64 = 500_000;
    /// Every test state is published at `k · PERIOD_NS + T0` by this I/O epoch.
    const T0: u64 = 1_000_000_000;
    const IO_EPOCH: u64 = 0x10;
    /// Where the robot stands: inside every limit.
    const POSE: [f64; 3] = [0.3; 3];

    fn policy(max_consecutive_misses: u32) -> FaultPolicy {
        let mut p = FaultPolicy::from_config(&CellConfig::spec());
        p.max_consecutive_misses = max_consecutive_misses;
        // The test states stand still under any torque (no plant): to the observer that is a
        // collision. Its own test turns it on.
        p.collision.enabled = false;
        p
    }

    fn cycle_with(policy: FaultPolicy, lockstep: bool) -> ControllerCycle {
        cycle_on(policy, lockstep, &[])
    }

    fn cycle_on(
        policy: FaultPolicy,
        lockstep: bool,
        belts: &[delta_conveyor::Belt],
    ) -> ControllerCycle {
        let model = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
        let law = Controller::new(ControllerKind::Pid, &GainProfile::RECOMMENDED, model, TS);
        let limits = HandoverLimits {
            deceleration_radps2: 20.0,
            position_tolerance_rad: 1e-3,
            velocity_tolerance_radps: 1e-2,
        };
        let core =
            ControllerCore::new(law, TS, 100.0, limits).with_belts(crate::BeltFollower::new(belts));
        let setup = CycleSetup {
            law: ControllerKind::Pid,
            epoch: Epoch::from_raw(0x20).unwrap(),
            machine_verdict: 1,
            lockstep,
            period_ns: PERIOD_NS,
            trace_cycles: None,
            clock: || 7,
        };
        ControllerCycle::new(core, policy, setup)
    }

    fn cycle() -> ControllerCycle {
        cycle_with(policy(0), false)
    }

    fn state(k: u64, q: [f64; 3]) -> JointState {
        let header = Header::new(k, T0 + k * PERIOD_NS, Epoch::from_raw(IO_EPOCH).unwrap());
        JointState::new(header, q, [0.0; 3], [0.0; 3])
    }

    fn bad_state(k: u64) -> JointState {
        state(k, [f64::NAN; 3])
    }

    /// A chunk of planner `epoch` at rest at `q` from cycle `first`.
    fn at_rest(epoch: u64, first: u64, q: f64) -> SetpointChunk {
        let mut c = SetpointChunk::empty(Header::new(0, 1, Epoch::from_raw(epoch).unwrap()), first);
        c.count = 32;
        for p in c.points.iter_mut() {
            *p = JointSetpoint::at_rest([q; 3]);
        }
        c
    }

    fn io_status(k: u64, fault: FaultRecord, watchdog: WatchdogState) -> IoStatus {
        let header = Header::new(k, T0 + k * PERIOD_NS, Epoch::from_raw(IO_EPOCH).unwrap());
        let mut s = IoStatus::new(
            header,
            BackendKind::Simulation,
            ClockKind::Realtime,
            PERIOD_NS,
        );
        s.fault = fault;
        s.watchdog = watchdog as u8;
        s
    }

    /// What one wake-up published.
    #[derive(Debug)]
    struct Outcome {
        torque: Option<TorqueCommand>,
        status: Option<ControllerStatus>,
    }

    /// One wake-up as the process runs it: the states, the chunks if the state in hand has no
    /// setpoint yet, the torque, and the slack with the torque published `late_ns` after its
    /// deadline (negative: in time), the chunks (if not received before) and the I/O statuses.
    fn wake(
        c: &mut ControllerCycle,
        states: &[JointState],
        chunks: &[SetpointChunk],
        io: &[IoStatus],
        late_ns: i64,
    ) -> Outcome {
        for s in states {
            c.receive_state(*s);
        }
        let newest = states.last().map_or(T0, |s| s.header.stamp_ns);
        let header = match c.take_state(newest + 20_000) {
            Intake::Nothing => {
                return Outcome {
                    torque: None,
                    status: None,
                };
            }
            Intake::Stopped(status) => {
                return Outcome {
                    torque: None,
                    status: Some(*status),
                };
            }
            Intake::State(header) => header,
        };
        let mut chunks_left = chunks;
        if c.lacks_setpoint() {
            for chunk in std::mem::take(&mut chunks_left) {
                c.receive_chunk(chunk);
            }
        }
        let slack = |c: &mut ControllerCycle| {
            for chunk in chunks_left {
                c.receive_chunk(chunk);
            }
            for s in io {
                c.receive_io_status(s);
            }
        };
        let torque = match c.compute_torque() {
            Torque::Withheld(status) => {
                let status = *status;
                slack(c);
                return Outcome {
                    torque: None,
                    status: Some(status),
                };
            }
            Torque::Publish(torque) => torque,
        };
        let done = ((header.stamp_ns + PERIOD_NS) as i64 + late_ns) as u64;
        let sent = Sent {
            computed_ns: done - 1_000,
            sent_ns: done,
        };
        let status = *c.finish_cycle(sent, false);
        slack(c);
        Outcome {
            torque: Some(torque),
            status: Some(status),
        }
    }

    /// A healthy wake-up at cycle `k` on [`POSE`], in time.
    fn healthy(c: &mut ControllerCycle, k: u64) -> Outcome {
        wake(c, &[state(k, POSE)], &[], &[], -100_000)
    }

    fn mode(o: &Outcome) -> u8 {
        o.status.expect("a status").mode
    }

    #[test]
    fn the_status_error_is_formed_as_its_definition_says() {
        let mut c = cycle();
        healthy(&mut c, 0);
        let measured = [0.31, 0.29, 0.3];
        let s = wake(&mut c, &[state(1, measured)], &[], &[], -100_000)
            .status
            .expect("a status");
        let reference = s.reference.q;
        assert!(
            reference.iter().all(|q| (q - 0.3).abs() < 1e-12),
            "holds at the pose"
        );
        // The definition read as "<minuend> - <subtrahend>" of the two names it uses.
        let (minuend, subtrahend) = ControllerStatus::ERROR_DEFINITION
            .split_once(" - ")
            .expect("a difference");
        let named = |name: &str| match name {
            "q" => measured,
            "q_ref" => reference,
            other => panic!("unknown name {other:?} in the error's definition"),
        };
        for j in 0..3 {
            let expected = named(minuend)[j] - named(subtrahend)[j];
            assert_eq!(s.error[j], expected, "joint {}", j + 1);
        }
        assert!(
            s.error[0] > 0.0,
            "the robot past its reference is a positive error"
        );
    }

    #[test]
    fn a_healthy_cycle_publishes_its_torque_and_a_status_of_that_cycle() {
        let mut c = cycle();
        let o = healthy(&mut c, 0);
        let torque = o.torque.expect("a torque");
        assert_eq!(torque.header.cycle, 0);
        assert_eq!(
            torque.state_epoch, IO_EPOCH,
            "answers the I/O epoch it computed from"
        );
        let s = o.status.unwrap();
        assert_eq!((s.header.cycle, s.mode), (0, ControllerMode::Holding as u8));
        assert_eq!(s.slack_ns, 100_000);
        assert_eq!(s.wake_latency_ns, 20_000);
        assert!(!s.fault.is_fault());
        assert_eq!(c.counts().cycles, 1);
    }

    #[test]
    fn a_limit_breach_stops_with_the_record_naming_joint_value_and_limit() {
        let mut c = cycle();
        healthy(&mut c, 0);
        let limit = CellConfig::spec().robot.limits.joint_max_rad;
        let o = wake(&mut c, &[state(1, [0.3, 1.4, 0.3])], &[], &[], -100_000);
        assert!(o.torque.is_none(), "no torque in the cycle of the breach");
        let s = o.status.unwrap();
        assert_eq!(s.mode, ControllerMode::Stopped as u8);
        assert_eq!(s.fault.fault_code(), Some(FaultCode::PositionLimit));
        assert_eq!(
            (s.fault.cycle, s.fault.joint, s.fault.value, s.fault.limit),
            (1, 1, 1.4, limit)
        );
        assert_eq!(c.fault(), Some(s.fault));
        // Stopped for good: a healthy state later gets no torque, the record stays.
        let later = healthy(&mut c, 2);
        assert!(later.torque.is_none());
        assert_eq!(later.status.unwrap().fault, s.fault);
    }

    #[test]
    fn bad_states_stop_only_when_enough_come_in_a_row() {
        let max = CellConfig::spec()
            .runtime
            .controller
            .max_consecutive_bad_samples;
        assert!(max >= 2, "the spec allows a run shorter than the limit");
        let mut c = cycle();
        healthy(&mut c, 0);
        // One short of the limit, over several wake-ups, then a good one: counted, no stop.
        let mut k = 1;
        for _ in 0..max - 1 {
            let o = wake(&mut c, &[bad_state(k)], &[], &[], -100_000);
            assert!(o.torque.is_none() && o.status.is_none(), "{o:?}");
            k += 1;
        }
        assert!(healthy(&mut c, k).torque.is_some());
        assert!(c.fault().is_none());
        assert_eq!(c.counts().rejected_states, u64::from(max - 1));
        // The limit in a row, within one wake-up: a controlled stop.
        let run: Vec<JointState> = (k + 1..=k + u64::from(max)).map(bad_state).collect();
        let o = wake(&mut c, &run, &[], &[], -100_000);
        assert!(o.torque.is_none());
        let s = o.status.expect("the stop is published");
        assert_eq!(s.mode, ControllerMode::Stopped as u8);
        assert_eq!(s.fault.fault_code(), Some(FaultCode::InvalidSample));
        assert_eq!((s.fault.cycle, s.fault.limit), (k, f64::from(max)));
        assert_eq!(c.counts().rejected_states, u64::from(2 * max - 1));
    }

    #[test]
    fn bad_chunks_in_a_row_stop_with_the_verdict_published() {
        let max = CellConfig::spec()
            .runtime
            .controller
            .max_consecutive_bad_samples;
        let mut bad = at_rest(3, 0, 0.3);
        bad.count = 0;
        assert!(bad.validate().is_err());
        let mut c = cycle();
        let few = vec![bad; max as usize - 1];
        let o = wake(&mut c, &[state(0, POSE)], &few, &[], -100_000);
        assert!(o.torque.is_some());
        let s = o.status.unwrap();
        assert_eq!(s.planner_verdict, PlannerVerdict::RejectedInvalid as u8);
        assert_ne!(s.mode, ControllerMode::Stopped as u8);
        let o = wake(&mut c, &[state(1, POSE)], &[bad], &[], -100_000);
        assert!(o.torque.is_none());
        let s = o.status.unwrap();
        assert_eq!(s.fault.fault_code(), Some(FaultCode::InvalidSample));
        assert_eq!(s.fault.cycle, 1);
        assert_eq!(s.planner_verdict, PlannerVerdict::RejectedInvalid as u8);
        assert_eq!(c.counts().rejected_chunks, u64::from(max));
    }

    #[test]
    fn skipped_cycles_are_misses_and_never_stop_with_the_limit_off() {
        let mut c = cycle_with(policy(0), false);
        for k in 0..3 {
            healthy(&mut c, k);
        }
        // States 3..=9 never computed (overwritten while late), 10 late as well.
        let o = wake(&mut c, &[state(10, POSE)], &[], &[], 1_000);
        assert!(o.torque.is_some());
        let s = o.status.unwrap();
        assert_eq!((s.deadline_misses, s.consecutive_misses), (8, 8));
        assert_ne!(s.mode, ControllerMode::Stopped as u8);
        assert_eq!(c.counts().skipped_cycles, 7);
        // One in time ends the run.
        let s = healthy(&mut c, 11).status.unwrap();
        assert_eq!((s.deadline_misses, s.consecutive_misses), (8, 0));
        assert!(c.fault().is_none());
    }

    #[test]
    fn a_run_of_misses_stops_once_it_reaches_the_limit() {
        let mut c = cycle_with(policy(4), false);
        healthy(&mut c, 0);
        // Two skipped and this one late: a run of 3, below the limit.
        let o = wake(&mut c, &[state(3, POSE)], &[], &[], 1_000);
        assert_eq!(o.status.unwrap().consecutive_misses, 3);
        assert!(c.fault().is_none());
        // One more late: 4 in a row, the torque of this cycle went out, then the stop.
        let o = wake(&mut c, &[state(4, POSE)], &[], &[], 1_000);
        assert!(
            o.torque.is_some(),
            "the miss is known only after the publish"
        );
        let s = o.status.unwrap();
        assert_eq!(s.mode, ControllerMode::Stopped as u8);
        assert_eq!(s.fault.fault_code(), Some(FaultCode::DeadlineMiss));
        assert_eq!((s.fault.cycle, s.fault.value, s.fault.limit), (4, 4.0, 4.0));
        assert!(healthy(&mut c, 5).torque.is_none());
    }

    #[test]
    fn lockstep_counts_no_misses() {
        let mut c = cycle_with(policy(1), true);
        healthy(&mut c, 0);
        let s = wake(&mut c, &[state(5, POSE)], &[], &[], 1_000_000)
            .status
            .unwrap();
        assert_eq!((s.deadline_misses, s.consecutive_misses), (0, 0));
        assert!(c.fault().is_none());
    }

    #[test]
    fn a_latched_io_fault_freezes_the_law_and_its_reset_resumes_at_rest() {
        let mut c = cycle();
        // Tracking a stream that moves away from the pose.
        let mut moving = at_rest(3, 0, 0.3);
        for (i, p) in moving.points.iter_mut().enumerate() {
            let q = 0.3 + 0.2 * i as f64 * TS;
            *p = JointSetpoint {
                q: [q; 3],
                qdot: [0.2; 3],
                qddot: [0.0; 3],
            };
        }
        wake(&mut c, &[state(0, POSE)], &[moving], &[], -100_000);
        for k in 1..9 {
            assert_eq!(mode(&healthy(&mut c, k)), ControllerMode::Tracking as u8);
        }
        // The I/O latched in its cycle 8; its status arrives in the slack of cycle 9, whose
        // torque is already out.
        let trip = FaultRecord::new(FaultCode::DriveFault, 8, Some(2), 1.0, 0.0);
        let latched = io_status(8, trip, WatchdogState::Armed);
        let o = wake(&mut c, &[state(9, POSE)], &[], &[latched], -100_000);
        assert!(o.torque.is_some());
        assert_eq!(mode(&o), ControllerMode::Tracking as u8);
        let measured = [0.31, 0.32, 0.33];
        let o = wake(&mut c, &[state(10, measured)], &[], &[], -100_000);
        assert!(o.torque.is_none(), "no torque while the drives are held");
        let s = o.status.unwrap();
        assert_eq!(s.mode, ControllerMode::Frozen as u8);
        assert_eq!(s.fault, trip, "the I/O's own record");
        assert_eq!(
            s.header.cycle, 10,
            "status 8 decides cycle 8 + IO_STATUS_LAG"
        );
        assert_eq!(s.reference, JointSetpoint::at_rest(measured));
        assert!(c.core().is_frozen());
        // The latch holds across cycles without a new I/O status; a status of another I/O
        // epoch says nothing about these drives.
        let mut foreign = io_status(10, FaultRecord::NONE, WatchdogState::Armed);
        foreign.header.epoch = IO_EPOCH + 1;
        let o = wake(&mut c, &[state(11, measured)], &[], &[foreign], -100_000);
        assert_eq!(mode(&o), ControllerMode::Frozen as u8);
        assert_eq!((c.counts().freezes, c.counts().frozen_cycles), (1, 2));
        // The reset in I/O cycle 11, received in the slack of the frozen cycle 12: on at rest
        // from the measured pose in cycle 13, no fault, holding.
        let cleared = io_status(11, FaultRecord::NONE, WatchdogState::Disarmed);
        let o = wake(&mut c, &[state(12, measured)], &[], &[cleared], -100_000);
        assert_eq!(mode(&o), ControllerMode::Frozen as u8);
        let o = wake(&mut c, &[state(13, measured)], &[], &[], -100_000);
        assert!(o.torque.is_some());
        let s = o.status.unwrap();
        assert_eq!(s.mode, ControllerMode::Holding as u8);
        assert!(!s.fault.is_fault());
        assert_eq!(s.reference, JointSetpoint::at_rest(measured));
        assert!(!c.core().is_frozen());
        assert!(c.fault().is_none(), "a freeze is not a controlled stop");
        assert_eq!(c.counts().freezes, 1);
    }

    /// An I/O status decides the cycle [`IO_STATUS_LAG`] after its own, however early it
    /// arrives: a status received in the slack of its own cycle (a quick I/O process) freezes
    /// the same cycle as one received a cycle later.
    #[test]
    fn an_io_status_decides_the_cycle_its_lag_after_whenever_it_arrives() {
        let trip = FaultRecord::new(FaultCode::DriveFault, 5, Some(0), 1.0, 0.0);
        let latched = io_status(5, trip, WatchdogState::Armed);
        let frozen_from = |arrives_with: u64| {
            let mut c = cycle();
            for k in 0..12 {
                let io: &[IoStatus] = if k == arrives_with { &[latched] } else { &[] };
                let o = wake(&mut c, &[state(k, POSE)], &[], io, -100_000);
                if o.torque.is_none() {
                    return k;
                }
            }
            panic!("never frozen");
        };
        assert_eq!(frozen_from(5), 5 + IO_STATUS_LAG);
        assert_eq!(frozen_from(6), 5 + IO_STATUS_LAG);
        // Late (the controller missed cycles): in effect at once.
        assert_eq!(frozen_from(8), 9);
    }

    #[test]
    fn a_tripped_watchdog_freezes_like_a_latched_fault() {
        let mut c = cycle();
        healthy(&mut c, 0);
        let tripped = io_status(0, FaultRecord::NONE, WatchdogState::Tripped);
        let o = wake(&mut c, &[state(1, POSE)], &[], &[tripped], -100_000);
        assert!(o.torque.is_some(), "status 0 decides cycle 2");
        let s = wake(&mut c, &[state(2, POSE)], &[], &[], -100_000)
            .status
            .unwrap();
        assert_eq!(s.mode, ControllerMode::Frozen as u8);
        assert_eq!(s.fault.fault_code(), Some(FaultCode::TorqueTimeout));
    }

    /// The verdict on a refused stream is in the status of the very cycle that refused it, not
    /// one cycle late: the chunk was taken into the ring (verdict Accepted, its planner's epoch)
    /// in the same cycle whose step then found it discontinuous.
    #[test]
    fn a_refused_stream_is_in_the_status_of_the_cycle_that_refused_it() {
        let mut c = cycle();
        // A stream at the pose, run out, then held there.
        wake(
            &mut c,
            &[state(0, POSE)],
            &[at_rest(3, 0, 0.3)],
            &[],
            -100_000,
        );
        for k in 1..40 {
            healthy(&mut c, k);
        }
        let s = healthy(&mut c, 40).status.unwrap();
        assert_eq!(s.mode, ControllerMode::Holding as u8);
        assert_eq!(s.planner_verdict, PlannerVerdict::Accepted as u8);
        // Another planner's stream 0.05 rad away, arriving for the very next cycle.
        let jumpy = at_rest(5, 41, 0.35);
        let o = wake(&mut c, &[state(41, POSE)], &[jumpy], &[], -100_000);
        assert!(o.torque.is_some(), "the robot keeps holding");
        let s = o.status.unwrap();
        assert_eq!(s.header.cycle, 41);
        assert_eq!(
            s.planner_verdict,
            PlannerVerdict::RejectedDiscontinuous as u8,
            "refused in the status of cycle 41: {s:?}"
        );
        assert_eq!(s.mode, ControllerMode::Holding as u8);
        assert_eq!(s.reference.q, POSE);
        assert_eq!(c.counts().refused_streams, 1);
        // It stays refused in the next status, and is counted once.
        let s = healthy(&mut c, 42).status.unwrap();
        assert_eq!(
            s.planner_verdict,
            PlannerVerdict::RejectedDiscontinuous as u8
        );
        assert_eq!(c.counts().refused_streams, 1);
    }

    #[test]
    fn no_state_is_an_announcement_before_the_first_cycle_and_a_stop_after_it() {
        let mut c = cycle();
        let announced = *c.state_timed_out().expect("re-announced");
        assert_eq!(announced.mode, ControllerMode::Starting as u8);
        assert!(c.fault().is_none());
        healthy(&mut c, 0);
        let timeout = CellConfig::spec().runtime.controller.stale_state_timeout_s;
        let s = *c.state_timed_out().expect("the stop is published");
        assert_eq!(s.mode, ControllerMode::Stopped as u8);
        assert_eq!(s.fault.fault_code(), Some(FaultCode::StaleState));
        assert_eq!((s.fault.cycle, s.fault.value), (0, timeout));
        assert!(c.state_timed_out().is_none(), "entered once");
    }

    #[test]
    fn a_torque_held_at_the_limit_stops_the_controller() {
        let mut p = policy(0);
        p.max_saturated_cycles = 3;
        let mut c = cycle_with(p, false);
        // Held at the pose by the first stream, while the robot is measured far from it: the
        // PID's command exceeds the limit every cycle.
        wake(
            &mut c,
            &[state(0, POSE)],
            &[at_rest(3, 0, 0.3)],
            &[],
            -100_000,
        );
        let far = [0.6; 3];
        for k in 1..3 {
            assert!(
                wake(&mut c, &[state(k, far)], &[], &[], -100_000)
                    .torque
                    .is_some()
            );
        }
        let o = wake(&mut c, &[state(3, far)], &[], &[], -100_000);
        assert!(o.torque.is_none());
        let s = o.status.unwrap();
        assert_eq!(s.fault.fault_code(), Some(FaultCode::TorqueLimit));
        assert_eq!((s.fault.cycle, s.fault.limit), (3, 100.0));
        assert!(s.fault.value >= 100.0);
    }

    /// The shipped belt: along +x, 10⁵ counts per metre.
    fn belt() -> delta_conveyor::Belt {
        delta_conveyor::Belt::new([-0.6, 0.0, -1.05], [1.0, 0.0], 100_000.0, 0.4).unwrap()
    }

    /// [`at_rest`] with every point riding conveyor 0, the plan expecting its count at `count`.
    fn riding_at_rest(epoch: u64, first: u64, q: f64, count: u32) -> SetpointChunk {
        let mut c = at_rest(epoch, first, q);
        for r in c.rides.iter_mut() {
            *r = delta_protocol::BeltRide {
                weight: 1.0,
                weight_rate: 0.0,
                speed_mps: 0.0,
                count,
                conveyor: 0,
            };
        }
        c
    }

    #[test]
    fn a_riding_setpoint_moves_with_the_belt_count_of_its_own_state() {
        let mut c = cycle_on(policy(0), false, &[belt()]);
        // The belt stands 500 counts (5 mm) past the plan's forecast.
        let s = state(0, POSE).with_belts(&[1_500]);
        let o = wake(
            &mut c,
            &[s],
            &[riding_at_rest(3, 0, 0.3, 1_000)],
            &[],
            -100_000,
        );
        assert!(o.torque.is_some());
        let reference = o.status.unwrap().reference.q;
        let kin = delta_robot::DeltaKinematics::new(Geometry::RL5);
        let planned = kin.fk(&POSE.into()).unwrap();
        let followed = kin.fk(&reference.into()).unwrap();
        let shift = followed - planned;
        assert!(
            (shift - delta_robot::Vector3::new(0.005, 0.0, 0.0)).norm() < 1e-9,
            "{shift:?}"
        );
    }

    #[test]
    fn a_ride_on_a_belt_the_state_does_not_carry_stops_the_controller_by_name() {
        let mut c = cycle_on(policy(0), false, &[belt()]);
        let o = wake(
            &mut c,
            &[state(0, POSE)],
            &[riding_at_rest(3, 0, 0.3, 1_000)],
            &[],
            -100_000,
        );
        assert!(o.torque.is_none(), "no torque from a guess");
        let s = o.status.unwrap();
        assert_eq!(s.mode, ControllerMode::Stopped as u8);
        assert_eq!(s.fault.fault_code(), Some(FaultCode::BeltNotMeasured));
        assert_eq!((s.fault.value, s.fault.limit), (0.0, 0.0));
    }

    /// A state at `q`, at rest, whose drives applied `applied` since the last one.
    fn state_after(k: u64, q: [f64; 3], applied: [f64; 3]) -> JointState {
        let mut s = state(k, q);
        s.tau_measured = applied;
        s
    }

    /// Cycles from `from` at `q`, each state reporting the torque published for the one before
    /// (as the drives do), until the controller stops or `to`: the cycle it stopped in.
    fn run_applied(c: &mut ControllerCycle, from: u64, to: u64, q: [f64; 3]) -> Option<u64> {
        let mut applied = [0.0; 3];
        for k in from..to {
            let o = wake(c, &[state_after(k, q, applied)], &[], &[], -100_000);
            match o.torque {
                Some(t) => applied = t.tau,
                None => return Some(k),
            }
        }
        None
    }

    fn observing() -> ControllerCycle {
        let mut p = policy(0);
        p.collision.enabled = true;
        let mut c = cycle_with(p, false);
        wake(
            &mut c,
            &[state(0, POSE)],
            &[at_rest(3, 0, 0.3)],
            &[],
            -100_000,
        );
        c
    }

    /// Held at the pose the PID commands gravity, which the model explains: no residual. Then
    /// joint 1 is measured 10 mrad off and stays there under the PID's push: a torque the robot
    /// does not answer is an external one, a collision on that joint, a controlled stop
    /// [`IO_STATUS_LAG`] cycles after it was seen.
    #[test]
    fn an_unexplained_torque_stops_with_collision_naming_the_joint() {
        let mut c = observing();
        let threshold = CellConfig::spec().runtime.controller.collision.threshold_nm;
        // The first state after the start reports zero applied torque: the observer starts
        // again there (1..), so the hold is watched from a consistent state.
        assert_eq!(run_applied(&mut c, 1, 200, POSE), None);
        assert!(c.fault().is_none());
        let peak = c.collision_peak_nm().expect("the observer runs");
        assert!(peak.iter().all(|r| *r < threshold[0]), "{peak:?}");
        let stopped = run_applied(&mut c, 200, 300, [0.31, 0.3, 0.3]).expect("detected");
        let stop = c.fault().unwrap();
        assert_eq!(stop.fault_code(), Some(FaultCode::Collision));
        assert_eq!(stop.joint, 0);
        assert_eq!(stopped, stop.cycle + IO_STATUS_LAG);
        assert!(stop.value.abs() > threshold[0], "{stop}");
        assert_eq!(stop.limit, threshold[0]);
        assert_eq!(c.status().fault, stop);
        assert_eq!(c.status().mode, ControllerMode::Stopped as u8);
    }

    /// Drives that brake stop the arms with a torque the model does not know: the observer
    /// sees the jump of the momentum at once. Without an I/O fault that is a collision
    /// [`IO_STATUS_LAG`] cycles later; with the I/O's latched status of the same cycle the law
    /// freezes first, and there is no collision.
    #[test]
    fn a_braking_io_fault_freezes_before_its_residual_is_a_collision() {
        let outcome = |io_trips: bool| {
            let mut c = observing();
            assert_eq!(run_applied(&mut c, 1, 100, POSE), None);
            // State 100: the arms' rates jump as no torque the model knows would make them.
            let mut jolt = state(100, POSE);
            jolt.qdot = [1.0; 3];
            let o = wake(&mut c, &[jolt], &[], &[], -100_000);
            assert!(o.torque.is_some());
            let trip = FaultRecord::new(FaultCode::DriveFault, 100, Some(1), 1.0, 0.0);
            let io = [io_status(100, trip, WatchdogState::Armed)];
            let io: &[IoStatus] = if io_trips { &io } else { &[] };
            let o = wake(&mut c, &[state(101, POSE)], &[], io, -100_000);
            assert!(o.torque.is_some());
            let o = wake(&mut c, &[state(102, POSE)], &[], &[], -100_000);
            assert!(o.torque.is_none());
            (mode(&o), c.fault())
        };
        let (mode, fault) = outcome(false);
        assert_eq!(mode, ControllerMode::Stopped as u8);
        let fault = fault.expect("a collision");
        assert_eq!(fault.fault_code(), Some(FaultCode::Collision));
        assert_eq!(fault.cycle, 100);
        let (mode, fault) = outcome(true);
        assert_eq!(mode, ControllerMode::Frozen as u8);
        assert!(fault.is_none(), "no collision: {fault:?}");
    }

    #[test]
    fn the_first_stop_holds() {
        let mut c = cycle();
        healthy(&mut c, 0);
        wake(&mut c, &[state(1, [0.3, 1.4, 0.3])], &[], &[], -100_000);
        let first = c.fault().unwrap();
        assert!(c.state_timed_out().is_none());
        let run: Vec<JointState> = (2..10).map(bad_state).collect();
        wake(&mut c, &run, &[], &[], -100_000);
        assert_eq!(c.fault(), Some(first));
        assert_eq!(c.status().fault, first);
    }
}
