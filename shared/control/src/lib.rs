//! The four joint-space control laws of CONTROL.md §7 behind one trait, and the Grünwald–Letnikov
//! fractional operator they share (§6).
//!
//! A law is plain data plus a `compute`/`post_update` pair: no allocation after construction, no
//! I/O, no clocks. The offline simulation and the real-time controller run exactly this code.

pub mod abf_ntsmc;
pub mod fopid;
pub mod gl;
pub mod instsmc;
pub mod pid;
pub mod signal;
pub mod step;

pub use abf_ntsmc::AbfNtsmc;
pub use delta_law::{
    AbfNtsmcGains, ControllerKind, FopidGains, GainProfile, InstsmcGains, PidGains, gains,
};
pub use fopid::Fopid;
pub use gl::{DualOrderGl, GlKernel, KernelUnavailable};
pub use instsmc::Instsmc;
pub use pid::Pid;
pub use step::OpenStep;

use delta_robot::{
    DeltaModel, JointReference, KinematicsError, ModelNeeds, ModelTerms, PlantState, Vector3,
};
use signal::check_inputs;
use thiserror::Error;

#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum ControlError {
    #[error("measured {what} is not finite: ({:.6}, {:.6}, {:.6})", .value[0], .value[1], .value[2])]
    NonFiniteMeasurement { what: &'static str, value: [f64; 3] },
    #[error("reference {what} is not finite: ({:.6}, {:.6}, {:.6})", .value[0], .value[1], .value[2])]
    NonFiniteReference { what: &'static str, value: [f64; 3] },
    #[error("nominal model cannot be evaluated at the measured state: {0}")]
    Model(#[from] KinematicsError),
    /// Finite inputs that overflowed inside the law (for example an absurd joint rate squared in
    /// Ĉq̇). The law's state is as it was before this sample (the INSTSMC integral, the GL
    /// histories and the adaptation all advance only on success).
    #[error("control law output is not finite: ({:.6}, {:.6}, {:.6})", .value[0], .value[1], .value[2])]
    NonFiniteOutput { value: [f64; 3] },
}

/// Internal signals worth publishing and logging.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Diagnostics {
    /// The law's sliding variable (s for ABF-NTSMC, σ for INSTSMC; zero for PID and FOPID).
    pub sliding: Vector3<f64>,
    /// Adaptive estimate B̂0 (ABF-NTSMC only) [N·m].
    pub b0: f64,
    /// Adaptive estimate B̂1 (ABF-NTSMC only).
    pub b1: f64,
}

/// M, C q̇, G at the measured state for a law's compute: the terms the caller evaluated, else
/// the law's own model evaluated there into `slot`. A reference either way, so that the
/// caller's terms (about 560 bytes) are not copied.
#[inline(always)]
pub(crate) fn model_terms<'t>(
    model: &DeltaModel,
    measured: &PlantState,
    evaluated: Option<&'t ModelTerms>,
    slot: &'t mut Option<ModelTerms>,
) -> Result<&'t ModelTerms, ControlError> {
    Ok(match evaluated {
        Some(terms) => terms,
        None => slot.insert(model.terms(&measured.q, &measured.qdot)?),
    })
}

/// Ĝ(q) where `enabled` (from the caller's terms, else G alone from the model, without M and
/// C q̇), and zero otherwise without evaluating the model, so that a law without feed-forward
/// never fails where the model would.
pub(crate) fn gravity_feed_forward(
    enabled: bool,
    model: &DeltaModel,
    q: &Vector3<f64>,
    evaluated: Option<&ModelTerms>,
) -> Result<Vector3<f64>, ControlError> {
    Ok(match (enabled, evaluated) {
        (false, _) => Vector3::zeros(),
        (true, Some(terms)) => terms.gravity,
        (true, None) => model.gravity(q)?,
    })
}

