//! `validate()` accepts plausible samples and names the field of an implausible one.

use delta_protocol::samples::NO_JOINT;
use delta_protocol::validate::{MAX_ABS_ANGLE, MAX_ABS_TORQUE};
use delta_protocol::{
    BackendKind, BeltRide, CONVEYORS_MAX, ClockKind, ControllerKind, ControllerMode,
    ControllerStatus, Epoch, FaultCode, FaultRecord, Field, Header, IoStatus, JointSetpoint,
    JointState, PROTOCOL_VERSION, PlannerVerdict, SETPOINT_CHUNK_LEN, SetpointChunk, TorqueCommand,
    ValidationError, WatchdogState,
};

fn header(k: u64) -> Header {
    Header::new(k, 1_000 + k, Epoch::from_raw(0xdead_beef).unwrap())
}

fn state() -> JointState {
    JointState::new(
        header(3),
        [0.1, -0.2, 0.3],
        [1.0, 0.0, -1.0],
        [0.5, 0.5, 0.5],
    )
}

#[test]
fn joint_state() {
    assert_eq!(state().validate(), Ok(()));

    let mut s = state();
    s.qdot[2] = f64::NAN;
    let err = s.validate().unwrap_err();
    assert!(matches!(
        err,
        ValidationError::NonFinite {
            sample: "JointState",
            field: Field {
                name: "qdot",
                point: None,
                joint: Some(2)
            },
            ..
        }
    ));
    assert!(
        err.to_string()
            .starts_with("JointState.qdot[2] = NaN is not finite"),
        "{err}"
    );

    let mut s = state();
    s.q[0] = MAX_ABS_ANGLE * 1.01;
    assert!(matches!(
        s.validate(),
        Err(ValidationError::OutOfRange {
            field: Field {
                name: "q",
                joint: Some(0),
                ..
            },
            ..
        })
    ));

    let mut s = state();
    s.tau_measured[1] = f64::NEG_INFINITY;
    assert!(matches!(
        s.validate(),
        Err(ValidationError::NonFinite {
            field: Field {
                name: "tau_measured",
                ..
            },
            ..
        })
    ));

    let mut s = state();
    s.header.protocol_version = PROTOCOL_VERSION + 1;
    assert!(matches!(
        s.validate(),
        Err(ValidationError::ProtocolVersion {
            found,
            expected: PROTOCOL_VERSION,
            ..
        }) if found == PROTOCOL_VERSION + 1
    ));
}

#[test]
fn torque_command() {
    let t = TorqueCommand::new(header(9), 42, [1.0, -2.0, 3.0]);
    assert_eq!(t.validate(), Ok(()));

    let mut bad = t;
    bad.tau[1] = MAX_ABS_TORQUE + 1.0;
    assert!(matches!(
        bad.validate(),
        Err(ValidationError::OutOfRange {
            field: Field {
                name: "tau",
                joint: Some(1),
                ..
            },
            ..
        })
    ));

    let mut bad = t;
    bad.state_epoch = 0;
    assert!(matches!(
        bad.validate(),
        Err(ValidationError::MissingEpoch { .. })
    ));

    let mut bad = t;
    bad.header.epoch = 0;
    assert!(matches!(
        bad.validate(),
        Err(ValidationError::MissingEpoch {
            sample: "TorqueCommand"
        })
    ));
}

fn chunk(count: u32) -> SetpointChunk {
    let mut c = SetpointChunk::empty(header(10), 20);
    for (i, p) in c.points.iter_mut().enumerate().take(count as usize) {
        *p = JointSetpoint {
            q: [0.01 * i as f64; 3],
            qdot: [0.1; 3],
            qddot: [1.0; 3],
        };
    }
    c.count = count;
    c
}

#[test]
fn setpoint_chunk() {
    assert_eq!(chunk(1).validate(), Ok(()));
    assert_eq!(chunk(SETPOINT_CHUNK_LEN as u32).validate(), Ok(()));
    assert_eq!(chunk(5).end_cycle(), 25);
    assert_eq!(chunk(5).valid_points().len(), 5);

    assert_eq!(
        chunk(0).validate(),
        Err(ValidationError::SetpointCount { count: 0, max: 32 })
    );
    let mut c = chunk(4);
    c.count = 33;
    assert_eq!(
        c.validate(),
        Err(ValidationError::SetpointCount { count: 33, max: 32 })
    );
    assert_eq!(
        c.valid_points().len(),
        32,
        "valid_points never reads past the array"
    );

    let mut c = chunk(4);
    c.first_cycle = u64::MAX - 1;
    assert!(matches!(
        c.validate(),
        Err(ValidationError::CycleOverflow { count: 4, .. })
    ));

    let mut c = chunk(8);
    c.points[6].qddot[1] = f64::NAN;
    let err = c.validate().unwrap_err();
    assert!(
        err.to_string()
            .starts_with("SetpointChunk.points[6].qddot[1] = NaN"),
        "{err}"
    );

    // Garbage past `count` is ignored.
    let mut c = chunk(2);
    c.points[5].q[0] = f64::NAN;
    assert_eq!(c.validate(), Ok(()));
}

