//! PID with conditional-integration anti-windup (CONTROL.md §7.1, §8.2).
//!
//! ```text
//! e_k   = q_d,k − q_k            ė_k = q̇_d,k − q̇_k
//! I⁺    = I_{k−1} + Ts e_k
//! τ_cmd = Kp ⊙ e_k + Ki ⊙ I⁺ + Kd ⊙ ė_k  [+ Ĝ(q_k) if gravity_ff]
//! post:  I_k = I⁺, except components with |τ_cmd,i| > τ_max and sign(τ_cmd,i) = sign(e_k,i),
//!        which keep I_{k−1}
//! ```

use crate::signal::{check_output, sign};
use crate::{
    ControlError, ControlLaw, ControllerKind, Diagnostics, PidGains, gravity_feed_forward,
};
use delta_robot::{DeltaModel, JointReference, ModelNeeds, ModelTerms, PlantState, Vector3};

#[derive(Debug, Clone)]
pub struct Pid {
    kp: Vector3<f64>,
    ki: Vector3<f64>,
    kd: Vector3<f64>,
    gravity_ff: bool,
    model: DeltaModel,
    period_s: f64,
    /// I_{k−1}.
    integral: Vector3<f64>,
    /// What compute left for post_update: I⁺ and e_k.
    pending: Option<PendingIntegral>,
}

#[derive(Debug, Clone, Copy)]
struct PendingIntegral {
    candidate: Vector3<f64>,
    error: Vector3<f64>,
}

impl Pid {
    pub fn new(gains: &PidGains, model: DeltaModel, period_s: f64) -> Pid {
        Pid {
            kp: gains.kp.into(),
            ki: gains.ki.into(),
            kd: gains.kd.into(),
            gravity_ff: gains.gravity_ff,
            model,
            period_s,
            integral: Vector3::zeros(),
            pending: None,
        }
    }

    /// The integral state I_{k−1} (after the last post_update).
    pub fn integral(&self) -> Vector3<f64> {
        self.integral
    }

    /// τ_cmd of CONTROL.md §7.1 from checked inputs and the feed-forward.
    #[inline]
    fn torque(
        &mut self,
        measured: &PlantState,
        reference: &JointReference,
        feed_forward: Vector3<f64>,
    ) -> Result<Vector3<f64>, ControlError> {
        let error = reference.q - measured.q;
        let error_rate = reference.qdot - measured.qdot;
        let candidate = self.integral + error * self.period_s;
        let tau = self.kp.component_mul(&error)
            + self.ki.component_mul(&candidate)
            + self.kd.component_mul(&error_rate)
            + feed_forward;
        let tau = check_output(tau)?;
        self.pending = Some(PendingIntegral { candidate, error });
        Ok(tau)
    }
}

