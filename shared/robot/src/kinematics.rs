//! Inverse and forward kinematics, the velocity Jacobian, its derivative and the singularity
//! measures (CONTROL.md §2.3–§2.6).
//!
//! Every function returns an error value for an unreachable, degenerate or non-finite input; none
//! of them ever returns a NaN.

use crate::elementary::sin_cos3;
use crate::geometry::{Geometry, arm_frames};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Below this, a length or determinant is treated as zero (CONTROL.md §2.4).
const DEGENERATE_EPS: f64 = 1e-12;

/// What can go wrong in the kinematics. Each variant carries the input that caused it.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum KinematicsError {
    #[error("input {what} is not finite: ({:.6}, {:.6}, {:.6})", .value[0], .value[1], .value[2])]
    NonFinite { what: &'static str, value: [f64; 3] },
    #[error(
        "platform position ({:.4}, {:.4}, {:.4}) m is out of reach of arm {}: |C| = {:.6} exceeds rho = {:.6}",
        .point[0], .point[1], .point[2], .arm + 1, .c, .rho
    )]
    Unreachable {
        point: [f64; 3],
        arm: usize,
        c: f64,
        rho: f64,
    },
    #[error(
        "joint angles ({:.6}, {:.6}, {:.6}) rad cannot be assembled: {reason}",
        .q[0], .q[1], .q[2]
    )]
    NotAssemblable { q: [f64; 3], reason: &'static str },
    #[error(
        "joint angles ({:.6}, {:.6}, {:.6}) rad are serially singular at arm {}: s_i·b_i = {:.3e}",
        .q[0], .q[1], .q[2], .arm + 1, .value
    )]
    SerialSingular { q: [f64; 3], arm: usize, value: f64 },
    #[error(
        "joint angles ({:.6}, {:.6}, {:.6}) rad are parallel-singular: det Ax = {:.3e}",
        .q[0], .q[1], .q[2], .det
    )]
    ParallelSingular { q: [f64; 3], det: f64 },
}

fn finite(what: &'static str, v: &Vector3<f64>) -> Result<(), KinematicsError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(KinematicsError::NonFinite {
            what,
            value: (*v).into(),
        })
    }
}

/// Wraps an angle to [−π, π).
fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::PI;
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w >= PI { w - 2.0 * PI } else { w }
}

/// Kinematics of one robot: the geometry plus the precomputed arm frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeltaKinematics {
    geometry: Geometry,
    u: [Vector3<f64>; 3],
    v: [Vector3<f64>; 3],
}

/// The per-arm vectors of CONTROL.md §2.5 at one configuration, from which J, J⁻¹, J̇ and the
/// singularity measures all follow. Computing them once per cycle and deriving the rest is what
/// keeps the model cheap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JacobianTerms {
    /// Joint angles the terms were evaluated at.
    pub q: Vector3<f64>,
    /// Platform centre P.
    pub p: Vector3<f64>,
    /// Forearm vectors s_i = P − c_i (elbow to platform joint).
    pub s: [Vector3<f64>; 3],
    /// Elbow velocity per unit joint rate, b_i = ∂B_i/∂θ_i.
    pub b: [Vector3<f64>; 3],
    /// b'_i = ∂b_i/∂θ_i.
    pub b_prime: [Vector3<f64>; 3],
    /// Ax = [s_1ᵀ; s_2ᵀ; s_3ᵀ].
    pub ax: Matrix3<f64>,
    /// Inverse of Ax.
    pub ax_inv: Matrix3<f64>,
    /// det Ax, the one the inverse divides by.
    pub ax_det: f64,
    /// Diagonal of Bq, s_i·b_i.
    pub bq: Vector3<f64>,
}

/// Per arm, sin θ_i, cos θ_i and the sphere centre c_i (see [`DeltaKinematics::fk`]).
///
/// The helpers that pass this (and `JacobianTerms`) between FK, the Jacobian terms and the model
/// are `#[inline(always)]`: as separate functions they handed the structs over through memory,
/// which made FK 40 % slower (the loads waited on the partly written struct) and made
/// `DeltaModel::terms` copy the 430-byte terms several times; inlined, they stay in registers.
struct ArmAngles {
    sin: [f64; 3],
    cos: [f64; 3],
    centre: [Vector3<f64>; 3],
}

