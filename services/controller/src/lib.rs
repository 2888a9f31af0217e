//! The controller's cycle logic, free of IPC so it can be tested without processes: the cycle
//! with its fault policy ([`ControllerCycle`]), the setpoint ring fed by planner chunks, one
//! control step ([`ControllerCore`]), the summary, and the command line that starts the process
//! ([`Args`]).

pub mod args;
pub mod belt;
pub mod collision;
pub mod cycle;
pub mod ring;
pub mod spin;
pub mod summary;
pub mod trace;

pub use args::Args;
pub use belt::{BeltCounts, BeltFollower, RideError};
pub use collision::{CollisionMonitor, MomentumObserver};
pub use cycle::{
    ControllerCycle, CycleCounts, CycleSetup, FaultPolicy, IO_STATUS_LAG, Intake, Sent, Torque,
};
pub use ring::{ChunkVerdict, SetpointRing};
pub use spin::SpinSchedule;
pub use summary::{RunFacts, SteadyStateHistograms, Summary};
pub use trace::{Trace, TraceRow};

use delta_control::{ControlError, ControlLaw, Controller, Diagnostics, OpenStep};
use delta_protocol::{FaultCode, FaultRecord, JointSetpoint, SetpointChunk};
use delta_robot::{
    DeltaModel, JointReference, ModelNeeds, ModelTerms, PlantState, Vector3, WorkspaceLimits,
};
use delta_sim::TrackingStats;

/// Where the reference of a cycle came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReferenceSource {
    /// The planner's setpoint for this very cycle.
    Planner,
    /// The setpoints ran out: the last reference brought to rest with bounded deceleration.
    RunningOut,
    /// At rest on the last reference (or on the measured position before any setpoint).
    Hold,
}

/// How the controller leaves a planner's stream and takes up the next one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandoverLimits {
    /// Deceleration that brings the reference to rest when the setpoints run out [rad/s²].
    pub deceleration_radps2: f64,
    /// Largest position jump accepted when a new stream starts [rad].
    pub position_tolerance_rad: f64,
    /// Largest velocity jump accepted when a new stream starts [rad/s].
    pub velocity_tolerance_radps: f64,
}

impl HandoverLimits {
    /// `[controller]`'s hold deceleration and continuity tolerances.
    pub fn from_config(c: &delta_config::ControllerSection) -> Self {
        Self {
            deceleration_radps2: c.hold_deceleration_radps2,
            position_tolerance_rad: c.continuity_position_rad,
            velocity_tolerance_radps: c.continuity_velocity_radps,
        }
    }
}

/// Why the last stream switch was refused, for the status.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discontinuity {
    pub cycle: u64,
    pub joint: usize,
    /// Position (or velocity) jump and its tolerance.
    pub jump: f64,
    pub tolerance: f64,
    pub is_velocity: bool,
}

/// What one control step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// Saturated torque to publish [N·m].
    pub tau: Vector3<f64>,
    pub reference: JointReference,
    pub source: ReferenceSource,
    /// Whether the law's command exceeded the torque limit on some joint (and was clamped).
    pub saturated: bool,
}

/// The law, the torque limit, the reference bookkeeping and the tracking statistics.
pub struct ControllerCore {
    law: Controller,
    period_s: f64,
    torque_limit_nm: f64,
    limits: HandoverLimits,
    ring: SetpointRing,
    last_reference: Option<JointReference>,
    /// Whether the last reference came from a planner (a later stream must then be continuous).
    tracked_a_stream: bool,
    last_source: ReferenceSource,
    refused: Option<Discontinuity>,
    /// Epoch of the planner whose stream is buffered (0: none yet).
    stream_epoch: u64,
    /// Epoch of the planner taken over from last: its late chunks are dropped.
    retired_epoch: u64,
    /// Epoch of the planner whose stream was refused last: none of its chunks is taken again, so
    /// it cannot crowd out a planner that does start where the reference is.
    refused_epoch: u64,
    stats: TrackingStats,
    /// The step whose torque is computed but whose post_update and statistics are still due.
    unfinished: Option<UnfinishedStep>,
    /// The I/O process holds the drives in a latched fault: no step runs until [`ControllerCore::resume`].
    frozen: bool,
    /// The conveyors riding setpoints move with.
    belts: BeltFollower,
}

