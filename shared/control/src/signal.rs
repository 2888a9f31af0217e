//! The helper functions of spec §1, element-wise over joint vectors, and the input checks every
//! law runs first.

use crate::ControlError;
use delta_robot::{JointReference, PlantState, Vector3};

/// `sign(x)` with `sign(0) = 0` (spec §1). Not `f64::signum`, which gives ±1 at ±0.
pub fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// `sig^a(x) = |x|^a · sign(x)` (spec §1), so `sig^a(0) = 0`.
pub fn sig_pow(x: f64, exponent: f64) -> f64 {
    x.abs().powf(exponent) * sign(x)
}

/// `sat(x) = min(1, max(−1, x))`.
pub fn sat(x: f64) -> f64 {
    x.clamp(-1.0, 1.0)
}

/// `sgn_φ(x)`: `sign(x)` for φ = 0, else the boundary-layer `sat(x/φ)`.
pub fn sign_with_boundary_layer(x: f64, boundary_layer: f64) -> f64 {
    if boundary_layer == 0.0 {
        sign(x)
    } else {
        sat(x / boundary_layer)
    }
}

/// [`sig_pow`] per component.
pub fn sig_pow_vec(x: &Vector3<f64>, exponent: f64) -> Vector3<f64> {
    x.map(|v| sig_pow(v, exponent))
}

/// [`sign_with_boundary_layer`] per component.
pub fn sign_with_boundary_layer_vec(x: &Vector3<f64>, boundary_layer: f64) -> Vector3<f64> {
    x.map(|v| sign_with_boundary_layer(v, boundary_layer))
}

/// `|x|^a` per component.
pub fn abs_pow_vec(x: &Vector3<f64>, exponent: f64) -> Vector3<f64> {
    x.map(|v| v.abs().powf(exponent))
}

fn all_finite(v: &Vector3<f64>) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Rejects a non-finite measurement or reference before any law state is touched, so that a bad
/// sample can neither produce a NaN torque nor poison an integrator or a GL history.
pub fn check_inputs(measured: &PlantState, reference: &JointReference) -> Result<(), ControlError> {
    let measurements = [
        ("joint angles", &measured.q),
        ("joint rates", &measured.qdot),
    ];
    for (what, value) in measurements {
        if !all_finite(value) {
            return Err(ControlError::NonFiniteMeasurement {
                what,
                value: (*value).into(),
            });
        }
    }
    let references = [
        ("joint angles", &reference.q),
        ("joint rates", &reference.qdot),
        ("joint accelerations", &reference.qddot),
    ];
    for (what, value) in references {
        if !all_finite(value) {
            return Err(ControlError::NonFiniteReference {
                what,
                value: (*value).into(),
            });
        }
    }
    Ok(())
}

/// Last line of defence: finite inputs can still overflow (a huge joint rate squared in Ĉq̇, say),
/// and the caller must never be handed a non-finite torque.
pub fn check_output(tau: Vector3<f64>) -> Result<Vector3<f64>, ControlError> {
    if all_finite(&tau) {
        Ok(tau)
    } else {
        Err(ControlError::NonFiniteOutput { value: tau.into() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sign_of_zero_is_zero() {
        assert_eq!(sign(0.0), 0.0);
        assert_eq!(sign(-0.0), 0.0);
        assert_eq!(sign(2.5), 1.0);
        assert_eq!(sign(-1e-300), -1.0);
    }

    #[test]
    fn signed_power_is_odd_and_zero_at_zero() {
        assert_eq!(sig_pow(0.0, 0.7), 0.0);
        assert!((sig_pow(8.0, 1.0 / 3.0) - 2.0).abs() < 1e-15);
        assert!((sig_pow(-8.0, 1.0 / 3.0) + 2.0).abs() < 1e-15);
        assert!((sig_pow(-2.0, 5.0 / 3.0) + 2f64.powf(5.0 / 3.0)).abs() < 1e-15);
    }

    #[test]
    fn boundary_layer_is_sign_at_zero_width_and_saturation_otherwise() {
        assert_eq!(sign_with_boundary_layer(1e-9, 0.0), 1.0);
        assert_eq!(sign_with_boundary_layer(0.0, 0.0), 0.0);
        assert!((sign_with_boundary_layer(0.005, 0.01) - 0.5).abs() < 1e-15);
        assert_eq!(sign_with_boundary_layer(-0.5, 0.01), -1.0);
    }
}