/// det A and the adjugate of a 3×3 matrix A, so that A⁻¹ = adj(A) / det A: the determinant
/// checked against the singularity threshold is the one the inverse divides by, computed once.
/// These are the cofactor expressions of nalgebra's `determinant` and `try_inverse` for 3×3, in
/// the same order, so the results are bit for bit the ones those two calls gave (the
/// `inverse_matches_nalgebra_bit_for_bit` test checks it).
fn determinant_and_adjugate(a: &Matrix3<f64>) -> (f64, Matrix3<f64>) {
    let (m11, m12, m13) = (a[(0, 0)], a[(0, 1)], a[(0, 2)]);
    let (m21, m22, m23) = (a[(1, 0)], a[(1, 1)], a[(1, 2)]);
    let (m31, m32, m33) = (a[(2, 0)], a[(2, 1)], a[(2, 2)]);
    let minor_m12_m23 = m22 * m33 - m32 * m23;
    let minor_m11_m23 = m21 * m33 - m31 * m23;
    let minor_m11_m22 = m21 * m32 - m31 * m22;
    let det = m11 * minor_m12_m23 - m12 * minor_m11_m23 + m13 * minor_m11_m22;
    #[rustfmt::skip]
    let adjugate = Matrix3::new(
        minor_m12_m23,  m13 * m32 - m33 * m12, m12 * m23 - m22 * m13,
        -minor_m11_m23, m11 * m33 - m31 * m13, m13 * m21 - m23 * m11,
        minor_m11_m22,  m12 * m31 - m32 * m11, m11 * m22 - m21 * m12,
    );
    (det, adjugate)
}

/// Singularity measures of CONTROL.md §2.6.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Singularity {
    /// Type-I (serial) measure min_i |s_i·b_i| / (l·L).
    pub mu_i: f64,
    /// Type-II (parallel) measure |det Ax| / l³.
    pub mu_ii: f64,
    /// 2-norm condition number of J.
    pub cond_j: f64,
}

impl DeltaKinematics {
    pub fn new(geometry: Geometry) -> Self {
        let (u, v) = arm_frames();
        Self { geometry, u, v }
    }

    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// Radial unit vector u_i of arm i.
    pub fn radial(&self, arm: usize) -> Vector3<f64> {
        self.u[arm]
    }

    /// Inverse kinematics, knee-out assembly only (CONTROL.md §2.3).
    pub fn ik(&self, p: &Vector3<f64>) -> Result<Vector3<f64>, KinematicsError> {
        finite("platform position", p)?;
        let g = &self.geometry;
        let (big_l, small_l) = (g.upper_arm_m, g.forearm_m);
        let a = g.base_radius_m - g.platform_radius_m;
        let mut q = Vector3::zeros();
        for i in 0..3 {
            let xi = p.dot(&self.u[i]) - a;
            let yi = p.dot(&self.v[i]);
            let z = p.z;
            let ca = -2.0 * big_l * xi;
            let cb = 2.0 * big_l * z;
            let cc = xi * xi + yi * yi + z * z + big_l * big_l - small_l * small_l;
            let rho = ca.hypot(cb);
            if rho <= 0.0 || cc.abs() > rho {
                return Err(KinematicsError::Unreachable {
                    point: (*p).into(),
                    arm: i,
                    c: cc,
                    rho,
                });
            }
            q[i] = wrap_angle(cb.atan2(ca) + (-cc / rho).acos());
        }
        Ok(q)
    }

    /// sin θ_i, cos θ_i and the sphere centres c_i = B_i − r·u_i at joint angles q: what FK, the
    /// Jacobian terms and the gravity torque all start from. Computed once per configuration,
    /// all three joints at once ([`sin_cos3`]), because the sines and cosines are most of the cost
    /// of FK.
    #[inline(always)]
    fn arms(&self, q: &Vector3<f64>) -> ArmAngles {
        let g = &self.geometry;
        let mut arms = ArmAngles {
            sin: [0.0; 3],
            cos: [0.0; 3],
            centre: [Vector3::zeros(); 3],
        };
        (arms.sin, arms.cos) = sin_cos3([q[0], q[1], q[2]]);
        for i in 0..3 {
            let c = arms.cos[i];
            let s = arms.sin[i];
            arms.centre[i] = self.u[i]
                * (g.base_radius_m - g.platform_radius_m + g.upper_arm_m * c)
                - Vector3::z() * (g.upper_arm_m * s);
        }
        arms
    }

