//! One control step (compute + post_update) of each law in steady state, GL history full
//! (Nm = 4000), and the GL operator alone.
//!
//! `critical_parts/*`: the two dependency chains of ABF-NTSMC's torque, alone and one after the
//! other in either order, to show whether the processor overlaps them. The law's chain is its
//! two fractional powers as the law links them (z = χ1 ⊙ sig^{γ/β}(e1) feeds s, s feeds
//! sig^μ(s)), with the RECOMMENDED exponents and gains; the model's is `DeltaModel::terms` and
//! M v + C q̇ + G. Both read only the sample, so a processor that overlapped independent work
//! would run the pair in about the longer of the two. `law_chain_libm` is the law's chain with
//! the platform's `powf` (glibc's, table-driven) for reference: the laws do not use it, because
//! its last bits differ between libm versions.
//!
//! `cargo bench -p delta-benches --bench laws -- --warm-up-time 1 --measurement-time 3`

use criterion::{Criterion, criterion_group, criterion_main};
use delta_control::gl::{DualOrderGl, GlKernel};
use delta_control::{ControlLaw, Controller, ControllerKind, GainProfile};
use delta_robot::{DeltaModel, Geometry, JointReference, MassParams, PlantState, Vector3};
use std::hint::black_box;

const TS: f64 = 0.5e-3;
const TAU_MAX: f64 = 100.0;
const MEMORY: usize = 4000;
/// Distinct input samples cycled through, so that no step sees the same numbers twice in a row.
const SAMPLES: usize = 4096;

fn sample(k: usize) -> (PlantState, JointReference) {
    let t = k as f64 * TS;
    let w = 2.0 * std::f64::consts::PI * 0.7;
    let angle = Vector3::new(w * t, w * t + 2.1, w * t + 4.2);
    let reference = JointReference {
        q: angle.map(|a| 0.325430 + 0.12 * a.sin()),
        qdot: angle.map(|a| 0.12 * w * a.cos()),
        qddot: angle.map(|a| -0.12 * w * w * a.sin()),
    };
    let measured = PlantState {
        q: reference.q + angle.map(|a| 1e-3 * (a + 0.4).cos()),
        qdot: reference.qdot + angle.map(|a| 1e-2 * (3.0 * a).sin()),
    };
    (measured, reference)
}

fn step(controller: &mut Controller, sample: &(PlantState, JointReference)) -> Vector3<f64> {
    let step = controller
        .open_step(&sample.0, &sample.1, None, TAU_MAX)
        .expect("valid sample");
    controller.close_step(step);
    step.tau
}

fn bench_laws(c: &mut Criterion) {
    let model = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
    let samples: Vec<_> = (0..SAMPLES).map(sample).collect();
    let mut group = c.benchmark_group("law_step");
    for kind in ControllerKind::ALL {
        let mut profile = GainProfile::RECOMMENDED;
        profile.fopid.memory_samples = MEMORY;
        profile.abf_ntsmc.memory_samples = MEMORY;
        let mut controller = Controller::new(kind, &profile, model, TS);
        // Fill the GL history so every step does the full Nm-long sums.
        for s in samples.iter().cycle().take(MEMORY + 100) {
            step(&mut controller, s);
        }
        let mut k = 0;
        group.bench_function(kind.cli_name(), |b| {
            b.iter(|| {
                k = (k + 1) % SAMPLES;
                black_box(step(&mut controller, black_box(&samples[k])))
            })
        });
    }
    group.finish();
}

fn bench_gl(c: &mut Criterion) {
    let inputs: Vec<Vector3<f64>> = (0..SAMPLES).map(|k| sample(k).0.q).collect();
    let mut group = c.benchmark_group("gl_push_and_eval");
    let mut kernels = vec![GlKernel::Scalar];
    for fast in [GlKernel::Avx2Fma, GlKernel::Avx512F] {
        if fast.is_available() {
            kernels.push(fast);
        }
    }
    for kernel in kernels {
        let mut gl = DualOrderGl::with_kernel([-0.2, 0.8], MEMORY, TS, kernel).expect("available");
        for x in inputs.iter().cycle().take(MEMORY + 100) {
            gl.push_and_eval(x);
        }
        let mut k = 0;
        group.bench_function(format!("{kernel:?}"), |b| {
            b.iter(|| {
                k = (k + 1) % SAMPLES;
                black_box(gl.push_and_eval(black_box(&inputs[k])))
            })
        });
    }
    group.finish();
}