/// One discrete-time control law of CONTROL.md §7. Per sample k the caller runs `compute`,
/// saturates the command to ±τ_max, applies it and then runs `post_update` with both values
/// (CONTROL.md §5.1).
///
/// `compute` is what the torque of sample k needs, and no more: the INSTSMC integral advances
/// there, but the fractional laws only evaluate the O(1) heads of their GL sums
/// ([`DualOrderGl::eval`]). `post_update` applies what depends on the torque actually applied (PID
/// anti-windup) or may come after the torque: the ABF-NTSMC adaptation, and the GL push that sums
/// the O(Nm) tails of sample k + 1. A real-time caller publishes the torque between the two, so
/// that only `compute` lies between the state and the torque. A `compute` that returns an error
/// has changed nothing, and no `post_update` follows it.
///
/// A law implements [`ControlLaw::compute_checked`]; `compute` and `compute_with_terms` are that
/// one method behind the input check, without and with the model evaluated by the caller.
pub trait ControlLaw {
    fn kind(&self) -> ControllerKind;
    /// τ_cmd for sample k from the measurement at t_k and the reference at t_k (unsaturated).
    /// Evaluates the law's nominal model where the law needs it.
    fn compute(
        &mut self,
        measured: &PlantState,
        reference: &JointReference,
    ) -> Result<Vector3<f64>, ControlError> {
        check_inputs(measured, reference)?;
        self.compute_checked(measured, reference, None)
    }
    /// [`ControlLaw::compute`] with the nominal model already evaluated: `terms` must be
    /// `self.model().terms(&measured.q, &measured.qdot)`, which a caller that checks limits on
    /// the same terms computes once per sample. The same value, bit for bit, as `compute`.
    fn compute_with_terms(
        &mut self,
        measured: &PlantState,
        reference: &JointReference,
        terms: &ModelTerms,
    ) -> Result<Vector3<f64>, ControlError> {
        check_inputs(measured, reference)?;
        debug_assert_eq!(terms.jacobian.q, measured.q, "model terms of another state");
        self.compute_checked(measured, reference, Some(terms))
    }
    /// The law's τ_cmd from inputs that passed [`signal::check_inputs`]: on `terms` where the
    /// caller evaluated the model at the measured state, else on what the law evaluates of its
    /// model itself, and only that (a law without feed-forward evaluates none).
    fn compute_checked(
        &mut self,
        measured: &PlantState,
        reference: &JointReference,
        terms: Option<&ModelTerms>,
    ) -> Result<Vector3<f64>, ControlError>;
    /// The nominal model the law computes with.
    fn model(&self) -> &DeltaModel;
    /// What of the model `compute_with_terms` reads from its terms: a caller that evaluates the
    /// model for it forms only that ([`DeltaModel::terms_into`]).
    fn model_needs(&self) -> ModelNeeds {
        ModelNeeds::Dynamics
    }
    /// Called once after compute with the command and the value actually applied (saturated to
    /// ±τ_max by the caller).
    fn post_update(&mut self, tau_cmd: &Vector3<f64>, tau_applied: &Vector3<f64>);
    fn diagnostics(&self) -> Diagnostics;
    /// Back to the state at k = 0.
    fn reset(&mut self);
    /// The bumpless transfer of a resume after the drives tripped: the law was frozen at the
    /// trip, and its error memory (integrals, GL histories) belongs to the move the robot left.
    /// At a trip at speed that memory holds the dynamic torque of the move, not what holds the
    /// arms at the pose they stopped in, so resuming on it would step the torque. It restarts
    /// instead so that, at rest on a reference at the measured pose, the law commands `holding`
    /// (the nominal gravity torque there): a law with gravity feed-forward restarts its memory
    /// empty, one without seeds its integrating term with `holding`. What the law learned that
    /// is not a memory of that error, the adaptive gains B̂0 and B̂1, is kept.
    fn resume_at_rest(&mut self, holding: &Vector3<f64>);

    /// The closed-loop step's part before the torque ([`step`]): `compute` (on `terms` where the
    /// caller evaluated the model) and the saturation to ±`torque_limit_nm`. The offline
    /// simulation and the real-time controller both step through this and
    /// [`ControlLaw::close_step`].
    fn open_step(
        &mut self,
        measured: &PlantState,
        reference: &JointReference,
        terms: Option<&ModelTerms>,
        torque_limit_nm: f64,
    ) -> Result<OpenStep, ControlError> {
        step::open(self, measured, reference, terms, torque_limit_nm)
    }

    /// The closed-loop step's part after the torque went out: `post_update` with the step's
    /// command and applied torque.
    fn close_step(&mut self, step: OpenStep) {
        self.post_update(&step.tau_cmd, &step.tau);
    }
}

/// Any of the four laws, dispatched statically (the real-time loop calls it 2000 times a second
/// and must not go through a vtable or a heap box).
#[derive(Debug, Clone)]
pub enum Controller {
    Pid(Pid),
    Fopid(Fopid),
    Instsmc(Instsmc),
    AbfNtsmc(AbfNtsmc),
}