    /// Forward kinematics by three-sphere intersection, choosing the solution below the base
    /// (CONTROL.md §2.4).
    pub fn fk(&self, q: &Vector3<f64>) -> Result<Vector3<f64>, KinematicsError> {
        finite("joint angles", q)?;
        self.fk_from(q, &self.arms(q))
    }

    /// FK from the sphere centres of `arms` (evaluated at the finite q).
    #[inline(always)]
    fn fk_from(&self, q: &Vector3<f64>, arms: &ArmAngles) -> Result<Vector3<f64>, KinematicsError> {
        let l = self.geometry.forearm_m;
        let [c1, c2, c3] = arms.centre;
        let d12 = c2 - c1;
        let d = d12.norm();
        if d < DEGENERATE_EPS {
            return Err(KinematicsError::NotAssemblable {
                q: (*q).into(),
                reason: "sphere centres 1 and 2 coincide",
            });
        }
        let ex = d12 / d;
        let w = c3 - c1;
        let i = ex.dot(&w);
        let ey_raw = w - ex * i;
        let ey_norm = ey_raw.norm();
        if ey_norm < DEGENERATE_EPS {
            return Err(KinematicsError::NotAssemblable {
                q: (*q).into(),
                reason: "the three sphere centres are collinear",
            });
        }
        let ey = ey_raw / ey_norm;
        let j = ey.dot(&w);
        let ez = ex.cross(&ey);
        let x = d / 2.0;
        let y = (i * i + j * j - 2.0 * i * x) / (2.0 * j);
        let z2 = l * l - x * x - y * y;
        if z2.is_nan() || z2 < 0.0 {
            return Err(KinematicsError::NotAssemblable {
                q: (*q).into(),
                reason: "the forearm spheres do not intersect",
            });
        }
        let sigma = if ez.z >= 0.0 { -1.0 } else { 1.0 };
        Ok(c1 + ex * x + ey * y + ez * (sigma * z2.sqrt()))
    }

    /// Jacobian terms at q, with P from forward kinematics.
    pub fn terms(&self, q: &Vector3<f64>) -> Result<JacobianTerms, KinematicsError> {
        Ok(self.terms_and_cos(q)?.0)
    }

    /// [`DeltaKinematics::terms`] and cos θ_i, which the gravity torque needs as well.
    #[inline(always)]
    pub(crate) fn terms_and_cos(
        &self,
        q: &Vector3<f64>,
    ) -> Result<(JacobianTerms, [f64; 3]), KinematicsError> {
        finite("joint angles", q)?;
        let arms = self.arms(q);
        let p = self.fk_from(q, &arms)?;
        finite("platform position", &p)?;
        Ok((self.terms_from_arms(q, &p, &arms)?, arms.cos))
    }

    /// Jacobian terms at q with a known platform position P (for example P_d with q_d = IK(P_d)),
    /// which saves a forward kinematics. The caller guarantees that q and P belong together.
    pub fn terms_at(
        &self,
        q: &Vector3<f64>,
        p: &Vector3<f64>,
    ) -> Result<JacobianTerms, KinematicsError> {
        finite("joint angles", q)?;
        finite("platform position", p)?;
        self.terms_from_arms(q, p, &self.arms(q))
    }