fn status() -> ControllerStatus {
    let mut s = ControllerStatus::new(
        header(11),
        ControllerKind::AbfNtsmc,
        ControllerMode::Tracking,
    );
    s.reference = JointSetpoint::at_rest([0.1, 0.2, 0.3]);
    s.error = [1e-3, -1e-3, 0.0];
    s.sliding = [0.01, 0.02, 0.03];
    s.b0 = 2.0;
    s.b1 = 0.5;
    s.slack_ns = -1_000;
    s.planner_verdict = PlannerVerdict::Accepted.code();
    s
}

#[test]
fn controller_status() {
    let s = status();
    assert_eq!(s.validate(), Ok(()));
    assert_eq!(s.law(), Ok(ControllerKind::AbfNtsmc));
    assert_eq!(s.mode(), Ok(ControllerMode::Tracking));
    assert_eq!(s.planner_verdict(), Ok(PlannerVerdict::Accepted));

    let mut bad = s;
    bad.law = 0;
    assert_eq!(
        bad.validate(),
        Err(ValidationError::UnknownCode {
            sample: "ControllerStatus",
            field: "law",
            code: 0
        })
    );
    let mut bad = s;
    bad.mode = 99;
    assert!(matches!(
        bad.validate(),
        Err(ValidationError::UnknownCode {
            field: "mode",
            code: 99,
            ..
        })
    ));

    let mut bad = s;
    bad.reference.qdot[0] = f64::INFINITY;
    let err = bad.validate().unwrap_err();
    assert!(
        err.to_string()
            .starts_with("ControllerStatus.reference.qdot[0] = inf"),
        "{err}"
    );

    let mut bad = s;
    bad.b1 = f64::NAN;
    assert!(matches!(
        bad.validate(),
        Err(ValidationError::NonFinite {
            field: Field { name: "b1", .. },
            ..
        })
    ));

    // A NaN is the fact a NonFiniteInput fault reports; elsewhere the value must be finite.
    let mut f = s;
    f.fault = FaultRecord::new(FaultCode::NonFiniteInput, 11, Some(2), f64::NAN, 0.0);
    assert_eq!(f.validate(), Ok(()));
    f.fault.code = FaultCode::TorqueLimit.code();
    assert!(matches!(
        f.validate(),
        Err(ValidationError::NonFinite {
            field: Field {
                name: "fault.value",
                ..
            },
            ..
        })
    ));
    f.fault = FaultRecord::new(FaultCode::TorqueLimit, 11, None, 12.0, 10.0);
    assert_eq!(f.fault.joint, NO_JOINT);
    assert!(f.fault.is_fault());
    assert_eq!(f.validate(), Ok(()));
    f.fault.joint = 3;
    assert!(matches!(
        f.validate(),
        Err(ValidationError::UnknownCode {
            field: "fault.joint",
            code: 3,
            ..
        })
    ));
    f.fault.joint = 0;
    f.fault.code = 500;
    assert!(matches!(
        f.validate(),
        Err(ValidationError::UnknownCode {
            field: "fault.code",
            code: 500,
            ..
        })
    ));
}

#[test]
fn io_status() {
    let mut s = IoStatus::new(
        header(12),
        BackendKind::Simulation,
        ClockKind::Lockstep,
        250_000,
    );
    assert_eq!(s.validate(), Ok(()));
    assert_eq!(s.watchdog(), Ok(WatchdogState::Disarmed));
    assert_eq!(s.backend(), Ok(BackendKind::Simulation));
    assert_eq!(s.clock(), Ok(ClockKind::Lockstep));
    s.drives_enabled = 0b111;
    assert_eq!(s.validate(), Ok(()));
    s.drives_enabled = 0b1000;
    assert!(matches!(
        s.validate(),
        Err(ValidationError::InvalidBits {
            field: "drives_enabled",
            ..
        })
    ));
    s.drives_enabled = 0;
    s.clock = 0;
    assert!(matches!(
        s.validate(),
        Err(ValidationError::UnknownCode { field: "clock", .. })
    ));
}

