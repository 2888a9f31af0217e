//! Adaptive backstepping fractional-order non-singular terminal sliding-mode control
//! (CONTROL.md §7.4, paper eqs. 25–34).
//!
//! ```text
//! e1 = q − q_d,   ė1 = q̇ − q̇_d,   e2 = ė1 + K1 ⊙ e1       (x2d = −K1 ⊙ e1 + q̇_d)
//! z_k  = χ1 ⊙ sig^{γ/β}(e1_k)
//! F_k  = GL_{α−1}(z)_k,   Dz_k = GL_{α}(z)_k
//! s_k  = e1 + e2 + F_k
//! v_k   = q̈_d − (1 + K1) ⊙ ė1 − Dz_k − h ⊙ s_k − h ⊙ sig^{μ}(s_k)
//! τ_cmd = M̂ v_k + Ĉ q̇_k + Ĝ − (B̂0_k + B̂1_k ‖q_k‖) · sgn_φ(s_k)
//! post (after τ, with the unsaturated s_k and ‖q_k‖): z_k into the GL history, and
//!   if ‖s_k‖ > s_dz and no joint saturated:  B̂0 ← clip(B̂0 + Ts γ0 ‖s_k‖, 0, B_max),
//!                     B̂1 ← clip(B̂1 + Ts γ1 ‖s_k‖ ‖q_k‖, 0, B_max)
//! ```

use crate::gl::{DualOrderGl, GlKernel, KernelUnavailable};
use crate::signal::{check_output, sig_pow_vec, sign_with_boundary_layer_vec};
use crate::{AbfNtsmcGains, ControlError, ControlLaw, ControllerKind, Diagnostics, model_terms};
use delta_robot::{DeltaModel, JointReference, ModelTerms, PlantState, Vector3};

#[derive(Debug, Clone)]
pub struct AbfNtsmc {
    k1: Vector3<f64>,
    h: Vector3<f64>,
    chi1: Vector3<f64>,
    gamma_over_beta: f64,
    mu: f64,
    gamma0: f64,
    gamma1: f64,
    b0_initial: f64,
    b1_initial: f64,
    b_max: f64,
    boundary_layer: f64,
    adaptation_dead_zone: f64,
    model: DeltaModel,
    period_s: f64,
    /// Orders [α − 1, α] on z: the surface's fractional integral and its derivative.
    surface_integral_and_derivative: DualOrderGl,
    /// B̂0_k, B̂1_k: what the next compute uses.
    b0: f64,
    b1: f64,
    /// s_k of the last compute (unsaturated by construction: s does not depend on τ).
    sliding: Vector3<f64>,
    /// ‖q_k‖ of the last compute.
    joint_norm: f64,
    /// z_k of the last compute, pushed into the GL history by `post_update`.
    surface_sample: Vector3<f64>,
    /// A compute has run whose adaptation step and GL push are still due.
    adaptation_pending: bool,
}

impl AbfNtsmc {
    /// The law on the fastest GL kernel this CPU has.
    pub fn new(gains: &AbfNtsmcGains, model: DeltaModel, period_s: f64) -> AbfNtsmc {
        let operator = DualOrderGl::new(Self::orders(gains), gains.memory_samples, period_s);
        Self::from_operator(gains, model, period_s, operator)
    }

    /// The law on an explicitly chosen GL kernel (so that two machines round identically).
    pub fn with_kernel(
        gains: &AbfNtsmcGains,
        model: DeltaModel,
        period_s: f64,
        kernel: GlKernel,
    ) -> Result<AbfNtsmc, KernelUnavailable> {
        let operator =
            DualOrderGl::with_kernel(Self::orders(gains), gains.memory_samples, period_s, kernel)?;
        Ok(Self::from_operator(gains, model, period_s, operator))
    }

    /// [α − 1, α]: the surface's fractional integral of z and its derivative.
    fn orders(gains: &AbfNtsmcGains) -> [f64; 2] {
        [gains.alpha - 1.0, gains.alpha]
    }

    fn from_operator(
        gains: &AbfNtsmcGains,
        model: DeltaModel,
        period_s: f64,
        operator: DualOrderGl,
    ) -> AbfNtsmc {
        AbfNtsmc {
            k1: gains.k1.into(),
            h: gains.h.into(),
            chi1: gains.chi1.into(),
            gamma_over_beta: gains.gamma_over_beta,
            mu: gains.mu,
            gamma0: gains.gamma0,
            gamma1: gains.gamma1,
            b0_initial: gains.b0_initial,
            b1_initial: gains.b1_initial,
            b_max: gains.b_max,
            boundary_layer: gains.boundary_layer,
            adaptation_dead_zone: gains.adaptation_dead_zone,
            model,
            period_s,
            surface_integral_and_derivative: operator,
            b0: gains.b0_initial,
            b1: gains.b1_initial,
            sliding: Vector3::zeros(),
            joint_norm: 0.0,
            surface_sample: Vector3::zeros(),
            adaptation_pending: false,
        }
    }