    /// The Jacobian terms at finite q and P, with `arms` evaluated at q.
    #[inline(always)]
    fn terms_from_arms(
        &self,
        q: &Vector3<f64>,
        p: &Vector3<f64>,
        arms: &ArmAngles,
    ) -> Result<JacobianTerms, KinematicsError> {
        let big_l = self.geometry.upper_arm_m;
        let mut s = [Vector3::zeros(); 3];
        let mut b = [Vector3::zeros(); 3];
        let mut b_prime = [Vector3::zeros(); 3];
        let mut bq = Vector3::zeros();
        for i in 0..3 {
            let (sin, cos) = (arms.sin[i], arms.cos[i]);
            s[i] = p - arms.centre[i];
            b[i] = (self.u[i] * (-sin) - Vector3::z() * cos) * big_l;
            b_prime[i] = (self.u[i] * (-cos) + Vector3::z() * sin) * big_l;
            bq[i] = s[i].dot(&b[i]);
        }
        let scale_i = self.geometry.forearm_m * big_l;
        for (arm, v) in bq.iter().enumerate() {
            if v.abs() / scale_i < DEGENERATE_EPS {
                return Err(KinematicsError::SerialSingular {
                    q: (*q).into(),
                    arm,
                    value: *v,
                });
            }
        }
        let ax = Matrix3::from_rows(&[s[0].transpose(), s[1].transpose(), s[2].transpose()]);
        let (det, adjugate) = determinant_and_adjugate(&ax);
        let l3 = self.geometry.forearm_m.powi(3);
        let measure = det.abs() / l3;
        if measure.is_nan() || measure < DEGENERATE_EPS {
            return Err(KinematicsError::ParallelSingular {
                q: (*q).into(),
                det,
            });
        }
        let ax_inv = adjugate / det;
        Ok(JacobianTerms {
            q: *q,
            p: *p,
            s,
            b,
            b_prime,
            ax,
            ax_inv,
            ax_det: det,
            bq,
        })
    }

    /// Singularity measures at q (runs FK).
    pub fn singularity(&self, q: &Vector3<f64>) -> Result<Singularity, KinematicsError> {
        Ok(self.terms(q)?.singularity(&self.geometry))
    }
}

impl JacobianTerms {
    /// J = Ax⁻¹ Bq, column c = ∂P/∂θ_c.
    #[inline]
    pub fn jacobian(&self) -> Matrix3<f64> {
        let mut j = self.ax_inv;
        for c in 0..3 {
            j.column_mut(c).scale_mut(self.bq[c]);
        }
        j
    }

    /// Platform velocity Ṗ = J q̇.
    #[inline]
    pub fn platform_velocity(&self, qdot: &Vector3<f64>) -> Vector3<f64> {
        self.ax_inv * self.bq.component_mul(qdot)
    }

    /// Joint rates from a platform velocity, θ̇ = J⁻¹ Ṗ = Bq⁻¹ Ax Ṗ (no matrix inversion).
    pub fn joint_rates(&self, pdot: &Vector3<f64>) -> Vector3<f64> {
        (self.ax * pdot).component_div(&self.bq)
    }

    /// (ṡ_i, Bq˙_ii) at joint rates q̇ given the platform velocity Ṗ.
    #[inline]
    fn rates(&self, qdot: &Vector3<f64>, pdot: &Vector3<f64>) -> ([Vector3<f64>; 3], Vector3<f64>) {
        let mut s_dot = [Vector3::zeros(); 3];
        let mut bq_dot = Vector3::zeros();
        for i in 0..3 {
            s_dot[i] = pdot - self.b[i] * qdot[i];
            bq_dot[i] = s_dot[i].dot(&self.b[i]) + self.s[i].dot(&self.b_prime[i]) * qdot[i];
        }
        (s_dot, bq_dot)
    }

    /// J̇ q̇ = Ax⁻¹ (Bq˙ q̇ − Ax˙ Ṗ), without forming J̇ (CONTROL.md §2.5).
    #[inline]
    pub fn jdot_qdot(&self, qdot: &Vector3<f64>) -> Vector3<f64> {
        let pdot = self.platform_velocity(qdot);
        let (s_dot, bq_dot) = self.rates(qdot, &pdot);
        let ax_dot_pdot = Vector3::new(
            s_dot[0].dot(&pdot),
            s_dot[1].dot(&pdot),
            s_dot[2].dot(&pdot),
        );
        self.ax_inv * (bq_dot.component_mul(qdot) - ax_dot_pdot)
    }

    /// J̇ = Ax⁻¹ (Bq˙ − Ax˙ J).
    pub fn jdot(&self, qdot: &Vector3<f64>) -> Matrix3<f64> {
        let pdot = self.platform_velocity(qdot);
        let (s_dot, bq_dot) = self.rates(qdot, &pdot);
        let ax_dot = Matrix3::from_rows(&[
            s_dot[0].transpose(),
            s_dot[1].transpose(),
            s_dot[2].transpose(),
        ]);
        self.ax_inv * (Matrix3::from_diagonal(&bq_dot) - ax_dot * self.jacobian())
    }