impl ControlLaw for Pid {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Pid
    }

    fn compute_checked(
        &mut self,
        measured: &PlantState,
        reference: &JointReference,
        terms: Option<&ModelTerms>,
    ) -> Result<Vector3<f64>, ControlError> {
        let feed_forward = gravity_feed_forward(self.gravity_ff, &self.model, &measured.q, terms)?;
        self.torque(measured, reference, feed_forward)
    }

    fn model(&self) -> &DeltaModel {
        &self.model
    }

    /// The gravity feed-forward at most.
    fn model_needs(&self) -> ModelNeeds {
        ModelNeeds::Gravity
    }

    fn post_update(&mut self, tau_cmd: &Vector3<f64>, tau_applied: &Vector3<f64>) {
        let Some(PendingIntegral { candidate, error }) = self.pending.take() else {
            return;
        };
        for i in 0..3 {
            // The caller saturates to ±τ_max, so "|τ_cmd,i| > τ_max" is "the caller changed it".
            let saturated = tau_cmd[i] != tau_applied[i];
            // Integrating would push further into the saturation only if the error has the sign
            // of the command; an opposite error is allowed to unwind the integrator.
            let winding_up = sign(tau_cmd[i]) == sign(error[i]);
            if !(saturated && winding_up) {
                self.integral[i] = candidate[i];
            }
        }
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::default()
    }

    fn reset(&mut self) {
        self.integral = Vector3::zeros();
        self.pending = None;
    }

    fn resume_at_rest(&mut self, holding: &Vector3<f64>) {
        // At rest on the reference only Ki·I and the feed-forward act.
        let carried = if self.gravity_ff {
            Vector3::zeros()
        } else {
            *holding
        };
        self.integral = carried.zip_map(&self.ki, |t, ki| if ki > 0.0 { t / ki } else { 0.0 });
        self.pending = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::GainProfile;
    use crate::test_support::*;

    #[test]
    fn at_rest_on_the_reference_gives_the_feed_forward_only() {
        let state = rest_state();
        let reference = rest_reference();
        let mut with_ff = Pid::new(&GainProfile::RECOMMENDED.pid, nominal_model(), TS);
        let tau = with_ff.compute(&state, &reference).unwrap();
        assert_vec_close(&tau, &nominal_terms(&state).gravity, 1e-14);
        let mut without_ff = Pid::new(&GainProfile::TABLE1.pid, nominal_model(), TS);
        assert_eq!(
            without_ff.compute(&state, &reference).unwrap(),
            Vector3::zeros()
        );
    }

    #[test]
    fn first_two_samples_by_hand() {
        let gains = GainProfile::RECOMMENDED.pid;
        let mut pid = Pid::new(&gains, nominal_model(), TS);
        let (state, reference) = moving_sample();
        let g = nominal_terms(&state).gravity;
        let tau0 = pid.compute(&state, &reference).unwrap();
        for i in 0..3 {
            let e = reference.q[i] - state.q[i];
            let edot = reference.qdot[i] - state.qdot[i];
            let integral = 0.0 + TS * e;
            let expected = gains.kp[i] * e + gains.ki[i] * integral + gains.kd[i] * edot + g[i];
            assert_close(tau0[i], expected, 1e-12);
        }
        pid.post_update(&tau0, &tau0);
        let (state1, reference1) = second_sample();
        let g1 = nominal_terms(&state1).gravity;
        let tau1 = pid.compute(&state1, &reference1).unwrap();
        for i in 0..3 {
            let e0 = reference.q[i] - state.q[i];
            let e1 = reference1.q[i] - state1.q[i];
            let edot1 = reference1.qdot[i] - state1.qdot[i];
            let integral = TS * e0 + TS * e1;
            let expected = gains.kp[i] * e1 + gains.ki[i] * integral + gains.kd[i] * edot1 + g1[i];
            assert_close(tau1[i], expected, 1e-12);
        }
    }

    #[test]
    fn table1_first_sample_by_hand() {
        // No feed-forward: τ = 400 e + 10 (Ts e) + 15 ė.
        let mut pid = Pid::new(&GainProfile::TABLE1.pid, nominal_model(), TS);
        let (state, reference) = moving_sample();
        let tau = pid.compute(&state, &reference).unwrap();
        for i in 0..3 {
            let e = reference.q[i] - state.q[i];
            let edot = reference.qdot[i] - state.qdot[i];
            assert_close(tau[i], 400.0 * e + 10.0 * (TS * e) + 15.0 * edot, 1e-12);
        }
    }

    #[test]
    fn anti_windup_holds_the_integrator_in_saturation() {
        let mut pid = Pid::new(&GainProfile::TABLE1.pid, nominal_model(), TS);
        let state = rest_state();
        // Joint 1: large positive error, saturating in the error's direction: must hold.
        // Joint 2: small error, unsaturated: integrates.
        // Joint 3: positive error but a command driven negative by the derivative term and
        // saturated: integrating unwinds, so it integrates.
        let mut reference = rest_reference();
        reference.q += Vector3::new(0.5, 0.01, 0.1);
        reference.qdot = Vector3::new(0.0, 0.0, -20.0);
        for _ in 0..100 {
            let tau = pid.compute(&state, &reference).unwrap();
            assert!(tau[0] > TAU_MAX && tau[2] < -TAU_MAX && tau[1].abs() < TAU_MAX);
            let applied = saturate(&tau);
            pid.post_update(&tau, &applied);
        }
        let integral = pid.integral();
        assert_eq!(integral[0], 0.0);
        assert_close(integral[1], 100.0 * TS * 0.01, 1e-9);
        assert_close(integral[2], 100.0 * TS * 0.1, 1e-9);
    }

    #[test]
    fn anti_windup_integrates_again_once_out_of_saturation() {
        let mut pid = Pid::new(&GainProfile::TABLE1.pid, nominal_model(), TS);
        let state = rest_state();
        let mut reference = rest_reference();
        reference.q[0] += 0.5;
        let tau = pid.compute(&state, &reference).unwrap();
        pid.post_update(&tau, &saturate(&tau));
        assert_eq!(pid.integral()[0], 0.0);
        reference.q[0] = state.q[0] + 0.1;
        let tau = pid.compute(&state, &reference).unwrap();
        pid.post_update(&tau, &saturate(&tau));
        assert_close(pid.integral()[0], TS * 0.1, 1e-12);
    }

    #[test]
    fn reset_replays_identically() {
        let mut pid = Pid::new(&GainProfile::RECOMMENDED.pid, nominal_model(), TS);
        let first = run_sequence(&mut pid, 300);
        pid.reset();
        assert_eq!(first, run_sequence(&mut pid, 300));
    }

    #[test]
    fn non_finite_input_is_an_error() {
        for gains in [GainProfile::TABLE1.pid, GainProfile::RECOMMENDED.pid] {
            let mut pid = Pid::new(&gains, nominal_model(), TS);
            assert_rejects_non_finite(&mut pid);
        }
    }
}
