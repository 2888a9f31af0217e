//! The robot math on the real-time path: IK, FK, the model terms M / C q̇ / G, and one plant step
//! (RK4 × 4 sub-steps).
//!
//! `cargo bench -p delta-benches --bench model -- --warm-up-time 1 --measurement-time 3`

use criterion::{Criterion, criterion_group, criterion_main};
use delta_robot::plant::{Plant, PlantKnobs, PlantState};
use delta_robot::{DeltaKinematics, DeltaModel, Geometry, MassParams, Vector3, WorkspaceLimits};
use std::hint::black_box;

/// Distinct poses cycled through so no call sees the same input twice in a row.
const POSES: usize = 1024;

fn poses() -> Vec<Vector3<f64>> {
    (0..POSES)
        .map(|i| {
            let a = i as f64 * 0.01;
            Vector3::new(
                0.15 * a.cos(),
                0.1 * (1.3 * a).sin(),
                -1.0 + 0.05 * (0.7 * a).sin(),
            )
        })
        .collect()
}

fn bench_model(c: &mut Criterion) {
    let kin = DeltaKinematics::new(Geometry::RL5);
    let model = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
    let points = poses();
    let angles: Vec<Vector3<f64>> = points.iter().map(|p| kin.ik(p).unwrap()).collect();
    let rates: Vec<Vector3<f64>> = (0..POSES)
        .map(|i| Vector3::new(1.0, -0.5, 0.3) * (i as f64 * 0.02).sin())
        .collect();
    let mut i = 0;
    c.bench_function("ik", |b| {
        b.iter(|| {
            i = (i + 1) % POSES;
            black_box(kin.ik(black_box(&points[i])).unwrap())
        })
    });
    c.bench_function("fk", |b| {
        b.iter(|| {
            i = (i + 1) % POSES;
            black_box(kin.fk(black_box(&angles[i])).unwrap())
        })
    });
    // What the controller checks on every measured state before the law runs (CONTROL.md §2.6).
    c.bench_function("limits_check", |b| {
        b.iter(|| {
            i = (i + 1) % POSES;
            let terms = kin.terms(black_box(&angles[i])).unwrap();
            black_box(WorkspaceLimits::SPEC.check(&terms, black_box(&rates[i]), kin.geometry()))
        })
    });
    c.bench_function("model_terms_m_cqdot_g", |b| {
        b.iter(|| {
            i = (i + 1) % POSES;
            black_box(
                model
                    .terms(black_box(&angles[i]), black_box(&rates[i]))
                    .unwrap(),
            )
        })
    });
    for (name, knobs) in [
        ("plant_step_paper", PlantKnobs::PAPER),
        ("plant_step_robust", PlantKnobs::ROBUST),
    ] {
        let q0 = kin.ik(&Vector3::new(0.0, 0.0, -1.0)).unwrap();
        let initial = PlantState {
            q: q0,
            qdot: Vector3::zeros(),
        };
        let mut plant = Plant::new(
            Geometry::RL5,
            &MassParams::RL5,
            knobs,
            100.0,
            0.0005,
            initial,
        )
        .unwrap();
        let start = plant.clone();
        let mut n = 0u32;
        c.bench_function(name, |b| {
            b.iter(|| {
                // Hold the arm near home: gravity torque plus a small wobble.
                let s = plant.state();
                let hold = model.terms(&s.q, &s.qdot).unwrap().gravity;
                n = n.wrapping_add(1);
                let tau = hold + Vector3::repeat(0.5 * (f64::from(n) * 0.01).sin());
                plant.step(black_box(&tau)).unwrap();
                if n.is_multiple_of(20_000) {
                    plant = start.clone();
                }
            })
        });
    }
}

criterion_group!(benches, bench_model);
criterion_main!(benches);