    /// Singularity measures (CONTROL.md §2.6).
    pub fn singularity(&self, geometry: &Geometry) -> Singularity {
        let (mu_i, mu_ii) = self.singularity_measures(geometry);
        Singularity {
            mu_i,
            mu_ii,
            cond_j: self.condition_number(),
        }
    }

    /// (μ_I, μ_II) of CONTROL.md §2.6, from what the terms already hold.
    #[inline]
    fn singularity_measures(&self, geometry: &Geometry) -> (f64, f64) {
        let mu_i = self.bq.abs().min() / (geometry.forearm_m * geometry.upper_arm_m);
        let mu_ii = self.ax_det.abs() / geometry.forearm_m.powi(3);
        (mu_i, mu_ii)
    }

    /// cond₂(J) = σ_max/σ_min, from the eigenvalues of JᵀJ in closed form (∞ where the smallest
    /// is not positive).
    pub fn condition_number(&self) -> f64 {
        let j = self.jacobian();
        let (lo, hi) = symmetric_eigenvalue_range(&(j.transpose() * j));
        let lo = lo.max(0.0);
        if lo > 0.0 {
            (hi / lo).sqrt()
        } else {
            f64::INFINITY
        }
    }

    /// ‖J‖_F · ‖J⁻¹‖_F: an upper bound of cond₂(J), since ‖A‖₂ ≤ ‖A‖_F, and at most 3 cond₂(J),
    /// since ‖A‖_F ≤ √3 ‖A‖₂. J⁻¹ = Bq⁻¹ Ax, so it takes no inverse and no eigenvalues: a
    /// handful of multiply-adds, three divisions and one square root.
    #[inline]
    pub fn condition_bound(&self) -> f64 {
        let mut jacobian_sq = 0.0;
        let mut inverse_sq = 0.0;
        for c in 0..3 {
            let bq_sq = self.bq[c] * self.bq[c];
            jacobian_sq += bq_sq * self.ax_inv.column(c).norm_squared();
            inverse_sq += self.s[c].norm_squared() / bq_sq;
        }
        (jacobian_sq * inverse_sq).sqrt()
    }
}

/// Smallest and largest eigenvalue of a symmetric 3 × 3 matrix, in closed form (the
/// trigonometric solution of the characteristic cubic): about a tenth of the cost of an
/// iterative eigen-decomposition, which made the singularity check the dearest part of the
/// controller's per-cycle limit check.
fn symmetric_eigenvalue_range(a: &Matrix3<f64>) -> (f64, f64) {
    let off = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let q = (a[(0, 0)] + a[(1, 1)] + a[(2, 2)]) / 3.0;
    let d = |i: usize| a[(i, i)] - q;
    let p2 = d(0).powi(2) + d(1).powi(2) + d(2).powi(2) + 2.0 * off;
    if p2 <= f64::EPSILON * f64::EPSILON * q.abs().max(f64::MIN_POSITIVE).powi(2) {
        // A multiple of the identity (to rounding): one triple eigenvalue.
        return (q, q);
    }
    let p = (p2 / 6.0).sqrt();
    let b = (a - Matrix3::identity() * q) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let largest = q + 2.0 * p * phi.cos();
    let smallest = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    (smallest, largest)
}

/// Software joint limits and safe-stop thresholds of CONTROL.md §2.6.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceLimits {
    /// Lowest joint angle [rad].
    pub joint_min_rad: f64,
    /// Highest joint angle [rad].
    pub joint_max_rad: f64,
    /// Highest joint rate magnitude [rad/s].
    pub joint_rate_max_radps: f64,
    /// Smallest Type-I measure μ_I allowed.
    pub min_mu_i: f64,
    /// Smallest Type-II measure μ_II allowed.
    pub min_mu_ii: f64,
    /// Largest cond₂(J) allowed.
    pub max_cond_j: f64,
}

impl WorkspaceLimits {
    /// The values of CONTROL.md §2.6 (joint rate limit: the project's own, about 7× the door
    /// path's 1.5 rad/s peak).
    pub const SPEC: WorkspaceLimits = WorkspaceLimits {
        joint_min_rad: -0.6,
        joint_max_rad: 1.3,
        joint_rate_max_radps: 10.0,
        min_mu_i: 0.05,
        min_mu_ii: 0.05,
        max_cond_j: 100.0,
    };
}

