//! A trip of the drives in the middle of a move, against the real plant: the law frozen while the
//! brakes hold the joints, then a bumpless resume from the measured pose. Deterministic: the
//! closed loop of `delta_sim::run`, with [`ControllerCore`] in the controller's place.

use delta_config::CellConfig;
use delta_control::{Controller, ControllerKind};
use delta_controller::{ControllerCore, HandoverLimits};
use delta_protocol::{Epoch, Header, JointSetpoint, SETPOINT_CHUNK_LEN, SetpointChunk};
use delta_robot::{DeltaModel, PlantState, Vector3};
use delta_sim::SimSetup;
use std::path::Path;

/// Cycles of the door path tracked before the trip: mid-move, the robot at speed.
const TRIP_AT: u64 = 1500;
/// The drives stay tripped 2 s at 2 kHz.
const FROZEN_CYCLES: u64 = 4000;
/// Torques after the resume checked against the holding torque.
const CHECKED: u64 = 200;

fn shipped() -> CellConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/delta-rt.toml");
    CellConfig::load(&path).expect("the shipped configuration loads")
}

fn setup(cfg: &CellConfig, profile: &str, controller: ControllerKind) -> SimSetup {
    SimSetup {
        geometry: cfg.robot.geometry,
        mass: cfg.robot.mass,
        knobs: *cfg.scenario("paper").unwrap(),
        gains: *cfg.profile(profile).unwrap(),
        controller,
        trajectory: *cfg.trajectory("door").unwrap(),
        period_s: cfg.cell.control_period_s,
        torque_limit_nm: cfg.cell.torque_limit_nm,
        duration_s: 4.0,
    }
}

/// The door path's setpoints from cycle `first`, as a planner would send them.
fn chunk(setup: &SimSetup, first: u64) -> SetpointChunk {
    let kin = *setup.nominal_model().kinematics();
    let mut c = SetpointChunk::empty(Header::new(0, 1, Epoch::from_raw(7).unwrap()), first);
    c.count = SETPOINT_CHUNK_LEN as u32;
    for (i, p) in c.points.iter_mut().enumerate() {
        let t = (first + i as u64) as f64 * setup.period_s;
        let r = setup.trajectory.joint_reference(&kin, t).unwrap();
        *p = JointSetpoint {
            q: r.q.into(),
            qdot: r.qdot.into(),
            qddot: r.qddot.into(),
        };
    }
    c
}

fn core(cfg: &CellConfig, setup: &SimSetup) -> ControllerCore {
    let c = &cfg.runtime.controller;
    ControllerCore::new(
        Controller::new(
            setup.controller,
            &setup.gains,
            setup.nominal_model(),
            setup.period_s,
        ),
        setup.period_s,
        setup.torque_limit_nm,
        HandoverLimits {
            deceleration_radps2: c.hold_deceleration_radps2,
            position_tolerance_rad: c.continuity_position_rad,
            velocity_tolerance_radps: c.continuity_velocity_radps,
        },
    )
}

#[test]
fn a_law_frozen_through_a_trip_resumes_at_the_holding_torque_with_its_gains_unchanged() {
    let cfg = shipped();
    for (profile, kind) in ["recommended", "table1"]
        .into_iter()
        .flat_map(|p| ControllerKind::ALL.map(|k| (p, k)))
    {
        let mut setup = setup(&cfg, profile, kind);
        // Without its dead zone the adaptation moves B̂0, B̂1 before the trip on this path, so
        // that keeping them through the freeze is something to check.
        setup.gains.abf_ntsmc.adaptation_dead_zone = 0.0;
        let mut plant = setup.build_plant().unwrap();
        let mut core = core(&cfg, &setup);
        let model: DeltaModel = setup.nominal_model();
        for k in 0..TRIP_AT {
            if core.ring().get(k).is_none() {
                core.offer(&chunk(&setup, k));
            }
            let out = core.step(k, &plant.measure()).unwrap();
            plant.step(&out.tau).unwrap();
        }
        let speed = plant.measure().qdot.norm();
        assert!(
            speed > 0.2,
            "{profile}/{kind:?}: tripped mid-move ({speed} rad/s)"
        );

        // The drives trip: brakes in, no torque; the planner goes on streaming.
        core.freeze();
        let at_trip = core.diagnostics();
        if kind == ControllerKind::AbfNtsmc {
            assert!(
                at_trip.b0 > 0.0,
                "{profile}: the adaptation ran before the trip"
            );
        }
        plant.set_brakes(true);
        for k in TRIP_AT..TRIP_AT + FROZEN_CYCLES {
            if core.ring().get(k).is_none() {
                core.offer(&chunk(&setup, k));
            }
            plant.step(&Vector3::zeros()).unwrap();
        }
        assert_eq!(
            core.diagnostics(),
            at_trip,
            "{profile}/{kind:?}: nothing adapted while frozen"
        );

        // Reset: the law resumes on the braked pose; the drives release with the first torque.
        let resume_at = TRIP_AT + FROZEN_CYCLES;
        let pose: PlantState = plant.measure();
        let holding = model.gravity(&pose.q).unwrap();
        core.resume(resume_at, &pose, &holding);
        let resumed = core.diagnostics();
        assert_eq!(
            (resumed.b0, resumed.b1),
            (at_trip.b0, at_trip.b1),
            "{profile}/{kind:?}: gains as at the trip"
        );
        plant.set_brakes(false);
        for k in resume_at..resume_at + CHECKED {
            // The stream the robot left is not taken up again: it is elsewhere now.
            if core.ring().get(k).is_none() {
                core.offer(&chunk(&setup, k));
            }
            let out = core.step(k, &plant.measure()).unwrap();
            let off = (out.tau - holding).norm();
            assert!(
                off <= 0.1 * holding.norm(),
                "{profile}/{kind:?}: torque {:?} at cycle {} of the resume is {off:.3} N·m off the holding \
                 torque {:?} ({:.3} N·m allowed)",
                out.tau,
                k - resume_at,
                holding,
                0.1 * holding.norm()
            );
            plant.step(&out.tau).unwrap();
        }
        let drift = (plant.measure().q - pose.q).norm();
        assert!(
            drift < 0.01,
            "{profile}/{kind:?}: held where it stopped ({drift} rad)"
        );
    }
}