impl Controller {
    /// The law `kind` with its gains from `profile`, the nominal model and the period Ts [s].
    /// Allocates the GL tables of the fractional laws; nothing allocates after this.
    pub fn new(
        kind: ControllerKind,
        profile: &GainProfile,
        model: DeltaModel,
        period_s: f64,
    ) -> Controller {
        match kind {
            ControllerKind::Pid => Controller::Pid(Pid::new(&profile.pid, model, period_s)),
            ControllerKind::Fopid => Controller::Fopid(Fopid::new(&profile.fopid, model, period_s)),
            ControllerKind::Instsmc => {
                Controller::Instsmc(Instsmc::new(&profile.instsmc, model, period_s))
            }
            ControllerKind::AbfNtsmc => {
                Controller::AbfNtsmc(AbfNtsmc::new(&profile.abf_ntsmc, model, period_s))
            }
        }
    }
}

impl Controller {
    /// Same as [`Controller::new`] with the GL kernel of the fractional laws chosen explicitly
    /// (PID and INSTSMC have none and ignore it). The offline simulation and the real-time
    /// controller must run the same kernel to agree bit for bit.
    pub fn with_kernel(
        kind: ControllerKind,
        profile: &GainProfile,
        model: DeltaModel,
        period_s: f64,
        kernel: GlKernel,
    ) -> Result<Controller, KernelUnavailable> {
        Ok(match kind {
            ControllerKind::Fopid => {
                Controller::Fopid(Fopid::with_kernel(&profile.fopid, model, period_s, kernel)?)
            }
            ControllerKind::AbfNtsmc => Controller::AbfNtsmc(AbfNtsmc::with_kernel(
                &profile.abf_ntsmc,
                model,
                period_s,
                kernel,
            )?),
            ControllerKind::Pid | ControllerKind::Instsmc => {
                if !kernel.is_available() {
                    return Err(KernelUnavailable { kernel });
                }
                Controller::new(kind, profile, model, period_s)
            }
        })
    }

    /// The GL kernel of a fractional law; `None` for PID and INSTSMC.
    pub fn gl_kernel(&self) -> Option<GlKernel> {
        match self {
            Controller::Fopid(law) => Some(law.operator().kernel()),
            Controller::AbfNtsmc(law) => Some(law.operator().kernel()),
            Controller::Pid(_) | Controller::Instsmc(_) => None,
        }
    }
}

macro_rules! dispatch {
    ($self:expr, $law:ident => $body:expr) => {
        match $self {
            Controller::Pid($law) => $body,
            Controller::Fopid($law) => $body,
            Controller::Instsmc($law) => $body,
            Controller::AbfNtsmc($law) => $body,
        }
    };
}

impl ControlLaw for Controller {
    fn kind(&self) -> ControllerKind {
        dispatch!(self, law => law.kind())
    }

    fn compute_checked(
        &mut self,
        measured: &PlantState,
        reference: &JointReference,
        terms: Option<&ModelTerms>,
    ) -> Result<Vector3<f64>, ControlError> {
        dispatch!(self, law => law.compute_checked(measured, reference, terms))
    }

    fn model(&self) -> &DeltaModel {
        dispatch!(self, law => law.model())
    }

    fn model_needs(&self) -> ModelNeeds {
        dispatch!(self, law => law.model_needs())
    }

    fn post_update(&mut self, tau_cmd: &Vector3<f64>, tau_applied: &Vector3<f64>) {
        dispatch!(self, law => law.post_update(tau_cmd, tau_applied))
    }

    fn diagnostics(&self) -> Diagnostics {
        dispatch!(self, law => law.diagnostics())
    }

    fn reset(&mut self) {
        dispatch!(self, law => law.reset())
    }

    fn resume_at_rest(&mut self, holding: &Vector3<f64>) {
        dispatch!(self, law => law.resume_at_rest(holding))
    }
}

impl From<Pid> for Controller {
    fn from(law: Pid) -> Self {
        Controller::Pid(law)
    }
}

impl From<Fopid> for Controller {
    fn from(law: Fopid) -> Self {
        Controller::Fopid(law)
    }
}

impl From<Instsmc> for Controller {
    fn from(law: Instsmc) -> Self {
        Controller::Instsmc(law)
    }
}

impl From<AbfNtsmc> for Controller {
    fn from(law: AbfNtsmc) -> Self {
        Controller::AbfNtsmc(law)
    }
}

