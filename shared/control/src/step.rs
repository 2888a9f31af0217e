//! One closed-loop step, as the offline simulation and the real-time controller both run it:
//! the law's compute on the state of sample k, the saturation to ±τ_max, and — once the torque
//! is applied (published) — the law's update with both torques. [`ControlLaw::open_step`] is the
//! part between the state and the torque; [`ControlLaw::close_step`] the part a real-time caller
//! runs after the torque has gone out.

use crate::{ControlError, ControlLaw};
use delta_robot::{JointReference, ModelTerms, PlantState, Vector3};

/// The torque of one sample, computed and saturated, whose law update is still due: pass it to
/// [`ControlLaw::close_step`] of the law that opened it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[must_use = "a step's law update is due: pass it to close_step"]
pub struct OpenStep {
    /// The law's command (finite: a law's compute fails on a non-finite output) [N·m].
    pub tau_cmd: Vector3<f64>,
    /// The command saturated to ±τ_max: the torque applied [N·m].
    pub tau: Vector3<f64>,
}

impl OpenStep {
    /// `tau_cmd` with each joint clamped to ±`torque_limit_nm`.
    pub fn saturating(tau_cmd: Vector3<f64>, torque_limit_nm: f64) -> OpenStep {
        OpenStep {
            tau_cmd,
            tau: saturate(&tau_cmd, torque_limit_nm),
        }
    }

    /// Whether the saturation changed the command.
    pub fn saturated(&self) -> bool {
        self.tau != self.tau_cmd
    }
}

/// Each joint's torque clamped to ±`torque_limit_nm`.
#[inline]
pub fn saturate(tau: &Vector3<f64>, torque_limit_nm: f64) -> Vector3<f64> {
    tau.map(|t| t.clamp(-torque_limit_nm, torque_limit_nm))
}

/// The step's part before the torque: `compute` (on `terms`, the caller's evaluation of the
/// law's model at `measured`, where given) and the saturation. An error leaves the law as it
/// was, and no step is open.
pub(crate) fn open<L: ControlLaw + ?Sized>(
    law: &mut L,
    measured: &PlantState,
    reference: &JointReference,
    terms: Option<&ModelTerms>,
    torque_limit_nm: f64,
) -> Result<OpenStep, ControlError> {
    let tau_cmd = match terms {
        Some(terms) => law.compute_with_terms(measured, reference, terms)?,
        None => law.compute(measured, reference)?,
    };
    Ok(OpenStep::saturating(tau_cmd, torque_limit_nm))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{TAU_MAX, TS, moving_reference, nominal_model};
    use crate::{Controller, ControllerKind, GainProfile};

    #[test]
    fn a_step_saturates_each_joint_and_says_so() {
        let s = OpenStep::saturating(Vector3::new(120.0, -5.0, -130.0), 100.0);
        assert_eq!(s.tau, Vector3::new(100.0, -5.0, -100.0));
        assert!(s.saturated());
        assert!(!OpenStep::saturating(Vector3::new(1.0, -2.0, 3.0), 100.0).saturated());
    }

    /// The step is the law's compute, saturate and post_update, in that order, bit for bit,
    /// with the model evaluated by the law or by the caller.
    #[test]
    fn open_then_close_is_compute_saturate_post_update_bit_for_bit() {
        for kind in ControllerKind::ALL {
            let mut by_hand = Controller::new(kind, &GainProfile::RECOMMENDED, nominal_model(), TS);
            let mut stepped = by_hand.clone();
            let mut with_terms = by_hand.clone();
            for k in 0..400 {
                let (measured, reference) = moving_reference(k);
                let tau_cmd = by_hand.compute(&measured, &reference).unwrap();
                let tau = crate::test_support::saturate(&tau_cmd);
                by_hand.post_update(&tau_cmd, &tau);

                let step = stepped
                    .open_step(&measured, &reference, None, TAU_MAX)
                    .unwrap();
                assert_eq!((step.tau_cmd, step.tau), (tau_cmd, tau), "{kind:?} k={k}");
                stepped.close_step(step);

                let terms = with_terms
                    .model()
                    .terms(&measured.q, &measured.qdot)
                    .unwrap();
                let step = with_terms
                    .open_step(&measured, &reference, Some(&terms), TAU_MAX)
                    .unwrap();
                assert_eq!((step.tau_cmd, step.tau), (tau_cmd, tau), "{kind:?} k={k}");
                with_terms.close_step(step);
            }
            assert_eq!(stepped.diagnostics(), by_hand.diagnostics(), "{kind:?}");
            assert_eq!(with_terms.diagnostics(), by_hand.diagnostics(), "{kind:?}");
        }
    }
}
