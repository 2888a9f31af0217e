//! The model checks of CONTROL.md §11 and the home-pose values given in §2.2, §2.5, §3.1 and
//! §3.3, with the tolerances given there.

use delta_robot::dynamics::LumpedParams;
use delta_robot::plant::{Plant, PlantKnobs, PlantState};
use delta_robot::{
    DeltaKinematics, DeltaModel, Geometry, KinematicsError, MassParams, Matrix3, Vector3,
};

fn model() -> DeltaModel {
    DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0)
}

fn kin() -> DeltaKinematics {
    DeltaKinematics::new(Geometry::RL5)
}

const HOME: [f64; 3] = [0.0, 0.0, -1.0];

/// Deterministic pseudo-random numbers in [0, 1) (no external crate, same sequence every run).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// Well-conditioned platform positions inside the working volume of the reference paths.
fn workspace_points(n: usize) -> Vec<Vector3<f64>> {
    let mut rng = Lcg(42);
    (0..n)
        .map(|_| {
            Vector3::new(
                rng.range(-0.25, 0.25),
                rng.range(-0.25, 0.25),
                rng.range(-1.15, -0.85),
            )
        })
        .collect()
}

fn workspace_states(n: usize) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let mut rng = Lcg(7);
    workspace_points(n)
        .into_iter()
        .map(|p| {
            let q = kin().ik(&p).unwrap();
            let qdot = Vector3::new(
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
            );
            (q, qdot)
        })
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn lumped_constants_match_spec() {
    let lp = LumpedParams::new(&Geometry::RL5, &MassParams::RL5, 0.0);
    assert!((lp.i_arm - 1.081837).abs() < 5e-7, "I_arm = {}", lp.i_arm);
    assert!((lp.k_arm - 1.299245).abs() < 5e-7, "k_arm = {}", lp.k_arm);
    assert!((lp.m_p - 3.966).abs() < 1e-12, "m_P = {}", lp.m_p);
    let with_payload = LumpedParams::new(&Geometry::RL5, &MassParams::RL5, 2.0);
    assert!((with_payload.m_p - 5.966).abs() < 1e-12);
}

#[test]
fn home_pose_values_match_spec() {
    let q = kin().ik(&Vector3::from(HOME)).unwrap();
    for t in q.iter() {
        assert!((t - 0.325430).abs() < 5e-7, "theta = {t}");
        assert!((t.to_degrees() - 18.6458).abs() < 5e-5);
    }
    let j = kin().terms(&q).unwrap().jacobian();
    let expected = Matrix3::new(
        -0.47044, 0.23522, 0.23522, 0.0, -0.40741, 0.40741, -0.16383, -0.16383, -0.16383,
    );
    assert!((j - expected).amax() < 5e-6, "J = {j}");
    let terms = model().terms(&q, &Vector3::zeros()).unwrap();
    for r in 0..3 {
        for c in 0..3 {
            let want = if r == c { 2.066 } else { -0.332 };
            assert!(
                (terms.mass[(r, c)] - want).abs() < 5e-4,
                "M = {}",
                terms.mass
            );
        }
        assert!(
            (terms.gravity[r] + 18.45).abs() < 5e-3,
            "G = {}",
            terms.gravity
        );
    }
    assert_eq!(terms.coriolis_qdot, Vector3::zeros());
}

#[test]
fn ik_fk_round_trip() {
    let k = kin();
    let mut worst: f64 = 0.0;
    for p in workspace_points(2000) {
        let q = k.ik(&p).unwrap();
        let back = k.fk(&q).unwrap();
        worst = worst.max((back - p).norm());
    }
    assert!(worst < 1e-10, "worst IK→FK error {worst:e} m");
}

#[test]
fn ik_is_knee_out() {
    // Knee-out: the elbow lies radially outside the lower forearm joint of its arm.
    let k = kin();
    let g = Geometry::RL5;
    for p in workspace_points(200) {
        let q = k.ik(&p).unwrap();
        for i in 0..3 {
            let u = k.radial(i);
            let elbow_radial = g.base_radius_m + g.upper_arm_m * q[i].cos();
            let joint_radial = p.dot(&u) + g.platform_radius_m;
            assert!(elbow_radial > joint_radial, "arm {i} knee-in at {p}");
        }
    }
}