#[cfg(test)]
pub(crate) mod test_support;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::*;

    #[test]
    fn controller_builds_the_requested_law() {
        for profile in [GainProfile::TABLE1, GainProfile::RECOMMENDED] {
            for kind in ControllerKind::ALL {
                let controller = Controller::new(kind, &profile, nominal_model(), TS);
                assert_eq!(controller.kind(), kind);
                let fractional = matches!(kind, ControllerKind::Fopid | ControllerKind::AbfNtsmc);
                assert_eq!(controller.gl_kernel().is_some(), fractional);
            }
        }
    }

    #[test]
    fn controller_dispatch_matches_the_law_itself() {
        let profile = GainProfile::RECOMMENDED;
        let mut direct = AbfNtsmc::new(&profile.abf_ntsmc, nominal_model(), TS);
        let mut wrapped = Controller::new(ControllerKind::AbfNtsmc, &profile, nominal_model(), TS);
        assert_eq!(
            run_sequence(&mut direct, 200),
            run_sequence(&mut wrapped, 200)
        );
    }

    /// A caller that evaluates the model once for its limit check and the law gets the very
    /// torques and diagnostics of `compute`, for every law and profile.
    #[test]
    fn compute_with_terms_is_compute_bit_for_bit() {
        for profile in [GainProfile::TABLE1, GainProfile::RECOMMENDED] {
            for kind in ControllerKind::ALL {
                let mut own = Controller::new(kind, &profile, nominal_model(), TS);
                let mut shared = own.clone();
                for k in 0..600 {
                    let (measured, reference) = moving_reference(k);
                    let a = own.compute(&measured, &reference).unwrap();
                    let terms = shared.model().terms(&measured.q, &measured.qdot).unwrap();
                    let mut needed = ModelTerms::unevaluated();
                    let needs = shared.model_needs();
                    (shared.model())
                        .terms_into(&measured.q, &measured.qdot, needs, &mut needed)
                        .unwrap();
                    // What the law needs gives the same torque as the whole model: it reads
                    // nothing that was left out.
                    let mut probe = shared.clone();
                    let c = probe
                        .compute_with_terms(&measured, &reference, &needed)
                        .unwrap();
                    let b = shared
                        .compute_with_terms(&measured, &reference, &terms)
                        .unwrap();
                    assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "{kind:?} k {k}");
                    assert_eq!(a.map(f64::to_bits), c.map(f64::to_bits), "{kind:?} k {k}");
                    if needs == ModelNeeds::Dynamics {
                        // A law that needs M and C q̇ refuses terms without them.
                        (shared.model())
                            .terms_into(
                                &measured.q,
                                &measured.qdot,
                                ModelNeeds::Gravity,
                                &mut needed,
                            )
                            .unwrap();
                        let mut probe = shared.clone();
                        let refused = probe.compute_with_terms(&measured, &reference, &needed);
                        assert!(refused.is_err(), "{kind:?} k {k}: {refused:?}");
                    }
                    own.post_update(&a, &saturate(&a));
                    shared.post_update(&b, &saturate(&b));
                    assert_eq!(own.diagnostics(), shared.diagnostics(), "{kind:?} k {k}");
                }
            }
        }
    }

    /// A compute repeated without a post_update between (a caller that retries) gives the same
    /// torque, and the GL history advances once.
    #[test]
    fn a_repeated_compute_pushes_once() {
        for kind in [ControllerKind::Fopid, ControllerKind::AbfNtsmc] {
            let profile = GainProfile::RECOMMENDED;
            let mut once = Controller::new(kind, &profile, nominal_model(), TS);
            let mut twice = once.clone();
            for k in 0..300 {
                let (measured, reference) = moving_reference(k);
                let a = once.compute(&measured, &reference).unwrap();
                let first = twice.compute(&measured, &reference).unwrap();
                let b = twice.compute(&measured, &reference).unwrap();
                assert_eq!(first, b, "{kind:?} k {k}");
                assert_eq!(a, b, "{kind:?} k {k}");
                once.post_update(&a, &saturate(&a));
                twice.post_update(&b, &saturate(&b));
            }
        }
    }

    #[test]
    fn scalar_and_fast_kernels_agree_in_closed_sequences() {
        for profile in [GainProfile::TABLE1, GainProfile::RECOMMENDED] {
            for kind in [ControllerKind::Fopid, ControllerKind::AbfNtsmc] {
                let best = GlKernel::best_available();
                let mut fast =
                    Controller::with_kernel(kind, &profile, nominal_model(), TS, best).unwrap();
                let mut scalar =
                    Controller::with_kernel(kind, &profile, nominal_model(), TS, GlKernel::Scalar)
                        .unwrap();
                assert_eq!(fast.gl_kernel(), Some(best));
                assert_eq!(scalar.gl_kernel(), Some(GlKernel::Scalar));
                let a = run_sequence(&mut fast, 500);
                let b = run_sequence(&mut scalar, 500);
                for ((tau_a, _), (tau_b, _)) in a.iter().zip(&b) {
                    assert_vec_close(tau_a, tau_b, 1e-11);
                }
            }
        }
    }
}