/// Why a control step produced no torque.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error(transparent)]
    Control(#[from] ControlError),
    #[error(transparent)]
    Ride(#[from] RideError),
}

/// What became of one chunk offered by a planner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Offer {
    /// Buffered; `handover` when it came from a new planner continuing the stream.
    Accepted { handover: bool },
    /// From a planner that has been taken over from: dropped without effect.
    Ignored,
    /// Not buffered, with the ring's reason.
    Rejected(ChunkVerdict),
    /// A new planner's chunk that does not continue the buffered stream.
    Discontinuous(Discontinuity),
}

pub fn reference_of(p: &JointSetpoint) -> JointReference {
    JointReference {
        q: p.q.into(),
        qdot: p.qdot.into(),
        qddot: p.qddot.into(),
    }
}

impl ControllerCore {
    pub fn new(
        law: Controller,
        period_s: f64,
        torque_limit_nm: f64,
        limits: HandoverLimits,
    ) -> Self {
        Self {
            law,
            period_s,
            torque_limit_nm,
            limits,
            ring: SetpointRing::new(),
            last_reference: None,
            tracked_a_stream: false,
            last_source: ReferenceSource::Hold,
            refused: None,
            stream_epoch: 0,
            retired_epoch: 0,
            refused_epoch: 0,
            stats: TrackingStats::new(),
            unfinished: None,
            frozen: false,
            belts: BeltFollower::none(),
        }
    }

    /// The same core following the cell's conveyors (`[[conveyors]]` in order) for setpoints
    /// that ride them.
    pub fn with_belts(mut self, belts: BeltFollower) -> Self {
        self.belts = belts;
        self
    }

    /// Epoch of the planner whose stream is buffered (0 before any).
    pub fn stream_epoch(&self) -> u64 {
        self.stream_epoch
    }

    /// Offers a validated chunk. The planner of the buffered stream extends it; another planner
    /// takes over only by continuing it (its first setpoint continuous with the buffered one of
    /// that cycle, or with the last one extrapolated by one period); once the stream has run out
    /// any planner may start a new one, whose continuity `step` checks when it takes it up.
    pub fn offer(&mut self, chunk: &SetpointChunk) -> Offer {
        let epoch = chunk.header.epoch;
        if self.is_retired(epoch) {
            return Offer::Ignored;
        }
        // Between two chunks of the running stream (all buffered setpoints used, the stream not
        // run out: a lockstep controller waiting for the next one) the ring is empty too; a
        // chunk of another planner must then continue the stream like any hand-over, or a
        // foreign stream would be taken mid-run.
        let between_chunks = self.ring.is_empty()
            && self.stream_epoch != 0
            && self.last_source == ReferenceSource::Planner;
        if epoch != self.stream_epoch && (!self.ring.is_empty() || between_chunks) {
            let first = chunk.first_cycle;
            // One period ahead at constant acceleration: a hand-over while the robot accelerates
            // hard (a planner taking over with a transition) is compared with where the
            // running stream would be, not with a constant-velocity guess that is off by q̈·Ts.
            let extrapolated = |r: JointReference| {
                let ts = self.period_s;
                JointReference {
                    q: r.q + r.qdot * ts + r.qddot * (0.5 * ts * ts),
                    qdot: r.qdot + r.qddot * ts,
                    qddot: r.qddot,
                }
            };
            let own = match self.ring.get(first) {
                Some(p) => Some(reference_of(p)),
                None if first == self.ring.end() => self
                    .ring
                    .get(first - 1)
                    .map(reference_of)
                    .or(self.last_reference.filter(|_| between_chunks))
                    .map(extrapolated),
                None => None,
            };
            let Some(own) = own else {
                return Offer::Rejected(ChunkVerdict::Gap {
                    expected: self.ring.end(),
                    first,
                });
            };
            let candidate = reference_of(&chunk.points[0]);
            if let Some(d) = self.continuity(first, &candidate, &own) {
                return Offer::Discontinuous(d);
            }
            return match self.ring.take_over(chunk) {
                ChunkVerdict::Accepted => {
                    self.retired_epoch = self.stream_epoch;
                    self.stream_epoch = epoch;
                    Offer::Accepted { handover: true }
                }
                other => Offer::Rejected(other),
            };
        }
        match self.ring.insert(chunk) {
            ChunkVerdict::Accepted => {
                self.stream_epoch = epoch;
                Offer::Accepted { handover: false }
            }
            other => Offer::Rejected(other),
        }
    }