#[test]
fn codes_round_trip() {
    for l in ControllerKind::ALL {
        assert_eq!(ControllerKind::from_code(l.code()), Some(l));
    }
    for &m in ControllerMode::ALL {
        assert_eq!(ControllerMode::from_code(m.code()), Some(m));
    }
    for &f in FaultCode::ALL {
        assert_eq!(FaultCode::from_code(f.code()), Some(f));
    }
    for &w in WatchdogState::ALL {
        assert_eq!(WatchdogState::from_code(w.code()), Some(w));
    }
    assert_eq!(ControllerKind::from_code(5), None);
}

#[test]
fn logger_status_validation() {
    use delta_protocol::{Epoch, Header, LoggerState, LoggerStatus};
    let s = LoggerStatus::new(Header::new(3, 1, Epoch::generate()), true);
    assert_eq!(s.validate(), Ok(()));
    assert!(s.paces());
    assert_eq!(s.logger_state(), Ok(LoggerState::Logging));
    assert_eq!(s.drained_cycle, u64::MAX, "nothing drained yet");
    let mut bad = s;
    bad.state = 9;
    assert!(bad.validate().unwrap_err().to_string().contains("state"));
    let mut bad = s;
    bad.pace = 2;
    assert!(bad.validate().unwrap_err().to_string().contains("pace"));
}

#[test]
fn the_machine_verdict_is_a_coded_enum() {
    use delta_protocol::MachineVerdict;
    let mut s = status();
    assert_eq!(s.machine_verdict(), Ok(MachineVerdict::NotRun));
    for &v in MachineVerdict::ALL {
        s.machine_verdict = v.code();
        assert_eq!(s.machine_verdict(), Ok(v));
        assert_eq!(s.validate(), Ok(()));
    }
    assert_eq!(
        MachineVerdict::ALL
            .iter()
            .map(|v| v.text())
            .collect::<Vec<_>>(),
        ["not run", "fit", "degraded", "unfit"]
    );
    s.machine_verdict = 4;
    assert_eq!(
        s.validate(),
        Err(ValidationError::UnknownCode {
            sample: "ControllerStatus",
            field: "machine_verdict",
            code: 4
        })
    );
}

#[test]
fn a_state_carries_at_most_conveyors_max_belt_counts() {
    let s = state().with_belts(&[7, u32::MAX]);
    assert_eq!(s.validate(), Ok(()));
    assert_eq!(
        (s.belt_count(0), s.belt_count(1), s.belt_count(2)),
        (Some(7), Some(u32::MAX), None)
    );
    let mut s = state();
    s.belts = CONVEYORS_MAX as u32 + 1;
    let err = s.validate().unwrap_err();
    assert!(
        err.to_string()
            .starts_with("JointState.belts = 5 is not below 5"),
        "{err}"
    );
}

#[test]
fn a_ride_names_its_weight_rate_speed_or_conveyor_when_implausible() {
    let ride = BeltRide {
        weight: 0.5,
        weight_rate: 2.0,
        speed_mps: 0.4,
        count: 123,
        conveyor: 1,
    };
    let mut c = chunk(4);
    c.rides[2] = ride;
    assert_eq!(c.validate(), Ok(()));
    // Rides past `count` are not read.
    c.rides[5].weight = f64::NAN;
    assert_eq!(c.validate(), Ok(()));

    for (bad, field) in [
        (
            BeltRide {
                weight: 1.5,
                ..ride
            },
            "rides.weight",
        ),
        (
            BeltRide {
                weight: -0.1,
                ..ride
            },
            "rides.weight",
        ),
        (
            BeltRide {
                weight: f64::NAN,
                ..ride
            },
            "rides.weight",
        ),
        (
            BeltRide {
                weight_rate: f64::INFINITY,
                ..ride
            },
            "rides.weight_rate",
        ),
        (
            BeltRide {
                speed_mps: 1e3,
                ..ride
            },
            "rides.speed_mps",
        ),
        (
            BeltRide {
                conveyor: CONVEYORS_MAX as u32,
                ..ride
            },
            "rides.conveyor",
        ),
    ] {
        let mut c = chunk(4);
        c.rides[3] = bad;
        let err = c.validate().unwrap_err().to_string();
        assert!(
            err.starts_with(&format!("SetpointChunk.points[3].{field} = ")),
            "{bad:?}: {err}"
        );
    }
}
