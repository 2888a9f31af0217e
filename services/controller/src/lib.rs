//! The controller's cycle logic, free of IPC so it can be tested without processes: the setpoint
//! ring fed by planner chunks, one control step, and the statistics the summary reports.

pub mod ring;

pub use ring::{ChunkVerdict, SetpointRing};

use delta_control::{ControlError, ControlLaw, Controller, Diagnostics};
use delta_protocol::JointSetpoint;
use delta_robot::{JointReference, PlantState, Vector3};
use delta_sim::TrackingStats;

/// Where the reference of a cycle came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReferenceSource {
    /// The planner's setpoint for this very cycle.
    Planner,
    /// No setpoint for this cycle: the last reference, held at rest.
    Hold,
}

/// What one control step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// Saturated torque to publish [N·m].
    pub tau: Vector3<f64>,
    pub reference: JointReference,
    pub source: ReferenceSource,
    pub diagnostics: Diagnostics,
}

/// The law, the torque limit, the reference bookkeeping and the tracking statistics.
pub struct ControllerCore {
    law: Controller,
    torque_limit_nm: f64,
    ring: SetpointRing,
    last_reference: Option<JointReference>,
    stats: TrackingStats,
}

pub fn reference_of(p: &JointSetpoint) -> JointReference {
    JointReference {
        q: p.q.into(),
        qdot: p.qdot.into(),
        qddot: p.qddot.into(),
    }
}

impl ControllerCore {
    pub fn new(law: Controller, torque_limit_nm: f64) -> Self {
        Self {
            law,
            torque_limit_nm,
            ring: SetpointRing::new(),
            last_reference: None,
            stats: TrackingStats::new(),
        }
    }

    pub fn ring(&self) -> &SetpointRing {
        &self.ring
    }

    pub fn ring_mut(&mut self) -> &mut SetpointRing {
        &mut self.ring
    }

    pub fn stats(&self) -> &TrackingStats {
        &self.stats
    }

    /// One control step for cycle `k` on the measured state: reference from the ring (or the last
    /// one held at rest, or the measured position at rest before any setpoint), compute, saturate,
    /// post-update. The same calls, in the same order, as `delta_sim::run`.
    pub fn step(&mut self, k: u64, measured: &PlantState) -> Result<StepOutput, ControlError> {
        let (reference, source) = match self.ring.get(k) {
            Some(p) => (reference_of(p), ReferenceSource::Planner),
            None => {
                let q = self.last_reference.map_or(measured.q, |r| r.q);
                (
                    JointReference {
                        q,
                        qdot: Vector3::zeros(),
                        qddot: Vector3::zeros(),
                    },
                    ReferenceSource::Hold,
                )
            }
        };
        let tau_cmd = self.law.compute(measured, &reference)?;
        let limit = self.torque_limit_nm;
        let tau = tau_cmd.map(|t| t.clamp(-limit, limit));
        self.law.post_update(&tau_cmd, &tau);
        self.ring.consumed_through(k);
        self.last_reference = Some(reference);
        self.stats.add(&(measured.q - reference.q), &tau);
        Ok(StepOutput {
            tau,
            reference,
            source,
            diagnostics: self.law.diagnostics(),
        })
    }
}