    /// The GL operator (orders [α − 1, α]).
    pub fn operator(&self) -> &DualOrderGl {
        &self.surface_integral_and_derivative
    }

    /// τ_cmd of CONTROL.md §7.4 from checked inputs and the model at the measured state. The GL
    /// sums are their O(1) heads; z_k enters the history in `post_update`.
    #[inline]
    fn torque(
        &mut self,
        measured: &PlantState,
        reference: &JointReference,
        terms: &ModelTerms,
    ) -> Result<Vector3<f64>, ControlError> {
        let e1 = measured.q - reference.q;
        let e1_dot = measured.qdot - reference.qdot;
        let e2 = e1_dot + self.k1.component_mul(&e1);
        let z = self
            .chi1
            .component_mul(&sig_pow_vec(&e1, self.gamma_over_beta));
        let [surface_integral, surface_derivative] = self.surface_integral_and_derivative.eval(&z);
        let s = e1 + e2 + surface_integral;
        let one_plus_k1 = self.k1.add_scalar(1.0);
        let v = reference.qddot
            - one_plus_k1.component_mul(&e1_dot)
            - surface_derivative
            - self.h.component_mul(&s)
            - self.h.component_mul(&sig_pow_vec(&s, self.mu));
        let joint_norm = measured.q.norm();
        let robust_gain = self.b0 + self.b1 * joint_norm;
        let tau = terms.mass * v + terms.coriolis_qdot + terms.gravity
            - sign_with_boundary_layer_vec(&s, self.boundary_layer) * robust_gain;
        let tau = check_output(tau)?;
        self.sliding = s;
        self.joint_norm = joint_norm;
        self.surface_sample = z;
        self.adaptation_pending = true;
        Ok(tau)
    }
}