    fn is_retired(&self, epoch: u64) -> bool {
        epoch != 0 && (epoch == self.retired_epoch || epoch == self.refused_epoch)
    }

    /// The last refused stream switch, if any.
    pub fn refused(&self) -> Option<&Discontinuity> {
        self.refused.as_ref()
    }

    /// The reference of cycle `k` when no planner provides one: the previous reference brought to
    /// rest joint by joint with the configured deceleration, then held.
    fn internal_reference(&self, measured: &PlantState) -> (JointReference, ReferenceSource) {
        let Some(prev) = self.last_reference else {
            let rest = JointReference {
                q: measured.q,
                qdot: Vector3::zeros(),
                qddot: Vector3::zeros(),
            };
            return (rest, ReferenceSource::Hold);
        };
        if prev.qdot == Vector3::zeros() {
            let rest = JointReference {
                q: prev.q,
                qdot: Vector3::zeros(),
                qddot: Vector3::zeros(),
            };
            return (rest, ReferenceSource::Hold);
        }
        let ts = self.period_s;
        let dv = self.limits.deceleration_radps2 * ts;
        let qdot = prev.qdot.map(|v| v - v.signum() * v.abs().min(dv));
        let q = prev.q + (prev.qdot + qdot) * (0.5 * ts);
        let qddot = (qdot - prev.qdot) / ts;
        (
            JointReference { q, qdot, qddot },
            ReferenceSource::RunningOut,
        )
    }

    /// Whether a new stream's first setpoint is continuous with the reference the controller
    /// would use instead.
    fn continuity(
        &self,
        k: u64,
        candidate: &JointReference,
        own: &JointReference,
    ) -> Option<Discontinuity> {
        let l = &self.limits;
        for joint in 0..3 {
            let dq = (candidate.q[joint] - own.q[joint]).abs();
            if dq.is_nan() || dq > l.position_tolerance_rad {
                return Some(Discontinuity {
                    cycle: k,
                    joint,
                    jump: dq,
                    tolerance: l.position_tolerance_rad,
                    is_velocity: false,
                });
            }
            let dv = (candidate.qdot[joint] - own.qdot[joint]).abs();
            if dv.is_nan() || dv > l.velocity_tolerance_radps {
                return Some(Discontinuity {
                    cycle: k,
                    joint,
                    jump: dv,
                    tolerance: l.velocity_tolerance_radps,
                    is_velocity: true,
                });
            }
        }
        None
    }

    /// Freezes the law while the I/O process holds the drives in a latched fault (brakes in,
    /// quick stop). No step runs then, so the law's state (integrals, GL memories, adaptive
    /// gains) stays what it was at the trip: integrating the error against braked joints would
    /// wind it up, and the first torque after a reset would jerk the arms. The step whose torque
    /// was published is finished first.
    pub fn freeze(&mut self) {
        self.finish_step();
        self.frozen = true;
    }

    /// Whether [`ControllerCore::freeze`] holds.
    pub fn is_frozen(&self) -> bool {
        self.frozen
    }

    /// The reference a frozen controller publishes and resumes on: the measured pose, at rest.
    /// A new planner plans from it; the law's frozen state meets an error that starts from zero.
    pub fn rest_at(measured: &PlantState) -> JointReference {
        JointReference {
            q: measured.q,
            qdot: Vector3::zeros(),
            qddot: Vector3::zeros(),
        }
    }

    /// Ends a freeze before cycle `k` on the measured state, bumplessly: the reference becomes
    /// the measured pose at rest ([`ControllerCore::rest_at`]) and the law restarts its error
    /// memory so that it commands `holding` there, the nominal gravity torque of the pose
    /// ([`ControlLaw::resume_at_rest`]), keeping its adaptive gains. The robot left the stream it followed when the drives stopped,
    /// so the buffered setpoints are dropped, and a planner's stream is taken up again only if it
    /// starts where the robot stands (the continuity check of every new stream).
    pub fn resume(&mut self, k: u64, measured: &PlantState, holding: &Vector3<f64>) {
        self.frozen = false;
        self.law.resume_at_rest(holding);
        self.ring.clear_from(k);
        self.last_reference = Some(Self::rest_at(measured));
        self.last_source = ReferenceSource::Hold;
        self.tracked_a_stream = true;
    }