/// What ABF-NTSMC's chain of powers reads of its gains.
struct ChainGains {
    k1: Vector3<f64>,
    h: Vector3<f64>,
    chi1: Vector3<f64>,
    gamma_over_beta: f64,
    mu: f64,
}

impl ChainGains {
    /// The law's chain, sig^{γ/β}(e1) → s → sig^μ(s), on the signed power `sig`.
    #[inline(always)]
    fn chain(
        &self,
        m: &PlantState,
        r: &JointReference,
        sig: impl Fn(&Vector3<f64>, f64) -> Vector3<f64>,
    ) -> Vector3<f64> {
        let e1 = m.q - r.q;
        let e1_dot = m.qdot - r.qdot;
        let z = self.chi1.component_mul(&sig(&e1, self.gamma_over_beta));
        let s = e1 + e1_dot + self.k1.component_mul(&e1) + z;
        r.qddot - self.h.component_mul(&s) - self.h.component_mul(&sig(&s, self.mu))
    }
}

fn bench_critical_parts(c: &mut Criterion) {
    use delta_control::signal::sig_pow_vec;
    let model = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
    let gains = GainProfile::RECOMMENDED.abf_ntsmc;
    let (k1, h, chi1) = (
        Vector3::from(gains.k1),
        Vector3::from(gains.h),
        Vector3::from(gains.chi1),
    );
    let samples: Vec<_> = (0..SAMPLES).map(sample).collect();
    let parts = ChainGains {
        k1,
        h,
        chi1,
        gamma_over_beta: gains.gamma_over_beta,
        mu: gains.mu,
    };
    let powers = |m: &PlantState, r: &JointReference| parts.chain(m, r, sig_pow_vec);
    let libm_powers = |m: &PlantState, r: &JointReference| {
        parts.chain(m, r, |x, a| x.map(|v| v.abs().powf(a).copysign(v)))
    };
    let mut group = c.benchmark_group("critical_parts");
    let mut k = 0;
    let mut next = || {
        k = (k + 1) % SAMPLES;
        black_box(&samples[k])
    };
    group.bench_function("one_power", |b| {
        b.iter(|| {
            let (m, r) = next();
            black_box(sig_pow_vec(&(m.q - r.q), gains.gamma_over_beta))
        })
    });
    group.bench_function("law_chain", |b| {
        b.iter(|| {
            let (m, r) = next();
            black_box(powers(m, r))
        })
    });
    group.bench_function("law_chain_libm", |b| {
        b.iter(|| {
            let (m, r) = next();
            black_box(libm_powers(m, r))
        })
    });
    group.bench_function("model", |b| {
        b.iter(|| {
            let (m, r) = next();
            let t = model.terms(&m.q, &m.qdot).expect("in the workspace");
            black_box(t.inverse_dynamics(&r.qddot))
        })
    });
    group.bench_function("model_then_law_chain", |b| {
        b.iter(|| {
            let (m, r) = next();
            let t = model.terms(&m.q, &m.qdot).expect("in the workspace");
            let v = powers(m, r);
            black_box(t.inverse_dynamics(&v))
        })
    });
    group.bench_function("law_chain_then_model", |b| {
        b.iter(|| {
            let (m, r) = next();
            let v = black_box(powers(m, r));
            let t = model.terms(&m.q, &m.qdot).expect("in the workspace");
            black_box(t.inverse_dynamics(&v))
        })
    });
    group.finish();
}

criterion_group!(benches, bench_laws, bench_gl, bench_critical_parts);
criterion_main!(benches);
