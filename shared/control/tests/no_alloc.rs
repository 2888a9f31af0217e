//! The real-time path allocates nothing: 10 000 steps (compute + post_update) of every law with
//! both gain profiles, on a moving reference, under a counting global allocator.

use delta_alloc_counter::{CountingAllocator, count_allocations};
use delta_control::{ControlLaw, Controller, ControllerKind, GainProfile};
use delta_robot::{DeltaModel, Geometry, JointReference, MassParams, PlantState, Vector3};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

const TS: f64 = 0.5e-3;
const TAU_MAX: f64 = 100.0;
const STEPS: usize = 10_000;

/// Sample k of a joint sinusoid around home, with a measurement that lags and wanders, so every
/// branch (sign changes, saturation, adaptation on and off) is taken somewhere in the run.
fn sample(k: usize) -> (PlantState, JointReference) {
    let t = k as f64 * TS;
    let w = 2.0 * std::f64::consts::PI * 0.7;
    let angle = Vector3::new(w * t, w * t + 2.1, w * t + 4.2);
    let reference = JointReference {
        q: angle.map(|a| 0.325430 + 0.12 * a.sin()),
        qdot: angle.map(|a| 0.12 * w * a.cos()),
        qddot: angle.map(|a| -0.12 * w * w * a.sin()),
    };
    let wander = 0.03 * (0.9 * t).sin();
    let measured = PlantState {
        q: reference.q + angle.map(|a| wander * (a + 0.4).cos()),
        qdot: reference.qdot + angle.map(|a| 0.3 * (3.0 * a).sin()),
    };
    (measured, reference)
}

#[test]
fn control_steps_do_not_allocate() {
    let model = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
    // Precomputed outside the counted region: building inputs is not what is under test.
    let samples: Vec<_> = (0..STEPS).map(sample).collect();
    for (profile_name, profile) in [
        ("table1", GainProfile::TABLE1),
        ("recommended", GainProfile::RECOMMENDED),
    ] {
        for kind in ControllerKind::ALL {
            let mut controller = Controller::new(kind, &profile, model, TS);
            let (checksum, allocations) = count_allocations(|| {
                let mut checksum = 0.0;
                for (measured, reference) in &samples {
                    let step = controller
                        .open_step(measured, reference, None, TAU_MAX)
                        .expect("valid sample");
                    let applied = step.tau;
                    controller.close_step(step);
                    checksum += applied.sum() + controller.diagnostics().sliding.sum();
                }
                checksum
            });
            assert!(checksum.is_finite());
            assert_eq!(
                allocations,
                0,
                "{} ({profile_name}) allocated {allocations} times in {STEPS} steps",
                kind.display_name()
            );
        }
    }
}
