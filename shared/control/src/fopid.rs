//! Fractional-order PID, PI^λ D^μ (CONTROL.md §7.2).
//!
//! ```text
//! e_k   = q_d,k − q_k
//! τ_cmd = Kp ⊙ e_k + Ki ⊙ GL_{−λ}(e)_k + Kd ⊙ GL_{μ}(e)_k  [+ Ĝ(q_k) if gravity_ff]
//! ```
//!
//! No anti-windup: the GL memory bounds the fractional integral. `compute` evaluates the O(1)
//! heads of the two GL sums; `post_update` pushes e_k and sums the tails for k + 1.

use crate::gl::{DualOrderGl, GlKernel, KernelUnavailable};
use crate::signal::check_output;
use crate::{
    ControlError, ControlLaw, ControllerKind, Diagnostics, FopidGains, gravity_feed_forward,
};
use delta_robot::{DeltaModel, JointReference, ModelNeeds, ModelTerms, PlantState, Vector3};

#[derive(Debug, Clone)]
pub struct Fopid {
    kp: Vector3<f64>,
    ki: Vector3<f64>,
    kd: Vector3<f64>,
    gravity_ff: bool,
    model: DeltaModel,
    /// Orders [−λ, μ] on e.
    integral_and_derivative: DualOrderGl,
    /// e_k of the last compute, pushed into the GL history by `post_update`.
    pending_error: Option<Vector3<f64>>,
    /// The share of the holding torque the fractional integral carried when a resume restarted
    /// its history (zero with gravity feed-forward, and until the first resume).
    resume_bias: Vector3<f64>,
}

impl Fopid {
    /// The law on the fastest GL kernel this CPU has.
    pub fn new(gains: &FopidGains, model: DeltaModel, period_s: f64) -> Fopid {
        let operator = DualOrderGl::new(Self::orders(gains), gains.memory_samples, period_s);
        Self::from_operator(gains, model, operator)
    }

    /// The law on an explicitly chosen GL kernel (so that two machines round identically).
    pub fn with_kernel(
        gains: &FopidGains,
        model: DeltaModel,
        period_s: f64,
        kernel: GlKernel,
    ) -> Result<Fopid, KernelUnavailable> {
        let operator =
            DualOrderGl::with_kernel(Self::orders(gains), gains.memory_samples, period_s, kernel)?;
        Ok(Self::from_operator(gains, model, operator))
    }

    /// [−λ, μ]: the integral and the derivative of e.
    fn orders(gains: &FopidGains) -> [f64; 2] {
        [-gains.integral_order, gains.derivative_order]
    }

    fn from_operator(gains: &FopidGains, model: DeltaModel, operator: DualOrderGl) -> Fopid {
        Fopid {
            kp: gains.kp.into(),
            ki: gains.ki.into(),
            kd: gains.kd.into(),
            gravity_ff: gains.gravity_ff,
            model,
            integral_and_derivative: operator,
            pending_error: None,
            resume_bias: Vector3::zeros(),
        }
    }

    /// The GL operator (orders [−λ, μ]).
    pub fn operator(&self) -> &DualOrderGl {
        &self.integral_and_derivative
    }

    /// τ_cmd of CONTROL.md §7.2 from checked inputs. The GL sums are their O(1) heads; e_k enters
    /// the history in `post_update`.
    #[inline]
    fn torque(
        &mut self,
        measured: &PlantState,
        reference: &JointReference,
        feed_forward: Vector3<f64>,
    ) -> Result<Vector3<f64>, ControlError> {
        let error = reference.q - measured.q;
        let [integral, derivative] = self.integral_and_derivative.eval(&error);
        let tau = self.kp.component_mul(&error)
            + self.ki.component_mul(&integral)
            + self.kd.component_mul(&derivative)
            + self.resume_bias
            + feed_forward;
        let tau = check_output(tau)?;
        self.pending_error = Some(error);
        Ok(tau)
    }
}

