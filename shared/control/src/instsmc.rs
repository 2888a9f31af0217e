//! Integral non-singular terminal sliding-mode control (CONTROL.md §7.3, paper eqs. 6–9).
//!
//! ```text
//! e = q − q_d,  ė = q̇ − q̇_d,  ω2 = ω1/(2 − ω1)
//! g_k   = λ1 sig^{ω1}(ė_k) + λ2 sig^{ω2}(e_k)
//! I_k   = I_{k−1} + Ts g_k
//! s_k   = e_k + I_k
//! ṡ_k   = ė_k + g_k
//! σ_k   = ṡ_k + c s_k
//! D_k   = 1 + λ1 ω1 |ė_k|^{ω1−1}
//! v_k   = q̈_d,k − (λ2 ω2 |e_k|^{ω2−1} ⊙ ė_k + c ṡ_k) ⊘ D_k − kv ⊙ σ_k − ε ⊙ sgn_φ(σ_k)
//! τ_cmd = M̂ v_k + Ĉ q̇_k + Ĝ
//! ```
//!
//! `D_k ≥ 1` because ω1 > 1 makes `|ė|^{ω1−1}` finite and non-negative everywhere: the law is
//! non-singular by construction, no guard needed.

use crate::signal::{Powers, check_output, sign_with_boundary_layer_vec};
use crate::{ControlError, ControlLaw, ControllerKind, Diagnostics, InstsmcGains, model_terms};
use delta_robot::{DeltaModel, JointReference, ModelTerms, PlantState, Vector3};

#[derive(Debug, Clone)]
pub struct Instsmc {
    lambda1: Vector3<f64>,
    lambda2: Vector3<f64>,
    omega1: f64,
    omega2: f64,
    c: Vector3<f64>,
    kv: Vector3<f64>,
    epsilon: Vector3<f64>,
    boundary_layer: f64,
    model: DeltaModel,
    period_s: f64,
    /// I_k of eq. (7), the integral of g; I_{k−1} between samples.
    integral: Vector3<f64>,
    /// σ of the last compute.
    sigma: Vector3<f64>,
    /// D of the last compute.
    denominator: Vector3<f64>,
}

impl Instsmc {
    pub fn new(gains: &InstsmcGains, model: DeltaModel, period_s: f64) -> Instsmc {
        Instsmc {
            lambda1: gains.lambda1.into(),
            lambda2: gains.lambda2.into(),
            omega1: gains.omega1,
            omega2: gains.omega1 / (2.0 - gains.omega1),
            c: gains.c.into(),
            kv: gains.kv.into(),
            epsilon: gains.epsilon.into(),
            boundary_layer: gains.boundary_layer,
            model,
            period_s,
            integral: Vector3::zeros(),
            sigma: Vector3::zeros(),
            denominator: Vector3::repeat(1.0),
        }
    }

    /// ω2 = ω1/(2 − ω1).
    pub fn omega2(&self) -> f64 {
        self.omega2
    }

    /// D_k of the last compute (all ones before the first).
    pub fn denominator(&self) -> Vector3<f64> {
        self.denominator
    }

    /// The integral state I_k of the last compute.
    pub fn integral(&self) -> Vector3<f64> {
        self.integral
    }

    /// τ_cmd of CONTROL.md §7.3 from checked inputs and the model at the measured state.
    #[inline]
    fn torque(
        &mut self,
        measured: &PlantState,
        reference: &JointReference,
        terms: &ModelTerms,
    ) -> Result<Vector3<f64>, ControlError> {
        let e = measured.q - reference.q;
        let e_dot = measured.qdot - reference.qdot;

        // Two powers of each of ė and e: one logarithm each.
        let e_dot_powers = Powers::of(&e_dot);
        let e_powers = Powers::of(&e);
        let g = self
            .lambda1
            .component_mul(&e_dot_powers.sig_pow(self.omega1))
            + self.lambda2.component_mul(&e_powers.sig_pow(self.omega2));
        let integral = self.integral + g * self.period_s;
        let s = e + integral;
        let s_dot = e_dot + g;
        let sigma = s_dot + self.c.component_mul(&s);
        let denominator = Vector3::repeat(1.0)
            + (self.lambda1 * self.omega1).component_mul(&e_dot_powers.abs_pow(self.omega1 - 1.0));
        let numerator = (self.lambda2 * self.omega2)
            .component_mul(&e_powers.abs_pow(self.omega2 - 1.0))
            .component_mul(&e_dot)
            + self.c.component_mul(&s_dot);
        let v = reference.qddot
            - numerator.component_div(&denominator)
            - self.kv.component_mul(&sigma)
            - self
                .epsilon
                .component_mul(&sign_with_boundary_layer_vec(&sigma, self.boundary_layer));
        let tau = check_output(terms.mass * v + terms.coriolis_qdot + terms.gravity)?;

        // The integral advances with the sample, not with the applied torque: nothing in the law
        // depends on saturation.
        self.integral = integral;
        self.sigma = sigma;
        self.denominator = denominator;
        Ok(tau)
    }
}