#[test]
fn bad_inputs_are_errors_not_nans() {
    let k = kin();
    assert!(matches!(
        k.ik(&Vector3::new(0.0, 0.0, -3.0)),
        Err(KinematicsError::Unreachable { .. })
    ));
    assert!(matches!(
        k.ik(&Vector3::new(f64::NAN, 0.0, -1.0)),
        Err(KinematicsError::NonFinite { .. })
    ));
    assert!(matches!(
        k.fk(&Vector3::new(0.0, f64::INFINITY, 0.0)),
        Err(KinematicsError::NonFinite { .. })
    ));
    // Arm 1 folded back over the base, arms 2 and 3 outstretched: the spheres cannot meet.
    assert!(matches!(
        k.fk(&Vector3::new(3.0, 0.0, 0.0)),
        Err(KinematicsError::NotAssemblable { .. })
    ));
    assert!(
        model()
            .terms(&Vector3::new(3.0, 0.0, 0.0), &Vector3::zeros())
            .is_err()
    );
    let msg = k.ik(&Vector3::new(0.0, 0.0, -3.0)).unwrap_err().to_string();
    assert!(
        msg.contains("-3.0000") && msg.contains("out of reach"),
        "{msg}"
    );
}

#[test]
fn jacobian_matches_finite_differences_of_fk() {
    let k = kin();
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for p in workspace_points(300) {
        let q = k.ik(&p).unwrap();
        let j = k.terms(&q).unwrap().jacobian();
        let mut fd = Matrix3::zeros();
        for c in 0..3 {
            let mut dq = Vector3::zeros();
            dq[c] = h;
            fd.set_column(
                c,
                &((k.fk(&(q + dq)).unwrap() - k.fk(&(q - dq)).unwrap()) / (2.0 * h)),
            );
        }
        worst = worst.max((j - fd).norm() / j.norm());
    }
    assert!(worst < 1e-7, "J relative error {worst:e}");
}

#[test]
fn jdot_matches_finite_differences_of_j() {
    let k = kin();
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for (q, qdot) in workspace_states(300) {
        let terms = k.terms(&q).unwrap();
        let jdot = terms.jdot(&qdot);
        let jp = k.terms(&(q + qdot * h)).unwrap().jacobian();
        let jm = k.terms(&(q - qdot * h)).unwrap().jacobian();
        let fd = (jp - jm) / (2.0 * h);
        worst = worst.max((jdot - fd).norm() / fd.norm().max(1e-12));
        // The efficient product form agrees with the full matrix.
        assert!((terms.jdot_qdot(&qdot) - jdot * qdot).norm() < 1e-12 * (1.0 + jdot.norm()));
    }
    assert!(worst < 1e-6, "Jdot relative error {worst:e}");
}

#[test]
fn inverse_jacobian_without_inversion() {
    let k = kin();
    for (q, qdot) in workspace_states(200) {
        let terms = k.terms(&q).unwrap();
        let back = terms.joint_rates(&terms.platform_velocity(&qdot));
        assert!((back - qdot).norm() < 1e-12 * (1.0 + qdot.norm()));
    }
}

#[test]
fn mass_matrix_symmetric_positive_definite() {
    let m = model();
    let i_arm = m.lumped().i_arm;
    for (q, qdot) in workspace_states(500) {
        let mass = m.terms(&q, &qdot).unwrap().mass;
        assert!((mass - mass.transpose()).amax() < 1e-14);
        let eig = mass.symmetric_eigenvalues();
        assert!(
            eig.min() >= i_arm - 1e-12,
            "λ_min = {} below I_arm",
            eig.min()
        );
    }
}

fn mass_at(q: &Vector3<f64>) -> Matrix3<f64> {
    model().terms(q, &Vector3::zeros()).unwrap().mass
}

