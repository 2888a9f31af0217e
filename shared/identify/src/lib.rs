//! Identification of a Delta robot's lumped dynamics model from a logged run (`deltactl
//! identify`).
//!
//! The lumped model of `delta_robot::dynamics`, with Coulomb and viscous friction and a torque
//! offset per joint, is linear in twelve numbers θ: the arm inertia I_arm, the arm static moment
//! k_arm, the translating mass m_P, and F_c, F_v and an offset per joint ([`regressor`]). A log's
//! joint angles, rates and applied torques give, sample by sample, τ = Φ(q, q̇, q̈) θ; stacked, a
//! linear least-squares problem.
//!
//! [`identify`] does, in order:
//! 1. zero-phase filtering of q, q̇ and τ (forward-backward 2nd-order Butterworth, [`filter`]),
//!    q̈ by central differences of the filtered q̇;
//! 2. leaves out each segment's ends and the samples near a saturated (or braked) torque: their
//!    torque is the limit's, not the model's;
//! 3. the base-parameter check: the singular values of the column-normalised regressor, its
//!    condition number (a log over [`MAX_CONDITION_NUMBER`] is refused as not exciting) and the
//!    parameter combinations it leaves undetermined;
//! 4. the bounded least squares min ‖Wθ − τ‖² with the masses and inertias positive and the
//!    friction not negative, a QP solved by Clarabel;
//! 5. each parameter's standard deviation σ² (WᵀW)⁻¹ and the residual torque RMS per joint.
//!
//! [`excite::design`] writes the motion to identify from: a pick-and-place job over the
//! workspace, chosen among candidates for the regressor's condition number and planned within
//! the cell's limits.
//!
//! **What cannot be separated.** The underlying masses — upper arm mass, centre of mass and
//! inertia, the elbow pin, the forearm pair and its split ρ between elbow and platform, the
//! plate, the payload and the drives' inertia — enter the joint torques only through I_arm, k_arm
//! and m_P. No motion separates them; the lumped set is what is identified (and all that the
//! controllers and the planner use).

/// What a model identified from joint torques cannot tell apart, in the report's words.
pub const NOT_SEPARABLE: &str = "The underlying masses (upper arm mass, centre of mass and \
    inertia, elbow pin, forearm pair and its elbow/platform split, plate, payload, drive inertia) \
    enter the joint torques only through arm_inertia_kgm2, arm_static_moment_kgm and \
    platform_mass_kg: they cannot be separated from joint torques, whatever the motion.";

pub mod excite;
pub mod filter;
pub mod fit;
pub mod regressor;

pub use excite::{Excitation, ExciteError, ExciteOptions, design};
pub use fit::{
    Estimate, Identification, IdentifyError, MAX_CONDITION_NUMBER, MIN_USABLE_S, Options,
    RANK_TOLERANCE, Segment, Trace, identify,
};
pub use regressor::{PARAMETER_NAMES, PARAMETERS, Regressor, Theta, model_of, regressor, theta_of};