impl ControlLaw for Fopid {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Fopid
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

    fn post_update(&mut self, _tau_cmd: &Vector3<f64>, _tau_applied: &Vector3<f64>) {
        // e_k into the history, and the tails of both sums for k + 1.
        if let Some(error) = self.pending_error.take() {
            self.integral_and_derivative.push(&error);
        }
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::default()
    }

    fn reset(&mut self) {
        self.integral_and_derivative.reset();
        self.pending_error = None;
        self.resume_bias = Vector3::zeros();
    }

    fn resume_at_rest(&mut self, holding: &Vector3<f64>) {
        // A GL history cannot be seeded with a torque; the integral restarts empty and a bias
        // carries what it held.
        self.integral_and_derivative.reset();
        self.pending_error = None;
        self.resume_bias = if self.gravity_ff {
            Vector3::zeros()
        } else {
            *holding
        };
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
        let mut with_ff = Fopid::new(&GainProfile::RECOMMENDED.fopid, nominal_model(), TS);
        let mut without_ff = Fopid::new(&GainProfile::TABLE1.fopid, nominal_model(), TS);
        for _ in 0..10 {
            let tau = with_ff.compute(&state, &reference).unwrap();
            assert_vec_close(&tau, &nominal_terms(&state).gravity, 1e-14);
            assert_eq!(
                without_ff.compute(&state, &reference).unwrap(),
                Vector3::zeros()
            );
        }
    }

    #[test]
    fn first_two_samples_by_hand() {
        for gains in [GainProfile::TABLE1.fopid, GainProfile::RECOMMENDED.fopid] {
            let (lambda, mu) = (gains.integral_order, gains.derivative_order);
            let mut fopid = Fopid::new(&gains, nominal_model(), TS);
            let (state0, reference0) = moving_sample();
            let (state1, reference1) = second_sample();
            let tau0 = fopid.compute(&state0, &reference0).unwrap();
            fopid.post_update(&tau0, &tau0);
            let tau1 = fopid.compute(&state1, &reference1).unwrap();
            let ff = |s: &PlantState| {
                if gains.gravity_ff {
                    nominal_terms(s).gravity
                } else {
                    Vector3::zeros()
                }
            };
            let (g0, g1) = (ff(&state0), ff(&state1));
            for i in 0..3 {
                let e0 = reference0.q[i] - state0.q[i];
                let e1 = reference1.q[i] - state1.q[i];
                // GL_a at k = 0 is Ts^-a e0; at k = 1, Ts^-a (e1 + w1 e0) with w1 = −a.
                let integral0 = TS.powf(lambda) * e0;
                let derivative0 = TS.powf(-mu) * e0;
                let expected0 =
                    gains.kp[i] * e0 + gains.ki[i] * integral0 + gains.kd[i] * derivative0 + g0[i];
                assert_close(tau0[i], expected0, 1e-12);
                let integral1 = TS.powf(lambda) * (e1 + lambda * e0);
                let derivative1 = TS.powf(-mu) * (e1 - mu * e0);
                let expected1 =
                    gains.kp[i] * e1 + gains.ki[i] * integral1 + gains.kd[i] * derivative1 + g1[i];
                assert_close(tau1[i], expected1, 1e-12);
            }
        }
    }

    #[test]
    fn reset_replays_identically() {
        let mut gains = GainProfile::RECOMMENDED.fopid;
        gains.memory_samples = 120; // wraps inside the run
        let mut fopid = Fopid::new(&gains, nominal_model(), TS);
        let first = run_sequence(&mut fopid, 300);
        fopid.reset();
        assert_eq!(first, run_sequence(&mut fopid, 300));
    }

    #[test]
    fn non_finite_input_is_an_error() {
        for gains in [GainProfile::TABLE1.fopid, GainProfile::RECOMMENDED.fopid] {
            let mut fopid = Fopid::new(&gains, nominal_model(), TS);
            assert_rejects_non_finite(&mut fopid);
        }
    }
}