#[test]
fn mdot_minus_two_c_is_skew_and_c_qdot_is_christoffel() {
    let m = model();
    let h = 1e-6;
    for (q, qdot) in workspace_states(200) {
        let mdot = (mass_at(&(q + qdot * h)) - mass_at(&(q - qdot * h))) / (2.0 * h);
        let c = m.coriolis_matrix(&q, &qdot).unwrap();
        let n = mdot - c * 2.0;
        let skew_err = (n + n.transpose()).norm() / mdot.norm().max(1e-12);
        assert!(skew_err < 1e-6, "Ṁ − 2C not skew: {skew_err:e}");

        // Christoffel vector c_i = Σ_jk (∂M_ij/∂q_k − ½ ∂M_jk/∂q_i) q̇_j q̇_k.
        let dm: Vec<Matrix3<f64>> = (0..3)
            .map(|k| {
                let mut dq = Vector3::zeros();
                dq[k] = h;
                (mass_at(&(q + dq)) - mass_at(&(q - dq))) / (2.0 * h)
            })
            .collect();
        let mut christoffel = Vector3::zeros();
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    christoffel[i] += (dm[k][(i, j)] - 0.5 * dm[i][(j, k)]) * qdot[j] * qdot[k];
                }
            }
        }
        let cq = m.terms(&q, &qdot).unwrap().coriolis_qdot;
        assert!(
            (cq - christoffel).norm() < 1e-6 * (1.0 + cq.norm()),
            "Cq̇ {cq} vs Christoffel {christoffel}"
        );
        assert!((cq - c * qdot).norm() < 1e-12 * (1.0 + cq.norm()));
    }
}

#[test]
fn gravity_is_gradient_of_potential() {
    let m = model();
    let h = 1e-6;
    for (q, _) in workspace_states(200) {
        let g = m.terms(&q, &Vector3::zeros()).unwrap().gravity;
        for i in 0..3 {
            let mut dq = Vector3::zeros();
            dq[i] = h;
            let vp = m.energy(&(q + dq), &Vector3::zeros()).unwrap().1;
            let vm = m.energy(&(q - dq), &Vector3::zeros()).unwrap().1;
            let fd = (vp - vm) / (2.0 * h);
            assert!(rel(g[i], fd) < 1e-7, "G[{i}] = {} vs {fd}", g[i]);
        }
    }
}

fn free_plant(model: DeltaModel, initial: PlantState) -> Plant {
    let knobs = PlantKnobs {
        disturbance_gain: 0.0,
        ..PlantKnobs::PAPER
    };
    Plant::from_model(model, knobs, 100.0, 0.0005, initial).unwrap()
}

fn energy_drift(model: DeltaModel, initial: PlantState, seconds: f64) -> (f64, f64) {
    let mut plant = free_plant(model, initial);
    let total = |s: &PlantState| {
        let (t, v) = model.energy(&s.q, &s.qdot).unwrap();
        (t + v, t)
    };
    let (e0, _) = total(plant.state());
    let mut max_drift: f64 = 0.0;
    let mut max_kinetic: f64 = 0.0;
    for _ in 0..(seconds / 0.0005).round() as usize {
        plant.step(&Vector3::zeros()).unwrap();
        let (e, t) = total(plant.state());
        max_drift = max_drift.max((e - e0).abs());
        max_kinetic = max_kinetic.max(t);
    }
    (max_drift, max_kinetic)
}

#[test]
fn energy_conserved_falling_under_gravity() {
    let q0 = kin().ik(&Vector3::from(HOME)).unwrap();
    let (drift, kinetic) = energy_drift(
        model(),
        PlantState {
            q: q0,
            qdot: Vector3::zeros(),
        },
        0.25,
    );
    assert!(
        kinetic > 0.1,
        "the arms should have fallen (T = {kinetic} J)"
    );
    assert!(
        drift < 1e-6 * kinetic,
        "drift {drift:e} J for T = {kinetic} J"
    );
}

#[test]
fn energy_conserved_spinning_without_gravity() {
    let mut lumped = *model().lumped();
    lumped.gravity = 0.0;
    let m = DeltaModel::from_lumped(kin(), lumped);
    let q0 = kin().ik(&Vector3::new(0.02, -0.03, -0.95)).unwrap();
    let state = PlantState {
        q: q0,
        qdot: Vector3::new(0.3, -0.2, 0.1),
    };
    let (drift, kinetic) = energy_drift(m, state, 1.0);
    assert!(
        drift < 1e-6 * kinetic,
        "drift {drift:e} J for T = {kinetic} J"
    );
}