/// A breached workspace limit, with the value and the limit.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum LimitViolation {
    #[error("joint {} angle {value:.6} rad is outside [{min}, {max}] rad", .joint + 1)]
    JointPosition {
        joint: usize,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("joint {} rate {value:.6} rad/s exceeds ±{max} rad/s", .joint + 1)]
    JointRate { joint: usize, value: f64, max: f64 },
    #[error("serial singularity measure mu_I = {value:.4} is below {min}")]
    SerialMeasure { value: f64, min: f64 },
    #[error("parallel singularity measure mu_II = {value:.4} is below {min}")]
    ParallelMeasure { value: f64, min: f64 },
    #[error("Jacobian condition number {value:.2} exceeds {max}")]
    Condition { value: f64, max: f64 },
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
}

/// Where [`JacobianTerms::condition_bound`] is at most this share of the limit on cond₂(J), the
/// closed-form value is certainly within the limit too. The bound is exact to a few rounding
/// errors, and the closed form's relative error at cond₂(J) = κ is below 1e-8 κ² (the
/// eigenvalues of JᵀJ come out to about 1e-8 of the largest even where two of them meet and the
/// `acos` is ill-conditioned): at κ ≤ [`CONDITION_BOUND_DECIDES_UP_TO`] that is under 3e-5, well
/// inside this margin.
const CONDITION_BOUND_MARGIN: f64 = 1.0 - 1e-3;

/// Above this the closed form's own error grows as κ², so a bound above it never decides: the
/// closed form does, as [`WorkspaceLimits::check`] does.
const CONDITION_BOUND_DECIDES_UP_TO: f64 = 50.0;

impl WorkspaceLimits {
    /// Checks joint position and rate limits and, from the Jacobian terms, the singularity
    /// thresholds; returns the singularity measures.
    pub fn check(
        &self,
        terms: &JacobianTerms,
        qdot: &Vector3<f64>,
        geometry: &Geometry,
    ) -> Result<Singularity, LimitViolation> {
        self.check_joints(terms, qdot)?;
        let m = terms.singularity(geometry);
        self.check_measures(m.mu_i, m.mu_ii)?;
        self.check_condition(m.cond_j)?;
        Ok(m)
    }

    /// The verdict of [`WorkspaceLimits::check`], the same for every state (the same violation,
    /// with the same value), without the measures' values where the state is within the
    /// limits: cond₂(J) is evaluated in closed form only where its cheap bound
    /// ([`JacobianTerms::condition_bound`]) does not already decide that it is within the limit.
    /// What the controller runs between the state and the torque.
    #[inline]
    pub fn verdict(
        &self,
        terms: &JacobianTerms,
        qdot: &Vector3<f64>,
        geometry: &Geometry,
    ) -> Result<(), LimitViolation> {
        self.check_joints(terms, qdot)?;
        let (mu_i, mu_ii) = terms.singularity_measures(geometry);
        self.check_measures(mu_i, mu_ii)?;
        let decided_within =
            self.max_cond_j.min(CONDITION_BOUND_DECIDES_UP_TO) * CONDITION_BOUND_MARGIN;
        if terms.condition_bound() <= decided_within {
            return Ok(());
        }
        self.check_condition(terms.condition_number())
    }

    #[inline]
    fn check_joints(
        &self,
        terms: &JacobianTerms,
        qdot: &Vector3<f64>,
    ) -> Result<(), LimitViolation> {
        for joint in 0..3 {
            let value = terms.q[joint];
            if !(self.joint_min_rad..=self.joint_max_rad).contains(&value) {
                return Err(LimitViolation::JointPosition {
                    joint,
                    value,
                    min: self.joint_min_rad,
                    max: self.joint_max_rad,
                });
            }
            let rate = qdot[joint];
            if rate.is_nan() || rate.abs() > self.joint_rate_max_radps {
                return Err(LimitViolation::JointRate {
                    joint,
                    value: rate,
                    max: self.joint_rate_max_radps,
                });
            }
        }
        Ok(())
    }

    #[inline]
    fn check_measures(&self, mu_i: f64, mu_ii: f64) -> Result<(), LimitViolation> {
        if mu_i < self.min_mu_i {
            return Err(LimitViolation::SerialMeasure {
                value: mu_i,
                min: self.min_mu_i,
            });
        }
        if mu_ii < self.min_mu_ii {
            return Err(LimitViolation::ParallelMeasure {
                value: mu_ii,
                min: self.min_mu_ii,
            });
        }
        Ok(())
    }

