//! Shared fixtures of the law tests: the nominal model, states at and away from home, a moving
//! reference, and the checks every law must pass.

use crate::{ControlError, ControlLaw, Diagnostics};
use delta_robot::{
    DeltaModel, Geometry, JointReference, MassParams, ModelTerms, PlantState, Vector3,
};

pub const TS: f64 = 0.5e-3;
pub const TAU_MAX: f64 = 100.0;
/// θ_i at the home pose P = (0, 0, −1) (CONTROL.md §2.2).
pub const HOME_RAD: f64 = 0.325430;

pub fn nominal_model() -> DeltaModel {
    DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0)
}

pub fn nominal_terms(state: &PlantState) -> ModelTerms {
    nominal_model().terms(&state.q, &state.qdot).unwrap()
}

pub fn rest_state() -> PlantState {
    PlantState {
        q: Vector3::repeat(HOME_RAD),
        qdot: Vector3::zeros(),
    }
}

pub fn rest_reference() -> JointReference {
    JointReference {
        q: Vector3::repeat(HOME_RAD),
        qdot: Vector3::zeros(),
        qddot: Vector3::zeros(),
    }
}

/// A state away from home with every error, rate and acceleration non-zero and of mixed signs.
pub fn moving_sample() -> (PlantState, JointReference) {
    (
        PlantState {
            q: Vector3::new(0.30, 0.36, 0.28),
            qdot: Vector3::new(0.4, -0.3, 0.2),
        },
        JointReference {
            q: Vector3::new(0.31, 0.345, 0.29),
            qdot: Vector3::new(0.5, -0.25, 0.1),
            qddot: Vector3::new(2.0, -1.0, 3.0),
        },
    )
}

/// The sample after [`moving_sample`], roughly one period on.
pub fn second_sample() -> (PlantState, JointReference) {
    (
        PlantState {
            q: Vector3::new(0.3002, 0.35985, 0.2801),
            qdot: Vector3::new(0.41, -0.29, 0.21),
        },
        JointReference {
            q: Vector3::new(0.31025, 0.34488, 0.29005),
            qdot: Vector3::new(0.501, -0.2505, 0.1015),
            qddot: Vector3::new(2.01, -1.02, 2.97),
        },
    )
}

/// Sample k of a smooth joint-space reference around home with a measurement that lags it.
pub fn moving_reference(k: usize) -> (PlantState, JointReference) {
    let t = k as f64 * TS;
    let w = std::f64::consts::PI;
    let phase = Vector3::new(0.0, 2.1, 4.2);
    let amplitude = 0.1;
    let angle = phase.map(|p| w * t + p);
    let reference = JointReference {
        q: angle.map(|a| HOME_RAD + amplitude * a.sin()),
        qdot: angle.map(|a| amplitude * w * a.cos()),
        qddot: angle.map(|a| -amplitude * w * w * a.sin()),
    };
    let measured = PlantState {
        q: reference.q + angle.map(|a| 2e-3 * (a + 0.3).cos()),
        qdot: reference.qdot + angle.map(|a| 2e-2 * (a - 0.2).sin()),
    };
    (measured, reference)
}

pub fn saturate(tau: &Vector3<f64>) -> Vector3<f64> {
    tau.map(|t| t.clamp(-TAU_MAX, TAU_MAX))
}

/// Relative to |expected|, with a 1 N·m (or 1 rad) floor so that values near zero are compared
/// absolutely.
pub fn assert_close(actual: f64, expected: f64, relative: f64) {
    let tolerance = relative * expected.abs().max(1.0);
    assert!(
        (actual - expected).abs() <= tolerance,
        "{actual:e} vs {expected:e}: difference {:e} > {tolerance:e}",
        (actual - expected).abs()
    );
}

pub fn assert_vec_close(actual: &Vector3<f64>, expected: &Vector3<f64>, relative: f64) {
    for i in 0..3 {
        assert_close(actual[i], expected[i], relative);
    }
}

/// `steps` samples of compute, saturation and post_update on [`moving_reference`].
pub fn run_sequence(law: &mut impl ControlLaw, steps: usize) -> Vec<(Vector3<f64>, Diagnostics)> {
    (0..steps)
        .map(|k| {
            let (measured, reference) = moving_reference(k);
            let tau = law.compute(&measured, &reference).unwrap();
            law.post_update(&tau, &saturate(&tau));
            (tau, law.diagnostics())
        })
        .collect()
}

/// Every non-finite field is rejected with the right error, and the rejected samples leave no
/// trace: the sequence afterwards is the one a fresh law produces.
pub fn assert_rejects_non_finite(law: &mut impl ControlLaw) {
    law.reset();
    let clean = run_sequence(law, 50);
    law.reset();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for field in 0..5 {
            for joint in 0..3 {
                let (mut measured, mut reference) = moving_reference(0);
                let target = match field {
                    0 => &mut measured.q,
                    1 => &mut measured.qdot,
                    2 => &mut reference.q,
                    3 => &mut reference.qdot,
                    _ => &mut reference.qddot,
                };
                target[joint] = bad;
                let result = law.compute(&measured, &reference);
                match (field, result) {
                    (0 | 1, Err(ControlError::NonFiniteMeasurement { .. })) => {}
                    (2..=4, Err(ControlError::NonFiniteReference { .. })) => {}
                    (_, other) => panic!("field {field} joint {joint} {bad}: {other:?}"),
                }
            }
        }
    }
    assert_eq!(clean, run_sequence(law, 50));
}
