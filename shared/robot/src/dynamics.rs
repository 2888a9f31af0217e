//! Lumped-mass (Codourey) dynamics model of CONTROL.md §3.1:
//! `M(q) q̈ + C(q, q̇) q̇ + G(q) = τ` with `M = I_arm I + m_P JᵀJ`, `C = m_P Jᵀ J̇`,
//! `G = −g k_arm cos θ + m_P g Jᵀ e_z`.

use crate::GRAVITY_MPS2;
use crate::elementary::sin_cos3;
use crate::geometry::Geometry;
use crate::kinematics::{DeltaKinematics, JacobianTerms, KinematicsError};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Mass properties of the robot (CONTROL.md §3.3), as published for the real robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassParams {
    /// Upper arm mass m_ua [kg].
    pub upper_arm_mass_kg: f64,
    /// Distance of the upper arm's centre of mass from the shoulder axis, along the arm, l_g [m].
    pub upper_arm_com_m: f64,
    /// Offset of the upper arm's centre of mass normal to the arm line, d_⊥ [m].
    pub upper_arm_com_offset_m: f64,
    /// Upper arm inertia about its centre of mass, I_ua,cm [kg·m²].
    pub upper_arm_inertia_kgm2: f64,
    /// Gearbox ratio k_g (motor turns per arm turn).
    pub gear_ratio: f64,
    /// Gearbox inertia at the motor side, I_g [kg·m²].
    pub gearbox_inertia_kgm2: f64,
    /// Motor rotor inertia at the motor side [kg·m²].
    pub rotor_inertia_kgm2: f64,
    /// Elbow pin mass m_elbow [kg].
    pub elbow_mass_kg: f64,
    /// Mass of one forearm pair m_fa [kg].
    pub forearm_pair_mass_kg: f64,
    /// Travelling plate mass m_plat [kg].
    pub plate_mass_kg: f64,
    /// Share ρ of the forearm pair mass lumped at the elbow (the rest goes to the platform).
    pub forearm_elbow_share: f64,
}

impl MassParams {
    /// The Autonox24 RL5-1450-6kg values of CONTROL.md §3.3.
    pub const RL5: MassParams = MassParams {
        upper_arm_mass_kg: 3.696,
        upper_arm_com_m: 0.2463,
        upper_arm_com_offset_m: 0.027,
        upper_arm_inertia_kgm2: 0.065408,
        gear_ratio: 55.0,
        gearbox_inertia_kgm2: 2.07e-4,
        rotor_inertia_kgm2: 0.0,
        elbow_mass_kg: 0.226,
        forearm_pair_mass_kg: 1.050,
        plate_mass_kg: 2.916,
        forearm_elbow_share: 2.0 / 3.0,
    };
}

/// The lumped constants the model is written in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LumpedParams {
    /// Per-joint constant inertia I_arm [kg·m²].
    pub i_arm: f64,
    /// Arm static moment k_arm [kg·m].
    pub k_arm: f64,
    /// Translating platform mass m_P [kg], payload included.
    pub m_p: f64,
    /// Gravity g [m/s²].
    pub gravity: f64,
}

impl LumpedParams {
    pub fn new(geometry: &Geometry, mass: &MassParams, payload_kg: f64) -> Self {
        let i_ua_axis = mass.upper_arm_inertia_kgm2
            + mass.upper_arm_mass_kg
                * (mass.upper_arm_com_m.powi(2) + mass.upper_arm_com_offset_m.powi(2));
        let m_e = mass.elbow_mass_kg + mass.forearm_elbow_share * mass.forearm_pair_mass_kg;
        let i_drive =
            mass.gear_ratio.powi(2) * (mass.gearbox_inertia_kgm2 + mass.rotor_inertia_kgm2);
        let big_l = geometry.upper_arm_m;
        Self {
            i_arm: i_drive + i_ua_axis + m_e * big_l * big_l,
            k_arm: mass.upper_arm_mass_kg * mass.upper_arm_com_m + m_e * big_l,
            m_p: mass.plate_mass_kg
                + payload_kg
                + 3.0 * (1.0 - mass.forearm_elbow_share) * mass.forearm_pair_mass_kg,
            gravity: GRAVITY_MPS2,
        }
    }
}

