//! Reference trajectories of CONTROL.md §4: a door-shaped pick-and-place path with rounded corners
//! and a smooth circle, both C² with analytic velocity and acceleration, and their conversion to
//! joint space through the Jacobian (§4.4).

pub mod path;
pub mod smoothstep;
pub mod transition;

pub use path::{CartesianSample, CirclePath, DoorPath, Trajectory};
pub use transition::{MotionLimits, Transition, TransitionError};

use delta_robot::{
    DeltaKinematics, Geometry, JointReference, KinematicsError, LimitViolation, Vector3,
    WorkspaceLimits,
};
use serde::Serialize;
use thiserror::Error;

/// Joint-space reference from a Cartesian sample: q_d = IK(P_d), q̇_d = J⁻¹ V_d,
/// q̈_d = J⁻¹ (A_d − J̇ q̇_d), all analytic and without inverting J.
pub fn joint_reference(
    kinematics: &DeltaKinematics,
    sample: &CartesianSample,
) -> Result<JointReference, KinematicsError> {
    let q = kinematics.ik(&sample.p)?;
    let terms = kinematics.terms_at(&q, &sample.p)?;
    let qdot = terms.joint_rates(&sample.v);
    let qddot = terms.joint_rates(&(sample.a - terms.jdot_qdot(&qdot)));
    Ok(JointReference { q, qdot, qddot })
}

/// A motion a planner can publish: the platform's position, velocity and acceleration at any
/// time t from the motion's start (t = 0). The reference paths and pick-and-place jobs are both.
pub trait CartesianReference {
    fn sample(&self, t: f64) -> CartesianSample;
}

impl CartesianReference for Trajectory {
    fn sample(&self, t: f64) -> CartesianSample {
        Trajectory::sample(self, t)
    }
}

/// The platform state of a joint-space reference: P = FK(q), V = J q̇, A = J q̈ + J̇ q̇ (the
/// inverse of [`joint_reference`]).
pub fn cartesian_state(
    kinematics: &DeltaKinematics,
    reference: &JointReference,
) -> Result<CartesianSample, KinematicsError> {
    let p = kinematics.fk(&reference.q)?;
    let terms = kinematics.terms_at(&reference.q, &p)?;
    Ok(CartesianSample {
        p,
        v: terms.platform_velocity(&reference.qdot),
        a: terms.platform_velocity(&reference.qddot) + terms.jdot_qdot(&reference.qdot),
    })
}

/// Why a trajectory failed its workspace check.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum WorkspaceError {
    #[error("trajectory leaves the workspace at t = {t:.4} s: {violation}")]
    Breach { t: f64, violation: LimitViolation },
    #[error(
        "cannot check the trajectory: sampling period {period_s} s over a horizon of {horizon_s} s \
         (allowed: a finite period > 0 and at most {MAX_CHECK_SAMPLES} samples)"
    )]
    Sampling { period_s: f64, horizon_s: f64 },
}

/// Most samples one workspace check evaluates (a guard against a degenerate period or horizon).
pub const MAX_CHECK_SAMPLES: f64 = 1e7;

/// Extremes of a trajectory over the checked horizon (compare CONTROL.md §2.6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WorkspaceReport {
    pub q_min_rad: f64,
    pub q_max_rad: f64,
    pub qdot_max_radps: f64,
    pub mu_i_min: f64,
    pub mu_ii_min: f64,
    pub cond_j_max: f64,
}

impl Trajectory {
    /// Joint reference at time t.
    pub fn joint_reference(
        &self,
        kinematics: &DeltaKinematics,
        t: f64,
    ) -> Result<JointReference, KinematicsError> {
        joint_reference(kinematics, &self.sample(t))
    }

    /// Samples the trajectory every `period_s` over one full cycle (after the circle's ramp) and
    /// checks every sample against the limits: reachable, inside the joint position and rate limits,
    /// and away from singularities.
    pub fn check_workspace(
        &self,
        geometry: &Geometry,
        limits: &WorkspaceLimits,
        period_s: f64,
    ) -> Result<WorkspaceReport, WorkspaceError> {
        let kinematics = DeltaKinematics::new(*geometry);
        let horizon_s = self.check_horizon_s();
        let steps = (horizon_s / period_s).ceil();
        if !(period_s > 0.0 && horizon_s > 0.0 && steps <= MAX_CHECK_SAMPLES) {
            return Err(WorkspaceError::Sampling {
                period_s,
                horizon_s,
            });
        }
        let steps = steps as u64;
        let mut report = WorkspaceReport {
            q_min_rad: f64::INFINITY,
            q_max_rad: f64::NEG_INFINITY,
            qdot_max_radps: 0.0,
            mu_i_min: f64::INFINITY,
            mu_ii_min: f64::INFINITY,
            cond_j_max: 0.0,
        };
        for k in 0..=steps {
            let t = k as f64 * period_s;
            let fail = |violation| WorkspaceError::Breach { t, violation };
            let sample = self.sample(t);
            let reference = joint_reference(&kinematics, &sample)
                .map_err(|e| fail(LimitViolation::Kinematics(e)))?;
            let terms = kinematics
                .terms_at(&reference.q, &sample.p)
                .map_err(|e| fail(LimitViolation::Kinematics(e)))?;
            let m = limits
                .check(&terms, &reference.qdot, geometry)
                .map_err(fail)?;
            report.q_min_rad = report.q_min_rad.min(reference.q.min());
            report.q_max_rad = report.q_max_rad.max(reference.q.max());
            report.qdot_max_radps = report.qdot_max_radps.max(reference.qdot.amax());
            report.mu_i_min = report.mu_i_min.min(m.mu_i);
            report.mu_ii_min = report.mu_ii_min.min(m.mu_ii);
            report.cond_j_max = report.cond_j_max.max(m.cond_j);
        }
        Ok(report)
    }
}

/// Platform position at the start of the trajectory (t = 0).
pub fn start_position(trajectory: &Trajectory) -> Vector3<f64> {
    trajectory.sample(0.0).p
}
