//! The regressor of the lumped model: τ = Φ(q, q̇, q̈) θ, one row per joint.
//!
//! The model of `delta_robot::dynamics` with friction and an offset per joint,
//!
//! ```text
//! τ_i = I_arm q̈_i − k_arm g cos θ_i + m_P [Jᵀ (J q̈ + J̇ q̇ + g e_z)]_i
//!       + F_c,i tanh(q̇_i / v_s) + F_v,i q̇_i + o_i,
//! ```
//!
//! is linear in θ = (I_arm, k_arm, m_P, F_c, F_v, o): twelve numbers. v_s, the smoothing velocity of
//! the Coulomb term, is not identified (it is the plant's, or the drive maker's); the same smooth
//! sign as the plant's avoids a bias at velocity reversals.
//!
//! The masses behind I_arm, k_arm and m_P (upper arm mass, centre of mass and inertia, elbow pin,
//! forearm pair and its split ρ between elbow and platform, plate, payload, drive inertia) cannot
//! be separated from joint torques, whatever the motion: the torques depend on them only through
//! these three sums. So the lumped set is what is identified.

use delta_robot::{DeltaKinematics, KinematicsError, ModelParams, Vector3};
use nalgebra::{SMatrix, SVector};

/// Number of parameters θ.
pub const PARAMETERS: usize = 12;

/// Φ at one sample: 3 joints × 12 parameters.
pub type Regressor = SMatrix<f64, 3, PARAMETERS>;
/// θ.
pub type Theta = SVector<f64, PARAMETERS>;

/// Index of I_arm in θ.
pub const ARM_INERTIA: usize = 0;
/// Index of k_arm in θ.
pub const ARM_STATIC_MOMENT: usize = 1;
/// Index of m_P in θ.
pub const PLATFORM_MASS: usize = 2;
/// Index of F_c of joint 1 in θ (joints 2 and 3 follow).
pub const COULOMB: usize = 3;
/// Index of F_v of joint 1 in θ.
pub const VISCOUS: usize = 6;
/// Index of the offset of joint 1 in θ.
pub const OFFSET: usize = 9;

/// The name of each parameter of θ, as the report prints it.
pub const PARAMETER_NAMES: [&str; PARAMETERS] = [
    "arm_inertia_kgm2",
    "arm_static_moment_kgm",
    "platform_mass_kg",
    "coulomb_friction_nm[0]",
    "coulomb_friction_nm[1]",
    "coulomb_friction_nm[2]",
    "viscous_friction_nms_per_rad[0]",
    "viscous_friction_nms_per_rad[1]",
    "viscous_friction_nms_per_rad[2]",
    "torque_offset_nm[0]",
    "torque_offset_nm[1]",
    "torque_offset_nm[2]",
];

/// Φ(q, q̇, q̈) with gravity `gravity` [m/s²] and Coulomb smoothing `smoothing_radps`.
pub fn regressor(
    kinematics: &DeltaKinematics,
    gravity: f64,
    smoothing_radps: f64,
    q: &Vector3<f64>,
    qdot: &Vector3<f64>,
    qddot: &Vector3<f64>,
) -> Result<Regressor, KinematicsError> {
    let terms = kinematics.terms(q)?;
    let j = terms.jacobian();
    // The platform's acceleration plus gravity, the force per unit of m_P.
    let platform = j * qddot + terms.jdot_qdot(qdot) + Vector3::z() * gravity;
    let platform_torque = j.tr_mul(&platform);
    let mut phi = Regressor::zeros();
    for i in 0..3 {
        phi[(i, ARM_INERTIA)] = qddot[i];
        phi[(i, ARM_STATIC_MOMENT)] = -gravity * q[i].cos();
        phi[(i, PLATFORM_MASS)] = platform_torque[i];
        phi[(i, COULOMB + i)] = (qdot[i] / smoothing_radps).tanh();
        phi[(i, VISCOUS + i)] = qdot[i];
        phi[(i, OFFSET + i)] = 1.0;
    }
    Ok(phi)
}