/// The lumped model as a cell uses it (`[robot.model]` of the configuration, or the `model.toml`
/// that `deltactl identify` writes): the constants the dynamics are linear in, with the friction
/// and the torque offset that joint torques also show.
///
/// The underlying masses (upper arm, elbow, the forearms' split ρ, the plate) enter the dynamics
/// only through `arm_inertia_kgm2`, `arm_static_moment_kgm` and `platform_mass_kg`: these are what
/// a model identified from joint torques holds, whatever the motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelParams {
    /// I_arm: per-joint constant inertia, drive and arm about the shoulder axis, the elbow mass at
    /// the arm's end [kg·m²].
    pub arm_inertia_kgm2: f64,
    /// k_arm: static moment of the arm and the elbow mass about the shoulder axis [kg·m].
    pub arm_static_moment_kgm: f64,
    /// m_P: translating mass, plate, the forearms' platform share and the payload carried while
    /// the model was made [kg].
    pub platform_mass_kg: f64,
    /// F_c per joint, the Coulomb term F_c tanh(q̇/v_s) [N·m].
    pub coulomb_friction_nm: [f64; 3],
    /// F_v per joint, the viscous term F_v q̇ [N·m·s/rad].
    pub viscous_friction_nms_per_rad: [f64; 3],
    /// v_s of the Coulomb term [rad/s].
    pub coulomb_smoothing_radps: f64,
    /// Constant torque per joint (a drive's current offset, an unmodelled spring) [N·m].
    pub torque_offset_nm: [f64; 3],
}

impl ModelParams {
    /// The nominal model of a robot's mass properties: no payload, no friction, no offset.
    pub fn nominal(geometry: &Geometry, mass: &MassParams) -> Self {
        let lumped = LumpedParams::new(geometry, mass, 0.0);
        Self {
            arm_inertia_kgm2: lumped.i_arm,
            arm_static_moment_kgm: lumped.k_arm,
            platform_mass_kg: lumped.m_p,
            coulomb_friction_nm: [0.0; 3],
            viscous_friction_nms_per_rad: [0.0; 3],
            coulomb_smoothing_radps: 0.01,
            torque_offset_nm: [0.0; 3],
        }
    }

    /// The lumped constants with `payload_kg` more on the platform.
    pub fn lumped(&self, payload_kg: f64) -> LumpedParams {
        LumpedParams {
            i_arm: self.arm_inertia_kgm2,
            k_arm: self.arm_static_moment_kgm,
            m_p: self.platform_mass_kg + payload_kg,
            gravity: GRAVITY_MPS2,
        }
    }

    /// Friction and offset torque at joint rates q̇ [N·m]: F_c tanh(q̇/v_s) + F_v q̇ + offset.
    pub fn friction_and_offset(&self, qdot: &Vector3<f64>) -> Vector3<f64> {
        Vector3::from_fn(|i, _| {
            self.coulomb_friction_nm[i] * (qdot[i] / self.coulomb_smoothing_radps).tanh()
                + self.viscous_friction_nms_per_rad[i] * qdot[i]
                + self.torque_offset_nm[i]
        })
    }
}

/// M, C q̇ and G at one state, with the Jacobian terms they came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelTerms {
    pub jacobian: JacobianTerms,
    /// Mass matrix M(q) [kg·m²].
    pub mass: Matrix3<f64>,
    /// Coriolis and centrifugal torque C(q, q̇) q̇ [N·m].
    pub coriolis_qdot: Vector3<f64>,
    /// Gravity torque G(q) [N·m].
    pub gravity: Vector3<f64>,
}

/// What of the model a caller computes with, besides the Jacobian terms (which every limit
/// check needs) and G.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelNeeds {
    /// The Jacobian terms and G: M and C q̇ are not formed, and are NaN in the terms, so that a
    /// computation using them yields NaN (a non-finite torque, refused) rather than a wrong
    /// value.
    Gravity,
    /// The Jacobian terms, M, C q̇ and G.
    Dynamics,
}

impl ModelTerms {
    /// Every value NaN: a slot for [`DeltaModel::terms_into`] before its first evaluation.
    pub fn unevaluated() -> Self {
        let nan3 = Vector3::repeat(f64::NAN);
        let nan33 = Matrix3::repeat(f64::NAN);
        Self {
            jacobian: JacobianTerms {
                q: nan3,
                p: nan3,
                s: [nan3; 3],
                b: [nan3; 3],
                b_prime: [nan3; 3],
                ax: nan33,
                ax_inv: nan33,
                ax_det: f64::NAN,
                bq: nan3,
            },
            mass: nan33,
            coriolis_qdot: nan3,
            gravity: nan3,
        }
    }