impl ControlLaw for Instsmc {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Instsmc
    }

    fn compute_checked(
        &mut self,
        measured: &PlantState,
        reference: &JointReference,
        terms: Option<&ModelTerms>,
    ) -> Result<Vector3<f64>, ControlError> {
        let mut evaluated = None;
        let terms = model_terms(&self.model, measured, terms, &mut evaluated)?;
        self.torque(measured, reference, terms)
    }

    fn model(&self) -> &DeltaModel {
        &self.model
    }

    fn post_update(&mut self, _tau_cmd: &Vector3<f64>, _tau_applied: &Vector3<f64>) {}

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics {
            sliding: self.sigma,
            ..Diagnostics::default()
        }
    }

    fn reset(&mut self) {
        self.integral = Vector3::zeros();
        self.sigma = Vector3::zeros();
        self.denominator = Vector3::repeat(1.0);
    }

    fn resume_at_rest(&mut self, _holding: &Vector3<f64>) {
        // Model-based: Ĝ is in every torque; the integral of the surface restarts, so σ = 0 at
        // rest on the reference.
        self.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::GainProfile;
    use crate::signal::sign;
    use crate::test_support::*;

    #[test]
    fn omega2_follows_omega1() {
        let law = Instsmc::new(&GainProfile::TABLE1.instsmc, nominal_model(), TS);
        assert!((law.omega2() - 5.0).abs() < 1e-12);
    }

    #[test]
    fn at_rest_on_the_reference_gives_gravity_only() {
        for gains in [
            GainProfile::TABLE1.instsmc,
            GainProfile::RECOMMENDED.instsmc,
        ] {
            let mut law = Instsmc::new(&gains, nominal_model(), TS);
            let state = rest_state();
            for _ in 0..10 {
                let tau = law.compute(&state, &rest_reference()).unwrap();
                law.post_update(&tau, &tau);
                assert_vec_close(&tau, &nominal_terms(&state).gravity, 1e-14);
                assert_eq!(law.diagnostics().sliding, Vector3::zeros());
            }
        }
    }

    /// CONTROL.md §7.3 written out per joint, with the model terms from the robot crate.
    fn expected_torque(
        gains: &InstsmcGains,
        state: &PlantState,
        reference: &JointReference,
        previous_integral: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let omega1 = gains.omega1;
        let omega2 = omega1 / (2.0 - omega1);
        let phi = gains.boundary_layer;
        let mut v = Vector3::zeros();
        let mut integral = Vector3::zeros();
        let mut sigma = Vector3::zeros();
        for i in 0..3 {
            let e = state.q[i] - reference.q[i];
            let ed = state.qdot[i] - reference.qdot[i];
            let g = gains.lambda1[i] * ed.abs().powf(omega1) * sign(ed)
                + gains.lambda2[i] * e.abs().powf(omega2) * sign(e);
            integral[i] = previous_integral[i] + TS * g;
            let s = e + integral[i];
            let sd = ed + g;
            sigma[i] = sd + gains.c[i] * s;
            let d = 1.0 + gains.lambda1[i] * omega1 * ed.abs().powf(omega1 - 1.0);
            let switching = if phi == 0.0 {
                sign(sigma[i])
            } else {
                (sigma[i] / phi).clamp(-1.0, 1.0)
            };
            v[i] = reference.qddot[i]
                - (gains.lambda2[i] * omega2 * e.abs().powf(omega2 - 1.0) * ed + gains.c[i] * sd)
                    / d
                - gains.kv[i] * sigma[i]
                - gains.epsilon[i] * switching;
        }
        let terms = nominal_terms(state);
        (
            terms.mass * v + terms.coriolis_qdot + terms.gravity,
            integral,
            sigma,
        )
    }

    #[test]
    fn first_two_samples_by_hand() {
        for gains in [
            GainProfile::TABLE1.instsmc,
            GainProfile::RECOMMENDED.instsmc,
        ] {
            let mut law = Instsmc::new(&gains, nominal_model(), TS);
            let (state0, reference0) = moving_sample();
            let (state1, reference1) = second_sample();
            let (expected0, integral0, sigma0) =
                expected_torque(&gains, &state0, &reference0, &Vector3::zeros());
            let tau0 = law.compute(&state0, &reference0).unwrap();
            assert_vec_close(&tau0, &expected0, 1e-12);
            assert_vec_close(&law.diagnostics().sliding, &sigma0, 1e-12);
            law.post_update(&tau0, &saturate(&tau0));
            let (expected1, _, _) = expected_torque(&gains, &state1, &reference1, &integral0);
            let tau1 = law.compute(&state1, &reference1).unwrap();
            assert_vec_close(&tau1, &expected1, 1e-12);
        }
    }

    #[test]
    fn first_sample_by_hand_with_numbers() {
        // table1, joint 1 of `moving_sample`: e = −0.01, ė = −0.1, q̈_d = 2, ω1 = 5/3, ω2 = 5.
        //   g  = 1.2·(−0.1^{5/3}) + 1.3·(−0.01^5) = −0.0258532164   (0.1^{5/3} = 0.0215443469)
        //   I  = Ts g,  s = e + I,  ṡ = ė + g,  σ = ṡ + 15 s
        //   D  = 1 + 1.2·(5/3)·0.1^{2/3} = 1.430886938
        //   v  = 2 − (1.3·5·0.01⁴·ė + 15 ṡ)/D − 0.913 σ − 0.351 sign σ
        let gains = GainProfile::TABLE1.instsmc;
        let (e, ed, qdd) = (-0.01_f64, -0.1_f64, 2.0);
        let g = 1.2 * -(0.1_f64.powf(5.0 / 3.0)) + 1.3 * -(0.01_f64.powi(5));
        assert!((g - -0.025853216).abs() < 1e-8, "{g}");
        let s = e + TS * g;
        let sd = ed + g;
        let sigma = sd + 15.0 * s;
        let d = 1.0 + 1.2 * (5.0 / 3.0) * 0.1_f64.powf(2.0 / 3.0);
        assert!((d - 1.430886938).abs() < 1e-8, "{d}");
        let v0 = qdd - (1.3 * 5.0 * 0.01_f64.powi(4) * ed + 15.0 * sd) / d - 0.913 * sigma + 0.351;
        assert!(sigma < 0.0);
        let (state, reference) = moving_sample();
        let (expected, _, _) = expected_torque(&gains, &state, &reference, &Vector3::zeros());
        // Joint 1 of v enters τ through the first column of M̂; recover it from the torque.
        let terms = nominal_terms(&state);
        let m_inv = terms.mass.try_inverse().unwrap();
        let v = m_inv * (expected - terms.coriolis_qdot - terms.gravity);
        assert_close(v[0], v0, 1e-12);
        let mut law = Instsmc::new(&gains, nominal_model(), TS);
        assert_vec_close(&law.compute(&state, &reference).unwrap(), &expected, 1e-12);
    }

    #[test]
    fn denominator_is_at_least_one() {
        let mut law = Instsmc::new(&GainProfile::RECOMMENDED.instsmc, nominal_model(), TS);
        for k in 0..2000 {
            let (mut measured, reference) = moving_reference(k);
            // Rates from tiny to large, both signs, and exactly zero error rate.
            let scale = [0.0, 1e-12, 1e-3, 1.0, 50.0][k % 5];
            measured.qdot = reference.qdot + Vector3::new(scale, -scale, 0.5 * scale);
            let tau = law.compute(&measured, &reference).unwrap();
            law.post_update(&tau, &saturate(&tau));
            assert!(law.denominator().iter().all(|&d| d >= 1.0 && d.is_finite()));
            assert!(tau.iter().all(|t| t.is_finite()));
        }
    }

    #[test]
    fn reset_replays_identically() {
        let mut law = Instsmc::new(&GainProfile::RECOMMENDED.instsmc, nominal_model(), TS);
        let first = run_sequence(&mut law, 300);
        law.reset();
        assert_eq!(first, run_sequence(&mut law, 300));
    }

    #[test]
    fn non_finite_input_is_an_error() {
        for gains in [
            GainProfile::TABLE1.instsmc,
            GainProfile::RECOMMENDED.instsmc,
        ] {
            let mut law = Instsmc::new(&gains, nominal_model(), TS);
            assert_rejects_non_finite(&mut law);
        }
    }
}