    /// The torque every command is saturated to [N·m].
    pub fn torque_limit_nm(&self) -> f64 {
        self.torque_limit_nm
    }

    pub fn ring(&self) -> &SetpointRing {
        &self.ring
    }

    pub fn ring_mut(&mut self) -> &mut SetpointRing {
        &mut self.ring
    }

    /// The law's diagnostics now (the adaptive gains a frozen law keeps).
    pub fn diagnostics(&self) -> Diagnostics {
        self.law.diagnostics()
    }

    pub fn stats(&self) -> &TrackingStats {
        &self.stats
    }

    /// The law's nominal model: the controller evaluates it once per cycle, at the measured
    /// state, for both its limit check and [`ControllerCore::compute_torque`].
    pub fn model(&self) -> &DeltaModel {
        self.law.model()
    }

    /// What of the model the law computes with ([`checked_model`] forms that much).
    pub fn model_needs(&self) -> ModelNeeds {
        self.law.model_needs()
    }

    /// One whole control step for cycle `k` on the measured state (no conveyor read): the model
    /// evaluated, [`ControllerCore::compute_torque`], then [`ControllerCore::finish_step`].
    pub fn step(&mut self, k: u64, measured: &PlantState) -> Result<StepOutput, StepError> {
        let terms = self
            .model()
            .terms(&measured.q, &measured.qdot)
            .map_err(ControlError::from)?;
        let out = self.compute_torque(k, measured, &terms, &BeltCounts::NONE)?;
        self.finish_step();
        Ok(out)
    }

    /// What lies between the state of cycle `k` and its torque: the reference from the ring (or
    /// the last one held at rest, or the measured position at rest before any setpoint), moved
    /// with its belt when it rides one (on `belts`, the counts of the same state), the
    /// law's compute on the model `terms` at `measured` ([`ControllerCore::model`]), the
    /// saturation. Everything else the step owes (the law's post_update, with the GL tails of
    /// k + 1, and the tracking statistics) is left to [`ControllerCore::finish_step`], which the
    /// controller runs once the torque is published. The same calls, in the same order, as
    /// `delta_sim::run`. A step not finished is finished first.
    pub fn compute_torque(
        &mut self,
        k: u64,
        measured: &PlantState,
        terms: &ModelTerms,
        belts: &BeltCounts,
    ) -> Result<StepOutput, StepError> {
        self.finish_step();
        self.belts.observe(k as f64 * self.period_s, belts);
        let (mut reference, mut source) = match self.ring.get(k) {
            Some(p) => {
                let planned = reference_of(p);
                let ride = self.ring.ride(k);
                let reference = self
                    .belts
                    .ride(self.law.model().kinematics(), &planned, &ride)?;
                (reference, ReferenceSource::Planner)
            }
            None => self.internal_reference(measured),
        };
        // Taking up a new stream after the last one ran out: only if it starts where the
        // reference is; otherwise refuse it and keep bringing the robot to rest.
        // The same holds for a controller (re)started into a running cell (k > 0): it must not
        // jump onto a stream that is elsewhere. Only a fresh cell's first stream, at k = 0, is
        // taken as it comes (the I/O process put the robot at its start).
        if source == ReferenceSource::Planner
            && self.last_source != ReferenceSource::Planner
            && (self.tracked_a_stream || k > 0)
        {
            let (own, own_source) = self.internal_reference(measured);
            if let Some(d) = self.continuity(k, &reference, &own) {
                self.refused = Some(d);
                self.refused_epoch = self.stream_epoch;
                self.stream_epoch = 0;
                self.ring.clear_from(k);
                reference = own;
                source = own_source;
            } else {
                self.refused = None;
            }
        }
        let step = self
            .law
            .open_step(measured, &reference, Some(terms), self.torque_limit_nm)?;
        self.ring.consumed_through(k);
        self.last_reference = Some(reference);
        self.last_source = source;
        self.tracked_a_stream |= source == ReferenceSource::Planner;
        self.unfinished = Some(UnfinishedStep {
            step,
            error: measured.q - reference.q,
        });
        Ok(StepOutput {
            tau: step.tau,
            reference,
            source,
            saturated: step.saturated(),
        })
    }