    /// Inverse dynamics M q̈ + C q̇ + G.
    pub fn inverse_dynamics(&self, qddot: &Vector3<f64>) -> Vector3<f64> {
        self.mass * qddot + self.coriolis_qdot + self.gravity
    }
}

/// (M, C q̇, G): [`ModelTerms`] without the Jacobian terms.
pub(crate) type MassCoriolisGravity = (Matrix3<f64>, Vector3<f64>, Vector3<f64>);

/// The dynamics model of one robot with one set of lumped parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeltaModel {
    kinematics: DeltaKinematics,
    lumped: LumpedParams,
}

impl DeltaModel {
    /// Model of the robot carrying `payload_kg` on the platform.
    pub fn new(geometry: Geometry, mass: &MassParams, payload_kg: f64) -> Self {
        Self::from_lumped(
            DeltaKinematics::new(geometry),
            LumpedParams::new(&geometry, mass, payload_kg),
        )
    }

    /// Model of a cell's lumped parameters (nominal or identified) carrying `payload_kg` more.
    pub fn from_params(geometry: Geometry, params: &ModelParams, payload_kg: f64) -> Self {
        Self::from_lumped(DeltaKinematics::new(geometry), params.lumped(payload_kg))
    }

    pub fn from_lumped(kinematics: DeltaKinematics, lumped: LumpedParams) -> Self {
        Self { kinematics, lumped }
    }

    pub fn kinematics(&self) -> &DeltaKinematics {
        &self.kinematics
    }

    pub fn lumped(&self) -> &LumpedParams {
        &self.lumped
    }

    /// M, C q̇ and G at (q, q̇); runs FK once, and evaluates sin/cos of each joint angle once for
    /// FK, the Jacobian terms and G together.
    pub fn terms(
        &self,
        q: &Vector3<f64>,
        qdot: &Vector3<f64>,
    ) -> Result<ModelTerms, KinematicsError> {
        let (jacobian, cos) = self.kinematics.terms_and_cos(q)?;
        let (mass, coriolis_qdot, gravity) = self.mass_coriolis_gravity(&jacobian, &cos, qdot);
        Ok(ModelTerms {
            jacobian,
            mass,
            coriolis_qdot,
            gravity,
        })
    }

    /// [`DeltaModel::terms`] written into `out`, without forming what `needs` leaves out
    /// (M and C q̇ are then NaN): the controller's one model evaluation per cycle, in a slot it
    /// keeps, so that the terms are not copied between the limit check and the law. Where it
    /// fails, `out` keeps its old value.
    #[inline]
    pub fn terms_into(
        &self,
        q: &Vector3<f64>,
        qdot: &Vector3<f64>,
        needs: ModelNeeds,
        out: &mut ModelTerms,
    ) -> Result<(), KinematicsError> {
        let (jacobian, cos) = self.kinematics.terms_and_cos(q)?;
        match needs {
            ModelNeeds::Dynamics => {
                let (mass, coriolis_qdot, gravity) =
                    self.mass_coriolis_gravity(&jacobian, &cos, qdot);
                out.mass = mass;
                out.coriolis_qdot = coriolis_qdot;
                out.gravity = gravity;
            }
            ModelNeeds::Gravity => {
                out.mass = Matrix3::repeat(f64::NAN);
                out.coriolis_qdot = Vector3::repeat(f64::NAN);
                out.gravity = self.gravity_at(&jacobian.jacobian(), &cos);
            }
        }
        out.jacobian = jacobian;
        Ok(())
    }

    /// M, C q̇ and G from already computed Jacobian terms.
    pub fn terms_from(&self, jac: &JacobianTerms, qdot: &Vector3<f64>) -> ModelTerms {
        let cos = sin_cos3([jac.q[0], jac.q[1], jac.q[2]]).1;
        let (mass, coriolis_qdot, gravity) = self.mass_coriolis_gravity(jac, &cos, qdot);
        ModelTerms {
            jacobian: *jac,
            mass,
            coriolis_qdot,
            gravity,
        }
    }

