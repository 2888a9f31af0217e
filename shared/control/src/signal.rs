//! The helper functions of CONTROL.md §1.3, element-wise over joint vectors, and the input checks
//! every law runs first.

use crate::ControlError;
use delta_robot::elementary::{exp3, ln3};
use delta_robot::{JointReference, PlantState, Vector3};

/// `sign(x)` with `sign(0) = 0` (CONTROL.md §1.3). Not `f64::signum`, which gives ±1 at ±0.
pub fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// `sig^a(x) = |x|^a · sign(x)` (CONTROL.md §1.3), so `sig^a(0) = 0`. The definition, with
/// `powf`; the laws evaluate it per joint vector with [`Powers`].
pub fn sig_pow(x: f64, exponent: f64) -> f64 {
    x.abs().powf(exponent) * sign(x)
}

/// Powers of one joint vector x, for exponents a > 0 (every exponent of the laws): `ln|x|` is
/// taken once per component, then any number of `sig^a(x)` and `|x|^a` as `exp(a · ln|x|)`,
/// all three joints at once ([`delta_robot::elementary`]). `ln 0 = −∞` gives `|0|^a = 0` and
/// `ln ∞ = ∞` gives ∞, as `powf` does; values differ from `powf`'s in the last bits (a relative
/// error below `(|a ln|x|| + 2) · 2⁻⁵²`), and cost a fraction of three `powf` calls.
#[derive(Debug, Clone, Copy)]
pub struct Powers {
    x: Vector3<f64>,
    ln_abs: [f64; 3],
}

impl Powers {
    #[inline]
    pub fn of(x: &Vector3<f64>) -> Powers {
        Powers {
            x: *x,
            ln_abs: ln3([x[0].abs(), x[1].abs(), x[2].abs()]),
        }
    }

    /// `sig^a(x)` per component.
    #[inline]
    pub fn sig_pow(&self, exponent: f64) -> Vector3<f64> {
        let magnitude = self.abs_pow(exponent);
        Vector3::from_fn(|i, _| magnitude[i] * sign(self.x[i]))
    }

    /// `|x|^a` per component.
    #[inline]
    pub fn abs_pow(&self, exponent: f64) -> Vector3<f64> {
        exp3(self.ln_abs.map(|l| exponent * l)).into()
    }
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

/// `sig^a(x)` per component, by [`Powers`].
pub fn sig_pow_vec(x: &Vector3<f64>, exponent: f64) -> Vector3<f64> {
    Powers::of(x).sig_pow(exponent)
}

/// [`sign_with_boundary_layer`] per component.
pub fn sign_with_boundary_layer_vec(x: &Vector3<f64>, boundary_layer: f64) -> Vector3<f64> {
    x.map(|v| sign_with_boundary_layer(v, boundary_layer))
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

    /// exp(a ln|x|) is `powf` to within its error bound, over the magnitudes the laws see and
    /// the edges: 0, subnormals, ∞, NaN.
    #[test]
    fn powers_from_the_logarithm_are_powf_to_the_last_bits() {
        let exponents = [0.7, 5.0 / 3.0, 1.2, 0.2, 1.0 / 1.9, 1.9];
        let mut x = 1e-300;
        while x < 1e300 {
            let v = Vector3::new(x, -x, 0.37 * x);
            let powers = Powers::of(&v);
            for a in exponents {
                let (signed, magnitude) = (powers.sig_pow(a), powers.abs_pow(a));
                for i in 0..3 {
                    let reference = sig_pow(v[i], a);
                    if !(1e-300..1e300).contains(&reference.abs()) {
                        // Under- or overflowing: the same 0 or ∞, or both in the last binades.
                        let got = signed[i];
                        assert!(got == reference || got.abs() < 1e-299 || got.abs() > 1e299);
                        continue;
                    }
                    let tolerance = 4.0 * f64::EPSILON * (2.0 + (a * v[i].abs().ln()).abs());
                    let error = (signed[i] - reference).abs();
                    assert!(
                        error <= tolerance * reference.abs(),
                        "sig^{a}({}) = {}, powf {reference}",
                        v[i],
                        signed[i]
                    );
                    assert_eq!(magnitude[i], signed[i].abs());
                }
            }
            x *= 1.37;
        }
        let tiny = f64::MIN_POSITIVE / 4.0; // subnormal
        let edges = Vector3::new(0.0, f64::NEG_INFINITY, tiny);
        for a in exponents {
            let signed = Powers::of(&edges).sig_pow(a);
            assert_eq!(signed[0], 0.0);
            assert_eq!(signed[1], f64::NEG_INFINITY);
            let reference = tiny.powf(a);
            assert!((signed[2] - reference).abs() <= 1e-13 * reference);
            assert_eq!(
                Powers::of(&Vector3::repeat(-0.0)).abs_pow(a),
                Vector3::zeros()
            );
            assert!(Powers::of(&Vector3::repeat(f64::NAN)).sig_pow(a)[0].is_nan());
        }
    }

    #[test]
    fn boundary_layer_is_sign_at_zero_width_and_saturation_otherwise() {
        assert_eq!(sign_with_boundary_layer(1e-9, 0.0), 1.0);
        assert_eq!(sign_with_boundary_layer(0.0, 0.0), 0.0);
        assert!((sign_with_boundary_layer(0.005, 0.01) - 0.5).abs() < 1e-15);
        assert_eq!(sign_with_boundary_layer(-0.5, 0.01), -1.0);
    }
}