impl ControlLaw for AbfNtsmc {
    fn kind(&self) -> ControllerKind {
        ControllerKind::AbfNtsmc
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

    fn post_update(&mut self, tau_cmd: &Vector3<f64>, tau_applied: &Vector3<f64>) {
        if !std::mem::take(&mut self.adaptation_pending) {
            return;
        }
        let s_norm = self.sliding.norm();
        // Inside the dead-zone (the boundary layer) s is never exactly zero in sampled data, and
        // pure integral adaptation would drift without bound (CONTROL.md §8.3, §12.12). While a
        // drive is at its limit, s grows because the torque cannot be applied, not because the
        // bound on the uncertainty is too low: adapting then winds B̂ towards B_max, and the
        // switching term it leaves behind stays after the drive has come out of the limit
        // (CONTROL.md §12.13).
        let saturated = tau_cmd != tau_applied;
        if s_norm > self.adaptation_dead_zone && !saturated {
            let step0 = self.period_s * self.gamma0 * s_norm;
            let step1 = self.period_s * self.gamma1 * s_norm * self.joint_norm;
            self.b0 = (self.b0 + step0).clamp(0.0, self.b_max);
            self.b1 = (self.b1 + step1).clamp(0.0, self.b_max);
        }
        // z_k into the history, and the tails of both sums for k + 1.
        self.surface_integral_and_derivative
            .push(&self.surface_sample);
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics {
            sliding: self.sliding,
            b0: self.b0,
            b1: self.b1,
        }
    }

    fn reset(&mut self) {
        self.surface_integral_and_derivative.reset();
        self.b0 = self.b0_initial;
        self.b1 = self.b1_initial;
        self.forget_the_surface();
    }

    fn resume_at_rest(&mut self, _holding: &Vector3<f64>) {
        // Model-based: Ĝ is in every torque. The surface's fractional memory restarts (s = 0 at
        // rest on the reference, so the switching term is off); B̂0, B̂1 are kept.
        self.surface_integral_and_derivative.reset();
        self.forget_the_surface();
    }
}

impl AbfNtsmc {
    fn forget_the_surface(&mut self) {
        self.sliding = Vector3::zeros();
        self.joint_norm = 0.0;
        self.surface_sample = Vector3::zeros();
        self.adaptation_pending = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::GainProfile;
    use crate::signal::sign;
    use crate::test_support::*;

    #[test]
    fn at_rest_on_the_reference_gives_gravity_only() {
        for gains in [
            GainProfile::TABLE1.abf_ntsmc,
            GainProfile::RECOMMENDED.abf_ntsmc,
        ] {
            let mut law = AbfNtsmc::new(&gains, nominal_model(), TS);
            let state = rest_state();
            for _ in 0..10 {
                let tau = law.compute(&state, &rest_reference()).unwrap();
                law.post_update(&tau, &tau);
                assert_vec_close(&tau, &nominal_terms(&state).gravity, 1e-14);
                let diagnostics = law.diagnostics();
                assert_eq!(diagnostics.sliding, Vector3::zeros());
                assert_eq!((diagnostics.b0, diagnostics.b1), (0.0, 0.0));
            }
        }
    }

    /// CONTROL.md §7.4 written out per joint for samples k = 0 and k = 1, where the GL sums are
    /// `Ts^-a z_0` and `Ts^-a (z_1 − a z_0)`.
    fn expected_torques(
        gains: &AbfNtsmcGains,
        samples: [(PlantState, JointReference); 2],
    ) -> [(Vector3<f64>, Vector3<f64>); 2] {
        let alpha = gains.alpha;
        let phi = gains.boundary_layer;
        let sig = |x: f64, a: f64| x.abs().powf(a) * sign(x);
        let z = samples.map(|(state, reference)| {
            Vector3::from_fn(|i, _| {
                gains.chi1[i] * sig(state.q[i] - reference.q[i], gains.gamma_over_beta)
            })
        });
        let integral_order = alpha - 1.0;
        let surface_integral = [
            z[0] * TS.powf(-integral_order),
            (z[1] - z[0] * integral_order) * TS.powf(-integral_order),
        ];
        let surface_derivative = [
            z[0] * TS.powf(-alpha),
            (z[1] - z[0] * alpha) * TS.powf(-alpha),
        ];
        let (mut b0, mut b1) = (gains.b0_initial, gains.b1_initial);
        let mut out = [(Vector3::zeros(), Vector3::zeros()); 2];
        for k in 0..2 {
            let (state, reference) = samples[k];
            let mut v = Vector3::zeros();
            let mut s = Vector3::zeros();
            for i in 0..3 {
                let e1 = state.q[i] - reference.q[i];
                let e1d = state.qdot[i] - reference.qdot[i];
                let x2d = -gains.k1[i] * e1 + reference.qdot[i];
                let e2 = state.qdot[i] - x2d;
                s[i] = e1 + e2 + surface_integral[k][i];
                v[i] = reference.qddot[i]
                    - (1.0 + gains.k1[i]) * e1d
                    - surface_derivative[k][i]
                    - gains.h[i] * s[i]
                    - gains.h[i] * sig(s[i], gains.mu);
            }
            let q_norm = (state.q[0].powi(2) + state.q[1].powi(2) + state.q[2].powi(2)).sqrt();
            let switching = s.map(|x| {
                if phi == 0.0 {
                    sign(x)
                } else {
                    (x / phi).clamp(-1.0, 1.0)
                }
            });
            let terms = nominal_terms(&state);
            let tau = terms.mass * v + terms.coriolis_qdot + terms.gravity
                - switching * (b0 + b1 * q_norm);
            out[k] = (tau, s);
            // Adaptation after the torque, with this sample's s and ‖q‖.
            let s_norm = s.norm();
            if s_norm > gains.adaptation_dead_zone {
                b0 = (b0 + TS * gains.gamma0 * s_norm).clamp(0.0, gains.b_max);
                b1 = (b1 + TS * gains.gamma1 * s_norm * q_norm).clamp(0.0, gains.b_max);
            }
        }
        out
    }

    #[test]
    fn first_two_samples_by_hand() {
        for mut gains in [
            GainProfile::TABLE1.abf_ntsmc,
            GainProfile::RECOMMENDED.abf_ntsmc,
        ] {
            // Non-zero initial estimates, so that the robust term and its update order show.
            gains.b0_initial = 1.5;
            gains.b1_initial = 0.75;
            let samples = [moving_sample(), second_sample()];
            let expected = expected_torques(&gains, samples);
            let mut law = AbfNtsmc::new(&gains, nominal_model(), TS);
            for (k, (state, reference)) in samples.iter().enumerate() {
                let tau = law.compute(state, reference).unwrap();
                assert_vec_close(&tau, &expected[k].0, 1e-12);
                assert_vec_close(&law.diagnostics().sliding, &expected[k].1, 1e-12);
                // Applied as commanded: the by-hand adaptation has no saturation rule (the
                // held adaptation has its own test).
                law.post_update(&tau, &tau);
            }
            // The samples are well outside the dead-zone: the estimates moved.
            let diagnostics = law.diagnostics();
            assert!(diagnostics.b0 > 1.5 && diagnostics.b1 > 0.75);
        }
    }

    #[test]
    fn estimates_stay_in_bounds_under_large_sliding_variable() {
        for mut gains in [
            GainProfile::TABLE1.abf_ntsmc,
            GainProfile::RECOMMENDED.abf_ntsmc,
        ] {
            // A short GL memory keeps 20 000 debug-build steps quick; the adaptation does not
            // depend on it.
            gains.memory_samples = 200;
            let mut law = AbfNtsmc::new(&gains, nominal_model(), TS);
            let mut reached_bound = false;
            for k in 0..20_000 {
                let (mut measured, reference) = moving_reference(k);
                // A large, sign-alternating error keeps ‖s‖ ≫ s_dz the whole time.
                let offset = if (k / 500) % 2 == 0 { 0.08 } else { -0.08 };
                measured.q += Vector3::new(offset, -offset, 0.5 * offset);
                let tau = law.compute(&measured, &reference).unwrap();
                // Applied as commanded: a saturated drive would hold the adaptation.
                law.post_update(&tau, &tau);
                let Diagnostics { sliding, b0, b1 } = law.diagnostics();
                assert!(sliding.norm() > gains.adaptation_dead_zone);
                assert!((0.0..=gains.b_max).contains(&b0), "k {k}: B̂0 = {b0}");
                assert!((0.0..=gains.b_max).contains(&b1), "k {k}: B̂1 = {b1}");
                reached_bound |= b0 == gains.b_max && b1 == gains.b_max;
            }
            assert!(reached_bound);
        }
    }

    #[test]
    fn estimates_do_not_move_inside_the_dead_zone() {
        for mut gains in [
            GainProfile::TABLE1.abf_ntsmc,
            GainProfile::RECOMMENDED.abf_ntsmc,
        ] {
            gains.b0_initial = 2.0;
            gains.b1_initial = 1.0;
            let mut law = AbfNtsmc::new(&gains, nominal_model(), TS);
            for k in 0..5000 {
                let (_, reference) = moving_reference(k);
                // Tiny tracking errors: ‖s‖ ≈ (1 + K1)·1e-5 ≪ s_dz.
                let measured = PlantState {
                    q: reference.q + Vector3::repeat(1e-5 * (k as f64 * 0.01).sin()),
                    qdot: reference.qdot,
                };
                let tau = law.compute(&measured, &reference).unwrap();
                law.post_update(&tau, &saturate(&tau));
                let diagnostics = law.diagnostics();
                assert!(diagnostics.sliding.norm() <= gains.adaptation_dead_zone);
                assert_eq!((diagnostics.b0, diagnostics.b1), (2.0, 1.0));
            }
        }
    }

    #[test]
    fn reset_replays_identically() {
        let mut gains = GainProfile::TABLE1.abf_ntsmc;
        gains.memory_samples = 150; // wraps inside the run
        let mut law = AbfNtsmc::new(&gains, nominal_model(), TS);
        let first = run_sequence(&mut law, 400);
        assert!(
            first.last().unwrap().1.b0 > 0.0,
            "the run must exercise the adaptation"
        );
        law.reset();
        assert_eq!(first, run_sequence(&mut law, 400));
    }

    #[test]
    fn non_finite_input_is_an_error() {
        for gains in [
            GainProfile::TABLE1.abf_ntsmc,
            GainProfile::RECOMMENDED.abf_ntsmc,
        ] {
            let mut law = AbfNtsmc::new(&gains, nominal_model(), TS);
            assert_rejects_non_finite(&mut law);
        }
    }

    #[test]
    fn adaptation_holds_while_a_drive_saturates_and_resumes_after() {
        let mut law = AbfNtsmc::new(&GainProfile::RECOMMENDED.abf_ntsmc, nominal_model(), TS);
        let (measured, reference) = moving_reference(0);
        let mut offset = measured;
        offset.q[0] += 0.05;
        let tau = law.compute(&offset, &reference).unwrap();
        // One joint at the limit is enough: B̂ is one gain for all three.
        let mut applied = tau;
        applied[2] = tau[2] - 1.0;
        law.post_update(&tau, &applied);
        let held = law.diagnostics();
        assert!(held.sliding.norm() > GainProfile::RECOMMENDED.abf_ntsmc.adaptation_dead_zone);
        assert_eq!(
            (held.b0, held.b1),
            (0.0, 0.0),
            "no adaptation while saturated"
        );

        let tau = law.compute(&offset, &reference).unwrap();
        law.post_update(&tau, &tau);
        let resumed = law.diagnostics();
        assert!(resumed.b0 > 0.0 && resumed.b1 > 0.0, "{resumed:?}");
    }

    #[test]
    fn post_update_without_compute_does_nothing() {
        let mut law = AbfNtsmc::new(&GainProfile::TABLE1.abf_ntsmc, nominal_model(), TS);
        let (measured, reference) = moving_reference(0);
        let mut offset = measured;
        offset.q[0] += 0.05;
        let tau = law.compute(&offset, &reference).unwrap();
        law.post_update(&tau, &tau);
        let after_one = law.diagnostics();
        law.post_update(&tau, &tau);
        assert_eq!(law.diagnostics(), after_one);
    }
}
