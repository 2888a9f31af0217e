//! Identification of a simulated robot whose true parameters are known: the `identify` scenario
//! of the shipped configuration (payload, arm, forearm and plate masses off by 10 %, robust
//! friction, 20-bit encoders, the 2 N·m disturbance), driven through the excitation job by
//! ABF-NTSMC on the nominal model, in the offline closed loop that a lockstep cell reproduces.

use delta_config::CellConfig;
use delta_control::ControllerKind;
use delta_identify::{ExciteOptions, IdentifyError, Options, Segment, design, identify};
use delta_robot::dynamics::LumpedParams;
use delta_sim::SimSetup;
use delta_trajectory::{DoorPath, Trajectory};
use std::path::PathBuf;

fn cell() -> CellConfig {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/delta-rt.toml");
    CellConfig::load(&path).unwrap()
}

/// The log of `duration_s` of the excitation on the `identify` plant, as the I/O process reports
/// it: state k with the torque applied over the period that ended at t_k.
fn excitation_log(cell: &CellConfig, duration_s: f64) -> Segment {
    let excitation = design(
        cell,
        &ExciteOptions {
            duration_s,
            ..ExciteOptions::default()
        },
    )
    .unwrap();
    let setup = SimSetup {
        geometry: cell.robot.geometry,
        mass: cell.robot.mass,
        knobs: *cell.scenario("identify").unwrap(),
        gains: *cell.profile("recommended").unwrap(),
        controller: ControllerKind::AbfNtsmc,
        trajectory: Trajectory::Door(DoorPath::SPEC),
        period_s: cell.cell.control_period_s,
        torque_limit_nm: cell.cell.torque_limit_nm,
        duration_s,
    };
    let mut segment = Segment::default();
    let mut previous_tau = None;
    delta_sim::run_with(&setup, &cell.robot.mass, &excitation.plan, |rec| {
        if let Some(tau) = previous_tau {
            segment.push(rec.measured.q.into(), rec.measured.qdot.into(), tau);
        }
        previous_tau = Some(rec.tau.into());
    })
    .unwrap();
    segment
}

fn relative(got: f64, want: f64) -> f64 {
    (got - want).abs() / want.abs()
}

#[test]
fn a_20_s_excitation_recovers_the_masses_within_3_percent_and_the_friction_within_10() {
    let cell = cell();
    let knobs = *cell.scenario("identify").unwrap();
    let log = excitation_log(&cell, 20.0);
    let mut options = Options::new(cell.cell.control_period_s, cell.cell.torque_limit_nm);
    options.coulomb_smoothing_radps = knobs.coulomb_smoothing_radps;
    let id = identify(
        &delta_robot::DeltaKinematics::new(cell.robot.geometry),
        &[log],
        &options,
    )
    .unwrap();
    let truth = LumpedParams::new(
        &cell.robot.geometry,
        &knobs.true_mass(&cell.robot.mass),
        knobs.extra_payload_kg,
    );
    let m = &id.model;
    eprintln!(
        "cond {:.1}, rms {:?}, used {}, saturated {}\n{m:#?}\ntruth {truth:?}",
        id.condition_number, id.residual_rms_nm, id.samples_used, id.samples_saturated
    );
    for (name, got, want) in [
        ("arm_inertia_kgm2", m.arm_inertia_kgm2, truth.i_arm),
        (
            "arm_static_moment_kgm",
            m.arm_static_moment_kgm,
            truth.k_arm,
        ),
        ("platform_mass_kg", m.platform_mass_kg, truth.m_p),
    ] {
        assert!(
            relative(got, want) < 0.03,
            "{name}: identified {got}, true {want}"
        );
    }
    for j in 0..3 {
        let coulomb = m.coulomb_friction_nm[j];
        let viscous = m.viscous_friction_nms_per_rad[j];
        assert!(
            relative(coulomb, knobs.coulomb_friction_nm) < 0.10,
            "joint {j}: Coulomb {coulomb}, true {}",
            knobs.coulomb_friction_nm
        );
        assert!(
            relative(viscous, knobs.viscous_friction_nms_per_rad) < 0.10,
            "joint {j}: viscous {viscous}, true {}",
            knobs.viscous_friction_nms_per_rad
        );
    }
    // The nominal model is off by more than the tolerance: the fit did recover something.
    let nominal = LumpedParams::new(&cell.robot.geometry, &cell.robot.mass, 0.0);
    assert!(relative(nominal.m_p, truth.m_p) > 0.2);
}

#[test]
fn a_short_or_still_log_is_refused() {
    let cell = cell();
    let kin = delta_robot::DeltaKinematics::new(cell.robot.geometry);
    let options = Options::new(cell.cell.control_period_s, cell.cell.torque_limit_nm);
    let log = excitation_log(&cell, 1.5);
    let e = identify(&kin, std::slice::from_ref(&log), &options).unwrap_err();
    assert!(matches!(e, IdentifyError::TooShort { .. }), "{e}");
    assert!(e.to_string().contains("at least 2 s"), "{e}");
    // Standing still (the first station held for 4 s): nothing but gravity and the offsets moves.
    let still = Segment {
        q: vec![log.q[0]; 8000],
        qdot: vec![[0.0; 3]; 8000],
        tau: vec![log.tau[0]; 8000],
    };
    let e = identify(&kin, &[still], &options).unwrap_err();
    match &e {
        IdentifyError::NotExciting { limit, .. } => assert_eq!(*limit, 200.0),
        other => panic!("{other}"),
    }
    assert!(e.to_string().contains("allowed: <= 200"), "{e}");
}