    /// The generalised momentum M q̇ and the torque Cᵀ q̇ at (q, q̇), from the Jacobian terms at
    /// q: what a momentum observer integrates. For this model Ṁ = C + Cᵀ (M = I_arm I + m_P JᵀJ,
    /// C = m_P Jᵀ J̇), so that ṗ = τ + τ_ext + Cᵀ q̇ − G without q̈.
    pub fn momentum_terms(
        &self,
        jac: &JacobianTerms,
        qdot: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let lp = &self.lumped;
        let pdot = jac.platform_velocity(qdot);
        let momentum = qdot * lp.i_arm + jac.jacobian().tr_mul(&pdot) * lp.m_p;
        let coriolis_t_qdot = jac.jdot(qdot).tr_mul(&pdot) * lp.m_p;
        (momentum, coriolis_t_qdot)
    }

    /// G(q) alone (what a gravity feed-forward needs), exactly `terms(q, ·).gravity` with the
    /// same errors, without forming M and C q̇.
    pub fn gravity(&self, q: &Vector3<f64>) -> Result<Vector3<f64>, KinematicsError> {
        let (jacobian, cos) = self.kinematics.terms_and_cos(q)?;
        Ok(self.gravity_at(&jacobian.jacobian(), &cos))
    }

    /// M, C q̇ and G without the Jacobian terms: what the plant integrates. Saves copying the
    /// terms (about 430 bytes) into a `ModelTerms` four times per RK4 sub-step.
    pub(crate) fn dynamics(
        &self,
        q: &Vector3<f64>,
        qdot: &Vector3<f64>,
    ) -> Result<MassCoriolisGravity, KinematicsError> {
        let (jacobian, cos) = self.kinematics.terms_and_cos(q)?;
        Ok(self.mass_coriolis_gravity(&jacobian, &cos, qdot))
    }

    /// [`DeltaModel::dynamics`] with the Jacobian J and the platform position P at q: what the
    /// plant needs while an external force acts on the platform (τ_ext = Jᵀ F).
    pub(crate) fn dynamics_with_jacobian(
        &self,
        q: &Vector3<f64>,
        qdot: &Vector3<f64>,
    ) -> Result<(MassCoriolisGravity, Matrix3<f64>, Vector3<f64>), KinematicsError> {
        let (jacobian, cos) = self.kinematics.terms_and_cos(q)?;
        let dynamics = self.mass_coriolis_gravity(&jacobian, &cos, qdot);
        Ok((dynamics, jacobian.jacobian(), jacobian.p))
    }

    /// (M, C q̇, G) from the Jacobian terms at q and cos θ_i (`cos` = `sin_cos3(jac.q).1`). J is
    /// formed once and shared by the three.
    #[inline(always)]
    fn mass_coriolis_gravity(
        &self,
        jac: &JacobianTerms,
        cos: &[f64; 3],
        qdot: &Vector3<f64>,
    ) -> MassCoriolisGravity {
        let lp = &self.lumped;
        let j = jac.jacobian();
        let mass = Matrix3::from_diagonal_element(lp.i_arm) + j.tr_mul(&j) * lp.m_p;
        let coriolis_qdot = j.tr_mul(&jac.jdot_qdot(qdot)) * lp.m_p;
        (mass, coriolis_qdot, self.gravity_at(&j, cos))
    }

    /// G from J and cos θ_i.
    #[inline(always)]
    fn gravity_at(&self, j: &Matrix3<f64>, cos: &[f64; 3]) -> Vector3<f64> {
        let lp = &self.lumped;
        Vector3::from(cos.map(|c| -lp.gravity * lp.k_arm * c))
            + j.row(2).transpose() * (lp.m_p * lp.gravity)
    }

    /// The matrix C(q, q̇) = m_P Jᵀ J̇ (only C q̇ is needed in control; this is for checks).
    pub fn coriolis_matrix(
        &self,
        q: &Vector3<f64>,
        qdot: &Vector3<f64>,
    ) -> Result<Matrix3<f64>, KinematicsError> {
        let jac = self.kinematics.terms(q)?;
        Ok(jac.jacobian().tr_mul(&jac.jdot(qdot)) * self.lumped.m_p)
    }