    /// The rest of the step [`ControllerCore::compute_torque`] began: the law's post_update
    /// (adaptation, GL push and the O(Nm) tails of the next cycle) and the tracking statistics.
    /// Returns the law's diagnostics after it. Does nothing to the law when no step is open.
    pub fn finish_step(&mut self) -> Diagnostics {
        if let Some(UnfinishedStep { step, error }) = self.unfinished.take() {
            self.law.close_step(step);
            self.stats.add(&error, &step.tau);
        }
        self.law.diagnostics()
    }
}

/// What [`ControllerCore::finish_step`] needs of the step [`ControllerCore::compute_torque`] ran.
#[derive(Debug, Clone, Copy)]
struct UnfinishedStep {
    step: OpenStep,
    /// q − q_d.
    error: Vector3<f64>,
}

/// The nominal model at the measured state, evaluated into `terms` as far as `needs` asks, or
/// the first breached limit of CONTROL.md §2.6 there as a fault record (checked on the model's
/// Jacobian terms; a state that cannot be assembled is a singularity).
#[inline]
pub fn checked_model(
    model: &DeltaModel,
    limits: &WorkspaceLimits,
    measured: &PlantState,
    k: u64,
    needs: ModelNeeds,
    terms: &mut ModelTerms,
) -> Result<(), FaultRecord> {
    use delta_robot::LimitViolation as V;
    if model
        .terms_into(&measured.q, &measured.qdot, needs, terms)
        .is_err()
    {
        return Err(FaultRecord::new(
            FaultCode::Singularity,
            k,
            None,
            0.0,
            limits.min_mu_ii,
        ));
    }
    let j = |joint: usize| Some(joint as u8);
    let geometry = model.kinematics().geometry();
    let violation = match limits.verdict(&terms.jacobian, &measured.qdot, geometry) {
        Ok(_) => return Ok(()),
        Err(violation) => violation,
    };
    Err(match violation {
        V::JointPosition {
            joint,
            value,
            min,
            max,
        } => {
            let limit = if value < min { min } else { max };
            FaultRecord::new(FaultCode::PositionLimit, k, j(joint), value, limit)
        }
        V::JointRate { joint, value, max } => {
            FaultRecord::new(FaultCode::VelocityLimit, k, j(joint), value, max)
        }
        V::SerialMeasure { value, min } | V::ParallelMeasure { value, min } => {
            FaultRecord::new(FaultCode::Singularity, k, None, value, min)
        }
        V::Condition { value, max } => {
            FaultRecord::new(FaultCode::Singularity, k, None, value, max)
        }
        V::Kinematics(_) => {
            FaultRecord::new(FaultCode::Singularity, k, None, 0.0, limits.min_mu_ii)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_control::{ControllerKind, GainProfile};
    use delta_protocol::{Epoch, Header, SetpointChunk};
    use delta_robot::{DeltaModel, Geometry, MassParams};

    const TS: f64 = 0.0005;
    const LIMITS: HandoverLimits = HandoverLimits {
        deceleration_radps2: 20.0,
        position_tolerance_rad: 1e-3,
        velocity_tolerance_radps: 1e-2,
    };

    fn core() -> ControllerCore {
        let model = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
        let law = Controller::new(ControllerKind::Pid, &GainProfile::RECOMMENDED, model, TS);
        ControllerCore::new(law, TS, 100.0, LIMITS)
    }

    /// A chunk moving every joint at `v` rad/s from `q0` at cycle `first`.
    fn moving(first: u64, q0: f64, v: f64) -> SetpointChunk {
        let mut c = SetpointChunk::empty(Header::new(0, 1, Epoch::from_raw(3).unwrap()), first);
        c.count = 32;
        for (i, p) in c.points.iter_mut().enumerate() {
            let q = q0 + v * i as f64 * TS;
            *p = JointSetpoint {
                q: [q; 3],
                qdot: [v; 3],
                qddot: [0.0; 3],
            };
        }
        c
    }

    fn state(q: f64) -> PlantState {
        PlantState {
            q: Vector3::repeat(q),
            qdot: Vector3::zeros(),
        }
    }

    #[test]
    fn between_two_chunks_a_foreign_stream_must_continue_the_running_one() {
        let mut c = core();
        assert!(matches!(
            c.offer(&moving(0, 0.3, 0.5)),
            Offer::Accepted { handover: false }
        ));
        for k in 0..32 {
            c.step(k, &state(0.3)).unwrap();
        }
        assert!(c.ring().is_empty(), "every buffered setpoint used");
        let foreign = |first: u64, q0: f64| {
            let mut f = moving(first, q0, 0.0);
            f.header.epoch = 99;
            f
        };
        // Elsewhere, a little ahead: a gap, refused.
        assert!(matches!(c.offer(&foreign(40, 0.1)), Offer::Rejected(_)));
        // At the right cycle but not where the stream is: refused.
        assert!(matches!(
            c.offer(&foreign(32, 0.1)),
            Offer::Discontinuous(_)
        ));
        // The running stream's next chunk is taken.
        let next = moving(32, 0.3 + 0.5 * 32.0 * TS, 0.5);
        assert!(matches!(
            c.offer(&next),
            Offer::Accepted { handover: false }
        ));
        assert_eq!(
            c.step(32, &state(0.3)).unwrap().source,
            ReferenceSource::Planner
        );
    }

    #[test]
    fn a_stream_that_runs_out_is_brought_to_rest_with_bounded_deceleration() {
        let mut c = core();
        assert_eq!(
            c.ring_mut().insert(&moving(0, 0.3, 0.5)),
            ChunkVerdict::Accepted
        );
        let mut k = 0;
        let mut last = None;
        while k < 32 {
            let out = c.step(k, &state(0.3)).unwrap();
            assert_eq!(out.source, ReferenceSource::Planner);
            last = Some(out.reference);
            k += 1;
        }
        let mut prev = last.unwrap();
        let mut saw_running_out = false;
        loop {
            let out = c.step(k, &state(0.3)).unwrap();
            let r = out.reference;
            let accel = (r.qdot - prev.qdot).amax() / TS;
            assert!(
                accel <= LIMITS.deceleration_radps2 * (1.0 + 1e-9),
                "deceleration {accel}"
            );
            assert!(r.qdot.iter().all(|v| *v >= 0.0), "never reverses");
            prev = r;
            k += 1;
            match out.source {
                ReferenceSource::RunningOut => saw_running_out = true,
                ReferenceSource::Hold => break,
                ReferenceSource::Planner => panic!("no planner any more"),
            }
            assert!(
                k < 1000,
                "comes to rest: 0.5 rad/s at 20 rad/s² takes 50 cycles"
            );
        }
        assert!(saw_running_out);
        assert_eq!(prev.qdot, Vector3::zeros());
        // Held from now on, where it stopped.
        let held = c.step(k, &state(0.3)).unwrap();
        assert_eq!(held.source, ReferenceSource::Hold);
        assert_eq!(held.reference.q, prev.q);
    }

    #[test]
    fn a_new_stream_must_start_where_the_reference_is() {
        let mut c = core();
        c.offer(&moving(0, 0.3, 0.0));
        for k in 0..40 {
            c.step(k, &state(0.3)).unwrap();
        }
        // Holding at 0.3 rad. A stream starting 0.05 rad away (another planner) is refused.
        let mut jumpy = moving(40, 0.35, 0.0);
        jumpy.header = Header::new(0, 1, Epoch::from_raw(5).unwrap());
        assert_eq!(c.offer(&jumpy), Offer::Accepted { handover: false });
        let out = c.step(40, &state(0.3)).unwrap();
        assert_eq!(out.source, ReferenceSource::Hold);
        let d = c.refused().copied().expect("refused");
        assert!(!d.is_velocity && (d.jump - 0.05).abs() < 1e-12 && d.cycle == 40);
        assert_eq!(out.reference.q, Vector3::repeat(0.3));
        // One starting at the held position is taken up (from another planner: the refused one
        // is not listened to any more).
        let mut again = moving(41, 0.3, 0.0);
        again.header = jumpy.header;
        assert_eq!(c.offer(&again), Offer::Ignored);
        let mut other = moving(41, 0.3, 0.0);
        other.header = Header::new(0, 1, Epoch::from_raw(9).unwrap());
        assert_eq!(c.offer(&other), Offer::Accepted { handover: false });
        let out = c.step(41, &state(0.3)).unwrap();
        assert_eq!(out.source, ReferenceSource::Planner);
        assert!(c.refused().is_none());
    }

    fn with_epoch(mut c: SetpointChunk, epoch: u64) -> SetpointChunk {
        c.header = Header::new(0, 1, Epoch::from_raw(epoch).unwrap());
        c
    }

    #[test]
    fn a_successor_takes_over_only_by_continuing_the_stream() {
        let mut c = core();
        assert_eq!(
            c.offer(&with_epoch(moving(0, 0.3, 0.2), 1)),
            Offer::Accepted { handover: false }
        );
        for k in 0..10 {
            c.step(k, &state(0.3)).unwrap();
        }
        // The running planner is ahead: cycles up to 64 are buffered.
        assert_eq!(
            c.offer(&with_epoch(moving(32, 0.3 + 0.2 * 32.0 * TS, 0.2), 1)),
            Offer::Accepted { handover: false }
        );
        // A planner with another plan for the buffered cycles is refused.
        let other = with_epoch(moving(16, 0.4, 0.2), 2);
        assert!(matches!(c.offer(&other), Offer::Discontinuous(_)));
        assert_eq!(c.stream_epoch(), 1);
        // The successor continuing the stream (overlapping, same plan) takes over.
        let successor = with_epoch(moving(16, 0.3 + 0.2 * 16.0 * TS, 0.2), 3);
        assert_eq!(c.offer(&successor), Offer::Accepted { handover: true });
        assert_eq!(c.stream_epoch(), 3);
        // What the predecessor had buffered beyond the successor's chunk is gone with it: the
        // stream never returns from the successor's plan to the retired one.
        assert_eq!(c.ring().end(), successor.end_cycle());
        // The retired predecessor's late chunks are dropped.
        assert_eq!(
            c.offer(&with_epoch(moving(48, 0.3 + 0.2 * 48.0 * TS, 0.2), 1)),
            Offer::Ignored
        );
        // Continuing at the very end works too (extrapolated by one period).
        let end = c.ring().end();
        let next = with_epoch(moving(end, 0.3 + 0.2 * end as f64 * TS, 0.2), 4);
        assert_eq!(c.offer(&next), Offer::Accepted { handover: true });
    }

    #[test]
    fn only_a_fresh_cells_first_stream_is_taken_as_it_comes() {
        // At k = 0 of a fresh cell the first stream is taken even away from the robot.
        let mut c = core();
        c.offer(&moving(0, 0.3, 0.1));
        let out = c.step(0, &state(0.2)).unwrap();
        assert_eq!(out.source, ReferenceSource::Planner);
        // A controller started into a running cell holds where the robot is and refuses a
        // stream that is elsewhere.
        let mut late = core();
        let out = late.step(500, &state(0.2)).unwrap();
        assert_eq!(
            (out.source, out.reference.q),
            (ReferenceSource::Hold, Vector3::repeat(0.2))
        );
        late.offer(&moving(501, 0.3, 0.1));
        let out = late.step(501, &state(0.2)).unwrap();
        assert_eq!(out.source, ReferenceSource::Hold);
        assert!(late.refused().is_some());
    }

    /// Inside the limits the terms are the model's own, bit for bit; a breached joint limit, a
    /// rate limit and a state the model cannot evaluate are each the fault of their kind.
    #[test]
    fn checked_model_returns_the_terms_or_the_fault() {
        let c = core();
        let limits = WorkspaceLimits::SPEC;
        let inside = state(0.3);
        let mut terms = ModelTerms::unevaluated();
        let check = |s: &PlantState, k, terms: &mut ModelTerms| {
            checked_model(c.model(), &limits, s, k, ModelNeeds::Dynamics, terms)
        };
        check(&inside, 5, &mut terms).unwrap();
        let fault = check(&state(1.4), 6, &mut terms).unwrap_err();
        assert_eq!(fault.fault_code(), Some(FaultCode::PositionLimit));
        assert_eq!((fault.cycle, fault.limit), (6, limits.joint_max_rad));
        let mut fast = inside;
        fast.qdot[1] = -12.0;
        let fault = check(&fast, 7, &mut terms).unwrap_err();
        assert_eq!(fault.fault_code(), Some(FaultCode::VelocityLimit));
        assert_eq!(fault.value, -12.0);
        check(&inside, 5, &mut terms).unwrap();
        assert_eq!(
            terms,
            c.model().terms(&inside.q, &inside.qdot).unwrap(),
            "the limit check evaluates the model once and hands it on"
        );
        // The model cannot be evaluated (here: no finite angles): a singularity stop.
        let fault = check(&state(f64::NAN), 8, &mut terms).unwrap_err();
        assert_eq!(fault.fault_code(), Some(FaultCode::Singularity));
    }

    /// `compute_torque` then `finish_step` is `step`: same torques, statistics and diagnostics.
    #[test]
    fn the_split_step_is_the_whole_step() {
        let model = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
        let law = Controller::new(
            ControllerKind::AbfNtsmc,
            &GainProfile::RECOMMENDED,
            model,
            TS,
        );
        let mut whole = ControllerCore::new(law, TS, 100.0, LIMITS);
        let mut split = ControllerCore::new(whole.law.clone(), TS, 100.0, LIMITS);
        for c in [&mut whole, &mut split] {
            c.offer(&moving(0, 0.3, 0.5));
        }
        for k in 0..60 {
            let measured = PlantState {
                q: Vector3::repeat(0.3 + 0.01 * (k as f64 * 0.1).sin()),
                qdot: Vector3::repeat(0.4),
            };
            let a = whole.step(k, &measured).unwrap();
            let terms = split.model().terms(&measured.q, &measured.qdot).unwrap();
            let b = split
                .compute_torque(k, &measured, &terms, &BeltCounts::NONE)
                .unwrap();
            assert_eq!(a, b, "cycle {k}");
            assert_eq!(whole.finish_step(), split.finish_step(), "cycle {k}");
        }
        assert_eq!(whole.stats(), split.stats());
    }
}

#[cfg(test)]
mod recovery_tests {
    use super::*;
    use delta_control::{ControllerKind, GainProfile};
    use delta_protocol::{Epoch, Header, SetpointChunk};
    use delta_robot::{DeltaModel, Geometry, MassParams};

    #[test]
    fn after_a_run_out_a_new_stream_ahead_of_time_is_taken_up() {
        let ts = 0.0005;
        let model = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
        let law = Controller::new(ControllerKind::Pid, &GainProfile::RECOMMENDED, model, ts);
        let limits = HandoverLimits {
            deceleration_radps2: 20.0,
            position_tolerance_rad: 1e-3,
            velocity_tolerance_radps: 1e-2,
        };
        let mut c = ControllerCore::new(law, ts, 100.0, limits);
        let chunk = |first: u64, q: f64, epoch: u64| {
            let mut ch =
                SetpointChunk::empty(Header::new(0, 1, Epoch::from_raw(epoch).unwrap()), first);
            ch.count = 32;
            for p in ch.points.iter_mut() {
                *p = JointSetpoint::at_rest([q; 3]);
            }
            ch
        };
        let st = PlantState {
            q: Vector3::repeat(0.3),
            qdot: Vector3::zeros(),
        };
        assert_eq!(
            c.offer(&chunk(0, 0.3, 1)),
            Offer::Accepted { handover: false }
        );
        for k in 0..100 {
            c.step(k, &st).unwrap();
        }
        // Ran out at 32, holding since. A new planner starts 40 cycles ahead, at the held pose.
        assert_eq!(
            c.offer(&chunk(140, 0.3, 2)),
            Offer::Accepted { handover: false }
        );
        for k in 100..140 {
            assert_eq!(
                c.step(k, &st).unwrap().source,
                ReferenceSource::Hold,
                "cycle {k}"
            );
        }
        assert_eq!(c.step(140, &st).unwrap().source, ReferenceSource::Planner);
    }
}
