//! The shipped configuration end to end: every law, both profiles, both scenarios and both paths
//! run through the offline closed loop and stay finite and bounded.

use delta_control::ControllerKind;
use delta_integration_tests::shipped_config;
use delta_sim::{SimSetup, run};

#[test]
fn every_shipped_combination_runs_finite() {
    let cfg = shipped_config();
    for (scenario, knobs) in &cfg.scenarios {
        for (profile, gains) in &cfg.profiles {
            for (path, trajectory) in &cfg.trajectories {
                for controller in ControllerKind::ALL {
                    let setup = SimSetup {
                        geometry: cfg.robot.geometry,
                        mass: cfg.robot.mass,
                        knobs: *knobs,
                        gains: *gains,
                        controller,
                        trajectory: *trajectory,
                        period_s: cfg.cell.control_period_s,
                        torque_limit_nm: cfg.cell.torque_limit_nm,
                        duration_s: 0.5,
                    };
                    let what = format!("{scenario}/{profile}/{path}/{}", controller.display_name());
                    let m = run(&setup, |_| {}).unwrap_or_else(|e| panic!("{what}: {e}"));
                    assert!(m.all_finite, "{what}: non-finite value");
                    assert_eq!(m.cycles, 1000, "{what}");
                    // Even the softest law keeps the arm within 0.2 rad of the reference.
                    assert!(m.max_error_rad.iter().all(|e| *e < 0.2), "{what}: {m:?}");
                }
            }
        }
    }
}