    /// Kinetic and potential energy (T, V) [J].
    pub fn energy(
        &self,
        q: &Vector3<f64>,
        qdot: &Vector3<f64>,
    ) -> Result<(f64, f64), KinematicsError> {
        let jac = self.kinematics.terms(q)?;
        let lp = &self.lumped;
        let pdot = jac.platform_velocity(qdot);
        let kinetic = 0.5 * lp.i_arm * qdot.norm_squared() + 0.5 * lp.m_p * pdot.norm_squared();
        let potential = -lp.gravity * lp.k_arm * q.iter().map(|t| t.sin()).sum::<f64>()
            + lp.m_p * lp.gravity * jac.p.z;
        Ok((kinetic, potential))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// M q̇ and Cᵀ q̇ are what they say, and Ṁ q̇ = (C + Cᵀ) q̇ (the property the momentum
    /// observer rests on), Ṁ by a central difference along q̇.
    #[test]
    fn momentum_terms_match_the_mass_and_coriolis_matrices() {
        let model = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 1.5);
        let kin = model.kinematics();
        let h = 1e-6;
        for (q, qdot) in [
            (Vector3::new(0.3, 0.4, 0.5), Vector3::new(1.0, -2.0, 0.5)),
            (Vector3::new(0.1, 0.6, 0.2), Vector3::new(-3.0, 0.7, 2.0)),
        ] {
            let jac = kin.terms(&q).unwrap();
            let (momentum, ct_qdot) = model.momentum_terms(&jac, &qdot);
            let terms = model.terms(&q, &qdot).unwrap();
            let c = model.coriolis_matrix(&q, &qdot).unwrap();
            assert!((momentum - terms.mass * qdot).amax() < 1e-12);
            assert!((ct_qdot - c.transpose() * qdot).amax() < 1e-9);
            let m_at = |q: Vector3<f64>| model.terms(&q, &qdot).unwrap().mass;
            let mdot = (m_at(q + qdot * h) - m_at(q - qdot * h)) / (2.0 * h);
            assert!(
                (mdot * qdot - (c + c.transpose()) * qdot).amax() < 1e-5,
                "{mdot} vs {}",
                c + c.transpose()
            );
        }
    }

    /// `terms` takes cos θ from the `sin_cos3` that FK needs, `terms_from` evaluates it again, `gravity`
    /// skips M and C q̇: all three agree bit for bit, and fail where `terms` fails.
    #[test]
    fn the_model_entry_points_agree_bit_for_bit() {
        let model = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
        let kin = model.kinematics();
        let mut state = 11u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        };
        let (mut full, mut gravity_only) = (ModelTerms::unevaluated(), ModelTerms::unevaluated());
        for _ in 0..5000 {
            let q = Vector3::new(0.9 * next(), 0.9 * next(), 0.9 * next()).add_scalar(0.3);
            let qdot = Vector3::new(3.0 * next(), 3.0 * next(), 3.0 * next());
            let into = |needs, out: &mut ModelTerms| model.terms_into(&q, &qdot, needs, out);
            match model.terms(&q, &qdot) {
                Ok(terms) => {
                    let jacobian = kin.terms(&q).unwrap();
                    assert_eq!(model.terms_from(&jacobian, &qdot), terms);
                    assert_eq!(model.gravity(&q).unwrap(), terms.gravity);
                    let (mass, coriolis_qdot, gravity) = model.dynamics(&q, &qdot).unwrap();
                    assert_eq!(
                        (mass, coriolis_qdot, gravity),
                        (terms.mass, terms.coriolis_qdot, terms.gravity)
                    );
                    into(ModelNeeds::Dynamics, &mut full).unwrap();
                    assert_eq!(full, terms);
                    into(ModelNeeds::Gravity, &mut gravity_only).unwrap();
                    assert_eq!(
                        (gravity_only.jacobian, gravity_only.gravity),
                        (terms.jacobian, terms.gravity)
                    );
                    assert!(gravity_only.mass.iter().all(|m| m.is_nan()));
                    assert!(gravity_only.coriolis_qdot.iter().all(|c| c.is_nan()));
                }
                Err(error) => {
                    assert_eq!(model.gravity(&q).unwrap_err(), error);
                    assert_eq!(model.dynamics(&q, &qdot).unwrap_err(), error);
                    let before = full;
                    assert_eq!(into(ModelNeeds::Dynamics, &mut full).unwrap_err(), error);
                    assert!(full == before || full.jacobian.q.iter().all(|q| q.is_nan()));
                }
            }
        }
    }
}