/// θ of a model.
pub fn theta_of(model: &ModelParams) -> Theta {
    let mut theta = Theta::zeros();
    theta[ARM_INERTIA] = model.arm_inertia_kgm2;
    theta[ARM_STATIC_MOMENT] = model.arm_static_moment_kgm;
    theta[PLATFORM_MASS] = model.platform_mass_kg;
    for i in 0..3 {
        theta[COULOMB + i] = model.coulomb_friction_nm[i];
        theta[VISCOUS + i] = model.viscous_friction_nms_per_rad[i];
        theta[OFFSET + i] = model.torque_offset_nm[i];
    }
    theta
}

/// The model of θ, with the Coulomb smoothing it was identified with.
pub fn model_of(theta: &Theta, smoothing_radps: f64) -> ModelParams {
    ModelParams {
        arm_inertia_kgm2: theta[ARM_INERTIA],
        arm_static_moment_kgm: theta[ARM_STATIC_MOMENT],
        platform_mass_kg: theta[PLATFORM_MASS],
        coulomb_friction_nm: [0, 1, 2].map(|i| theta[COULOMB + i]),
        viscous_friction_nms_per_rad: [0, 1, 2].map(|i| theta[VISCOUS + i]),
        coulomb_smoothing_radps: smoothing_radps,
        torque_offset_nm: [0, 1, 2].map(|i| theta[OFFSET + i]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_robot::plant::PlantKnobs;
    use delta_robot::{DeltaModel, GRAVITY_MPS2, Geometry, MassParams};

    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
    }

    /// Φ θ is DeltaModel's inverse dynamics plus the plant's friction, to rounding, at random
    /// states of a robot with a payload and scaled masses: the proof that the model is linear in
    /// θ and that Φ is its regressor.
    #[test]
    fn the_regressor_reproduces_the_model_and_the_plant_friction() {
        let knobs = PlantKnobs::IDENTIFY;
        let mass = knobs.true_mass(&MassParams::RL5);
        let model = DeltaModel::new(Geometry::RL5, &mass, knobs.extra_payload_kg);
        let lumped = model.lumped();
        let params = ModelParams {
            arm_inertia_kgm2: lumped.i_arm,
            arm_static_moment_kgm: lumped.k_arm,
            platform_mass_kg: lumped.m_p,
            coulomb_friction_nm: [knobs.coulomb_friction_nm; 3],
            viscous_friction_nms_per_rad: [knobs.viscous_friction_nms_per_rad; 3],
            coulomb_smoothing_radps: knobs.coulomb_smoothing_radps,
            torque_offset_nm: [0.0; 3],
        };
        let theta = theta_of(&params);
        let kin = *model.kinematics();
        let mut rng = Lcg(5);
        let mut checked = 0;
        for _ in 0..2000 {
            let q = Vector3::new(rng.next(), rng.next(), rng.next()) * 0.6 + Vector3::repeat(0.35);
            let qdot = Vector3::new(rng.next(), rng.next(), rng.next()) * 4.0;
            let qddot = Vector3::new(rng.next(), rng.next(), rng.next()) * 60.0;
            let Ok(terms) = model.terms(&q, &qdot) else {
                continue;
            };
            let want = terms.inverse_dynamics(&qddot) + knobs.friction(&qdot);
            let phi = regressor(
                &kin,
                GRAVITY_MPS2,
                knobs.coulomb_smoothing_radps,
                &q,
                &qdot,
                &qddot,
            )
            .unwrap();
            let got = phi * theta;
            let scale = want.amax().max(1.0);
            assert!(
                (got - want).amax() < 1e-9 * scale,
                "q {q:?}: regressor {got:?}, model {want:?}"
            );
            assert!(
                (params.friction_and_offset(&qdot) - knobs.friction(&qdot)).amax() < 1e-12,
                "ModelParams' friction is the plant's"
            );
            checked += 1;
        }
        assert!(checked > 1500, "only {checked} states assembled");
    }

    #[test]
    fn theta_and_model_round_trip() {
        let mut params = ModelParams::nominal(&Geometry::RL5, &MassParams::RL5);
        params.coulomb_friction_nm = [1.0, 2.0, 3.0];
        params.viscous_friction_nms_per_rad = [4.0, 5.0, 6.0];
        params.torque_offset_nm = [-0.1, 0.2, -0.3];
        assert_eq!(
            model_of(&theta_of(&params), params.coulomb_smoothing_radps),
            params
        );
    }
}
