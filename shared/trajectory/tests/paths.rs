//! The reference paths against CONTROL.md §4 and §2.6: continuity, analytic derivatives versus
//! numerical differentiation, the printed extremes, and the inverse-dynamics torque variation
//! baselines of §9.

use delta_robot::{DeltaKinematics, DeltaModel, Geometry, MassParams, Vector3, WorkspaceLimits};
use delta_trajectory::{CirclePath, DoorPath, Trajectory, WorkspaceError, joint_reference};

const TS: f64 = 0.0005;

fn paths() -> [(&'static str, Trajectory); 2] {
    [
        ("door", Trajectory::Door(DoorPath::SPEC)),
        ("circle", Trajectory::Circle(CirclePath::SPEC)),
    ]
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn cartesian_derivatives_match_numerical_differentiation() {
    let h = 1e-5;
    for (name, path) in paths() {
        for k in 0..2000 {
            let t = 0.003 + k as f64 * 0.005;
            let s = path.sample(t);
            let (sp, sm) = (path.sample(t + h), path.sample(t - h));
            let v_fd = (sp.p - sm.p) / (2.0 * h);
            let a_fd = (sp.v - sm.v) / (2.0 * h);
            assert!(
                (s.v - v_fd).norm() < 1e-6,
                "{name} V at t={t}: {} vs {}",
                s.v,
                v_fd
            );
            assert!(
                (s.a - a_fd).norm() < 1e-4,
                "{name} A at t={t}: {} vs {}",
                s.a,
                a_fd
            );
        }
    }
}

#[test]
fn paths_are_c2_and_start_at_rest() {
    for (name, path) in paths() {
        let s0 = path.sample(0.0);
        assert_eq!(s0.v, Vector3::zeros(), "{name}");
        // No jumps anywhere: consecutive samples at 0.5 ms differ by O(Ts).
        let mut prev = s0;
        for k in 1..20000 {
            let s = path.sample(k as f64 * TS);
            assert!(
                (s.p - prev.p).norm() < 2.0 * TS,
                "{name} position jump at k={k}"
            );
            assert!(
                (s.v - prev.v).norm() < 10.0 * TS,
                "{name} velocity jump at k={k}"
            );
            assert!(
                (s.a - prev.a).norm() < 300.0 * TS,
                "{name} acceleration jump at k={k}"
            );
            prev = s;
        }
    }
}

#[test]
fn door_peaks_match_spec() {
    let path = DoorPath::SPEC;
    let (mut vmax, mut amax): (f64, f64) = (0.0, 0.0);
    for k in 0..20000 {
        let s = path.sample(k as f64 * TS);
        vmax = vmax.max(s.v.norm());
        amax = amax.max(s.a.norm());
    }
    assert!((vmax - 0.99).abs() < 0.01, "peak speed {vmax}");
    assert!((amax - 5.5).abs() < 0.1, "peak acceleration {amax}");
    // Four back-and-forth moves in 10 s: at Pa at t = 0, 2.5, 5, 7.5.
    for c in 0..4 {
        let p = path.sample(c as f64 * 2.5).p;
        assert!((p - Vector3::from(path.start_m)).norm() < 1e-12);
        let p = path.sample(c as f64 * 2.5 + 1.0).p;
        assert!((p - Vector3::from(path.end_m)).norm() < 1e-12);
    }
}

#[test]
fn joint_reference_matches_numerical_differentiation() {
    let kin = DeltaKinematics::new(Geometry::RL5);
    for (name, path) in paths() {
        let reference = |k: usize| path.joint_reference(&kin, k as f64 * TS).unwrap();
        let (mut dv, mut da) = (Vec::new(), Vec::new());
        for k in 1..19999 {
            let (r, rp, rm) = (reference(k), reference(k + 1), reference(k - 1));
            let v_fd = (rp.q - rm.q) / (2.0 * TS);
            let a_fd = (rp.q - r.q * 2.0 + rm.q) / (TS * TS);
            dv.push((r.qdot - v_fd).amax());
            da.push((r.qddot - a_fd).amax());
        }
        let (mv, ma) = (median(dv.clone()), median(da.clone()));
        // CONTROL.md §4.4: they agree to 7e-6 rad/s and 2e-5 rad/s² median.
        assert!(mv < 1e-5, "{name}: median q̇ difference {mv:e}");
        assert!(ma < 5e-5, "{name}: median q̈ difference {ma:e}");
        assert!(
            dv.iter().cloned().fold(0.0, f64::max) < 1e-4,
            "{name}: max q̇ difference"
        );
        assert_eq!(reference(0).qdot, Vector3::zeros(), "{name} starts at rest");
    }
}

#[test]
fn reference_paths_stay_inside_spec_workspace_bounds() {
    let mut q_lo = f64::INFINITY;
    let mut q_hi = f64::NEG_INFINITY;
    for (name, path) in paths() {
        let report = path
            .check_workspace(&Geometry::RL5, &WorkspaceLimits::SPEC, TS)
            .unwrap();
        // CONTROL.md §2.6 for both paths: θ ∈ [0.025, 0.558], μ_I ≥ 0.89, μ_II ≥ 0.69, cond ≤ 2.13,
        // printed rounded to two digits (measured here: μ_II 0.6863, cond 2.1347 on the door).
        assert!(report.mu_i_min >= 0.89, "{name}: {report:?}");
        assert!(report.mu_ii_min >= 0.685, "{name}: {report:?}");
        assert!(report.cond_j_max < 2.14, "{name}: {report:?}");
        q_lo = q_lo.min(report.q_min_rad);
        q_hi = q_hi.max(report.q_max_rad);
    }
    assert!(
        (q_lo - 0.025).abs() < 1e-3 && (q_hi - 0.558).abs() < 1e-3,
        "θ ∈ [{q_lo}, {q_hi}]"
    );
}

#[test]
fn workspace_check_rejects_an_unreachable_path() {
    let mut door = DoorPath::SPEC;
    door.end_m = [0.9, 0.0, -1.0];
    let err = Trajectory::Door(door)
        .check_workspace(&Geometry::RL5, &WorkspaceLimits::SPEC, TS)
        .unwrap_err();
    match err {
        WorkspaceError::Breach { t, .. } => assert!(t > 0.0 && t < 1.25, "{err}"),
        other => panic!("expected a breach, got {other}"),
    }
}

#[test]
fn workspace_check_refuses_degenerate_sampling() {
    let door = Trajectory::Door(DoorPath::SPEC);
    for period in [0.0, -1.0, f64::NAN, 1e-12] {
        let err = door
            .check_workspace(&Geometry::RL5, &WorkspaceLimits::SPEC, period)
            .unwrap_err();
        assert!(matches!(err, WorkspaceError::Sampling { .. }), "{err}");
    }
    let mut circle = CirclePath::SPEC;
    circle.rate_radps = -1.0;
    let err = Trajectory::Circle(circle)
        .check_workspace(&Geometry::RL5, &WorkspaceLimits::SPEC, TS)
        .unwrap_err();
    assert!(matches!(err, WorkspaceError::Sampling { .. }), "{err}");
}

#[test]
fn inverse_dynamics_torque_variation_matches_spec_baselines() {
    // CONTROL.md §9: TV(τ_id) door (728.1, 378.5, 627.1), circle (29.5, 32.1, 31.2) N·m over 10 s.
    let model = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
    let kin = *model.kinematics();
    let baselines = [[728.1, 378.5, 627.1], [29.5, 32.1, 31.2]];
    for ((name, path), want) in paths().into_iter().zip(baselines) {
        let mut tv = Vector3::zeros();
        let mut prev: Option<Vector3<f64>> = None;
        for k in 0..20000 {
            let t = k as f64 * TS;
            let sample = path.sample(t);
            let r = joint_reference(&kin, &sample).unwrap();
            let jac = kin.terms_at(&r.q, &sample.p).unwrap();
            let tau = model.terms_from(&jac, &r.qdot).inverse_dynamics(&r.qddot);
            if let Some(p) = prev {
                tv += (tau - p).abs();
            }
            prev = Some(tau);
        }
        for i in 0..3 {
            assert!(
                (tv[i] - want[i]).abs() < 0.1,
                "{name} TV(τ_id)[{i}] = {} want {}",
                tv[i],
                want[i]
            );
        }
    }
}