    fn check_condition(&self, cond_j: f64) -> Result<(), LimitViolation> {
        if cond_j.is_nan() || cond_j > self.max_cond_j {
            return Err(LimitViolation::Condition {
                value: cond_j,
                max: self.max_cond_j,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_form_eigenvalue_range_matches_the_iterative_one() {
        let mut state = 11;
        for n in 0..20_000 {
            let m = Matrix3::from_fn(|_, _| lcg(&mut state));
            // Symmetric positive semi-definite like JᵀJ, some of them nearly singular.
            let mut a = m.transpose() * m;
            if n % 4 == 0 {
                a[(2, 2)] *= 1e-6;
            }
            let a = (a + a.transpose()) * 0.5;
            let eig = a.symmetric_eigenvalues();
            let (lo, hi) = symmetric_eigenvalue_range(&a);
            let scale = eig.max().abs().max(1e-300);
            assert!((hi - eig.max()).abs() <= 1e-12 * scale, "{a} {eig} {hi}");
            assert!((lo - eig.min()).abs() <= 1e-12 * scale, "{a} {eig} {lo}");
        }
        assert_eq!(
            symmetric_eigenvalue_range(&(Matrix3::identity() * 2.0)),
            (2.0, 2.0)
        );
        let d = Matrix3::from_diagonal(&Vector3::new(3.0, 1.0, 2.0));
        let (lo, hi) = symmetric_eigenvalue_range(&d);
        assert!((lo - 1.0).abs() < 1e-14 && (hi - 3.0).abs() < 1e-14);
    }

    /// Deterministic numbers in [−1, 1).
    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// Joint angles over and beyond the joint range, and angles bisected onto the edge of the
    /// assemblable set (where FK or Ax fails), so that cond₂(J) runs from near 1 to over 1000.
    fn states_up_to_the_singularities(kin: &DeltaKinematics) -> Vec<(JacobianTerms, f64)> {
        let mut state = 17;
        let mut out = Vec::new();
        let inside = Vector3::repeat(0.325430);
        while out.len() < 12_000 {
            let q = Vector3::from_fn(|_, _| 0.35 + 1.6 * lcg(&mut state));
            match kin.terms(&q) {
                Ok(terms) => out.push((terms, terms.condition_number())),
                Err(_) => {
                    // Bisect from home towards q onto the edge, keeping the assemblable side.
                    let (mut good, mut bad) = (inside, q);
                    for _ in 0..60 {
                        let mid = (good + bad) * 0.5;
                        if kin.terms(&mid).is_ok() {
                            good = mid;
                        } else {
                            bad = mid;
                        }
                    }
                    let terms = kin.terms(&good).unwrap();
                    out.push((terms, terms.condition_number()));
                }
            }
        }
        out
    }

    #[test]
    fn the_condition_bound_lies_between_cond_and_three_times_cond() {
        let kin = DeltaKinematics::new(Geometry::RL5);
        let states = states_up_to_the_singularities(&kin);
        let mut worst = 0.0f64;
        for (terms, cond) in &states {
            let bound = terms.condition_bound();
            if *cond < 1e4 {
                assert!(
                    bound >= cond * (1.0 - 1e-12),
                    "q {}: {bound} < {cond}",
                    terms.q
                );
                assert!(
                    bound <= 3.0 * cond * (1.0 + 1e-12),
                    "q {}: {bound}",
                    terms.q
                );
            }
            worst = worst.max(*cond);
        }
        assert!(
            worst > 1e3,
            "the sample reaches near-singular states: {worst}"
        );
    }

    /// `verdict` decides like `check` for every state: the same violation with the same value,
    /// whether its bound decided or the closed form did. Limits range from none to tight, with
    /// the cond₂(J) limit also placed at each state's own cond₂(J), at its bound, and a rounding
    /// error either side of both.
    #[test]
    fn the_verdict_is_the_checks_verdict_everywhere() {
        let kin = DeltaKinematics::new(Geometry::RL5);
        let geometry = kin.geometry();
        let states = states_up_to_the_singularities(&kin);
        let open = WorkspaceLimits {
            joint_min_rad: -10.0,
            joint_max_rad: 10.0,
            joint_rate_max_radps: 1e9,
            min_mu_i: 0.0,
            min_mu_ii: 0.0,
            max_cond_j: 100.0,
        };
        let mut rates = 23;
        let (mut by_bound, mut by_closed_form, mut rejected) = (0, 0, 0);
        for (terms, cond) in &states {
            let qdot = Vector3::from_fn(|_, _| 12.0 * lcg(&mut rates));
            let bound = terms.condition_bound();
            let mut limits = vec![WorkspaceLimits::SPEC, open];
            for max_cond_j in [
                1.0 + 1e-9,
                2.0,
                3.0,
                10.0,
                CONDITION_BOUND_DECIDES_UP_TO * CONDITION_BOUND_MARGIN,
                CONDITION_BOUND_DECIDES_UP_TO,
                1e3,
                1e8,
                *cond,
                cond * (1.0 + 1e-12),
                cond * (1.0 - 1e-12),
                bound,
                bound * (1.0 + 1e-12),
                bound * (1.0 - 1e-12),
                bound / CONDITION_BOUND_MARGIN,
            ] {
                limits.push(WorkspaceLimits { max_cond_j, ..open });
            }
            for l in limits {
                let checked = l.check(terms, &qdot, geometry).map(|_| ());
                assert_eq!(
                    l.verdict(terms, &qdot, geometry),
                    checked,
                    "q {} cond {cond} bound {bound} limits {l:?}",
                    terms.q
                );
                let decided = bound
                    <= l.max_cond_j.min(CONDITION_BOUND_DECIDES_UP_TO) * CONDITION_BOUND_MARGIN;
                match (checked.is_ok(), decided) {
                    (true, true) => by_bound += 1,
                    (true, false) => by_closed_form += 1,
                    (false, _) => rejected += 1,
                }
            }
        }
        // All three ways were taken, many times each.
        assert!(by_bound > 10_000 && by_closed_form > 1_000 && rejected > 10_000);
    }

    /// Within the joint range of CONTROL.md §2.6 the bound alone decides: the controller's check
    /// never needs the closed form there.
    #[test]
    fn within_the_joint_range_the_bound_decides() {
        let kin = DeltaKinematics::new(Geometry::RL5);
        let l = WorkspaceLimits::SPEC;
        let mut state = 29;
        let mut within = 0;
        for _ in 0..20_000 {
            let q = Vector3::from_fn(|_, _| {
                l.joint_min_rad
                    + (l.joint_max_rad - l.joint_min_rad) * (lcg(&mut state) + 1.0) / 2.0
            });
            let Ok(terms) = kin.terms(&q) else { continue };
            if l.check(&terms, &Vector3::zeros(), kin.geometry()).is_err() {
                continue;
            }
            within += 1;
            assert!(
                terms.condition_bound()
                    <= l.max_cond_j.min(CONDITION_BOUND_DECIDES_UP_TO) * CONDITION_BOUND_MARGIN,
                "q {q}: bound {}",
                terms.condition_bound()
            );
        }
        assert!(within > 5_000, "{within}");
    }

    #[test]
    fn inverse_matches_nalgebra_bit_for_bit() {
        let mut state = 3;
        for _ in 0..10_000 {
            let a = Matrix3::from_fn(|_, _| lcg(&mut state));
            let (det, adjugate) = determinant_and_adjugate(&a);
            assert_eq!(det.to_bits(), a.determinant().to_bits(), "{a}");
            let inverse = a.try_inverse().unwrap();
            assert_eq!(
                (adjugate / det).map(f64::to_bits),
                inverse.map(f64::to_bits),
                "{a}"
            );
        }
    }

    /// `terms` shares one evaluation of the arm angles between FK and the Jacobian terms;
    /// `terms_at` evaluates them again. Both give the same bits.
    #[test]
    fn terms_equal_terms_at_the_forward_kinematics() {
        let kin = DeltaKinematics::new(Geometry::RL5);
        let mut state = 5;
        for _ in 0..2000 {
            let p = Vector3::new(
                0.3 * lcg(&mut state),
                0.3 * lcg(&mut state),
                -1.0 + 0.25 * lcg(&mut state),
            );
            let q = kin.ik(&p).unwrap();
            let fk = kin.fk(&q).unwrap();
            assert_eq!(kin.terms(&q).unwrap(), kin.terms_at(&q, &fk).unwrap());
        }
    }
}
